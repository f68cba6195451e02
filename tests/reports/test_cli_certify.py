import json
from pathlib import Path

import pytest

from flexcert.reports.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_certify_paper_example(tmp_path, capsys):
    out = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "single_joint.toml"), "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "flexcert-certificate/4" and d["verdict"] == "certified" and d["certified"] is True and d["coverage"] == "global"
    assert len(d["input_sha256"]) == 64 and d["toolkit_version"]
    assert d["solver"]["solver"] == "lemma-2 closed form" and d["solver"]["status"] == "optimal"
    assert d["solver"]["cross_check"]["status"] == "optimal"
    for c in d["conditions"]:
        assert set(c) >= {"name", "passed", "value", "threshold", "detail", "margin"}
    assert len(d["matrices"]["P"]) == 2 and d["gamma"] > 0
    for key in ("samples", "worst", "sigma_lower", "lambda_1", "lambda_2"):
        assert key in d["region"]
    assert any("UGAS" in g for g in d["guarantees"])


def test_not_certified_exits_1_and_lists_the_failed_condition(tmp_path, capsys):
    text = (EXAMPLES / "planar_2r.toml").read_text().replace("q_min = [-0.6, 0.6]", "q_min = [-0.6, -0.3]")
    cfg = tmp_path / "singular.toml"
    cfg.write_text(text)
    out = tmp_path / "cert.json"
    assert main(["certify", str(cfg), "--json", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("flexcert: not certified: jacobian_nonsingular")
    d = json.loads(out.read_text())
    assert d["certified"] is False and d["failed"][0] == "jacobian_nonsingular"


def test_certify_bad_region_exits_2(tmp_path, capsys):
    text = (EXAMPLES / "planar_2r.toml").read_text().replace("q_min = [-0.6, 0.6]", "q_min = [-0.6]")
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert main(["certify", str(cfg), "--json", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert err == "flexcert: error: region.q_min: expected 2 numbers, got 1\n"
    assert not (tmp_path / "c.json").exists()


def test_certify_prints_gamma_against_both_infima(tmp_path, capsys):
    """With a region back-off the summary gives γ against the backed-off infimum and against the one
    without back-off (what the margin costs), both from the certificate's own numbers."""
    import json

    out = tmp_path / "c.json"
    assert main(["certify", str(EXAMPLES / "planar_3r.toml"), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    text = capsys.readouterr().out
    free = d["solver"]["gamma_samples_infimum"]
    assert d["solver"]["region_backoff"] == 1.0 and free < d["gamma"]
    assert (f"γ/γ* = {d['margins']['gamma_to_infimum']:.4f} (γ* with the back-off κ = 1; without it γ* = {free:.4g}, "
            f"γ/γ* = {d['gamma'] / free:.3g})") in text


def _sp_config(tmp_path, hz):
    """examples/single_joint_robust.toml with the singular-perturbation controller at ``hz`` on a small box."""
    import math

    w = 2 * math.pi * hz
    text = (EXAMPLES / "single_joint_robust.toml").read_text()
    for old, new in (("stiffness = [355305.8]", f"stiffness = [{2.5 * w * w}]"),
                     ("damping = [1319.47]", f"damping = [{2 * 2.5 * 0.7 * w}]"),
                     ("q_min = [-3.1416]", "q_min = [-0.5]"), ("q_max = [3.1416]", "q_max = [0.7]"),
                     ("samples = 2000", "samples = 200"),
                     ('[verify]\ncontroller = "decoupling"', '[verify]\ncontroller = "singular-perturbation"')):
        assert old in text, old
        text = text.replace(old, new)
    cfg = tmp_path / f"sp_{hz}.toml"
    cfg.write_text(text)
    return cfg


@pytest.mark.heavy
def test_a_singular_perturbation_certificate_through_the_cli_and_its_reports(tmp_path, capsys):
    cfg, out = _sp_config(tmp_path, 4.0), tmp_path / "sp.json"
    html, pdf = tmp_path / "sp.html", tmp_path / "sp.pdf"
    assert main(["certify", str(cfg), "--json", str(out), "--quiet"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("CERTIFIED (coverage: box; implemented loop (singular-perturbation, 1000 Hz, delay 1): box")
    d = json.loads(out.read_text())
    assert d["implemented"]["coverage"] == "box" and d["implemented"]["parameters"]["stiffness_scale"] == \
        {"interval": [0.8, 1.2]}
    assert d["matrices"]["P"] is None and d["gamma"] is None
    assert not any(g.startswith("UGAS") for g in d["guarantees"]) and "No UGAS" in d["guarantees"][0]
    assert main(["report", str(out), "--html", str(html), "--pdf", str(pdf)]) == 0
    text = html.read_text()
    assert "singular-perturbation torque controller (10)" in text and "No UGAS" in text
    assert pdf.read_bytes().startswith(b"%PDF")


@pytest.mark.heavy
def test_a_singular_perturbation_gain_set_beyond_the_robust_limit_exits_1(tmp_path, capsys):
    assert main(["certify", str(_sp_config(tmp_path, 6.0)), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("flexcert: not certified: implemented_loop_stable") and "stiffness × 0.8" in err
