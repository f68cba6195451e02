"""The per-sample pass of certify (verify/region.py, verify/lmi.py): J and M compiled and cross-checked against the
backend, σ(J) from JᵀJ, S the only per-sample matrix kept, per-block passes that equal the whole-batch ones, the
Cholesky screen of constraint generation, and the batched N and tolerated-change checks."""

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.sim import autodiff
from flexcert.verify import certificate, lmi, margins
from helpers import UR5_Q0, torque_gains


def _ur5():
    robot = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                          [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
    Ks, Kt = torque_gains(robot)
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), Ks, Kt)
    return robot, gains, verify.Region(UR5_Q0 - 0.05, UR5_Q0 + 0.05, samples=300)


@pytest.mark.skipif(autodiff.batch_kinematics(sim.planar_2r(task="cartesian")) is None, reason="no C compiler")
@pytest.mark.parametrize("name", ["ur5", "planar-3r", "ur5-joint"])
def test_the_compiled_pass_is_the_backend(name):
    if name == "ur5":
        robot = _ur5()[0]
    elif name == "ur5-joint":
        robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "joint")
    else:
        robot = sim.planar_3r(task="cartesian")
    rng = np.random.default_rng(3)
    qs = (UR5_Q0 if robot.n == 6 else np.array([0.3, 0.9, -0.4])) + rng.normal(scale=0.2, size=(700, robot.n))
    x, J, M = robot.kinematics_mass_batch(qs)                         # 700: two full blocks of 256 and a part
    xr, Jr = robot.kinematics_batch(qs)
    np.testing.assert_allclose(x, xr, rtol=0, atol=1e-13)
    np.testing.assert_allclose(J, Jr, rtol=0, atol=1e-12)
    np.testing.assert_allclose(M, robot.mass_matrix_batch(qs), rtol=0, atol=1e-13)


def test_sigma_and_the_norm_of_J_match_the_svd():
    robot, gains, region = _ur5()
    qs = next(iter(verify.sample_region(region)))
    data = verify.evaluate_chunk(robot, gains, qs)
    sv = np.linalg.svd(robot.kinematics_batch(qs)[1], compute_uv=False)
    np.testing.assert_allclose(data["sigma_min"], sv[:, -1], rtol=1e-12)
    np.testing.assert_allclose(data["J_norm"], sv[:, 0], rtol=1e-13)


def test_the_samples_keep_S_only_and_the_rest_rates_are_evaluated_again():
    robot, gains, region = _ur5()
    kept = verify.evaluate_samples(robot, gains, region, rest_rate=True)
    lean = verify.evaluate_samples(robot, gains, region)
    assert lean.rest_rate is None and kept.rest_rate.shape == (kept.count, 6, 6)
    np.testing.assert_allclose(verify.rest_rates(robot, gains, lean.q), kept.rest_rate, rtol=1e-12, atol=0)
    i = 17
    _, J = robot.kinematics_batch(lean.q[i:i + 1])
    X = J[0].T @ gains.Dd @ J[0] @ np.linalg.inv(robot.mass_matrix(lean.q[i]))
    np.testing.assert_allclose(kept.rest_rate[i], X, rtol=1e-10)


def test_per_block_passes_equal_the_whole_batch(monkeypatch):
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    A = sim.torque_loop_matrix(robot, gains)
    res = verify.solve_lmi(A, s.S, gains.Kd)
    whole_m = verify.sample_margins(s.S, res.Q)
    whole_rest = certificate.rest_gain_stage(robot, gains, res, s, False)["value"]
    P = res.P
    X = verify.rest_rates(robot, gains, s.q)
    assert whole_rest == pytest.approx(lmi.gamma_at_rest(P, X, gains.Kd)[0], rel=1e-14)
    kept = verify.evaluate_samples(robot, gains, region, rest_rate=True)       # small regions keep X
    assert certificate.rest_gain_stage(robot, gains, res, kept, False)["value"] == pytest.approx(whole_rest, rel=1e-13)
    monkeypatch.setattr(lmi, "BLOCK", 7)
    monkeypatch.setattr(certificate, "BLOCK", 7)
    np.testing.assert_array_equal(verify.sample_margins(s.S, res.Q), whole_m)
    assert lmi.per_sample(lambda a: a.sum(axis=(1, 2)), s.S).shape == (s.count,)
    assert certificate.rest_gain_stage(robot, gains, res, s, False)["value"] == pytest.approx(whole_rest, rel=1e-14)
    # the scale of the margins is S's, not a copy of S scaled
    np.testing.assert_allclose(verify.sample_margins(s.S, res.Q, 0.5),
                               np.linalg.eigvalsh(0.5 * s.S - np.linalg.inv(res.Q)[:6, :6])[:, 0], rtol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_cholesky_screen_finds_exactly_the_violated_samples(seed):
    """_violated_samples against the smallest LDLᵀ pivot of every sample: the same samples, most violated first."""
    rng = np.random.default_rng(seed)
    N, n = 3000, 4
    B = rng.normal(size=(N, n, n))
    S = B @ np.swapaxes(B, 1, 2) + 0.5 * np.eye(n)
    weak = rng.choice(N, size=25, replace=False)                # weakly damped samples, in a few blocks only
    S *= 40.0
    S[weak] /= 400.0
    C = rng.normal(size=(2 * n, 2 * n))
    Q = C @ C.T + 2.0 * np.eye(2 * n)
    counts = []
    for scale in (1.0, 0.5, 0.002):
        piv = verify.sample_pivots(S, Q, scale)
        expected = np.flatnonzero(piv <= 0)
        expected = expected[np.argsort(piv[expected])]
        got = lmi._violated_samples(S, Q, scale)
        np.testing.assert_array_equal(got, expected)
        counts.append(len(got))
    assert 0 < counts[0] < N and counts[-1] > counts[0]          # some violated, not all: both paths ran


def test_the_batched_N_eigenvalues_are_the_N_matrix():
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    res = verify.solve_lmi(sim.torque_loop_matrix(robot, gains), s.S, gains.Kd)
    qs = s.q[:9]
    ref = [np.linalg.eigvalsh(verify.N_matrix(gains.Dd, robot.task_jacobian(q), res.Q)).min() for q in qs]
    np.testing.assert_allclose(certificate._N_min_eigs(robot, gains, qs, res.Q), ref, rtol=1e-10)


def test_the_batched_vertex_check_is_the_loop_over_vertices():
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    res = verify.solve_lmi(sim.torque_loop_matrix(robot, gains), s.S, gains.Kd)
    vertices = np.array([[1, -1, 1, -1, 1, -1], [-1, -1, 1, 1, 1, -1], [1, 1, 1, 1, 1, 1]], dtype=float)
    lower = [np.linalg.inv(res.Q)[:6, :6]]
    for group in margins.PARAMETER_GROUPS:
        for rho in (0.01, 0.3, 0.9):
            A = margins._perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, rho * vertices)
            one_by_one = [margins._holds(margins._perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, rho * v)[None],
                                         res.P, lower) for v in vertices]
            assert margins._holds(A, res.P, lower) == all(one_by_one)
            for k, v in enumerate(vertices):
                np.testing.assert_array_equal(A[k], margins._perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, rho * v))


def test_a_per_sample_pass_that_disagrees_with_the_backend_is_not_certified(monkeypatch):
    """The cross-check can fail: J of the per-sample pass off by 1e-6 (relative) at every sample."""
    robot, gains, region = _ur5()
    good = verify.certify(robot, gains, region)
    cond = {c.name: c for c in good.conditions}["sample_kinematics_cross_check"]
    assert cond.passed and -cond.value < 1e-12
    original = sim.FlexiblePlant.kinematics_mass_batch

    def skewed(self, qs):
        x, J, M = original(self, qs)
        return x, J * (1.0 + 1e-6), M

    monkeypatch.setattr(sim.FlexiblePlant, "kinematics_mass_batch", skewed)
    bad = verify.certify(robot, gains, region)
    cond = {c.name: c for c in bad.conditions}["sample_kinematics_cross_check"]
    assert not cond.passed and -cond.value == pytest.approx(2e-6, rel=1e-3)
    assert bad.verdict == "not-certified" and "sample_kinematics_cross_check" in bad.to_dict()["failed"]


def test_gamma_at_rest_is_the_same_whether_the_samples_keep_X_or_not(monkeypatch):
    robot, gains, region = _ur5()
    kept = verify.certify(robot, gains, region, max_cells=1, accept_samples=True)
    monkeypatch.setattr(certificate, "REST_RATE_BYTES", 0)                 # as for 10⁶ samples: X evaluated again
    lean = verify.certify(robot, gains, region, max_cells=1, accept_samples=True)
    assert kept.verdict == lean.verdict == "samples-only"
    assert lean.gamma_at_rest == pytest.approx(kept.gamma_at_rest, rel=1e-13) and kept.gamma_at_rest > 0


@pytest.mark.parametrize("kappa", [1.0, 2.0, 5.0])
def test_the_infimum_without_back_off_is_the_scaled_optimum(kappa):
    """γ*(κ = 0) = γ*(κ)/√(1 + κ): the SDP is homogeneous in P (what certify reports instead of a second solve)."""
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    A = sim.torque_loop_matrix(robot, gains)
    backed = verify.solve_lmi(A, s.S, gains.Kd, backoff=kappa)
    free = verify.solve_lmi(A, s.S, gains.Kd)
    assert backed.gamma_infimum / np.sqrt(1.0 + kappa) == pytest.approx(free.gamma_infimum, rel=2e-5)
    cert = verify.certify(robot, gains, region, region_backoff=kappa, max_cells=1, accept_samples=True)
    assert cert.lmi["gamma_samples_infimum"] == pytest.approx(free.gamma_infimum, rel=2e-5)
    assert cert.gamma / cert.lmi["gamma_samples_infimum"] == pytest.approx(np.sqrt(1.0 + kappa), rel=0.02)
