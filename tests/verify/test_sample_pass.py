"""The per-sample pass of certify (verify/region.py, verify/lmi.py): J and M compiled and cross-checked against the
backend, σ(J) from JᵀJ, S the only per-sample matrix kept, per-block passes that equal the whole-batch ones, the
Cholesky screen of constraint generation, and the batched N and tolerated-change checks."""

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.sim import autodiff
from flexcert.verify import lmi, margins, spectra, stages
from flexcert.verify.statements import rest_gain_statement
from helpers import UR5_Q0, torque_gains


def _random_blocks(seed: int, count: int):
    """Random S (count, 6, 6) positive semidefinite, Q (12, 12) positive definite and R = (Q⁻¹)_zz."""
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(count, 6, 6))
    C = rng.normal(size=(12, 12))
    Q = C @ C.T + np.eye(12)
    return S @ np.swapaxes(S, 1, 2), Q, np.linalg.inv(Q)[:6, :6]


def _ur5():
    robot = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                          [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
    Ks, Kt = torque_gains(robot)
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), Ks, Kt)
    return robot, gains, verify.Box(UR5_Q0 - 0.05, UR5_Q0 + 0.05, samples=300)


@pytest.mark.skipif(autodiff.compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("name", ["ur5", "planar-3r", "ur5-joint"])
def test_the_compiled_pass_is_the_backend(name):
    """With a compiler the batch is compiled: a failure to build it is a failure here, not a skip (a CasADi map
    without an instruction count of its own made the pass silently fall back to the backend, and this test skip)."""
    if name == "ur5":
        robot = _ur5()[0]
    elif name == "ur5-joint":
        robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "joint")
    else:
        robot = sim.planar_3r(task="cartesian")
    assert autodiff.batch_kinematics(robot) is not None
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


def test_the_samples_keep_S_as_lower_triangles_and_the_norm_of_X_only():
    robot, gains, region = _ur5()
    lean = verify.evaluate_samples(robot, gains, region)
    assert isinstance(lean.S, verify.SymmetricBatch) and lean.S.packed.shape == (lean.count, 21)
    assert lean.S.nbytes == lean.count * 21 * 8 and lean.rest_rate_norm.shape == (lean.count,)
    X = verify.rest_rates(robot, gains, lean.q)
    np.testing.assert_allclose(lean.rest_rate_norm, np.sqrt((X ** 2).sum(axis=(1, 2))), rtol=1e-12)
    i = 17
    _, J = robot.kinematics_batch(lean.q[i:i + 1])
    X_hand = J[0].T @ gains.Dd @ J[0] @ np.linalg.inv(robot.mass_matrix(lean.q[i]))
    np.testing.assert_allclose(X[i], X_hand, rtol=1e-10)
    np.testing.assert_allclose(lean.S[i], 2 * J[0].T @ gains.Dd @ J[0], rtol=1e-12)


def test_per_block_passes_equal_the_whole_batch(monkeypatch):
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    A = sim.torque_loop_matrix(robot, gains)
    res = verify.solve_lmi(A, s.S, gains.Kd)
    whole_m = verify.sample_margins(s.S, res.Q)
    whole_rest = stages.rest_gain_stage(robot, gains, res, s, False)["value"]
    X = verify.rest_rates(robot, gains, s.q)
    assert whole_rest == pytest.approx(lmi.gamma_at_rest(res.P, X, gains.Kd)[0], rel=1e-14)
    monkeypatch.setattr(lmi, "BLOCK", 7)
    monkeypatch.setattr(stages, "REST_BATCH", 7)
    np.testing.assert_array_equal(verify.sample_margins(s.S, res.Q), whole_m)
    assert lmi.per_sample(lambda a: a.sum(axis=(1, 2)), s.S).shape == (s.count,)
    assert stages.rest_gain_stage(robot, gains, res, s, False)["value"] == pytest.approx(whole_rest, rel=1e-14)
    # the scale of the margins is S's, not a copy of S scaled
    np.testing.assert_allclose(verify.sample_margins(s.S, res.Q, 0.5),
                               np.linalg.eigvalsh(0.5 * np.asarray(s.S) - np.linalg.inv(res.Q)[:6, :6])[:, 0],
                               rtol=1e-10)
    # the screened worst margins are the smallest of every sample's
    idx, low = verify.lowest_sample_margins(s.S, res.Q, 8)
    np.testing.assert_array_equal(np.sort(idx), np.sort(np.argsort(whole_m)[:8]))
    np.testing.assert_allclose(low, np.sort(whole_m)[:8], rtol=1e-12)


def test_the_largest_rest_value_is_found_beyond_the_first_batch(monkeypatch):
    """The norms are only upper bounds: a configuration whose bound is inflated comes first and is not the largest;
    the second pass (every bound not below the value found) must reach the true maximum."""
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    res = verify.solve_lmi(sim.torque_loop_matrix(robot, gains), s.S, gains.Kd)
    X = verify.rest_rates(robot, gains, s.q)
    n = 6
    P = res.P
    each = verify.largest_eigenvalues(P[:n, :n] + P[:n, n:] @ X + np.swapaxes(P[:n, n:] @ X, 1, 2)
                                      + np.swapaxes(X, 1, 2) @ P[n:, n:] @ X)
    top = int(np.argmax(each))
    decoy = int(np.argmin(each))
    norms = s.rest_rate_norm.copy()
    norms[decoy] *= 1e3                                     # still a valid bound, now the largest
    monkeypatch.setattr(stages, "REST_BATCH", 1)
    got = stages.largest_rest_value(robot, gains, P, s.q, norms)
    assert got == pytest.approx(each[top], rel=1e-13) and each[decoy] < 0.9 * each[top]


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
    np.testing.assert_allclose(stages.N_min_eigenvalues(robot, gains, qs, res.Q), ref, rtol=1e-10)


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


def test_gamma_at_rest_of_a_certificate_is_the_maximum_over_every_sample():
    robot, gains, region = _ur5()
    cert = verify.certify(robot, gains, region, max_cells=1, accept_samples=True)
    qs = np.vstack(list(verify.sample_region(region)))
    brute = lmi.gamma_at_rest(cert.P, verify.rest_rates(robot, gains, qs), gains.Kd)[0]
    # the ±0.05 rad box is one cell of the coverage (certified) since the vertex Gram bound; γ at rest is the
    # samples' maximum either way
    assert cert.verdict in ("certified", "samples-only")
    assert cert.gamma_at_rest == pytest.approx(brute, rel=1e-13) and brute > 0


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
    assert cert.lmi.gamma_samples_infimum == pytest.approx(free.gamma_infimum, rel=2e-5)
    assert cert.gamma / cert.lmi.gamma_samples_infimum == pytest.approx(np.sqrt(1.0 + kappa), rel=0.02)


@pytest.mark.parametrize("group", margins.PARAMETER_GROUPS)
def test_the_perturbed_torque_loop_matrices_by_hand(group):
    """A' = [[0, I], [−(K_t' + K'B'⁻¹), −K_s']] with only the group's parameters changed by diag(1 + δ)."""
    robot, gains, _ = _ur5()
    deltas = np.array([[0.1, -0.2, 0.05, 0.3, -0.1, 0.0], [-0.3, 0.2, 0.1, -0.05, 0.4, -0.2]])
    got = margins._perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, group, deltas)
    for d, A in zip(deltas, got):
        scale = np.diag(1.0 + d)
        K = robot.K * (1.0 + d) if group == "K" else robot.K
        B = robot.B * (1.0 + d) if group == "B" else robot.B
        Ks = scale @ gains.Ks if group == "Ks" else gains.Ks
        Kt = scale @ gains.Kt if group == "Kt" else gains.Kt
        ref = np.block([[np.zeros((6, 6)), np.eye(6)], [-(Kt + np.diag(K / B)), -Ks]])
        np.testing.assert_allclose(A, ref, rtol=1e-14, atol=1e-9)


def test_the_vertex_check_needs_the_block_condition_as_well():
    """Q' ≻ 0 alone is not enough: a lower block too small for the Schur complement fails the check."""
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    res = verify.solve_lmi(sim.torque_loop_matrix(robot, gains), s.S, gains.Kd)
    A = margins._perturbed_A(robot.K, robot.B, gains.Ks, gains.Kt, "K", np.zeros((2, 6)))
    R = np.linalg.inv(res.Q)[:6, :6]
    assert margins._holds(A, res.P, [1.01 * R]) and not margins._holds(A, res.P, [0.99 * R])


def test_the_cross_check_is_relative_for_small_S_and_says_why_it_fails():
    robot, gains, region = _ur5()
    small = sim.GainSet(gains.Kd, gains.Dd * 1e-6, gains.Ks, gains.Kt)          # S of order 1e-6
    s = verify.evaluate_samples(robot, small, region)
    worst = np.arange(5)
    assert stages.kinematics_cross_check(robot, small, s, worst).passed
    s.S.packed[worst] *= 1.0 + 1e-6
    cond = stages.kinematics_cross_check(robot, small, s, worst)
    assert not cond.passed and -cond.value == pytest.approx(1e-6, rel=1e-3)
    assert "kinematics disagree" in cond.violation and "relative difference" in cond.detail


def test_rest_rates_and_pivots_with_their_defaults():
    robot, gains, region = _ur5()
    varying = sim.GainSet(gains.Kd, gains.Dd, gains.Ks, gains.Kt,
                          damping_of_q=lambda q: gains.Dd * (1.0 + 0.5 * np.sin(q[0])))
    qs = next(iter(verify.sample_region(region)))[:20]
    X = verify.rest_rates(robot, varying, qs)
    np.testing.assert_allclose(np.sqrt((X ** 2).sum(axis=(1, 2))), verify.evaluate_chunk(robot, varying, qs)["X_norm"],
                               rtol=1e-12)
    S, Q, R = _random_blocks(0, 50)
    W = S - 0.5 * (R + R.T)
    minors = np.stack([np.linalg.det(W[:, :k, :k]) for k in range(1, W.shape[1] + 1)], axis=1)
    pivots = minors / np.concatenate([np.ones((len(W), 1)), minors[:, :-1]], axis=1)   # pivot k = Δ_k / Δ_(k−1)
    piv = verify.sample_pivots(S, Q)
    definite = np.all(minors > 0, axis=1)
    assert definite.any() and (~definite).any()
    np.testing.assert_allclose(piv[definite], pivots[definite].min(axis=1), rtol=1e-9)
    assert np.all(piv[~definite] <= 0)


def test_per_sample_works_block_by_block(monkeypatch):
    monkeypatch.setattr(lmi, "BLOCK", 7)
    seen = []
    out = lmi.per_sample(lambda a, b: (seen.append(len(a)), a[:, 0] + b)[1], np.arange(40.0).reshape(20, 2), np.ones(20))
    assert seen == [7, 7, 6]
    np.testing.assert_array_equal(out, np.arange(0.0, 40.0, 2.0) + 1.0)


def test_the_margins_are_those_of_S_minus_the_Q_block():
    S, Q, R = _random_blocks(5, 30)
    np.testing.assert_allclose(verify.sample_margins(S, Q), [np.linalg.eigvalsh(Si - R).min() for Si in S], rtol=1e-10,
                               atol=1e-12)


def test_a_given_sigma_floor_is_the_threshold():
    robot, gains, region = _ur5()
    cert = verify.certify(robot, gains, region, sigma_floor=0.05, max_cells=1, accept_samples=True)
    cond = {c.name: c for c in cert.conditions}["jacobian_nonsingular"]
    assert cond.threshold == 0.05 and cert.region["sigma_floor"] == 0.05


def test_gamma_at_rest_says_what_it_covers():
    """Samples: evidence; joint space with M constant: every configuration; joint space with M(q): the torus."""
    robot, gains, region = _ur5()
    boxed = verify.certify(robot, gains, region, max_cells=1, accept_samples=True).margins["gamma_at_rest"]
    assert boxed["proven_everywhere"] is False and boxed["configurations"] == 300 + 64 + 1
    assert "sampled configurations of the region" in boxed["where"]
    single = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    Ks, Kt = torque_gains(single)
    one = verify.certify(single, sim.GainSet([1200.0], [77.0], Ks, Kt))
    rest = one.margins["gamma_at_rest"]
    assert rest["proven_everywhere"] is True and rest["where"] == "for every configuration (M constant)"
    assert one.to_dict()["margins"]["gamma_at_rest"]["value"] == pytest.approx(one.gamma_at_rest)
    arm = sim.planar_2r(task="joint")
    Ks, Kt = torque_gains(arm)
    g2 = sim.GainSet([300.0, 200.0], [40.0, 25.0], Ks, Kt)
    two = verify.certify(arm, g2)
    rest = two.margins["gamma_at_rest"]
    assert rest["proven_everywhere"] is False and rest["configurations"] == stages.REST_SAMPLES + 4 + 1
    assert rest["where"] == f"at any of {stages.REST_SAMPLES + 5} sampled configurations of [−π, π]ⁿ"
    torus = verify.Box([-np.pi] * 2, [np.pi] * 2, samples=stages.REST_SAMPLES)
    X = verify.rest_rates(arm, g2, verify.evaluate_samples(arm, g2, torus).q)
    assert two.gamma_at_rest == pytest.approx(lmi.gamma_at_rest(two.P, X, g2.Kd)[0], rel=1e-12)
    assert "evidence, not a proof" in two.guarantees[-1].text or any("evidence" in g for g in (s.text for s in two.guarantees))


def test_the_backoff_and_the_slack_reach_the_certificate():
    robot, gains, region = _ur5()
    cert = verify.certify(robot, gains, region, region_backoff=1.5, gamma_slack=0.05, max_cells=1, accept_samples=True)
    assert cert.lmi.backoff == 1.5
    assert cert.margins["gamma_to_infimum"] == pytest.approx(1.05, abs=0.01)


def test_the_task_inertia_bounds_are_the_eigenvalues_of_lambda():
    robot, gains, region = _ur5()
    qs = next(iter(verify.sample_region(region)))[:12]
    data = verify.evaluate_chunk(robot, gains, qs)
    ev = np.array([np.linalg.eigvalsh(robot.task_inertia(q)) for q in qs])
    assert data["lam_min"] == pytest.approx(ev[:, 0].min(), rel=1e-9)
    assert data["lam_max"] == pytest.approx(ev[:, -1].max(), rel=1e-9)


def test_the_default_sigma_floor_is_a_thousandth_of_the_median_norm():
    robot, gains, region = _ur5()
    cert = verify.certify(robot, gains, region, max_cells=1, accept_samples=True)
    qs = np.vstack(list(verify.sample_region(region)))
    norms = np.linalg.svd(robot.kinematics_batch(qs)[1], compute_uv=False)[:, 0]
    assert cert.region["sigma_floor"] == pytest.approx(1e-3 * np.median(norms), rel=1e-12)


def test_the_screen_reads_every_block_and_is_empty_when_all_hold():
    rng = np.random.default_rng(9)
    N, n = 2000, 3
    B = rng.normal(size=(N, n, n))
    S = 50.0 * (B @ np.swapaxes(B, 1, 2) + np.eye(n))
    Q = 4.0 * np.eye(2 * n)
    assert lmi._violated_samples(S, Q, 1.0).size == 0
    S[[1990, 1995]] = 1e-3 * np.eye(n)                        # violated in the last block only
    np.testing.assert_array_equal(np.sort(lmi._violated_samples(S, Q, 1.0)), [1990, 1995])


def test_gamma_at_rest_only_for_an_optimal_lmi_and_from_the_torus_in_the_global_case():
    from dataclasses import replace

    arm = sim.planar_2r(task="joint")
    Ks, Kt = torque_gains(arm)
    gains = sim.GainSet([300.0, 200.0], [40.0, 25.0], Ks, Kt)
    res = verify.solve_lmi(sim.torque_loop_matrix(arm, gains), 2.0 * gains.Dd[None], gains.Kd)
    box = verify.evaluate_samples(arm, gains, verify.Box([0.4, 1.0], [0.6, 1.2], samples=8)).subset([0])
    rest = stages.rest_gain_stage(arm, gains, res, box, True)
    torus = verify.Box([-np.pi] * 2, [np.pi] * 2, samples=stages.REST_SAMPLES)
    X = verify.rest_rates(arm, gains, verify.evaluate_samples(arm, gains, torus).q)
    assert rest["value"] == pytest.approx(lmi.gamma_at_rest(res.P, X, gains.Kd)[0], rel=1e-12)
    assert rest["value"] > 1.001 * lmi.gamma_at_rest(res.P, verify.rest_rates(arm, gains, box.q), gains.Kd)[0]
    said = rest_gain_statement(rest["value"], rest["where"], rest["proven_everywhere"]).text
    assert rest["proven_everywhere"] is False and said.endswith("between them it is evidence, not a proof).")
    assert stages.rest_gain_stage(arm, gains, replace(res, status=verify.SolverStatus.USER_LIMIT), box, True) is None
    single = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    Ks, Kt = torque_gains(single)
    one = verify.certify(single, sim.GainSet([1200.0], [77.0], Ks, Kt))
    assert any(g.endswith("for every configuration (M constant).") for g in (s.text for s in one.guarantees))


def test_the_task_inertia_bounds_of_a_heavy_planar_arm_and_at_a_singularity():
    """Λ of order 1 (λ(G) < 1, unlike the UR5's light wrist) and J singular at q = 0 (λ_max(Λ) infinite)."""
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 700.0], [60.0, 40.0], [45.0, 45.0], [-7000.0, -3000.0])
    qs = np.array([[0.3, 1.2], [-0.4, 2.0], [0.9, 0.7], [0.0, 0.0]])
    regular = verify.evaluate_chunk(robot, gains, qs[:3])
    ev = np.array([np.linalg.eigvalsh(robot.task_inertia(q)) for q in qs[:3]])
    assert ev.max() < 30 and regular["lam_min"] == pytest.approx(ev[:, 0].min(), rel=1e-9)
    assert regular["lam_max"] == pytest.approx(ev[:, -1].max(), rel=1e-9)
    data = verify.evaluate_chunk(robot, gains, qs)
    assert data["lam_max"] == np.inf and data["lam_min"] == pytest.approx(regular["lam_min"], rel=1e-12)


def test_gamma_at_rest_counts_the_first_sample():
    robot, gains, region = _ur5()
    s = verify.evaluate_samples(robot, gains, region)
    res = verify.solve_lmi(sim.torque_loop_matrix(robot, gains), s.S, gains.Kd)
    X = verify.rest_rates(robot, gains, s.q)
    each = np.array([lmi.gamma_at_rest(res.P, X[i:i + 1], gains.Kd)[0] for i in range(s.count)])
    first = int(np.argmax(each))
    others = [i for i in range(s.count) if each[i] < (1 - 1e-9) * each[first]]   # (two samples tie for the maximum)
    worst_first = s.subset([first] + others)                 # the first sample alone holds the maximum
    assert stages.rest_gain_stage(robot, gains, res, worst_first, False)["value"] == pytest.approx(each.max(),
                                                                                                       rel=1e-13)
    assert len(others) > s.count // 2


def test_the_task_inertia_bounds_from_the_extremes_of_G(monkeypatch):
    """Λ = (J M⁻¹ Jᵀ)⁻¹: λ_min(Λ) = 1/λ_max(G), λ_max(Λ) = 1/λ_min(G), and inf where that extreme of G is not
    positive (a singular J, whose λ_min(G) may round to a tiny negative)."""
    from flexcert.verify import region

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
    qs = np.array([[0.3, 0.9], [0.1, 1.2], [0.2, 0.4], [0.0, 0.0]])
    real = region.sample_pass
    expected = {(0.25, 4.0): (0.25, 4.0), (-1e-18, 2.0): (0.5, np.inf), (0.0, 0.5): (2.0, np.inf),
                (-3e-17, 0.0): (np.inf, np.inf)}
    for bounds, (lam_min, lam_max) in expected.items():
        def crafted(Js, Ms, Ds):
            S, J_range, _, X_norm = real(Js, Ms, Ds)
            return S, J_range, np.array(bounds), X_norm

        monkeypatch.setattr(region, "sample_pass", crafted)
        out = verify.evaluate_chunk(robot, gains, qs)
        assert (out["lam_min"], out["lam_max"]) == (lam_min, lam_max)
        assert type(out["lam_min"]) is float and type(out["lam_max"]) is float


# -- γ at rest's screen: a fresh-context review's attacks (its killing tests of unsound edits) ---------------------

class _IndexedRobot:
    """J, M looked up by q[:, 0] (the configuration's index)."""
    def __init__(self, Js, Ms):
        self.Js, self.Ms = Js, Ms

    def kinematics_mass_batch(self, qs):
        i = np.asarray(qs)[:, 0].astype(int)
        return None, self.Js[i], self.Ms[i]


class _ConstantDamping:
    def __init__(self, D):
        self.D = D

    def damping_batch(self, qs):
        return np.broadcast_to(self.D, (len(qs),) + self.D.shape).copy()


def _every_value(robot, gains, P, qs):
    X = verify.rest_rates(robot, gains, qs)
    n = X.shape[1]
    T = np.concatenate([np.broadcast_to(np.eye(n), X.shape), X], axis=1)
    TPT = np.swapaxes(T, 1, 2) @ P @ T
    return np.linalg.eigvalsh(0.5 * (TPT + np.swapaxes(TPT, 1, 2)))[:, -1]


def _qs(N):
    return np.stack([np.arange(N), np.zeros(N)], axis=1).astype(float)


def test_the_cross_term_of_the_bound_counts_twice():
    """300 configurations X = diag(3, 1e-3) (‖X‖ ≈ 3, value 4.6) fill the first batch; the largest value, 5.71, is at
    X = diag(1e-3, 1.45) (‖X‖ ≈ 1.45), on the axis where P's coupling is positive. Its bound
    1 + 2·0.9·1.45 + 1.45² = 5.71 is above 4.6; with the factor 2 dropped it is 4.41 and the configuration is skipped."""
    N = 301
    P = np.block([[np.eye(2), np.diag([-0.9, 0.9])], [np.diag([-0.9, 0.9]), np.eye(2)]])
    Js = np.broadcast_to(np.eye(2), (N, 2, 2)).copy()
    Ms = np.broadcast_to(np.diag([1 / 3, 1e3]), (N, 2, 2)).copy()
    Ms[-1] = np.diag([1e3, 1 / 1.45])                                   # X = JᵀD_dJM⁻¹ = M⁻¹
    robot, gains = _IndexedRobot(Js, Ms), _ConstantDamping(np.eye(2))
    norms = spectra.sample_pass(Js, Ms, np.eye(2))[3]
    every = _every_value(robot, gains, P, _qs(N))
    assert np.argmax(every) == N - 1 and every[-1] > 5.7 and every[0] < 4.7
    assert stages.largest_rest_value(robot, gains, P, _qs(N), norms) == pytest.approx(every.max(), rel=1e-12)


def _nan_case(N=2000, n=3, negative=0, nan=(), seed=4):
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.standard_normal((N, n, n)))[0]
    Ms = U @ (np.exp(rng.uniform(0, np.log(10), (N, n)))[:, :, None] * np.swapaxes(U, 1, 2))
    Js = rng.standard_normal((N, n, n))
    C = rng.standard_normal((2 * n, 2 * n))
    P = C @ C.T + np.eye(2 * n)
    Ms[:negative] = -Ms[:negative]              # not positive definite: NaN ‖X‖, finite X
    Ms[list(nan)] = np.nan                      # NaN ‖X‖ and NaN X
    return _IndexedRobot(Js, Ms), _ConstantDamping(np.eye(n)), P, spectra.sample_pass(Js, Ms, np.eye(n))[3]


def test_a_few_nan_mass_matrices_give_nan():
    """kills M8: the NaN norms (bound unknown) must be evaluated in the first batch."""
    robot, gains, P, norms = _nan_case(nan=(1500, 1700))
    assert np.isnan(stages.largest_rest_value(robot, gains, P, _qs(2000), norms))


def test_a_nan_value_in_the_second_pass_is_not_dropped(monkeypatch):
    """A NaN met in the second pass (a configuration whose norm was finite but whose X is not: the pass's and numpy's
    factorizations of an M at the edge of definiteness can disagree) makes the value NaN; max(best, nan) is best,
    which dropped it and every value of that pass (a fresh-context review's finding)."""
    robot, gains, P, norms = _nan_case(nan=(1999,))
    finite = np.sort(norms[np.isfinite(norms)])
    norms[1999] = finite[-2]                                 # second largest: outside a first batch of one
    monkeypatch.setattr(stages, "REST_BATCH", 1)
    assert np.isnan(stages.largest_rest_value(robot, gains, P, _qs(2000), norms))


def test_a_mass_matrix_that_is_not_positive_definite_gives_nan_rest_rates():
    robot, gains, P, norms = _nan_case(N=10, negative=3)
    X = verify.rest_rates(robot, gains, _qs(10))
    assert np.isnan(X[:3]).all() and np.isfinite(X[3:]).all() and np.isnan(norms[:3]).all()
    assert np.isnan(stages.largest_rest_value(robot, gains, P, _qs(10), norms))


def test_the_quadratic_term_of_the_bound_is_the_largest_eigenvalue_of_P_dd():
    """kills M24 (a2 = λ_min(P_ḋḋ)): 300 configurations X = diag(6, 1e-3) on the axis with P_ḋḋ = 0.2 (value 3.4) fill
    the first batch; the largest, 3.8, is at X = diag(1e-3, 1) where P_ḋḋ = 1; its bound 1 + 1.8 + 1 = 3.8 is above
    3.4, with λ_min(P_ḋḋ) = 0.2 it would be 3.0 and the configuration skipped."""
    N = 301
    P = np.block([[np.eye(2), np.diag([-0.4, 0.9])], [np.diag([-0.4, 0.9]), np.diag([0.2, 1.0])]])
    Js = np.broadcast_to(np.eye(2), (N, 2, 2)).copy()
    Ms = np.broadcast_to(np.diag([1 / 6, 1e3]), (N, 2, 2)).copy()
    Ms[-1] = np.diag([1e3, 1.0])
    robot, gains = _IndexedRobot(Js, Ms), _ConstantDamping(np.eye(2))
    norms = spectra.sample_pass(Js, Ms, np.eye(2))[3]
    every = _every_value(robot, gains, P, _qs(N))
    assert np.argmax(every) == N - 1 and every[-1] > 3.79 and every[0] < 3.41
    assert stages.largest_rest_value(robot, gains, P, _qs(N), norms) == pytest.approx(every.max(), rel=1e-12)
