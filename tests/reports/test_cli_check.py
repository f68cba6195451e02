"""`flexcert check` and `flexcert report` on honest and forged certificates; inputs bound by hash (DESIGN §15)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from flexcert.reports import config as cfgmod
from flexcert.reports.cli import main

ROOT = Path(__file__).resolve().parents[2]
UR5 = ROOT / "sim" / "data" / "ur5.urdf"

UR5_JOINT = """\
[robot]
model = "urdf"
urdf = "{urdf}"

[joints]
stiffness = [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0]
motor_inertia = [0.6, 0.6, 0.4, 0.12, 0.12, 0.12]

[task]
space = "joint"

[impedance]
stiffness = [300.0, 300.0, 200.0, 50.0, 50.0, 50.0]
damping = [30.0, 30.0, 20.0, 5.0, 5.0, 5.0]

[torque]
Ks = [75.40, 75.40, 75.40, 75.40, 75.40, 75.40]
Kt = [-9208.8, -9208.8, -9208.8, -17542.1, -17542.1, -17542.1]
"""


@pytest.fixture(scope="module")
def ur5_certificate(tmp_path_factory):
    """A UR5 (its URDF copied next to the config) certified in joint space, the JSON in a folder of its own."""
    d = tmp_path_factory.mktemp("ur5")
    shutil.copy(UR5, d / "ur5.urdf")
    (d / "ur5.toml").write_text(UR5_JOINT.format(urdf="ur5.urdf"))
    (d / "out").mkdir()
    assert main(["certify", str(d / "ur5.toml"), "--json", str(d / "out" / "c.json"), "-q"]) == 0
    return d


@pytest.fixture(scope="module")
def planar_certificate(tmp_path_factory):
    d = tmp_path_factory.mktemp("planar")
    shutil.copy(ROOT / "examples" / "planar_2r.toml", d / "planar.toml")
    assert main(["certify", str(d / "planar.toml"), "--json", str(d / "c.json"), "-q"]) == 0
    return d


def _forged(src: Path, dst: Path, edit) -> Path:
    d = json.loads(src.read_text())
    edit(d)
    dst.write_text(json.dumps(d))
    return dst


def test_the_certificate_records_every_input_by_content_hash(ur5_certificate):
    import hashlib

    d = json.loads((ur5_certificate / "out" / "c.json").read_text())
    inputs = d["inputs"]
    assert inputs["config"]["path"] == "../ur5.toml"                          # relative to the certificate
    assert inputs["config"]["sha256"] == hashlib.sha256((ur5_certificate / "ur5.toml").read_bytes()).hexdigest()
    assert inputs["urdf"] == {"path": "ur5.urdf",
                              "sha256": hashlib.sha256((ur5_certificate / "ur5.urdf").read_bytes()).hexdigest()}
    assert {"flexcert", "numpy", "cvxpy", "pinocchio", "python-flint", "casadi", "scipy"} <= set(d["versions"])
    assert d["gains"]["Kd"] == np.diag([300.0, 300.0, 200.0, 50.0, 50.0, 50.0]).tolist()


def test_check_passes_an_honest_third_party_style_urdf_certificate(ur5_certificate, capsys):
    assert main(["check", str(ur5_certificate / "out" / "c.json"), "--full"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1].startswith("VALID: certified certificate re-checked")
    assert "ok   coverage" in out and "global" in out


def test_a_changed_link_mass_invalidates_the_certificate_and_report_refuses_it(ur5_certificate, tmp_path, capsys):
    d = tmp_path / "ur5"
    shutil.copytree(ur5_certificate, d)
    urdf = d / "ur5.urdf"
    urdf.write_text(urdf.read_text().replace('<mass value="3.7"/>', '<mass value="3.8"/>', 1))
    cert = d / "out" / "c.json"
    assert main(["check", str(cert), "-q"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid certificate: inputs: the urdf file ur5.urdf has SHA-256" in err
    html = tmp_path / "r.html"
    assert main(["report", str(cert), "--html", str(html)]) == 1
    assert "refusing to render an invalid certificate: inputs:" in capsys.readouterr().err
    assert not html.exists()


@pytest.mark.parametrize("edit, failed", [
    (lambda d: d["matrices"].update(P=(-np.asarray(d["matrices"]["P"])).tolist()), "P_positive_definite"),
    (lambda d: d["matrices"].update(P=(0.01 * np.asarray(d["matrices"]["P"])).tolist()), "lmi_blocks"),
    (lambda d: d["gains"].update(Dd=(1.5 * np.asarray(d["gains"]["Dd"])).tolist()), "gains"),
])
def test_check_and_report_refuse_a_forged_certificate(planar_certificate, tmp_path, capsys, edit, failed):
    def consistent(d):
        edit(d)
        P = np.asarray(d["matrices"]["P"])
        if np.all(np.linalg.eigvalsh(P) > 0):    # keep γ consistent with the forged P, so γ does not catch it
            kd = np.linalg.eigvalsh(np.asarray(d["gains"]["Kd"])).min()
            d["gamma"] = float(np.sqrt(np.linalg.eigvalsh(P[:2, :2]).max() / kd))

    cert = _forged(planar_certificate / "c.json", planar_certificate / f"forged_{failed}.json", consistent)
    assert main(["check", str(cert), "-q"]) == 1
    assert f"invalid certificate: {failed}: " in capsys.readouterr().err
    html = tmp_path / "r.html"
    assert main(["report", str(cert), "--html", str(html), "-q"]) == 1
    assert f"refusing to render an invalid certificate: {failed}:" in capsys.readouterr().err
    assert not html.exists()


def test_report_renders_an_honest_certificate_and_check_writes_json(planar_certificate, tmp_path, capsys):
    html, js = tmp_path / "r.html", tmp_path / "check.json"
    assert main(["report", str(planar_certificate / "c.json"), "--html", str(html), "-q"]) == 0
    assert "CERTIFIED" in html.read_text()
    assert main(["check", str(planar_certificate / "c.json"), "--full", "--json", str(js), "-q"]) == 0
    d = json.loads(js.read_text())
    assert d["format"] == "flexcert-check/1" and d["valid"] is True
    assert [c["name"] for c in d["checks"]][-1] == "coverage" and all(c["passed"] for c in d["checks"])


@pytest.mark.parametrize("content, message", [
    ('{"format": "flexcert-certificate/3", "verdict": "maybe", "certified": true, "coverage": "box", '
     '"conditions": [], "matrices": {}, "region": {}, "solver": {}, "robot": {}, "gains": {}}',
     "certificate.verdict: expected one of certified, not-certified, samples-only, got 'maybe'"),
    ('{"format": "flexcert-certificate/3", "verdict": "certified", "certified": "yes", "coverage": "box", '
     '"conditions": [], "matrices": {}, "region": {}, "solver": {}, "robot": {}, "gains": {}}',
     "certificate.certified: expected true or false"),
    ('{"format": "flexcert-certificate/3", "verdict": "certified", "certified": true, "coverage": "box", '
     '"conditions": [], "matrices": {"P": [["a"]]}, "region": {}, "solver": {}, "robot": {}, "gains": {}}',
     "certificate.matrices.P: expected a matrix of numbers"),
    ('{"format": "flexcert-certificate/3", "verdict": "certified", "certified": true, "coverage": "box", '
     '"conditions": [], "matrices": {}, "region": {}, "solver": {}, "robot": {}, "gains": {}, '
     '"implemented": {"controller": "decoupling"}}',
     "certificate.implemented: expected a table with controller, time and coverage"),
])
@pytest.mark.parametrize("command", ["check", "report"])
def test_a_json_that_is_not_a_certificate_is_bad_input(tmp_path, capsys, content, message, command):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    html = tmp_path / "r.html"
    args = [command, str(bad)] + (["--html", str(html)] if command == "report" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flexcert: error: {message}") and err.count("\n") == 1
    assert not html.exists()


def test_check_without_its_config_is_bad_input(planar_certificate, tmp_path, capsys):
    moved = tmp_path / "c.json"
    shutil.copy(planar_certificate / "c.json", moved)
    assert main(["check", str(moved)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexcert: error: --config: the certificate's config planar.toml is not found") and err.count("\n") == 1
    assert main(["check", str(moved), "--config", str(planar_certificate / "planar.toml"), "-q"]) == 0


def test_check_with_another_config_names_the_inputs(planar_certificate, capsys):
    assert main(["check", str(planar_certificate / "c.json"), "--config", str(ROOT / "examples" / "planar_3r.toml"),
                 "-q"]) == 1
    assert "invalid certificate: inputs: the config file" in capsys.readouterr().err


def test_a_nan_link_mass_is_bad_input_naming_the_urdf(tmp_path, capsys):
    shutil.copy(UR5, tmp_path / "ur5.urdf")
    urdf = tmp_path / "ur5.urdf"
    urdf.write_text(urdf.read_text().replace('<mass value="3.7"/>', '<mass value="nan"/>', 1))
    (tmp_path / "ur5.toml").write_text(UR5_JOINT.format(urdf="ur5.urdf"))
    out = tmp_path / "c.json"
    assert main(["certify", str(tmp_path / "ur5.toml"), "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == ("flexcert: error: robot.urdf: ur5.urdf: link 'shoulder_link' <mass>: value='nan' is not "
                   "finite\n")
    assert not out.exists()


def test_tune_writes_the_urdf_relative_to_its_output(tmp_path):
    (tmp_path / "robots").mkdir()
    (tmp_path / "gains").mkdir()
    shutil.copy(UR5, tmp_path / "robots" / "ur5.urdf")
    spec = UR5_JOINT.format(urdf="robots/ur5.urdf").split("[impedance]")[0] + (
        "[impedance]\nbandwidth_hz = [2.0]\ndamping_ratio = [0.7]\nnominal_q = [0.0, -1.2, 1.4, -1.6, 1.5, -1.57]\n\n[torque]\nbandwidth_hz = [20.0]\n"
        "damping_ratio = [0.3]\n")
    (tmp_path / "spec.toml").write_text(spec)
    link = tmp_path / "link.toml"
    link.symlink_to(tmp_path / "spec.toml")
    assert main(["tune", str(link), "-o", str(tmp_path / "gains" / "g.toml"), "-q"]) == 0
    text = (tmp_path / "gains" / "g.toml").read_text()
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    assert 'urdf = "../robots/ur5.urdf"' in body and str(tmp_path) not in body
    assert "spec.toml" not in text                                # the symlink is not resolved, not even in the header
    cfg = cfgmod.load_config(tmp_path / "gains" / "g.toml")
    assert cfgmod.input_files(cfg)["urdf"]["sha256"] == cfgmod.input_files(cfgmod.load_config(link))["urdf"]["sha256"]


def test_a_campaign_is_identified_by_its_urdf_content_too(tmp_path):
    from flexcert.reports.campaign import _campaign_sha

    shutil.copy(UR5, tmp_path / "ur5.urdf")
    (tmp_path / "ur5.toml").write_text(UR5_JOINT.format(urdf="ur5.urdf"))
    before = _campaign_sha(cfgmod.load_config(tmp_path / "ur5.toml"))
    urdf = tmp_path / "ur5.urdf"
    urdf.write_text(urdf.read_text().replace('<mass value="3.7"/>', '<mass value="3.8"/>', 1))
    assert _campaign_sha(cfgmod.load_config(tmp_path / "ur5.toml")) != before
