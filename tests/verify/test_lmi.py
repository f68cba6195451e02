import math

import numpy as np
import pytest
import scipy.linalg
import sympy as sp

from flexcert import sim
from flexcert import verify
from helpers import table1_gains, joint_space_2r


def closed_form_gamma_single_joint(kd, dd, ks, w2):
    """By sympy: P* solves AᵀP + PA = −diag(1/(2d), 0), A = [[0, 1], [−w², −k_s]]; γ = sqrt(P*_zz / k_d)."""
    p1, p2, p3 = sp.symbols("p1 p2 p3")
    A = sp.Matrix([[0, 1], [-w2, -ks]])
    P = sp.Matrix([[p1, p2], [p2, p3]])
    R = sp.Matrix([[sp.Rational(1, 1) / (2 * dd), 0], [0, 0]])
    eqs = A.T * P + P * A + R
    sol = sp.solve([eqs[0, 0], eqs[0, 1], eqs[1, 1]], [p1, p2, p3], dict=True)[0]
    return math.sqrt(float(sol[p1]) / kd)


def test_single_joint_gamma_matches_closed_form(single_joint):
    gains = table1_gains()
    cert = verify.certify(single_joint, gains)
    assert cert.certified and cert.coverage == "global"
    ref = closed_form_gamma_single_joint(gains.Kd[0, 0], gains.Dd[0, 0], gains.Ks[0, 0], gains.Kt[0, 0] + 24000.0)
    # Lemma 2: the closed-form infimum, and a certified P backed off to within 1 % of it
    assert cert.lmi.solver == "lemma-2 closed form" and cert.lmi.status == "optimal"
    assert cert.lmi.iterations == 1 and cert.lmi.solver_iterations == 0 and 0 <= cert.lmi.solve_time < 5
    assert cert.lmi.message.startswith("closed form (Lemma 2): P* from the Lyapunov equation with "
                                          "Q* = E₁(2D_d)⁻¹E₁ᵀ, backed off by ε = 0.01")
    assert cert.lmi.gamma_infimum == pytest.approx(ref, rel=1e-9)
    assert ref * (1 + 1e-3) < cert.gamma <= ref * 1.01
    # the SDP, run as a cross-check, reaches the same infimum
    assert cert.lmi.cross_check["ratio_to_infimum"] == pytest.approx(1.0, abs=1e-4)


def test_joint_space_gamma_matches_lemma_2_path():
    robot, gains = joint_space_2r()
    cert = verify.certify(robot, gains)
    assert cert.certified and cert.coverage == "global"
    A = sim.torque_loop_matrix(robot, gains)
    E1 = np.vstack([np.eye(2), np.zeros((2, 2))])
    Pstar = scipy.linalg.solve_continuous_lyapunov(A.T, -E1 @ np.linalg.inv(2 * gains.Dd) @ E1.T)
    ref = math.sqrt(np.linalg.eigvalsh(Pstar[:2, :2]).max() / np.linalg.eigvalsh(gains.Kd).min())
    assert cert.lmi.gamma_infimum == pytest.approx(ref, rel=1e-9) and ref < cert.gamma <= 1.01 * ref
    assert cert.lmi.cross_check["ratio_to_infimum"] == pytest.approx(1.0, abs=1e-4)


def _random_joint_space_gains(rng, robot):
    """A valid joint-space gain set: K_d, D_d random SPD, K_s > 0, K_t + K/B > 0 (K_t may be negative)."""
    n = robot.n
    X, Y = rng.normal(size=(n, n)), rng.normal(size=(n, n))
    Kd = X @ X.T * 10 ** rng.uniform(1, 4) + np.eye(n)
    Dd = Y @ Y.T * 10 ** rng.uniform(-1, 2) + 0.01 * np.eye(n)
    wz = 2 * math.pi * 10 ** rng.uniform(0.5, 2.5, n)
    return sim.GainSet(Kd, Dd, 2 * rng.uniform(0.05, 1.0, n) * wz, wz ** 2 - robot.K / robot.B)


@pytest.mark.parametrize("model", ["planar-2r", "planar-3r"])
def test_no_valid_joint_space_gain_set_is_refused(model):
    """The red team found 44 of 169 valid joint-space sets refused for round-off (λ_min(Q) ≈ 1e-17)."""
    robot = (sim.planar_2r if model == "planar-2r" else sim.planar_3r)(task="joint")
    rng = np.random.default_rng(17)
    for _ in range(12):
        gains = _random_joint_space_gains(rng, robot)
        cert = verify.certify(robot, gains, exact=True)
        assert cert.verdict == "certified", [c.finding for c in cert.failed]
        # margins far above rounding: Q's smallest eigenvalue relative to its norm in the scaled state (z, ż/ω)
        Ti = np.linalg.inv(verify.scaling_matrix(cert.A))
        Qs = Ti.T @ cert.Q @ Ti
        assert np.linalg.eigvalsh(Qs).min() > 1e-4 * np.linalg.norm(Qs, 2)
        assert cert.gamma <= 1.01 * cert.lmi.gamma_infimum


def planar_2r_setup(samples=500, q_min=(-0.6, 0.6), q_max=(0.9, 2.2)):
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
    region = verify.Box(q_min, q_max, samples=samples)
    return robot, gains, region


@pytest.mark.heavy
def test_constraint_generation_reaches_the_all_samples_optimum():
    robot, gains, region = planar_2r_setup(500)
    samples = verify.evaluate_samples(robot, gains, region, progress=False)
    A = sim.torque_loop_matrix(robot, gains)
    cg = verify.solve_lmi(A, samples.S, gains.Kd)
    full = verify.solve_lmi(A, samples.S, gains.Kd, all_samples=True)
    assert cg.status == "optimal"
    assert len(cg.critical) < 20
    assert abs(cg.gamma - full.gamma) <= 1e-4 * full.gamma      # schur (cg) against blocks (all samples)
    # and every sample satisfies the LMI with the constraint-generation answer
    assert verify.sample_margins(samples.S, cg.Q).min() > 0


def test_planar_2r_box_is_covered_and_exactly_rechecked():
    robot, gains, region = planar_2r_setup(2000)
    cert = verify.certify(robot, gains, region)
    assert cert.certified and cert.coverage == "box"
    assert cert.rechecks.exact["all_passed"] and len(cert.rechecks.exact["blocks"]) >= 1
    # independent float check of N at random points of the box (not samples of the certificate)
    rng = np.random.default_rng(9)
    for q in rng.uniform(region.q_min, region.q_max, size=(200, 2)):
        N = verify.N_matrix(gains.Dd, robot.task_jacobian(q), cert.Q)
        assert np.linalg.eigvalsh(N).min() > 0
    assert cert.gamma >= cert.lmi.gamma_samples_infimum


@pytest.mark.parametrize("change, failed", [
    (dict(Dd=[[60.0, 0.0], [0.0, -1.0]]), "impedance_damping_Dd"),
    (dict(Dd=[[60.0, 5.0], [0.0, 60.0]]), "impedance_damping_Dd"),
    (dict(Kd=[[900.0, 0.0], [0.0, -5.0]]), "impedance_stiffness_Kd"),
    (dict(Kd=[[900.0, 1.0], [0.0, 900.0]]), "impedance_stiffness_Kd"),
    (dict(Kt=[-20001.0, -3876.0]), "torque_stiffness_Kt_plus_KBinv"),
])
def test_refuses_bad_gains_with_the_right_condition(change, failed):
    robot, gains, region = planar_2r_setup(200)
    args = dict(Kd=gains.Kd, Dd=gains.Dd, Ks=gains.Ks, Kt=gains.Kt)
    args.update(change)
    cert = verify.certify(robot, sim.GainSet(**args), region)
    assert not cert.certified
    assert cert.failed[0].name == failed
    assert cert.guarantees == ()


def test_refuses_a_region_containing_a_singularity():
    robot, gains, region = planar_2r_setup(500, q_min=(-0.6, -0.3), q_max=(0.9, 0.9))
    cert = verify.certify(robot, gains, region)
    assert not cert.certified and cert.failed[0].name == "jacobian_nonsingular"
    assert abs(cert.region["worst"][0]["q"][1]) < 0.05


def test_refuses_a_singularity_between_the_samples():
    """q₂ = 0 lies in the box but no sample is near it (corners at −0.4 and 0.6, centre 0.1)."""
    robot, gains, region = planar_2r_setup(1, q_min=(-0.6, -0.4), q_max=(0.9, 0.6))
    samples = verify.evaluate_samples(robot, gains, region, progress=False)
    assert np.abs(samples.q[:, 1]).min() > 0.05           # the samples alone look fine
    cert = verify.certify(robot, gains, region)
    assert not cert.certified
    assert [c.name for c in cert.failed] == ["region_between_samples"]
    assert abs(cert.region["coverage"]["violation"]["q"][1]) < 0.05


def test_inaccurate_solver_answer_is_not_certified():
    robot, gains, region = planar_2r_setup(200)
    cert = verify.certify(robot, gains, region, max_iters=2)
    assert not cert.certified
    assert cert.lmi.status != "optimal"
    assert "lmi_solver_status" in [c.name for c in cert.failed]


def find_float_accepted_indefinite_matrix():
    """A symmetric float matrix that numpy's Cholesky and eigvalsh accept but is exactly indefinite.

    B Bᵀ with B of rank 2 is singular; rounded to float64 its exact smallest
    eigenvalue is ±1e-16-ish, and for some seeds negative while float64 says positive.
    """
    rng = np.random.default_rng(1)
    for _ in range(2000):
        B = rng.normal(size=(3, 2))
        P = B @ B.T
        P = 0.5 * (P + P.T)
        if verify.exact_positive_definite(verify.to_rational(P))[0]:
            continue
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            continue
        if np.linalg.eigvalsh(P).min() > 0:
            return P
    raise AssertionError("no example found")


def test_exact_recheck_catches_what_float_accepts():
    P = find_float_accepted_indefinite_matrix()
    np.linalg.cholesky(P)                                   # float64 accepts it
    ok, pivot = verify.exact_positive_definite(verify.to_rational(P))
    assert not ok and pivot <= 0                            # exact arithmetic does not


def test_N_matrix_is_the_corrected_form():
    Dd, J = np.diag([2.0, 3.0]), np.array([[1.0, 0.5], [0.0, 2.0]])
    Q = np.diag([1.0, 2.0, 3.0, 4.0])
    N = verify.N_matrix(Dd, J, Q)
    Jinv = np.linalg.inv(J)
    np.testing.assert_allclose(N[:2, 2:4], -0.5 * Jinv.T)
    np.testing.assert_allclose(N[:2, 4:], 0.0)
    np.testing.assert_allclose(N[2:, 2:], 0.5 * Q)


@pytest.mark.slow
def test_random_unstable_gain_sets_are_never_certified(exhaustive):
    """K_t + KB⁻¹ indefinite makes A non-Hurwitz: whatever else, never certified."""
    robot = sim.planar_2r(task="joint")
    rng = np.random.default_rng(0)
    for _ in range(20 if exhaustive else 5):
        Kt = -robot.K / robot.B * rng.uniform(1.01, 2.0, 2)
        gains = sim.GainSet(rng.uniform(10, 1000, 2), rng.uniform(1, 100, 2), rng.uniform(1, 100, 2), Kt)
        assert np.linalg.eigvals(sim.torque_loop_matrix(robot, gains)).real.max() > 0
        assert not verify.certify(robot, gains).certified


def test_cartesian_task_needs_a_region():
    robot, gains, _ = planar_2r_setup()
    with pytest.raises(sim.InputError, match="^region: "):
        verify.certify(robot, gains)


@pytest.mark.parametrize("kwargs, field", [
    (dict(q_min=[0.0, 0.0], q_max=[1.0]), "q_max"),
    (dict(q_min=[0.0, 1.0], q_max=[1.0, 0.5]), "q_max"),
    (dict(q_min=[0.0, float("inf")], q_max=[1.0, 1.0]), "q_min"),
    (dict(q_min=[0.0, 0.0], q_max=[1.0, 1.0], samples=0), "samples"),
])
def test_region_rejects_bad_input(kwargs, field):
    with pytest.raises(sim.InputError, match=f"^{field}: "):
        verify.Box(**kwargs)


# -- the Schur (epigraph) form of the sample constraints ---------------------------------------------------------

@pytest.mark.parametrize("samples", [50, 400])
def test_schur_form_gives_the_blocks_optimum(samples):
    """One n×n cone per sample (Q ⪰ E₁YE₁ᵀ, Y ⪰ S_i⁻¹) is the same problem as the 3n×3n blocks."""
    robot, gains, region = planar_2r_setup(samples)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S
    A = sim.torque_loop_matrix(robot, gains)
    schur = verify.solve_lmi(A, S, gains.Kd, formulation="schur", backoff=0.2)
    blocks = verify.solve_lmi(A, S, gains.Kd, formulation="blocks", backoff=0.2)
    assert schur.status == blocks.status == "optimal"
    assert schur.formulation == "schur" and blocks.formulation == "blocks"
    assert abs(schur.gamma_infimum - blocks.gamma_infimum) <= 1e-4 * blocks.gamma_infimum
    for res in (schur, blocks):     # the answer is what the float check says, whatever the form
        assert verify.sample_pivots(S / 1.2, res.Q).min() > 0
        assert np.linalg.eigvalsh(res.Q).min() > 0


def test_schur_form_falls_back_to_the_blocks_when_not_optimal(monkeypatch):
    from flexcert.verify import lmi

    robot, gains, region = planar_2r_setup(100)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S
    A = sim.torque_loop_matrix(robot, gains)
    real = lmi._solve_sdp
    forms = []

    iters = []

    def schur_inaccurate(*args, form="blocks", **kw):
        forms.append(form)
        out = real(*args, form=form, **kw)
        iters.append(out[3])
        return ("optimal_inaccurate",) + out[1:] if form == "schur" else out

    monkeypatch.setattr(lmi, "_solve_sdp", schur_inaccurate)
    res = verify.solve_lmi(A, S, gains.Kd)
    assert res.status == "optimal" and res.formulation == "blocks"
    assert forms[:2] == ["schur", "blocks"]
    # each round tries the Schur form, then the blocks: the counts reported are those of the solves made
    assert res.iterations == len(forms) // 2 and forms == ["schur", "blocks"] * res.iterations
    assert res.solver_iterations == sum(iters)


def test_all_samples_sdp_holds_every_block_and_agrees_with_constraint_generation():
    robot, gains, region = planar_2r_setup(20)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S
    A = sim.torque_loop_matrix(robot, gains)
    full = verify.solve_lmi(A, S, gains.Kd, all_samples=True, formulation="blocks")
    cg = verify.solve_lmi(A, S, gains.Kd, formulation="blocks")
    assert full.status == cg.status == "optimal"
    assert full.critical == list(range(S.shape[0])) and full.iterations == 1
    assert abs(full.gamma - cg.gamma) <= 1e-4 * full.gamma


def test_ill_conditioned_samples_use_the_blocks():
    robot, gains, _ = planar_2r_setup(10)
    A = sim.torque_loop_matrix(robot, gains)
    S = np.array([np.diag([1e3, 1e-9]), np.diag([2e3, 3e3])])
    res = verify.solve_lmi(A, S, gains.Kd, formulation="schur")
    assert "blocks" in res.formulation


def test_unknown_formulation_is_an_input_error():
    robot, gains, _ = planar_2r_setup(10)
    with pytest.raises(sim.InputError, match="formulation: expected schur or blocks, got 'dense'"):
        verify.solve_lmi(sim.torque_loop_matrix(robot, gains), np.eye(2)[None], gains.Kd, formulation="dense")


@pytest.mark.parametrize("form, built", [("schur", "Schur form: 3 2×2 cone(s)"), ("blocks", "blocks: 3 6×6 block(s)")])
def test_the_sdp_is_built_in_the_form_asked_for(form, built):
    from flexcert.verify import lmi

    robot, gains, region = planar_2r_setup(50)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S[:3]
    A = sim.torque_loop_matrix(robot, gains)
    T = lmi.scaling_matrix(A)
    status, Ps, t, iters, msg = lmi._solve_sdp(T @ A @ np.linalg.inv(T), list(S), lmi.MARGIN, None, form=form)
    assert status == "optimal" and msg == f"solver status optimal ({built})"
    res = verify.solve_lmi(A, S, gains.Kd, formulation=form)
    assert res.formulation == form and built.split(":")[0] in res.message


@pytest.mark.parametrize("form", ["schur", "blocks"])
def test_the_sdp_reaches_the_lemma_2_infimum(form):
    """Joint space with constant D_d: every sample is S = 2D_d, and the SDP's optimum is the closed-form
    infimum P* of Lemma 2 (an independent answer: a Lyapunov equation)."""
    robot, gains = joint_space_2r()
    A = sim.torque_loop_matrix(robot, gains)
    S = np.repeat((2.0 * gains.Dd)[None], 4, axis=0)
    res = verify.solve_lmi(A, S, gains.Kd, formulation=form, slack=0.0)
    E1 = np.vstack([np.eye(2), np.zeros((2, 2))])
    Pstar = scipy.linalg.solve_continuous_lyapunov(A.T, -E1 @ np.linalg.inv(2 * gains.Dd) @ E1.T)
    ref = math.sqrt(np.linalg.eigvalsh(Pstar[:2, :2]).max() / np.linalg.eigvalsh(gains.Kd).min())
    assert res.status == "optimal" and res.formulation == form
    assert res.gamma == pytest.approx(ref, rel=1e-4)


# -- the Schur form in Clarabel's own conic form ------------------------------------------------------------------

def test_svec_is_clarabels_triangle_layout_and_an_isometry():
    """PSDTriangleConeT: the upper triangle column by column, off-diagonals times √2, so that
    svec(A)·svec(B) = tr(AB) (the cone's inner product)."""
    from flexcert.verify import lmi

    X = np.array([[1.0, 2.0, 4.0], [2.0, 3.0, 5.0], [4.0, 5.0, 6.0]])
    r2 = math.sqrt(2.0)
    np.testing.assert_array_equal(lmi._svec(X[None])[0], [1.0, r2 * 2, 3.0, r2 * 4, r2 * 5, 6.0])
    rng = np.random.default_rng(3)
    for r in (1, 2, 5, 12):
        A, B = rng.standard_normal((2, r, r))
        A, B = A + A.T, B + B.T
        assert float(lmi._svec(A[None])[0] @ lmi._svec(B[None])[0]) == pytest.approx(np.trace(A @ B), rel=1e-13, abs=1e-13)
        E = lmi._symmetric_basis(r)
        assert E.shape == (r * (r + 1) // 2, r, r)
        # the coordinates of A in that basis are its upper-triangle entries: Σ a_ij E_k = A
        rows, cols, _ = lmi._svec_basis(r)
        np.testing.assert_array_equal(np.einsum("k,kij->ij", A[rows, cols], E), A)


def test_the_schur_optimum_is_tight_and_feasible():
    """The P̂, t Clarabel returns: t = λ_max(P̂_zz) at the optimum, P̂ ≻ 0, Q̂ ≻ 0 and every sample's
    Schur condition S_i ⪰ (Q⁻¹)_zz holds (to the margin's order) — checked here with numpy, not the solver."""
    from flexcert.verify import lmi

    robot, gains, region = planar_2r_setup(50)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S[:4]
    A = sim.torque_loop_matrix(robot, gains)
    T = lmi.scaling_matrix(A)
    A_s = T @ A @ np.linalg.inv(T)
    status, P, t, iters, _ = lmi._solve_sdp(A_s, list(S), lmi.MARGIN, None, form="schur")
    assert status == "optimal" and iters > 0
    n = A.shape[0] // 2
    assert t == pytest.approx(np.linalg.eigvalsh(P[:n, :n]).max(), rel=1e-6)
    Q = -(A_s.T @ P + P @ A_s)
    assert np.linalg.eigvalsh(P).min() > 0 and np.linalg.eigvalsh(Q).min() > 0
    R = np.linalg.inv(Q)[:n, :n]
    for Si in S:
        assert np.linalg.eigvalsh(Si - R).min() >= -1e-6 * np.linalg.norm(Si, 2)
    # the same optimum as the cvxpy-built blocks (an independent construction of the problem)
    _, _, t_blocks, _, _ = lmi._solve_sdp(A_s, list(S), lmi.MARGIN, None, form="blocks")
    assert t == pytest.approx(t_blocks, rel=1e-4)


def test_the_schur_solve_reports_the_iteration_limit():
    from flexcert.verify import lmi

    robot, gains, region = planar_2r_setup(20)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S[:3]
    A = sim.torque_loop_matrix(robot, gains)
    status, *_ = lmi._solve_sdp(A, list(S), lmi.MARGIN, 1, form="schur")
    assert status == "user_limit"


class _FakeSolution:
    def __init__(self, status, x):
        self.status, self.x, self.iterations = status, x, 7


@pytest.mark.parametrize("clarabel_status, canonical", [("NumericalError", "solver_error"),
                                                         ("InsufficientProgress", "solver_error"),
                                                         ("AlmostSolved", "optimal_inaccurate"),
                                                         ("PrimalInfeasible", "infeasible"),
                                                         ("MaxTime", "user_limit")])
def test_a_schur_round_the_solver_did_not_solve_falls_back_to_the_blocks(monkeypatch, clarabel_status, canonical):
    """Clarabel's statuses map as cvxpy maps them; a numerical failure of the Schur form is a status (the
    round is solved again with the blocks), not a crash."""
    import clarabel

    from flexcert.verify import lmi

    robot, gains, region = planar_2r_setup(30)
    S = verify.evaluate_samples(robot, gains, region, progress=False).S
    A = sim.torque_loop_matrix(robot, gains)

    class Fake:
        def __init__(self, P, q, *args):
            self.n = len(q)

        def solve(self):
            return _FakeSolution(clarabel_status, [])

    monkeypatch.setattr(clarabel, "DefaultSolver", Fake)
    status, P, t, iters, msg = lmi._solve_schur(A, list(S[:2]), lmi.MARGIN, None, False, 1.0, 1.0)
    assert (status, P, t, iters) == (canonical, None, None, 7)
    assert msg.startswith(f"solver status {canonical} (Schur form")
    monkeypatch.undo()
    forms = []
    monkeypatch.setattr(lmi, "_solve_schur", lambda *a: forms.append("schur") or (canonical, None, None, 7, "x"))
    res = verify.solve_lmi(A, S, gains.Kd)
    assert res.status == "optimal" and res.formulation == "blocks" and forms


@pytest.mark.parametrize("text, match", [("KKT matrix not quasidefinite\nmore", "^Clarabel failed: KKT matrix not quasidefinite$"),
                                         ("", "^Clarabel failed: no message$")])
def test_a_clarabel_crash_is_a_solver_error(monkeypatch, text, match):
    import clarabel

    from flexcert.verify import lmi

    def crash(*args):
        raise RuntimeError(text)

    monkeypatch.setattr(clarabel, "DefaultSolver", crash)
    with pytest.raises(sim.SolverError, match=match):
        lmi._solve_schur(np.diag([-1.0, -2.0]), [np.eye(1)], lmi.MARGIN, None, False, 1.0, 1.0)


def test_a_solution_with_non_finite_entries_gives_no_P(monkeypatch):
    import clarabel

    from flexcert.verify import lmi

    class Fake:
        def __init__(self, P, q, *args):
            self.n = len(q)

        def solve(self):
            x = np.ones(self.n)
            x[0] = np.nan
            return _FakeSolution("Solved", x)

    monkeypatch.setattr(clarabel, "DefaultSolver", Fake)
    status, P, t, _, _ = lmi._solve_schur(np.diag([-1.0, -2.0]), [np.eye(1)], lmi.MARGIN, None, False, 1.0, 1.0)
    assert status == "optimal" and P is None and t is None


def test_the_lyapunov_solution_is_python_controls():
    """scipy's solver, as control.lyap calls it: the same P, with a residual at rounding."""
    import control

    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6)) - 4.0 * np.eye(6)
    assert np.linalg.eigvals(A).real.max() < 0
    Q = rng.normal(size=(6, 6))
    Q = Q @ Q.T + np.eye(6)
    P = verify.lyapunov_solution(A, Q)
    np.testing.assert_allclose(P, control.lyap(A.T, Q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(A.T @ P + P @ A, -Q, atol=1e-12 * np.abs(Q).max())
    np.testing.assert_array_equal(P, P.T)
