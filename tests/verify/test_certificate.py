"""The Certificate as a Python user sees it: a short repr, plain to_dict(), and its scope."""

import json

import numpy as np
import pytest

from flexcert import sim, verify
from helpers import table1_gains


def test_repr_is_a_short_summary(single_joint):
    cert = verify.certify(single_joint, table1_gains())
    text = repr(cert)
    assert text == f"Certificate(certified, coverage='global', gamma={cert.gamma:.4g}, failed=[])"
    refused = verify.certify(single_joint, table1_gains(), rate_hz=60.0)
    assert repr(refused).startswith("Certificate(not-certified, coverage=")
    assert "failed=['sampled_torque_loop_schur', 'lmi_solver_status', 'implemented_loop_stable', 'implemented_loop_coverage']" in repr(refused)
    assert len(repr(refused)) < 200


def test_to_dict_is_plain_json_with_the_scope(single_joint):
    d = verify.certify(single_joint, table1_gains(), rate_hz=1000.0).to_dict()
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert d["scope"]["time"].startswith("UGAS, passivity and the bounds: continuous time, perfect model; the loop "
                                         "as implemented (1000 Hz, delay 0) only locally")
    assert d["scope"]["configurations"].startswith("every configuration")
    assert all(isinstance(c["passed"], bool) and "finding" in c for c in d["conditions"])


@pytest.mark.heavy
def test_scope_of_a_sampled_box_says_samples_are_not_a_proof():
    robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "cartesian", "tool0")
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.4] * 6, [-9208.8] * 6)
    region = verify.Box([-0.3, -1.5, 1.1, -1.9, 1.2, -1.87], [0.3, -0.9, 1.7, -1.3, 1.8, -1.27], samples=200)
    cert = verify.certify(robot, gains, region, max_cells=2000)
    assert cert.coverage == "samples"
    assert cert.scope.configurations == f"the {cert.region['samples']} sampled configurations of the box only: " \
                                           "evidence, not a proof between samples"


def planar_2r_varying_damping():
    robot = sim.planar_2r(task="cartesian")
    Kd = np.diag([900.0, 900.0])
    from flexcert import tuning

    gains = sim.GainSet(Kd, [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0],
                        damping_of_q=tuning.ConfigurationDependentDamping(robot, Kd, [0.7, 0.7]))
    return robot, gains


def test_passing_at_samples_is_not_a_certificate():
    """The red team's false certificate: J is singular at q2 = 0 between the samples of this box."""
    robot, gains = planar_2r_varying_damping()
    region = verify.Box([-1.0, -0.4], [1.0, 0.6], samples=1)
    assert abs(robot.task_jacobian(np.array([0.3, 0.0]))).max() > 0        # a real robot ...
    assert np.linalg.svd(robot.task_jacobian(np.array([0.3, 0.0])), compute_uv=False)[-1] < 1e-12  # ... singular
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "not-certified" and not cert.certified and cert.guarantees == ()
    assert [c.name for c in cert.failed] == ["region_coverage"]
    cond = cert.failed[0]
    assert cond.finding == cert.region["coverage"]["reason"] and cond.finding.startswith("configuration-dependent D_d")
    assert cond.detail == "every point of the box covered by the cell bounds (Taylor models, bisection)" and cond.in_verdict
    evidence = verify.certify(robot, gains, region, accept_samples=True)
    assert evidence.verdict == "samples-only" and not evidence.certified
    assert len(evidence.guarantees) == 1 and evidence.guarantees[0].text.startswith("Evidence only")
    assert not {c.name: c for c in evidence.conditions}["region_coverage"].in_verdict
    assert not any("UGAS" in g for g in (s.text for s in evidence.guarantees))


@pytest.mark.heavy
def test_samples_only_verdict_exits_3_with_an_amber_banner(tmp_path, capsys):
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    cfg = tmp_path / "ur5.toml"
    text = (examples / "ur5_cartesian.toml").read_text()
    cfg.write_text(text.replace("samples = 20000", "samples = 500").replace("max_cells = 150000", "max_cells = 2000"))
    assert main(["certify", str(cfg), "--quiet"]) == 1
    assert "region_coverage" in capsys.readouterr().err
    cfg.write_text(cfg.read_text().replace("[verify]\n", "[verify]\naccept_samples = true\n"))
    html, js = tmp_path / "r.html", tmp_path / "c.json"
    assert main(["certify", str(cfg), "--quiet", "--json", str(js)]) == 3
    assert capsys.readouterr().out.startswith("PASSED AT ")
    d = json.loads(js.read_text())
    assert d["verdict"] == "samples-only" and d["certified"] is False
    assert main(["report", str(js), "--html", str(html), "--quiet"]) == 3
    text = html.read_text()
    assert 'class="banner amber"' in text and "SAMPLES — NOT A PROOF" in text and "UGAS" not in text


def test_a_refusal_before_the_lmi_covers_nothing(single_joint):
    cert = verify.certify(single_joint, table1_gains(), rate_hz=60.0)
    assert cert.coverage == "none" and cert.verdict == "not-certified"
    assert cert.scope.configurations.startswith("none: a condition before the LMI failed")


def test_certify_rechecks_the_robot_numbers(single_joint):
    import pytest

    from flexcert.sim import InputError

    gains = table1_gains()
    bad = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    object.__setattr__(bad, "K", np.array([np.nan]))          # past the plant's immutability
    with pytest.raises(InputError, match="stiffness: expected finite numbers"):
        verify.certify(bad, gains)
    nan_gains = sim.GainSet([1.0], [1.0], [1.0], [1.0])
    object.__setattr__(nan_gains, "Dd", np.array([[np.inf]]))
    with pytest.raises(InputError, match="Dd: expected finite numbers"):
        verify.certify(single_joint, nan_gains)


def _lying_solver(P):
    """A solve_lmi that reports 'optimal' with a given P (Q = −(AᵀP + PA) need not be positive)."""
    def solve(A, S, Kd, **kwargs):
        Q = -(A.T @ P + P @ A)
        return verify.LMIResult(verify.SolverStatus.OPTIMAL, P, 0.5 * (Q + Q.T), 1.0, [0], 1, 1, 0.0,
                                "solver status optimal")
    return solve


def test_solver_says_optimal_but_Q_is_indefinite(monkeypatch):
    from flexcert.verify import stages

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
    region = verify.Box([-0.6, 0.6], [0.9, 2.2], samples=50)
    P = np.eye(4)                                          # P ≻ 0, but AᵀP + PA is indefinite here
    A = sim.torque_loop_matrix(robot, gains)
    assert np.linalg.eigvalsh(-(A.T @ P + P @ A)).min() < 0
    monkeypatch.setattr(stages, "solve_lmi", _lying_solver(P))
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "not-certified"
    assert "lyapunov_Q_positive" in [c.name for c in cert.failed]
    # and the exact re-check alone refuses it too
    lmi = _lying_solver(P)(A, None, gains.Kd)
    samples = verify.evaluate_samples(robot, gains, region)
    data, condition = stages.exact_stage(A, lmi, samples, np.arange(3), verify.CertifyOptions())
    assert not condition.passed and data["Q_positive_definite"] is False and data["P_positive_definite"] is True


@pytest.mark.parametrize("coverage, proven", [("box", True), ("global", True), ("samples", False), ("none", False),
                                              (None, False)])
def test_only_a_box_or_global_implemented_coverage_is_a_proof(coverage, proven):
    from flexcert.verify.statements import implemented_proven

    assert implemented_proven({"coverage": coverage}) is proven
    assert implemented_proven({}) is False


def test_a_failed_exact_recheck_is_not_certified_though_the_lmi_and_every_float_check_pass(monkeypatch):
    """The exact stage runs last, after every float condition held; when it finds a pivot ≤ 0 (forced here: its
    LDLᵀ of Q is made to fail) the verdict is not-certified, naming exact_recheck."""
    from flexcert.verify import stages as cmod
    from flexcert.verify import exact as ex

    real = ex.exact_positive_definite
    calls = []

    def failing_on_Q(M):
        calls.append(M.nrows())
        ok, piv = real(M)
        return (False, -abs(piv)) if len(calls) == 2 else (ok, piv)     # the 2nd call is Q (P first)

    monkeypatch.setattr(cmod.ex, "exact_positive_definite", failing_on_Q)
    robot, gains = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), table1_gains()
    cert = verify.certify(robot, gains)
    assert cert.rechecks.exact is not None and not cert.rechecks.exact["Q_positive_definite"]
    assert cert.lmi.status == "optimal"
    assert [c.name for c in cert.failed] == ["exact_recheck"]
    assert cert.verdict == "not-certified" and not cert.certified


@pytest.mark.slow
def test_the_ur5_examples_prove_their_whole_boxes_in_the_cells_their_headers_state(tmp_path, exhaustive):
    """examples/ur5_cartesian_local.toml: "in one cell"; with --exhaustive also ur5_cartesian.toml, "about 35 000
    cells" (45 s of CPU, which the report tests no longer spend: their UR5 certificate is the local one)."""
    from pathlib import Path

    from flexcert.reports.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples"
    cases = [("ur5_cartesian_local.toml", 1, 1)] + ([("ur5_cartesian.toml", 30000, 40000)] if exhaustive else [])
    for name, fewest, most in cases:
        js = tmp_path / f"{name}.json"
        assert main(["certify", str(examples / name), "--quiet", "--json", str(js)]) == 0
        d = json.loads(js.read_text())
        cover = d["region"]["coverage"]
        assert d["verdict"] == "certified" and d["coverage"] == "box" and cover["open_cells"] == 0
        assert fewest <= cover["covered_cells"] <= most, (name, cover["covered_cells"])
