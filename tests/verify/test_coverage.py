"""Box coverage: singular configurations between sparse samples are found, a small URDF box is
covered, and the exact confirmation of the coverage weights can fail."""

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.verify import exact as ex

UR5_K = [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0]
UR5_B = [0.6, 0.6, 0.4, 0.12, 0.12, 0.12]
UR5_Q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])


@pytest.fixture(scope="module")
def ur5():
    robot = sim.UrdfRobot("builtin:ur5", UR5_K, UR5_B, "cartesian", "tool0")
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.4] * 6,
                        [-9208.8] * 3 + [-17542.1] * 3)
    return robot, gains


def test_2r_singularity_between_sparse_samples_is_found():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Box([-1.0, -0.4], [1.0, 0.6], samples=1)       # J singular at q2 = 0, between samples
    samples = verify.evaluate_samples(robot, gains, region)
    assert samples.sigma_min.min() > 20 * 1e-3 * np.median(samples.J_norm)   # every sample above the floor
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "not-certified" and cert.guarantees == ()
    assert [c.name for c in cert.failed] == ["region_between_samples"]
    assert abs(cert.region["coverage"]["violation"]["q"][1]) < 0.05
    bad, v = cert.failed[0], cert.region["coverage"]["violation"]
    assert v["what"] == "N not positive definite"
    assert bad.value == pytest.approx(v["margin"]) and bad.threshold == 0.0 and bad.sense == ">"
    assert bad.finding == cert.region["coverage"]["reason"] and bad.finding.startswith("a configuration inside")
    assert bad.detail == "every configuration between the samples passes (bisection of the box)"


def test_ur5_wrist_singularity_between_sparse_samples_is_found(ur5):
    robot, gains = ur5
    lo, hi = UR5_Q0 - 0.05, UR5_Q0 + 0.05
    lo[4], hi[4] = -0.3, 0.5                                             # q5 = 0 is the wrist singularity
    region = verify.Box(lo, hi, samples=3)
    assert verify.evaluate_samples(robot, gains, region).sigma_min.min() > 0.01
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "not-certified" and "region_between_samples" in [c.name for c in cert.failed]
    assert abs(cert.region["coverage"]["violation"]["q"][4]) < 0.05


def test_a_small_ur5_box_is_covered_rigorously(ur5):
    robot, gains = ur5
    cert = verify.certify(robot, gains, verify.Box(UR5_Q0 - 0.03, UR5_Q0 + 0.03, samples=50), region_backoff=1.0)
    assert cert.verdict == "certified" and cert.coverage == "box"
    cov = cert.region["coverage"]
    assert cov["covered_cells"] >= 1 and cov["margin_lower"] > 0 and cov["chart_lower"] > 0.05
    assert cert.rechecks.exact["coverage_weights"]["passed"]
    cond = {c.name: c for c in cert.conditions}["region_coverage"]
    assert cond.passed and cond.detail == cov["reason"] and cond.in_verdict
    # the covered lower bound is below every sampled value, as a bound must be
    assert cov["sigma_lower"] <= cert.region["sigma_lower"]


def test_coverage_bounds_hold_at_random_points_of_covered_cells(ur5):
    robot, gains = ur5
    cert = verify.certify(robot, gains, verify.Box(UR5_Q0 - 0.03, UR5_Q0 + 0.03, samples=20), region_backoff=1.0)
    W_L, W_R = verify.coverage_weights(gains.Dd, cert.Q)
    rng = np.random.default_rng(2)
    qs = rng.uniform(UR5_Q0 - 0.03, UR5_Q0 + 0.03, (300, 6))
    s_G = np.array([np.linalg.svd(W_L @ robot.task_jacobian(q) @ W_R, compute_uv=False)[-1] for q in qs])
    assert s_G.min() - 1.0 >= cert.region["coverage"]["margin_lower"]


def test_the_budget_leaves_the_box_uncovered(ur5):
    robot, gains = ur5
    cert = verify.certify(robot, gains, verify.Box(UR5_Q0 - 0.2, UR5_Q0 + 0.2, samples=20), region_backoff=1.0,
                          max_cells=20)
    assert cert.verdict == "not-certified" and cert.coverage == "samples"
    assert "cell budget of 20 reached" in cert.region["coverage"]["reason"]


def test_exact_confirmation_of_coverage_weights_can_fail():
    Dd = np.diag([90.0, 3.0])
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-900.0, 0, -30.0, 0], [0, -400.0, 0, -20.0]])
    P = verify.joint_space_lyapunov_bound(A, 2 * Dd) * 1.5
    Qr = ex.exact_lyapunov_Q(ex.to_rational(A), ex.to_rational(P))
    W_L, W_R = verify.coverage_weights(Dd, -(A.T @ P + P @ A))
    good = ex.exact_coverage_weights(W_L, W_R, Dd, Qr, 1e-8)
    assert good["passed"] is True and good["left_positive_definite"] is True and good["right_positive_definite"] is True
    assert good["left_smallest_pivot"] > 0 and good["right_smallest_pivot"] > 0 and good["eta"] == 1e-8
    left = ex.exact_coverage_weights(W_L * 1.001, W_R, Dd, Qr, 1e-8)
    assert left["left_positive_definite"] is False and left["right_positive_definite"] is True
    assert left["passed"] is False and left["left_smallest_pivot"] <= 0
    right = ex.exact_coverage_weights(W_L, W_R * 1.001, Dd, Qr, 1e-8)
    assert right["right_positive_definite"] is False and right["left_positive_definite"] is True
    assert right["passed"] is False and right["right_smallest_pivot"] <= 0
    # the slack η is what the float weights may be off by: 0.1 % off passes with η = 1 %
    assert ex.exact_coverage_weights(W_L * 1.001, W_R * 1.001, Dd, Qr, 1e-2)["passed"] is True


@pytest.mark.parametrize("half", [0.05, 0.2])
def test_cell_bounds_are_valid_and_tight_on_the_planar_chain(half):
    """The lower bounds of σ_min(J) and σ_min(G) over a cell hold at every point of a fine grid (valid), and
    lose little against the grid's minimum (the planar Taylor model is nearly exact): a dropped term of
    the bound fails the first, an inflated one the second."""
    from flexcert.verify.coverage import _Cells

    robot = sim.planar_2r(task="cartesian")
    rng = np.random.default_rng(8)
    Dd = np.diag([60.0, 40.0])
    W_L, W_R = np.sqrt(2.0) * np.sqrt(Dd), np.diag([1.3, 0.7])
    cells = _Cells(robot, W_L, W_R, 1e-6, 0.0)
    c = rng.uniform(-np.pi, np.pi, (12, 2))
    c[:, 1] = np.sign(c[:, 1]) * np.clip(np.abs(c[:, 1]), 0.8, 2.4)             # away from the singularity q2 = 0
    h = np.full((12, 2), half)
    ev = cells.evaluate(c, h)
    t = np.linspace(-1.0, 1.0, 41)
    grid = np.stack(np.meshgrid(t, t, indexing="ij"), axis=-1).reshape(-1, 2)
    for b in range(12):
        J = robot.kinematics_batch(c[b] + grid * h[b])[1]
        s_J = np.linalg.svd(J, compute_uv=False)[:, -1]
        s_G = np.linalg.svd(W_L @ J @ W_R, compute_uv=False)[:, -1]
        assert s_J.min() >= ev["low_J"][b] and s_G.min() >= ev["low_G"][b]
        G_c = W_L @ robot.task_jacobian(c[b]) @ W_R
        spread = np.linalg.norm(W_L @ J @ W_R - G_c, 2, axis=(1, 2)).max()   # Weyl's loss, on the grid
        assert ev["s_G"][b] - ev["low_G"][b] <= 1.25 * spread


def test_cell_bound_is_the_better_of_the_relative_and_the_vertex_gram_forms(ur5):
    """low_G of a cell, recomputed from the CellJacobian with explicit loops: the larger of the relative form
    (X = G(c)⁻¹ on the side whose first-order term is smaller, the vertex maximum of ‖XL(δ)‖,
    ½Σh_ih_j‖X∂_i∂_jG‖ and ‖X‖‖R‖) and the vertex Gram form; each wins on some of these cells."""
    import itertools

    from flexcert.verify.coverage import FLOAT_ERROR, _Cells

    robot, gains = ur5
    rng = np.random.default_rng(12)
    W_L, W_R = np.sqrt(2 * gains.Dd), np.diag(rng.uniform(0.5, 2.0, 6))
    cells = _Cells(robot, W_L, W_R, 1e-6, 0.05)
    c = rng.uniform(UR5_Q0 - 0.2, UR5_Q0 + 0.2, (6, 6))
    h = rng.uniform(0.005, 0.02, (6, 6)) * np.array([[1.0], [1.0], [1.0], [4.0], [4.0], [4.0]])
    ev = cells.evaluate(c, h)
    cb = robot.jacobian_cell_bounds(c, h)
    wins, rem_wins = [], []
    for b in range(6):
        G = W_L @ cb.J[b] @ W_R
        X = np.linalg.inv(G)
        dG = [W_L @ cb.dJ[b, k] @ W_R for k in range(6)]
        d2G = [[W_L @ cb.d2J[b, i, j] @ W_R for j in range(6)] for i in range(6)]
        rem = np.linalg.norm(W_R, 2) * sum(np.linalg.norm(W_L[:, rows], 2) * r[b] for rows, r in cb.blocks)
        entrywise = np.linalg.norm(np.abs(W_L) @ cb.entry_remainder[b] @ np.abs(W_R), 2) * (1 + FLOAT_ERROR)
        rem_wins.append(entrywise < rem)
        rem = min(rem, entrywise)                     # the block bounds, or the entry bounds weighted: the smaller
        tri = {side: sum(h[b, k] * np.linalg.norm(X @ dG[k] if side == "left" else dG[k] @ X, 2) for k in range(6))
               for side in ("left", "right")}
        side = "left" if tri["left"] < tri["right"] else "right"
        mul = (lambda Y: X @ Y) if side == "left" else (lambda Y: Y @ X)
        lin = max(np.linalg.norm(sum(s[k] * h[b, k] * mul(dG[k]) for k in range(6)), 2)
                  for s in itertools.product((1.0, -1.0), repeat=6))
        quad = 0.5 * sum(h[b, i] * h[b, j] * np.linalg.norm(mul(d2G[i][j]), 2) for i in range(6) for j in range(6))
        res = np.linalg.norm(mul(G) - np.eye(6))
        xn = np.linalg.norm(X, 2) * (1 + FLOAT_ERROR)
        total = (res + lin + quad + xn * rem) * (1 + FLOAT_ERROR) + FLOAT_ERROR * xn * np.linalg.norm(G, 2)
        relative = (1 - total) / xn
        # the vertex Gram bound: √μ − ½Σh_ih_j‖∂_i∂_jG‖ − ‖R‖, μ the least λ_min(GᵀG + GᵀL + LᵀG) at the 64 corners
        gram = [G.T @ G + G.T @ L + L.T @ G for L in (sum(s[k] * h[b, k] * dG[k] for k in range(6))
                                                       for s in itertools.product((1.0, -1.0), repeat=6))]
        mu = min(np.linalg.eigvalsh(A)[0] for A in gram)
        g, lin1 = np.linalg.norm(G, 2), sum(h[b, k] * np.linalg.norm(dG[k], 2) for k in range(6))
        mu -= FLOAT_ERROR * (g ** 2 + 2 * g * lin1)
        quad_abs = 0.5 * sum(h[b, i] * h[b, j] * np.linalg.norm(d2G[i][j], 2) for i in range(6) for j in range(6))
        vertex = np.sqrt(mu) * (1 - FLOAT_ERROR) - (quad_abs + rem) * (1 + FLOAT_ERROR)
        assert ev["low_G"][b] == pytest.approx(max(relative, vertex), rel=1e-12)   # the rounding terms included
        wins.append(vertex > relative)
        assert ev["s_G"][b] == pytest.approx(np.linalg.svd(G, compute_uv=False)[-1], rel=1e-12)
        assert ev["low_C"][b] == pytest.approx(cb.chart_lower[b] - FLOAT_ERROR, abs=1e-15)
    assert any(wins) and not all(wins) and any(rem_wins)


def test_the_weighted_entry_bound_holds_for_any_remainder_within_the_entry_bounds():
    """‖W_L R W_R‖₂ ≤ ‖|W_L| ρ |W_R|‖₂ whenever |R_ij| ≤ ρ_ij: random R at the bounds with random signs and
    inside them, dense weights with negative entries; and an infinite entry bound makes the bound infinite."""
    from flexcert.verify.coverage import _spectral_norm

    rng = np.random.default_rng(31)
    for _ in range(200):
        W_L, W_R = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
        rho = rng.uniform(0, 1, (6, 6)) * (rng.uniform(size=(6, 6)) < 0.7)
        bound = _spectral_norm((np.abs(W_L) @ rho @ np.abs(W_R))[None])[0]
        for scale in (1.0, rng.uniform(0, 1, (6, 6))):
            R = rho * rng.choice([-1.0, 1.0], (6, 6)) * scale
            assert np.linalg.norm(W_L @ R @ W_R, 2) <= bound * (1 + 1e-12)


def test_an_infinite_entry_bound_leaves_the_block_bound(ur5):
    """A cell whose entry bounds hold an inf (a ZYX cell reaching cos β = 0) gets the block bound, which is
    infinite there too: no finite σ_min(G) bound, and the cell is not covered."""
    from flexcert.verify.coverage import _Cells

    robot, gains = ur5
    cells = _Cells(robot, np.sqrt(2 * gains.Dd), np.eye(6), 1e-6, 0.0)
    ev = cells.evaluate(UR5_Q0[None], np.full((1, 6), 2.0))
    cb = robot.jacobian_cell_bounds(UR5_Q0[None], np.full((1, 6), 2.0))
    assert np.isinf(cb.entry_remainder).any() and ev["low_G"][0] == -np.inf and ev["key"][0] < 0


def test_vertex_norm_is_the_maximum_over_the_box_corners():
    from flexcert.verify.coverage import _vertex_norm

    rng = np.random.default_rng(5)
    D = rng.normal(size=(3, 4, 2, 4))
    h = rng.uniform(0.0, 1.0, (3, 4))
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing="ij")).reshape(4, -1).T
    ref = [max(np.linalg.norm(np.tensordot(s * h[b], D[b], axes=1), 2) for s in corners) for b in range(3)]
    np.testing.assert_allclose(_vertex_norm(D, h), ref, rtol=1e-13)
    # the 2ⁿ⁻¹ patterns stop at 10 joints: beyond, no vertex bound (infinite), so the triangle bound is used
    assert np.isfinite(_vertex_norm(np.zeros((2, 10, 1, 10)), np.ones((2, 10)))).all()
    assert _vertex_norm(np.zeros((2, 11, 1, 11)), np.ones((2, 11))).tolist() == [np.inf, np.inf]


def test_a_sigma_floor_violation_between_samples_is_reported_as_such():
    """The condition of a σ_min(J) violation found between the samples carries σ_min and the floor."""
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), [45.24] * 2, [-7209.0, -3876.0])
    region = verify.Box([-1.0, -0.4], [1.0, 0.6], samples=1)       # J singular at q2 = 0
    cert = verify.certify(robot, gains, region, sigma_floor=0.01)
    bad = {c.name: c for c in cert.failed}["region_between_samples"]
    v = cert.region["coverage"]["violation"]
    assert v["what"].startswith("σ_min(J) below the floor")
    assert bad.value == pytest.approx(v["sigma_min"]) and bad.threshold == pytest.approx(0.01)
    assert bad.sense == ">=" and bad.value < 0.01


def test_an_lmi_failure_on_a_box_adds_no_coverage_condition():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), [-1.0, 45.24], [-7209.0, -3876.0])
    cert = verify.certify(robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=10))
    assert [c.name for c in cert.failed] == ["torque_damping_Ks", "torque_loop_hurwitz", "lmi_solver_status"]
    assert "region_coverage" not in [c.name for c in cert.conditions] and cert.coverage == "none"


def test_an_inaccurate_inverse_is_paid_for_by_its_residual(monkeypatch):
    """X need not be G(c)⁻¹: the bound pays ‖XG(c) − I‖. With a 1 % wrong inverse and no deviation at
    all, the lower bound stays below σ_min(G(c))."""
    from flexcert.verify import coverage as cov

    rng = np.random.default_rng(1)
    M = rng.normal(size=(8, 4, 4)) + 3 * np.eye(4)
    true_inv = np.linalg.inv
    monkeypatch.setattr(cov.np.linalg, "inv", lambda A: true_inv(A) * 0.99)   # ‖X‖ too small
    s_min, low, _ = cov._relative_lower(M, np.zeros((8, 2, 4, 4)), np.zeros((8, 2, 2, 4, 4)), np.zeros(8),
                                        np.full((8, 2), 0.1))
    assert np.all(low <= s_min) and np.all(low > 0.95 * s_min)


def test_sigma_min_of_J_from_G_accounts_for_both_weights(ur5):
    """σ_min(J) ≥ σ_min(G)/(‖W_L‖‖W_R‖): with large joint-space weights the G route must divide by ‖W_R‖."""
    from flexcert.verify.coverage import _Cells

    robot, gains = ur5
    rng = np.random.default_rng(4)
    W_L, W_R = np.sqrt(2 * gains.Dd), 8.0 * np.eye(6)
    cells = _Cells(robot, W_L, W_R, 1e-6, 0.05)
    c = rng.uniform(UR5_Q0 - 0.2, UR5_Q0 + 0.2, (6, 6))
    h = np.full((6, 6), 0.004)
    ev = cells.evaluate(c, h)
    for b in range(6):
        qs = c[b] + h[b] * rng.choice([-1.0, 1.0], (32, 6))
        s_J = np.linalg.svd(robot.kinematics_batch(qs)[1], compute_uv=False)[:, -1]
        assert s_J.min() >= ev["low_J"][b]


def test_each_cell_takes_its_own_better_side():
    """Two cells: for the first X on the right is better, for the second X on the left; each gets the
    bound of its better side, (1 − h·0.01)/‖X‖, not that of a side chosen for the batch."""
    from flexcert.verify.coverage import FLOAT_ERROR, _relative_lower

    M = np.broadcast_to(np.diag([1.0, 100.0]), (2, 2, 2)).copy()
    dM = np.zeros((2, 1, 2, 2))
    dM[0, 0, 0, 1] = 1.0                      # X dM has norm 1, dM X norm 0.01: the right side
    dM[1, 0, 1, 0] = 1.0                      # the left side
    h = np.full((2, 1), 0.5)
    s_min, low, share = _relative_lower(M, dM, np.zeros((2, 1, 1, 2, 2)), np.zeros(2), h)
    expected = (1.0 - 0.5 * 0.01 * (1 + FLOAT_ERROR) * (1 + FLOAT_ERROR) - FLOAT_ERROR * 100.0 * (1 + FLOAT_ERROR)) \
        / (1 + FLOAT_ERROR)
    np.testing.assert_allclose(low, expected, rtol=1e-9)          # the worse side would give 0.5
    np.testing.assert_allclose(share[:, 0], 0.5 * 0.01, rtol=1e-12)
    assert s_min.tolist() == [1.0, 1.0]


def test_a_singular_cell_centre_has_no_lower_bound():
    from flexcert.verify.coverage import _relative_lower

    M = np.zeros((2, 3, 3))
    M[1] = np.eye(3)
    s_min, low, _ = _relative_lower(M, np.zeros((2, 1, 3, 3)), np.zeros((2, 1, 1, 3, 3)), np.zeros(2),
                                    np.full((2, 1), 0.1))
    assert s_min[0] == 0.0 and low[0] == -np.inf and low[1] == pytest.approx(1.0, rel=1e-6)


def test_relative_bound_holds_on_random_affine_cells():
    """For M(q) = M + Σ δ_k dM_k + ½Σ δ_kδ_l d2M_kl (an exact Taylor model, no remainder) the bound must not exceed σ_min(M(q))
    at any point of the cell: random ill-conditioned M, corners and inner points. Mixing the two sides
    (the vertex norm of one with the residual of the other) fails here."""
    import itertools

    from flexcert.verify.coverage import _relative_lower

    rng = np.random.default_rng(21)
    N, n = 400, 3
    M, dM, d2M, h = _random_taylor_cells(rng, N, n, 3, 3, 2.0, 0.1)
    _, low, _ = _relative_lower(M, dM, d2M, np.zeros(N), h)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))
    pts = np.concatenate([corners, rng.uniform(-1.0, 1.0, (24, n))])
    for b in range(N):
        d = pts * h[b]
        Mq = M[b] + np.einsum("pk,kij->pij", d, dM[b]) + 0.5 * np.einsum("pk,pl,klij->pij", d, d, d2M[b])
        assert np.linalg.svd(Mq, compute_uv=False)[:, -1].min() >= low[b] - 1e-12


def _random_taylor_cells(rng, N: int, n: int, m: int, cols: int, spread: float, h_max: float):
    """Random cells of an exact quadratic Taylor model: M (N, m, cols) with singular values e^[−spread, spread]
    (m ≥ cols: tall when m > cols), dM, d2M (symmetric in the joints) of mixed scales, h (N, n) in [0, h_max]."""
    U = np.linalg.qr(rng.normal(size=(N, m, m)))[0][:, :, :cols]
    V = np.linalg.qr(rng.normal(size=(N, cols, cols)))[0]
    M = U * np.exp(rng.uniform(-spread, spread, (N, 1, cols))) @ V
    dM = rng.normal(size=(N, n, m, cols)) * np.exp(rng.uniform(-2.0, 1.0, (N, n, 1, 1)))
    d2M = rng.normal(size=(N, n, n, m, cols)) * np.exp(rng.uniform(-1.0, 2.0, (N, 1, 1, 1, 1)))
    return M, dM, 0.5 * (d2M + d2M.transpose(0, 2, 1, 3, 4)), rng.uniform(0.0, h_max, (N, n))


@pytest.mark.parametrize("key, expected", [(0.0, "box"), (-1e-12, "samples"), (-1e-300, "samples")])
def test_a_cell_is_covered_only_when_its_key_is_not_negative(monkeypatch, key, expected):
    """The acceptance rule itself: a key a hair below 0 (a bound a hair short) never covers a cell."""
    from flexcert.verify import coverage as cov

    def evaluate(self, c, h):
        N = c.shape[0]
        full = lambda v: np.full(N, v, dtype=float)          # noqa: E731
        return {"key": full(key), "binding": np.ones(N, dtype=int), "split": np.zeros(N, dtype=int), "fail": np.zeros(N, dtype=int),
                "s_J": full(1.0), "s_G": full(2.0), "chart": full(1.0), "low_J": full(1.0), "low_G": full(2.0),
                "low_C": full(1.0)}

    monkeypatch.setattr(cov._Cells, "evaluate", evaluate)
    robot = sim.planar_2r()
    res = cov.cover_box(robot, np.eye(2), np.eye(4), [0.1, 0.5], [0.2, 0.6], 1e-3, max_cells=64)
    assert res.coverage == expected
    assert res.covered_cells == (1 if expected == "box" else 0)
    assert (res.cells == ".") if expected == "box" else res.cells is None


@pytest.mark.parametrize("factor, covered", [(1 + 0.9 * 1e-8, False), (1 + 3e-8, True)])
def test_the_cell_key_asks_for_the_weights_slack(factor, covered):
    """σ_min(G) must exceed 1 + η, not 1 (the float weights are confirmed exactly only up to 1 + η): a point
    cell with G(c) = factor·I, factor between 1 and 1 + η, is not covered; a little above 1 + η it is."""
    from flexcert.verify import coverage as cov

    assert cov.WEIGHT_SLACK == 1e-8
    robot = sim.planar_2r(task="cartesian")
    c = np.array([[0.3, 1.1]])
    W_R = factor * np.linalg.inv(robot.task_jacobian(c[0]))
    cells = cov._Cells(robot, np.eye(2), W_R, 1e-6, 0.0)
    ev = cells.evaluate(c, np.zeros((1, 2)))
    assert ev["s_G"][0] == pytest.approx(factor, rel=1e-12)
    assert (ev["key"][0] >= 0) == covered


def test_the_cell_tree_is_the_preorder_of_the_bisections():
    from flexcert.verify.coverage import _cell_tree

    # root 0 split along joint 1 into 1 (lower) and 2 (upper); 2 split along joint 0 into 3 and 4
    assert _cell_tree({0: (1, 1, 2), 2: (0, 3, 4)}) == "1.0.."
    assert _cell_tree({}) == "."
    assert _cell_tree({0: (11, 1, 2)}) == "b.."


def test_a_box_coverage_carries_a_tree_that_tiles_its_box():
    """The tree of a real coverage, rebuilt with exact ends (the checker's reader): as many leaves as covered cells,
    and their volumes add up to the box's exactly."""
    from flint import fmpq

    from flexcert.verify import checker

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), np.eye(2), np.eye(2))
    Q = np.diag([1e3, 1e3, 1.0, 1.0])
    lo, hi = [0.1, 0.8], [0.6, 1.6]
    res = verify.cover_box(robot, gains.Dd, Q, lo, hi, 1e-3, max_cells=4000)
    assert res.coverage == "box" and res.covered_cells > 1
    leaves = list(checker._tree_cells(res.cells, lo, hi))
    assert len(leaves) == res.covered_cells == res.cells.count(".")
    volume = sum(((b[0] - a[0]) * (b[1] - a[1]) for a, b in leaves), fmpq(0))
    assert volume == (fmpq(*hi[0].as_integer_ratio()) - fmpq(*lo[0].as_integer_ratio())) * \
        (fmpq(*hi[1].as_integer_ratio()) - fmpq(*lo[1].as_integer_ratio()))


def test_a_budget_failure_counts_the_cells_that_pass_and_names_the_failing_bound(ur5):
    """Cells are refined weakest-first: when the budget runs out, cells that already pass may still wait in the
    queue. They are counted with the covered ones; the bound that fails at the weakest cell is named, with the
    change that helps."""
    import re

    robot, gains = ur5
    cert = verify.certify(robot, gains, verify.Box(UR5_Q0 - 0.15, UR5_Q0 + 0.15, samples=20), region_backoff=3.0)
    Q = cert.Q
    res = verify.cover_box(robot, gains.Dd, Q, UR5_Q0 - 0.15, UR5_Q0 + 0.15, 1e-3, max_cells=30, batch=4)
    assert res.coverage == "samples"
    m = re.match(r"cell budget of 30 reached: (\d+) cells pass \((\d+) covered, (\d+) still queued\), (\d+) do not; "
                 r"at the weakest cell \(centre q = (\[[^]]*\]), half-widths ≤ ([0-9.]+) rad\) the bound that fails "
                 r"is σ_min\(G\) > 1 \+ η \(N\(q\) ≻ 0 through the LMI weights\): σ_min\(G\) − 1 ≥ (-[0-9.e-]+) there\. "
                 r"Try \[verify\] region_backoff", res.reason)
    assert m, res.reason
    passing, covered, queued, failing = (int(m.group(k)) for k in range(1, 5))
    assert passing == covered + queued and covered == res.covered_cells and queued > 0
    assert queued + failing == res.open_cells
    assert covered + res.open_cells == (res.evaluated_cells + 1) // 2        # the leaves of the bisection tree
    assert m.group(5) == str(np.round(res.open_examples[0]["center"], 4).tolist())
    assert float(m.group(6)) == pytest.approx(max(res.open_examples[0]["half_width"]), rel=1e-3)
    # the printed bound is the weakest cell's σ_min(G) lower bound, re-evaluated on that cell
    from flexcert.verify.coverage import _Cells

    W_L, W_R = verify.coverage_weights(gains.Dd, Q)
    ev = _Cells(robot, W_L, W_R, 1e-3, 0.0).evaluate(np.array([res.open_examples[0]["center"]]),
                                                     np.array([res.open_examples[0]["half_width"]]))
    assert int(ev["binding"][0]) == 1 and ev["key"][0] < 0
    assert m.group(7) == f"{float(ev['low_G'][0]) - 1.0:.3g}"


def test_progress_reports_the_proven_share_of_the_box_up_to_all_of_it():
    """The progress callback's true fraction (issue 28): the covered share of the box's volume, which only grows
    and is the whole box exactly when the box is covered (a cell budget is not a fraction of the work)."""
    from flexcert.verify import coverage as cov

    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), np.eye(2), np.eye(2))
    calls = []
    res = verify.cover_box(robot, gains.Dd, np.diag([1e3, 1e3, 1.0, 1.0]), [0.1, 0.8], [0.6, 1.6], 1e-3,
                           max_cells=4000, batch=1, progress=lambda *a: calls.append(a))
    assert res.coverage == "box"
    shares = [done for stage, done, total in calls if stage == "coverage-proven" and total == cov.PARTS]
    counts = [done for stage, done, _ in calls if stage == "coverage"]
    assert len(shares) == len(counts) >= 3 and counts[-1] == res.evaluated_cells
    assert shares == sorted(shares) and shares[0] < cov.PARTS and shares[-1] == cov.PARTS


@pytest.mark.parametrize("share, parts", [(0.0, 0), (0.5, 500_000), (1.0, 1_000_000), (1.0 + 1e-15, 1_000_000),
                                          (1.000002, 1_000_000), (0.9999999, 999_999), (-1e-18, 0)])
def test_a_share_in_parts_rounds_down_and_stays_in_range(share, parts):
    from flexcert.verify import coverage as cov

    assert cov.share_in_parts(share) == parts


@pytest.mark.parametrize("dM01, dM11, h, vertex, relative", [
    (0.0, -1.0, 2.0, 1.0, 0.8),                     # the large singular value moves: the vertex form is exact
    (1.0, 0.0, 0.5, np.sqrt((101 - np.sqrt(99 ** 2 + 4 * 0.25)) / 2), 0.95),  # a coupling: second order only
])
def test_the_vertex_gram_bound_is_exact_to_first_order(dM01, dM11, h, vertex, relative):
    """M(δ) = diag(1, 10) + δ D, one joint: λ_min(MᵀM + MᵀD δ + DᵀM δ) at δ = ±h is known by hand, and the
    relative form, which pays ‖X D‖h whatever direction D moves, is looser."""
    from flexcert.verify.coverage import _relative_lower, _vertex_gram_lower

    M = np.diag([1.0, 10.0])[None]
    dM = np.array([[[[0.0, dM01], [0.0, dM11]]]])
    args = (M, dM, np.zeros((1, 1, 1, 2, 2)), np.zeros(1), np.full((1, 1), h))
    assert _vertex_gram_lower(*args)[0] == pytest.approx(vertex, rel=1e-6)       # less the rounding allowance
    assert _vertex_gram_lower(*args)[0] <= vertex
    assert _relative_lower(*args)[1][0] == pytest.approx(relative, rel=1e-6)


def test_the_vertex_gram_bound_takes_every_corner_not_half_of_them():
    """σ_min(I + δ_0 I) = 1 + δ_0 is least at δ_0 = −h: λ_min(H(δ)) is not even in δ, so the bound must take all 2ⁿ
    corners (the ± symmetry of the norm in the relative form does not hold here): √(1 − 2h) ≤ 1 − h."""
    from flexcert.verify.coverage import _vertex_gram_lower

    h = 0.3
    dM = np.zeros((1, 2, 2, 2))
    dM[0, 0] = np.eye(2)                                                    # joint 0 scales M, joint 1 does nothing
    low = _vertex_gram_lower(np.eye(2)[None], dM, np.zeros((1, 2, 2, 2, 2)), np.zeros(1), np.full((1, 2), h))
    assert low[0] == pytest.approx(np.sqrt(1 - 2 * h), rel=1e-8) and low[0] <= 1 - h
    # more than 10 joints: no vertex bound
    many = _vertex_gram_lower(np.eye(11)[None], np.zeros((1, 11, 11, 11)), np.zeros((1, 11, 11, 11, 11)),
                              np.zeros(1), np.full((1, 11), 0.01))
    assert many[0] == -np.inf


@pytest.mark.parametrize("m", [3, 5])
def test_vertex_gram_bound_holds_on_random_cells_with_a_remainder(m):
    """For M(q) = M + Σ δ_k dM_k + ½Σ δ_kδ_l d2M_kl + R(δ), ‖R‖₂ ≤ rem (any R of that norm), the bound never
    exceeds σ_min(M(q)) at corners and inner points: random ill-conditioned M, square and tall (m > n)."""
    import itertools

    from flexcert.verify.coverage import _vertex_gram_lower

    rng = np.random.default_rng(23)
    N, n, cols = 300, 3, 3
    M, dM, d2M, h = _random_taylor_cells(rng, N, n, m, cols, 1.5, 0.15)
    rem = rng.uniform(0.0, 0.05, N)
    low = _vertex_gram_lower(M, dM, d2M, rem, h)
    assert np.isfinite(low).mean() > 0.5                                   # most cells get a bound to test
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))
    pts = np.concatenate([corners, rng.uniform(-1.0, 1.0, (16, n))])
    for b in range(N):
        d = pts * h[b]
        R = rng.normal(size=(len(pts), m, cols))
        R *= rem[b] / np.linalg.norm(R, 2, axis=(1, 2))[:, None, None]
        Mq = M[b] + np.einsum("pk,kij->pij", d, dM[b]) + 0.5 * np.einsum("pk,pl,klij->pij", d, d, d2M[b]) + R
        assert np.linalg.svd(Mq, compute_uv=False)[:, -1].min() >= low[b] - 1e-12
