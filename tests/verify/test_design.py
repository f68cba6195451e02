"""`verify.design` (DESIGN §14): the fastest certified bandwidth, never above the true robust limit."""

import dataclasses
import importlib
import math
import os
from pathlib import Path

import numpy as np
import pytest

from flexcert import sim, tuning, verify
from flexcert.reports.cli import main
from helpers import decode_design_gains, design_family

design_module = importlib.import_module("flexcert.verify.design")   # the module (verify.design is the function)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ROBOT = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
REGION = verify.Box([-3.1416], [3.1416], samples=200)
STIFFNESS = tuning.Interval(0.8, 1.2)
IMPLEMENTED = dict(rate_hz=1000.0, delay_samples=1, plant=tuning.PlantError(stiffness_scale=STIFFNESS))


make = design_family          # Table I's spec with the impedance at b Hz (ξ 0.7), the torque loop 18 Hz, ξ_z 0.2


def _robust_limit_by_eigenvalues(controller: str, family=make, points=(73, 9), tolerance=1e-4) -> float:
    """Second method: the sampled loop's spectral radius (tuning.loop_stability, no interval arithmetic, no
    search of the design) on a dense grid of set points × true stiffnesses; bisection on the bandwidth for the
    first one where any grid point is unstable."""
    timing = sim.Timing(1000.0, 1)
    qs = np.linspace(-math.pi, math.pi, points[0])
    scales = np.linspace(0.8, 1.2, points[1])

    def stable(b):
        gains = family(b)
        return all(tuning.loop_stability(ROBOT, gains, controller, [q], timing,
                                         tuning.PlantError(stiffness_scale=k)).stable for q in qs for k in scales)

    lo, hi = 1.0, 200.0
    assert stable(lo) and not stable(hi)
    while hi / lo - 1 > tolerance:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@pytest.mark.heavy
@pytest.mark.parametrize("controller", ["decoupling", "singular-perturbation"])
def test_the_designed_bandwidth_is_just_below_the_true_robust_limit(controller):
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, make, (1.0, 200.0), REGION, controller=controller, **IMPLEMENTED)
    truth = _robust_limit_by_eigenvalues(controller)
    assert result.success and result.status == 0
    assert 0.97 * truth <= result.bandwidth_hz <= truth, (result.bandwidth_hz, truth)
    # the returned set is the certified one, and is what make_gains gives at the answer
    assert result.certificate.verdict == "certified"
    np.testing.assert_array_equal(result.gains.Kd, make(result.bandwidth_hz).Kd)
    proofs = [h for h in result.history if h["stage"] == "proof"]
    assert proofs[-1]["passed"] and proofs[-1]["bandwidth_hz"] == result.bandwidth_hz
    # the screen's refusal above the answer is a real instability (the eigenvalue method agrees)
    assert result.screen_limit_hz <= truth * (1 + 2e-3)


def test_a_bandwidth_the_proof_refuses_is_never_returned(monkeypatch):
    """The screen passes up to the top; a fake certificate refuses above 40 Hz: the answer is the bisection's
    highest proven point, within the tolerance below the lowest refused one, and every refusal is in the history."""
    real = design_module.certify

    def certify(robot, gains, region=None, **options):
        cert = real(robot, gains, region, **options)
        b = math.sqrt(gains.Kd[0, 0] / 2.5) / (2 * math.pi)
        return cert if b <= 40.0 else dataclasses.replace(cert, verdict="not-certified", certified=False)

    monkeypatch.setattr(design_module, "certify", certify)
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, make, (2.0, 50.0), REGION)        # continuous, perfect model: no screen
    assert result.success and result.bandwidth_hz <= 40.0
    # the gains returned are the ones proven at the bandwidth reported
    np.testing.assert_array_equal(result.gains.Kd, make(result.bandwidth_hz).Kd)
    assert result.certificate.gains == result.gains.to_dict()
    assert result.refused_hz > 40.0 and result.refused_hz / result.bandwidth_hz - 1 <= verify.DESIGN_TOLERANCE
    refused = [h["bandwidth_hz"] for h in result.history if h["stage"] == "proof" and not h["passed"]]
    assert refused and min(refused) == result.refused_hz and all(b > result.bandwidth_hz for b in refused)
    assert "which the certificate refuses" in result.message


def test_nothing_in_the_range_certifies_is_a_result_not_an_exception():
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, make, (70.0, 200.0), REGION, **IMPLEMENTED)
    assert not result.success and result.status == 1 and result.gains is None and result.certificate is None
    assert result.message.startswith("nothing in [70, 200] Hz certifies: the screen refuses 70 Hz (margin -")


@pytest.mark.parametrize("value, message", [((5.0, 2.0), "expected 0 < lo < hi"), ((0.0, 2.0), "expected 0 < lo < hi"),
                                            ((1.0,), "expected \\[lo, hi\\]"), ("fast", "expected \\[lo, hi\\]")])
def test_a_bad_range_is_an_input_error(value, message):
    with pytest.raises(sim.InputError, match=message) as info:
        verify.design(ROBOT, make, value, REGION)
    assert info.value.field == "bandwidth_range_hz"


@pytest.mark.heavy
def test_flexcert_design_writes_gains_that_certify(tmp_path, capsys):
    import json

    gains, out, html = tmp_path / "gains.toml", tmp_path / "d.json", tmp_path / "d.html"
    spec = tmp_path / "spec.toml"
    spec.write_text((EXAMPLES / "single_joint_design.toml").read_text().replace(
        "impedance_bandwidth_hz = [1.0, 200.0]", "impedance_bandwidth_hz = [1.0, 200.0]\nwidth_factors = [0.0, 1.0]"))
    assert main(["design", str(spec), "-o", str(gains), "--json", str(out), "--html", str(html), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "flexcert-design/1" and d["success"] and d["certificate"]["verdict"] == "certified"
    assert capsys.readouterr().out.startswith(f"DESIGNED: the fastest certified impedance bandwidth is "
                                              f"{d['bandwidth_hz']:.6g} Hz")
    # the width sweep: the model's own stiffness allows more than ±20 %; factor 1 is the design itself
    narrow, designed = d["widths"]
    assert narrow["deviation"] == {} and designed["deviation"] == {"stiffness_scale": pytest.approx(20.0)}
    assert designed["bandwidth_hz"] == d["bandwidth_hz"] < narrow["bandwidth_hz"] < narrow["screen_refused_hz"]
    page = html.read_text()
    assert 'id="design"' in page and 'id="fig-design"' in page and f"{d['bandwidth_hz']:.6g}" in page
    # the certificate is bound to the gains file written: flexcert check re-checks it, flexcert certify reproduces it
    assert d["certificate"]["inputs"]["config"]["path"] == "gains.toml"
    assert main(["check", str(out), "--quiet"]) == 0
    assert main(["report", str(out), "--html", str(tmp_path / "r.html"), "--pdf", str(tmp_path / "r.pdf")]) == 0
    assert 'id="fig-design"' in (tmp_path / "r.html").read_text()
    assert (tmp_path / "r.pdf").read_bytes().startswith(b"%PDF")
    assert main(["certify", str(gains), "--quiet"]) == 0
    capsys.readouterr()
    text = gains.read_text()
    assert "[design]" not in text and 'controller = "decoupling"' in text
    # nothing certifies: exit 1, no gains written
    spec = tmp_path / "fast.toml"
    spec.write_text((EXAMPLES / "single_joint_design.toml").read_text().replace(
        "impedance_bandwidth_hz = [1.0, 200.0]", "impedance_bandwidth_hz = [70.0, 200.0]"))
    assert main(["design", str(spec), "-o", str(tmp_path / "none.toml"), "--html", str(tmp_path / "none.html"),
                 "--quiet"]) == 1
    assert not (tmp_path / "none.toml").exists() and not (tmp_path / "none.html").exists()
    assert capsys.readouterr().out.startswith("NOT DESIGNED: nothing in [70, 200] Hz certifies")


# -- a free torque loop: the grid, ranked by the screen, proven from the best down ------------------------------

SCREEN_LIMIT = {(10.0, 0.2): 60.0, (10.0, 0.8): 50.0, (40.0, 0.2): 58.0, (40.0, 0.8): 30.0}
PROOF_LIMIT = {(10.0, 0.2): 40.0, (10.0, 0.8): 50.0, (40.0, 0.2): 57.5, (40.0, 0.8): 30.0}


_free_make, _decode = design_family, decode_design_gains


@pytest.fixture
def fake_grid(monkeypatch):
    """A screen whose margin is the distance to SCREEN_LIMIT and a certificate that holds up to PROOF_LIMIT, per
    torque loop (the search logic alone, fast)."""
    base = design_module.certify(ROBOT, _free_make(2.0), REGION)
    calls = {"screen": [], "proof": []}

    def implemented_samples(robot, gains, controller, timing, error, lo, hi, qs, starts=3):
        b, key = _decode(gains)
        calls["screen"].append((b, key, starts))
        return verify.ImplementedSamples(1, SCREEN_LIMIT[key] / b - 1, [0.0], [1.0], "stiffness × 1.2")

    def certify(robot, gains, region=None, **options):
        b, key = _decode(gains)
        calls["proof"].append((b, key))
        ok = b <= PROOF_LIMIT[key]
        return dataclasses.replace(base, verdict="certified" if ok else "not-certified", certified=ok,
                                   gains=gains.to_dict())

    monkeypatch.setattr(design_module, "implemented_samples", implemented_samples)
    monkeypatch.setattr(design_module, "certify", certify)
    return calls


def test_a_free_torque_loop_is_proven_from_the_best_screened_candidate_down(fake_grid):
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, _free_make, (5.0, 100.0), REGION, torque_bandwidth_range_hz=(10.0, 40.0),
                               torque_damping_range=(0.2, 0.8), torque_grid=(2, 2), **IMPLEMENTED)
    assert result.success and result.torque == {"torque_bandwidth_hz": 40.0, "torque_damping_ratio": 0.2}
    assert 57.5 * (1 - verify.DESIGN_TOLERANCE) <= result.bandwidth_hz <= 57.5
    assert _decode(result.gains) == (pytest.approx(result.bandwidth_hz), (40.0, 0.2))
    table = {(c["torque_bandwidth_hz"], c["torque_damping_ratio"]): c for c in result.candidates}
    # tried: the best screened (60 Hz; proven only to 40) and the next (58 Hz) that can beat 40 Hz; not the others
    assert {k for k, c in table.items() if c["proof_tried"]} == {(10.0, 0.2), (40.0, 0.2)}
    assert table[(10.0, 0.2)]["proven_hz"] <= 40.0 < table[(10.0, 0.2)]["refused_hz"]
    assert {key for _, key in fake_grid["proof"]} == {(10.0, 0.2), (40.0, 0.2)}
    # every screened limit is within the grid's tolerance of the truth
    for key, c in table.items():
        assert c["screen_limit_hz"] <= SCREEN_LIMIT[key] < c["screen_refused_hz"] <= SCREEN_LIMIT[key] * 1.021
    # the coarse screen ran without the local search; the candidates tried were refined with it
    assert {s for _, k, s in fake_grid["screen"] if k == (40.0, 0.8)} == {0}
    assert {s for _, k, s in fake_grid["screen"] if k == (40.0, 0.2)} == {0, 3}
    refined = table[(40.0, 0.2)]
    assert refined["screen_refused_hz"] / refined["screen_limit_hz"] - 1 <= 1e-3
    assert "with the torque loop at 40 Hz, ξ_z 0.2" in result.message
    assert all("torque_bandwidth_hz" in h and "torque_damping_ratio" in h for h in result.history)


def test_no_torque_loop_of_the_grid_certifies(fake_grid, monkeypatch):
    monkeypatch.setitem(PROOF_LIMIT, (10.0, 0.2), 1.0)
    monkeypatch.setitem(PROOF_LIMIT, (10.0, 0.8), 1.0)
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, _free_make, (5.0, 100.0), REGION, torque_bandwidth_range_hz=(10.0, 10.0),
                               torque_damping_range=(0.2, 0.8), torque_grid=(3, 2), **IMPLEMENTED)
    assert len(result.candidates) == 2                 # lo == hi: one bandwidth, whatever the count
    assert not result.success and result.status == 1 and result.gains is None
    assert result.message.startswith("nothing in [5, 100] Hz certifies with any of the 2 torque loops of the grid: "
                                     "the certificate refuses 5 Hz")
    assert all(c["proof_tried"] and c["proven_hz"] is None and c["refused_hz"] == 5.0 for c in result.candidates)


@pytest.mark.parametrize("kwargs, field, message", [
    (dict(torque_bandwidth_range_hz=(40.0, 10.0)), "torque_bandwidth_range_hz", "expected 0 < lo <= hi"),
    (dict(torque_damping_range=(0.0, 0.5)), "torque_damping_range", "expected 0 < lo <= hi"),
    (dict(torque_damping_range=(0.2, 0.5), torque_grid=(2, 0)), "torque_grid", "expected counts >= 1"),
    (dict(torque_damping_range=(0.2, 0.5), torque_grid=(2, 2.5)), "torque_grid", "expected two whole numbers"),
    (dict(torque_damping_range=(0.2, 0.5), torque_grid=3), "torque_grid", "expected two point counts")])
def test_bad_torque_ranges_are_input_errors(kwargs, field, message):
    with pytest.raises(sim.InputError, match=message) as info:
        verify.design(ROBOT, _free_make, (1.0, 2.0), REGION, **kwargs)
    assert info.value.field == field


@pytest.mark.heavy
def test_a_free_torque_bandwidth_designs_the_best_of_its_grid_against_eigenvalues():
    """Torque bandwidth free in [10, 40] Hz (two grid points, ξ_z 0.2): the answer is within 3 % below the best
    robust limit of the two torque loops (second method), never above it, with the torque loop that has it."""
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, _free_make, (1.0, 200.0), REGION, torque_bandwidth_range_hz=(10.0, 40.0),
                               torque_grid=(2, 1), **IMPLEMENTED)
        truth = {w: _robust_limit_by_eigenvalues("decoupling", lambda b, w=w: _free_make(b, w), (37, 5), 1e-3)
                 for w in (10.0, 40.0)}
    best = max(truth, key=truth.get)
    assert result.success and result.torque == {"torque_bandwidth_hz": best}
    assert 0.97 * truth[best] <= result.bandwidth_hz <= truth[best], (result.bandwidth_hz, truth)
    assert [c["torque_bandwidth_hz"] for c in result.candidates] == [10.0, 40.0]


def test_a_free_torque_loop_needs_a_torque_spec(tmp_path, capsys):
    spec = tmp_path / "explicit.toml"
    text = (EXAMPLES / "single_joint_design.toml").read_text()
    text = text.replace("[torque]\nbandwidth_hz = [18.0]\ndamping_ratio = [0.2]", "[torque]\nKs = [20.0]\nKt = [-20000.0]")
    spec.write_text(text.replace("impedance_bandwidth_hz = [1.0, 200.0]",
                                 "impedance_bandwidth_hz = [1.0, 200.0]\ntorque_damping_ratio = [0.2, 0.8]"))
    assert main(["design", str(spec), "-o", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexcert: error: design.torque_damping_ratio: the torque loop is given as explicit gains")
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "g.toml").exists()


def test_a_design_json_without_a_certificate_is_refused_by_report(tmp_path, capsys):
    import json

    bad = tmp_path / "d.json"
    bad.write_text(json.dumps({"format": "flexcert-design/1", "success": False, "certificate": None}))
    assert main(["report", str(bad), "--html", str(tmp_path / "r.html")]) == 2
    assert "no certified gain set" in capsys.readouterr().err and not (tmp_path / "r.html").exists()


def test_the_torque_grid_is_geometric_in_the_bandwidth_and_uniform_in_the_damping():
    grid = design_module._torque_candidates((10.0, 40.0), (0.2, 0.8), (3, 3))
    assert [(g["torque_bandwidth_hz"], g["torque_damping_ratio"]) for g in grid] == [
        (pytest.approx(w), pytest.approx(z)) for w in (10.0, 20.0, 40.0) for z in (0.2, 0.5, 0.8)]
    assert design_module._torque_candidates(None, (0.5, 0.5), (3, 3)) == [{"torque_damping_ratio": 0.5}]
    assert design_module._torque_candidates(None, None, (3, 3)) == [{}]


def test_a_refinement_that_refuses_the_coarse_limit_searches_below_it(fake_grid, monkeypatch):
    """The local search (starts = 3) finds the loop unstable at 45 Hz where the corners alone (starts = 0) pass up
    to 60 Hz: the refined limit is below 45 Hz, and the proof is asked there, not at the coarse limit."""
    real = design_module.implemented_samples

    def implemented_samples(robot, gains, controller, timing, error, lo, hi, qs, starts=3):
        ev = real(robot, gains, controller, timing, error, lo, hi, qs, starts)
        b, key = _decode(gains)
        if starts and key == (10.0, 0.2):
            return dataclasses.replace(ev, margin=45.0 / b - 1)
        return ev

    monkeypatch.setattr(design_module, "implemented_samples", implemented_samples)
    monkeypatch.setitem(PROOF_LIMIT, (10.0, 0.2), 60.0)
    monkeypatch.setitem(PROOF_LIMIT, (40.0, 0.2), 30.0)
    monkeypatch.setitem(SCREEN_LIMIT, (10.0, 0.8), 40.0)
    with pytest.warns(tuning.TuningWarning):
        result = verify.design(ROBOT, _free_make, (5.0, 100.0), REGION, torque_bandwidth_range_hz=(10.0, 40.0),
                               torque_damping_range=(0.2, 0.8), torque_grid=(2, 2), **IMPLEMENTED)
    table = {(c["torque_bandwidth_hz"], c["torque_damping_ratio"]): c for c in result.candidates}
    assert table[(10.0, 0.2)]["screen_limit_hz"] <= 45.0 < table[(10.0, 0.2)]["screen_refused_hz"] <= 45.05
    assert all(b < 45.0 for b, key in fake_grid["proof"] if key == (10.0, 0.2))
    # 45 Hz beats what the others can reach (40 Hz screened, 30 Hz proven): the answer is (10, 0.2) below 45 Hz
    assert result.torque == {"torque_bandwidth_hz": 10.0, "torque_damping_ratio": 0.2}
    assert 45.0 * (1 - verify.DESIGN_TOLERANCE) <= result.bandwidth_hz < 45.0


@pytest.mark.parametrize("gains_path", ["-", "fifo"])
def test_a_design_certificate_needs_a_regular_gains_file(tmp_path, capsys, monkeypatch, gains_path):
    """The certificate in --json names the gains file it was proven for: standard output or a device (a FIFO
    here, never the real /dev/null) cannot be it (refused before any search)."""
    from flexcert import verify

    monkeypatch.setattr(verify, "design", lambda *a, **k: pytest.fail("the search ran before the refusal"))
    if gains_path == "fifo":
        gains_path = str(tmp_path / "fifo")
        os.mkfifo(gains_path)
    out = tmp_path / "d.json"
    assert main(["design", str(EXAMPLES / "single_joint_design.toml"), "-o", gains_path, "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexcert: error: --output: ") and "is not a regular file" in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == (["fifo"] if gains_path != "-" else [])
