"""Adversarial review of verify/checker.py: forgeries and unsound edits the shipped tests do not catch.

Two kinds of tests:

* plain tests pass on the original checker and fail on a surviving one-line mutant (named in the docstring);
* the last group are the review's findings: forged certificates the first checker accepted although their claim
  is false (a relabelled SP certificate, a dropped implemented loop, a global coverage for a Cartesian task,
  a box over the singular arm rendered by report, printed Q, robot, γ text, a non-symmetric P); fixed since.

Expected values come from independent computations: numpy eigenvalues/SVDs, brute-force sampling of the cell,
the TOML config read with tomllib; never from the checker itself.
"""

import copy
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from flint import arb, arb_mat, fmpq, fmpq_mat

from flexcert import sim
from flexcert.reports import config as cfgmod
from flexcert.reports.cli import main
from flexcert.verify import checker

ROOT = Path(__file__).resolve().parents[2]


# --- fixtures ---------------------------------------------------------------------------------------------------------

def _certify(name):
    cfg = cfgmod.load_config(ROOT / "examples" / name)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    cert = cfgmod.certify_config(cfg, robot, gains)
    data = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    return data, robot, gains, cfgmod.input_files(cfg), cfgmod.certificate_claims(cfg, robot)


@pytest.fixture(scope="module")
def planar():
    """The certified 2R example (box coverage), as in tests/verify/test_checker.py."""
    p = _certify("planar_2r.toml")
    assert p[0]["verdict"] == "certified" and p[0]["coverage"] == "box"
    return p


@pytest.fixture(scope="module")
def single():
    """The certified single joint (global coverage)."""
    p = _certify("single_joint.toml")
    assert p[0]["verdict"] == "certified" and p[0]["coverage"] == "global"
    return p


@pytest.fixture(scope="module")
def planar_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("planar")
    shutil.copy(ROOT / "examples" / "planar_2r.toml", d / "planar.toml")
    assert main(["certify", str(d / "planar.toml"), "--json", str(d / "c.json"), "-q"]) == 0
    return d


def run(data, fixture, full=False):
    _, robot, gains, inputs, claims = fixture
    return checker.check_certificate(data, robot, gains, inputs, claims, full=full)


def _fq(x):
    return fmpq(*float(x).as_integer_ratio())


def _np_Q(P, robot, gains):
    A = sim.torque_loop_matrix(robot, gains)
    return -(A.T @ P + P @ A)


def _np_N_min_eig(q, P, robot, gains):
    """λ_min(2JᵀD_dJ − (Q⁻¹)_zz) at q, all in numpy floats."""
    n = robot.n
    J = np.asarray(robot.task_jacobian(np.asarray(q, float)))
    return np.linalg.eigvalsh(2 * J.T @ gains.Dd @ J - np.linalg.inv(_np_Q(P, robot, gains))[:n, :n]).min()


def _np_block_min_eig(q, P, robot, gains):
    n = robot.n
    J = np.asarray(robot.task_jacobian(np.asarray(q, float)))
    E = np.vstack([np.eye(n), np.zeros((n, n))])
    return np.linalg.eigvalsh(np.block([[2 * J.T @ gains.Dd @ J, E.T], [E, _np_Q(P, robot, gains)]])).min()


def _np_gamma(P, Kd):
    n = len(Kd)
    return float(np.sqrt(np.linalg.eigvalsh(np.asarray(P)[:n, :n]).max() / np.linalg.eigvalsh(np.asarray(Kd)).min()))


# --- surviving mutants: each test passes on the original and fails on the named edit ---------------------------------

def test_a_critical_sample_below_the_box_is_refused(planar):
    """Kills ``_inside`` without its lower bound (only q ≤ q_max tested)."""
    data, robot, gains, *_ = planar
    d = copy.deepcopy(data)
    q = [data["region"]["box"]["q_min"][0] - 0.5, data["region"]["box"]["q_min"][1]]
    assert q[0] < data["region"]["box"]["q_min"][0]
    assert _np_block_min_eig(q, np.asarray(data["matrices"]["P"]), robot, gains) > 0   # only the box can refuse it
    d["rechecks"]["exact"]["blocks"][0]["q"] = q
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "lmi_blocks" and "not in the box" in res.message


def test_gamma_printed_1e_4_too_small_is_refused(planar):
    """Kills GAMMA_TOLERANCE loosened to 5e-4 (the shipped test only tries a 1e-3 error)."""
    data = planar[0]
    mine = _np_gamma(data["matrices"]["P"], data["gains"]["Kd"])
    assert abs(mine - data["gamma"]) <= 1e-12 * mine
    d = copy.deepcopy(data)
    d["gamma"] = mine * (1 - 1e-4)
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "gamma"


@pytest.mark.parametrize("rel", [1e-3, 1e-10])
def test_a_forged_Kt_is_refused(planar, rel):
    """Kills ``gains`` without Kt (1e-3) and GAINS_TOLERANCE loosened to 1e-8 (1e-10)."""
    data, _, gains, *_ = planar
    d = copy.deepcopy(data)
    d["gains"]["Kt"] = (np.asarray(data["gains"]["Kt"]) * (1 + rel)).tolist()
    gap = np.linalg.norm(np.asarray(d["gains"]["Kt"]) - gains.Kt) / np.linalg.norm(gains.Kt)
    assert gap > 1e-12                                                  # above the documented tolerance
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "gains"


def test_configuration_dependent_damping_flag_forged_is_refused(planar):
    """Kills the dropped ``configuration_dependent_damping`` comparison."""
    cfg = tomllib.loads((ROOT / "examples" / "planar_2r.toml").read_text())
    assert isinstance(cfg["impedance"]["damping"], list)              # constant D_d in the config
    d = copy.deepcopy(planar[0])
    d["gains"]["configuration_dependent_damping"] = True
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "gains"


def test_certified_with_the_implemented_loop_at_samples_only_is_refused(planar):
    """Kills the dropped implemented-loop condition of ``verdict``."""
    d = copy.deepcopy(planar[0])
    d["implemented"] = {"controller": "decoupling", "coverage": "samples", "time": "1000 Hz"}
    res = run(d, planar)
    assert not res.valid and "verdict" in [c.name for c in res.failed]


def test_certified_flag_inconsistent_with_the_verdict_is_refused(planar):
    """Kills the dropped ``certified`` ↔ verdict comparison."""
    d = copy.deepcopy(planar[0])
    d["certified"] = False
    res = run(d, planar)
    assert not res.valid and "verdict" in [c.name for c in res.failed]


def test_a_decoupling_certificate_without_P_is_refused(planar):
    """Kills ``sp_only`` with ``or`` instead of ``and`` (no P skips the Lyapunov checks)."""
    d = copy.deepcopy(planar[0])
    d["matrices"]["P"] = None
    res = run(d, planar)
    assert not res.valid and "P_positive_definite" in [c.name for c in res.failed]


def test_a_samples_only_certificate_with_a_negated_P_is_refused(planar):
    """Kills the Lyapunov checks run for "certified" only (a samples-only verdict still states its P and γ)."""
    d = copy.deepcopy(planar[0])
    P = -np.asarray(d["matrices"]["P"])
    assert np.linalg.eigvalsh(P).max() < 0
    d["matrices"]["P"] = P.tolist()
    d.update(verdict="samples-only", certified=False, coverage="samples")
    res = run(d, planar)
    assert not res.valid and "P_positive_definite" in [c.name for c in res.failed]


def test_global_coverage_for_a_cartesian_task_is_refused_with_full(planar):
    """Kills ``and`` for ``or`` in the global-coverage test: the 2R is singular at q₂ = 0, N fails there."""
    data, robot, gains, *_ = planar
    P = np.asarray(data["matrices"]["P"])
    assert np.linalg.svd(robot.task_jacobian(np.array([0.3, 0.0])), compute_uv=False).min() < 1e-12
    assert _np_N_min_eig([0.3, 0.0], P, robot, gains) < 0
    d = copy.deepcopy(data)
    d["coverage"] = "global"
    res = run(d, planar, full=True)
    assert not res.valid and "coverage" in [c.name for c in res.failed]


def _cell_with_violation(robot, gains, lo=(0.1, 0.7), w=0.01, frac=0.7, big=50.0):
    """A cell and R with 2J(c)ᵀD_dJ(c) − R = diag(ε, big) at the centre, ε = frac × the drop of its (1,1) entry
    over the cell (first order): brute-force sampling finds 2JᵀD_dJ − R not positive definite in the cell."""
    lo = list(lo)
    hi = [x + w for x in lo]
    c = [x + w / 2 for x in lo]

    def S(q):
        J = np.asarray(robot.task_jacobian(np.asarray(q, float)))
        return 2 * J.T @ gains.Dd @ J

    h = 1e-6
    grad = [(S(np.add(c, e))[0, 0] - S(np.subtract(c, e))[0, 0]) / (2 * h) for e in (np.array([h, 0]), np.array([0, h]))]
    eps = frac * (abs(grad[0]) + abs(grad[1])) * w / 2
    Rf = S(c) - np.diag([eps, big])
    g = np.linspace(0, 1, 21)
    worst = min(np.linalg.eigvalsh(S([lo[0] + a * w, lo[1] + b * w]) - Rf).min() for a in g for b in g)
    R = fmpq_mat([[_fq(Rf[i, j]) for j in range(2)] for i in range(2)])
    return [_fq(x) for x in lo], [_fq(x) for x in hi], R, worst


def test_the_cell_prover_refuses_a_cell_where_sampling_finds_a_violation(planar):
    """Kills the mean-value form without its factor 2, and with ∂J taken at the centre instead of over the cell."""
    robot, gains = planar[1:3]
    lo, hi, R, worst = _cell_with_violation(robot, gains)
    assert worst < 0                                                  # brute force: the claim is false on the cell
    ok, _ = checker._CellProver(robot, gains.Dd, R, 1e-3).prove(lo, hi)
    assert not ok


def test_certainly_positive_refuses_a_ball_matrix_holding_an_indefinite_one():
    """Kills Gershgorin without the off-diagonal discs: the ball holds [[1, 2], [2, 1]], eigenvalue −1."""
    assert np.linalg.eigvalsh(np.array([[1.0, 2.0], [2.0, 1.0]])).min() < 0
    M = arb_mat([[arb(1), arb(0, 2)], [arb(0, 2), arb(1)]])
    assert not checker._certainly_positive(M)
    assert not checker._certainly_positive(M, strict=False)


def test_a_sigma_floor_above_the_true_sigma_min_is_refused_with_full(planar):
    """Kills the dropped σ_min(J) ≥ σ̲ condition of the cells: σ_min(J) at the box corner (0.9, 0.6) is 0.12."""
    data, robot, *_ = planar
    q = np.array([0.9, 0.6])
    assert checker._inside(q, data["region"]["box"])
    smin = np.linalg.svd(robot.task_jacobian(q), compute_uv=False).min()
    assert smin < 0.2
    d = copy.deepcopy(data)
    d["region"]["sigma_floor"] = 0.2
    res = run(d, planar, full=True)
    assert not res.valid and "coverage" in [c.name for c in res.failed]


def test_a_box_stretched_over_q2_pi_is_refused_with_full(planar):
    """Kills a bisection that keeps only the lower half: the failure (q₂ = π) is in the upper halves."""
    data, robot, gains, *_ = planar
    assert _np_N_min_eig([0.0, np.pi], np.asarray(data["matrices"]["P"]), robot, gains) < 0
    d = copy.deepcopy(data)
    d["region"]["box"]["q_max"] = [data["region"]["box"]["q_max"][0], 3.3]
    res = run(d, planar, full=True)
    assert not res.valid and "coverage" in [c.name for c in res.failed]


def test_every_critical_sample_is_checked_not_only_the_first(planar):
    """Kills a check of the first critical sample only: P scaled just below the knife edge (numpy bisection over
    all blocks), a harmless sample at the centre of the box listed first."""
    data, robot, gains, *_ = planar
    P0 = np.asarray(data["matrices"]["P"])
    qs = [b["q"] for b in data["rechecks"]["exact"]["blocks"]]
    worst = lambda c: min(_np_block_min_eig(q, c * P0, robot, gains) for q in qs)   # noqa: E731
    lo, hi = 1e-3, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst(mid) < 0 else (lo, mid)
    c = 0.5 * (lo + hi) * (1 - 1e-6)
    centre = [0.15, 1.4]
    assert _np_block_min_eig(centre, c * P0, robot, gains) > 1e-7 > 0 > worst(c)
    d = copy.deepcopy(data)
    d["matrices"]["P"] = (c * P0).tolist()
    d["gamma"] = data["gamma"] * np.sqrt(c)
    d["rechecks"]["exact"]["blocks"] = [{"q": centre}] + data["rechecks"]["exact"]["blocks"]
    res = run(d, planar)
    assert not res.valid and res.failed[0].name == "lmi_blocks"


# --- the review's findings: forgeries the first checker accepted -------------------------------------------------

def test_a_decoupling_certificate_relabelled_singular_perturbation_is_refused(single):
    data = single[0]
    cfg = tomllib.loads((ROOT / "examples" / "single_joint.toml").read_text())
    assert cfg.get("verify", {}).get("controller", "decoupling") == "decoupling"
    d = copy.deepcopy(data)
    d["matrices"]["P"] = None
    d["implemented"] = {"controller": "singular-perturbation", "coverage": "global", "time": "continuous"}
    d["gamma"] = 123.0                                  # sqrt(λ_max(P_zz)/λ_min(K_d)) of the real P is 2.65e-4
    assert abs(_np_gamma(data["matrices"]["P"], data["gains"]["Kd"]) - 123.0) > 1
    assert not run(d, single, full=True).valid


def test_a_certificate_that_drops_its_implemented_loop_is_refused(tmp_path):
    text = (ROOT / "examples" / "single_joint_robust.toml").read_text()
    text = text.replace("stiffness = [355305.8]", "stiffness = [631654.7]").replace("damping = [1319.47]",
                                                                                      "damping = [1759.29]")
    (tmp_path / "rob.toml").write_text(text)
    cfg = tomllib.loads(text)
    assert cfg["controller"]["rate_hz"] == 1000.0             # the config asks for the loop as implemented
    assert main(["certify", str(tmp_path / "rob.toml"), "--json", str(tmp_path / "c.json"), "-q"]) == 1
    d = json.loads((tmp_path / "c.json").read_text())
    assert d["implemented"] is not None
    d.update(verdict="certified", certified=True, implemented=None, failed=[])
    d["conditions"] = [c for c in d["conditions"] if not c["name"].startswith("implemented")]
    d.setdefault("rechecks", {})["exact"] = {"blocks": [{"q": [0.0]}]}
    (tmp_path / "f.json").write_text(json.dumps(d))
    assert main(["check", str(tmp_path / "f.json"), "--full", "-q"]) == 1


def test_global_coverage_for_a_cartesian_task_is_refused_without_full(planar):
    data, robot, gains, *_ = planar
    assert _np_N_min_eig([0.3, 0.0], np.asarray(data["matrices"]["P"]), robot, gains) < 0
    d = copy.deepcopy(data)
    d["coverage"] = "global"
    assert not run(d, planar).valid


def test_report_refuses_a_box_stretched_over_the_singularity(planar_dir, tmp_path, planar):
    robot, gains = planar[1:3]
    d = json.loads((planar_dir / "c.json").read_text())
    assert _np_N_min_eig([0.2, 0.0], np.asarray(d["matrices"]["P"]), robot, gains) < 0
    d["region"]["box"]["q_min"] = [-0.6, -0.5]
    (planar_dir / "forged_box.json").write_text(json.dumps(d))
    assert main(["report", str(planar_dir / "forged_box.json"), "--html", str(tmp_path / "r.html"), "-q"]) == 1


def test_a_printed_Q_that_is_not_minus_AtP_PA_is_refused(planar):
    data, robot, gains, *_ = planar
    assert np.abs(_np_Q(np.asarray(data["matrices"]["P"]), robot, gains) - np.eye(4)).max() > 0.1
    d = copy.deepcopy(data)
    d["matrices"]["Q"] = np.eye(4).tolist()
    assert not run(d, planar, full=True).valid


def test_printed_joint_stiffness_differs_from_the_config_is_refused(planar):
    cfg = tomllib.loads((ROOT / "examples" / "planar_2r.toml").read_text())
    d = copy.deepcopy(planar[0])
    d["robot"]["stiffness"] = [10 * k for k in cfg["joints"]["stiffness"]]
    assert not run(d, planar, full=True).valid


def test_the_printed_coordinate_runs_are_checked_and_may_be_absent_in_an_earlier_certificate(planar):
    """The robot's coordinate runs (the units of the gains) are part of the printed robot: changed, refused;
    absent (a certificate written before they were recorded), accepted, and the units come from `angular`."""
    assert run(copy.deepcopy(planar[0]), planar, full=True).valid
    d = copy.deepcopy(planar[0])
    d["robot"]["coordinate_groups"] = [["position", 1], ["orientation", 1]]
    assert not run(d, planar, full=True).valid
    d = copy.deepcopy(planar[0])
    del d["robot"]["coordinate_groups"]
    assert run(d, planar, full=True).valid


def test_a_guarantee_text_with_a_wrong_gamma_is_refused(planar):
    data = planar[0]
    g = _np_gamma(data["matrices"]["P"], data["gains"]["Kd"])
    assert f"γ = {g:.6g}" in " ".join(data["guarantees"])
    d = copy.deepcopy(data)
    d["guarantees"] = [s.replace(f"γ = {g:.6g}", "γ = 1e-05") for s in data["guarantees"]]
    assert not run(d, planar, full=True).valid


def test_a_non_symmetric_P_is_refused(planar):
    d = copy.deepcopy(planar[0])
    P = np.asarray(d["matrices"]["P"])
    skew = np.zeros_like(P)
    skew[0, 1], skew[1, 0] = 1.0, -1.0
    assert np.abs((P + skew) - (P + skew).T).max() == 2.0
    d["matrices"]["P"] = (P + skew).tolist()
    assert not run(d, planar).valid


def test_a_refused_implemented_loop_relabelled_proven_is_refuted_at_a_corner(tmp_path):
    """80 Hz impedance on Table I at 1 kHz with one sample of delay: the implemented loop is unstable, certify says
    not-certified; the same JSON relabelled certified (implemented coverage global, every condition passed) is
    refuted by the checker's corner evidence. The instability by numpy: a pole of the sampled loop outside the
    unit circle."""
    from flexcert import tuning

    text = (ROOT / "examples" / "single_joint_robust.toml").read_text()
    text = text.replace("stiffness = [355305.8]", "stiffness = [631654.7]").replace("damping = [1319.47]",
                                                                                      "damping = [1759.29]")
    (tmp_path / "rob.toml").write_text(text)
    cfg = cfgmod.load_config(tmp_path / "rob.toml")
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    claims = cfgmod.certificate_claims(cfg, robot)
    cert = cfgmod.certify_config(cfg, robot, gains)
    assert cert.verdict == "not-certified" and claims.implemented
    d = json.loads(json.dumps(cert.to_dict(), allow_nan=False))
    worst = max(np.abs(np.linalg.eigvals(tuning.implemented_loop(robot, gains, "decoupling", np.asarray(q, float),
                                                                  claims.timing, claims.error.at(
                                                                      {k: v[s] for k, v in claims.error.ranges(1).items()}))
                                          )).max()
                for q in (d["region"]["box"]["q_min"], d["region"]["box"]["q_max"]) for s in (0, 1))
    assert worst > 1.0
    d.update(verdict="certified", certified=True, failed=[])
    d["implemented"]["coverage"] = "global"
    for c in d["conditions"]:
        c["passed"] = True
    res = checker.check_certificate(d, robot, gains, cfgmod.input_files(cfg), claims)
    assert not res.valid and "implemented_evidence" in [c.name for c in res.failed]
