"""Each erratum of docs/theory.md §2-4 pinned: the corrected form holds, the paper's printed form fails."""

import numpy as np
import pytest
import scipy.linalg

from flexcert import sim
from helpers import table1_gains


def plant_torque_accel(robot, q, v, theta, theta_dot, tau_m):
    """τ̈ of the plant (1)-(3) from the state and the motor torque."""
    tau = robot.K * (theta - q)
    qdd = robot.forward_dynamics(q, v, tau)
    thdd = (tau_m - tau) / robot.B
    return robot.K * (thdd - qdd), robot.K * (theta_dot - v), tau


def test_erratum_5_8_torque_dynamics_are_second_order():
    """With the compensation (6), B K⁻¹ τ̈ + τ = u (not B K⁻¹ τ̇ + τ = u as printed)."""
    robot = sim.planar_2r()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.normal(size=(2, 2))
        theta, theta_dot = q + rng.normal(scale=1e-3, size=2), v + rng.normal(scale=1e-2, size=2)
        u = rng.normal(scale=10, size=2)
        tau = robot.K * (theta - q)
        tau_m = u + sim.compensation(robot, q, v, tau, np.zeros(2))
        tau_ddot, tau_dot, tau = plant_torque_accel(robot, q, v, theta, theta_dot, tau_m)
        np.testing.assert_allclose(robot.B / robot.K * tau_ddot + tau, u, atol=1e-9)
        assert np.abs(robot.B / robot.K * tau_dot + tau - u).max() > 1e-3   # the printed form


def test_erratum_22_damping_acts_on_the_velocity_error(ur5_cartesian, ur5_tracking_state):
    """The ideal loop (z = 0) obeys Λë + (μ + D)ė + Ke = 0 with ė = ẋ − ẋ_d, not (μ + D)ẋ."""
    robot = ur5_cartesian
    q, v, xd_jet, gains = ur5_tracking_state
    tau_d = sim.desired_torque(robot, gains, q, v, xd_jet)
    qdd = robot.forward_dynamics(q, v, tau_d)
    x, J, Jdot = robot.kinematics(q, v, need_dot=True)
    xdot, xddot = J @ v, J @ qdd + Jdot @ v
    e, edot, eddot = robot.task_error(x, xd_jet[0]), xdot - xd_jet[1], xddot - xd_jet[2]
    Lam, mu = robot.task_inertia(q), robot.task_coriolis(q, v)
    corrected = Lam @ eddot + (mu + gains.Dd) @ edot + gains.Kd @ e
    printed = Lam @ eddot + (mu + gains.Dd) @ xdot + gains.Kd @ e
    assert np.abs(corrected).max() < 1e-8 * np.abs(gains.Kd @ e).max()
    assert np.abs(printed).max() > 1e-2


def test_erratum_matrix_A_blocks(single_joint):
    """(13) in w = (z, ż) has A = [[0, I], [−(K_t + KB⁻¹), −K_s]]; the printed A has other poles."""
    gains = table1_gains()
    A = sim.torque_loop_matrix(single_joint, gains)
    ks, w2 = gains.Ks[0, 0], gains.Kt[0, 0] + 12000.0 / 0.5
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.roots([1.0, ks, w2])), rtol=1e-12)
    printed = np.array([[0.0, 1.0], [-ks, -w2]])
    assert np.abs(np.sort_complex(np.linalg.eigvals(printed)) - np.sort_complex(np.roots([1.0, ks, w2]))).max() > 1.0
    # and the simulated torque error follows exp(A t), not exp(A_printed t)
    sc = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.2, samples=201)
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc, ideal=False)
    w0 = np.array([res.z[0, 0], res.z_dot[0, 0]])
    z_ok = np.array([(scipy.linalg.expm(A * t) @ w0)[0] for t in res.t])
    z_printed = np.array([(scipy.linalg.expm(printed * t) @ w0)[0] for t in res.t])
    assert np.abs(res.z[:, 0] - z_ok).max() < 1e-6 * np.abs(z_ok).max()
    assert np.abs(res.z[:, 0] - z_printed).max() > 0.1 * np.abs(z_ok).max()


def corrected_N(Dd, Jinv, Q):
    n = Dd.shape[0]
    E1 = np.vstack([np.eye(n), np.zeros((n, n))])
    top = np.hstack([Dd, -0.5 * Jinv.T @ E1.T])
    return np.vstack([top, np.hstack([-0.5 * E1 @ Jinv, 0.5 * Q])])


def test_erratum_N_matrix_quadratic_form():
    """V̇_c = −ė'Dė − ½w'Qw + ė'J⁻ᵀz equals −ξ'Nξ for the corrected N, not for the printed one."""
    rng = np.random.default_rng(2)
    n = 2
    Dd = np.array([[60.0, 5.0], [5.0, 40.0]])
    J = rng.normal(size=(n, n)) + 2 * np.eye(n)
    Jinv = np.linalg.inv(J)
    Qh = rng.normal(size=(2 * n, 2 * n))
    Q = Qh @ Qh.T + np.eye(2 * n)
    edot, w = rng.normal(size=n), rng.normal(size=2 * n)
    vdot = -edot @ Dd @ edot - 0.5 * w @ Q @ w + edot @ Jinv.T @ w[:n]
    xi = np.concatenate([edot, w])
    assert abs(-xi @ corrected_N(Dd, Jinv, Q) @ xi - vdot) < 1e-10 * abs(vdot)
    # the project's N (by a solve with J, not an inverse) is this matrix
    from flexcert import verify

    np.testing.assert_allclose(verify.N_matrix(Dd, J, Q), corrected_N(Dd, Jinv, Q), rtol=1e-12, atol=1e-12)
    printed = corrected_N(Dd, Jinv, Q)
    printed[n:, n:] = Q          # the paper writes Q, not ½Q, in the lower block
    assert abs(-xi @ printed @ xi - vdot) > 1e-3 * abs(vdot)


def test_erratum_N_condition_half_not_quarter():
    """N ≻ 0 ⇔ JᵀDJ ≻ ½E₁ᵀQ⁻¹E₁ ⇔ [[2JᵀDJ, E₁ᵀ], [E₁, Q]] ≻ 0; the printed ¼Q⁻¹ test can pass while N is indefinite."""
    n = 1
    Dd, J = np.array([[1.0]]), np.array([[1.0]])
    Q = np.diag([0.35, 1.0])     # ½·(1/0.35) = 1.43 > JᵀDJ = 1 > ¼·(1/0.35) = 0.71
    N = corrected_N(Dd, np.linalg.inv(J), Q)
    E1 = np.array([[1.0], [0.0]])
    assert np.linalg.eigvalsh(N).min() < 0
    assert (J.T @ Dd @ J - 0.25 * np.linalg.inv(Q)[:n, :n]).item() > 0          # printed condition "passes"
    assert (J.T @ Dd @ J - 0.5 * (E1.T @ np.linalg.inv(Q) @ E1)).item() < 0      # corrected condition fails
    lmi = np.block([[2 * J.T @ Dd @ J, E1.T], [E1, Q]])
    assert np.linalg.eigvalsh(lmi).min() < 0
    Q2 = np.diag([0.6, 1.0])
    lmi2 = np.block([[2 * J.T @ Dd @ J, E1.T], [E1, Q2]])
    assert np.linalg.eigvalsh(corrected_N(Dd, np.linalg.inv(J), Q2)).min() > 0 and np.linalg.eigvalsh(lmi2).min() > 0
    # the project's functions agree: N_matrix's sign, and the per-sample margin λ_min(2JᵀDJ − (Q⁻¹)_zz)
    from flexcert import verify

    S = (2 * J.T @ Dd @ J)[None]
    assert np.linalg.eigvalsh(verify.N_matrix(Dd, J, Q)).min() < 0 and verify.sample_margins(S, Q)[0] < 0
    assert verify.sample_pivots(S, Q)[0] < 0
    assert np.linalg.eigvalsh(verify.N_matrix(Dd, J, Q2)).min() > 0 and verify.sample_margins(S, Q2)[0] > 0
    assert verify.sample_margins(S, Q2)[0] == pytest.approx(2.0 - 1.0 / 0.6, rel=1e-12)


def test_erratum_Kt_may_be_negative(single_joint):
    """Table I gives K_t = ω_z² − k/b < 0; A is still Hurwitz and the loop converges (paper asks K_t ≻ 0)."""
    gains = table1_gains()
    assert gains.Kt[0, 0] < 0
    assert np.linalg.eigvals(sim.torque_loop_matrix(single_joint, gains)).real.max() < 0
    res = sim.simulate(single_joint, sim.Decoupling(single_joint, gains),
                       sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 1.0, samples=101), ideal=False)
    assert res.success and res.final_error < 1e-4 * res.max_error


class _TruncatedJet:
    """A C⁴ trajectory whose jet hides x_d⁽³⁾ and x_d⁽⁴⁾ (what a C² assumption would supply)."""

    constant = False

    def __init__(self, inner):
        self.inner, self.rate = inner, inner.rate

    def jet(self, t):
        out = self.inner.jet(t).copy()
        out[3:] = 0.0
        return out


@pytest.mark.heavy
def test_erratum_trajectory_must_be_C4(single_joint):
    """τ̈_d needs x_d up to the 4th derivative: without them the cascade (13) breaks."""
    gains = table1_gains()
    traj = sim.Sinusoid([0.2], [0.1], [2.0])
    sc_full = sim.Scenario(traj, [0.15], 0.5, samples=201)
    sc_trunc = sim.Scenario(_TruncatedJet(traj), [0.15], 0.5, samples=201)
    full = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc_full, ideal=False)
    trunc = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), sc_trunc, ideal=False)
    # measure both against the true τ_d (post-processing of the truncated run used the truncated ẍ_d too, so redo it)
    def zsim(res):
        return np.array([res.tau[k] - sim.desired_torque(single_joint, gains, res.q[k], res.q_dot[k], traj.jet(t))
                         for k, t in enumerate(res.t)])[:, 0]
    w0 = np.array([full.z[0, 0], full.z_dot[0, 0]])
    A = sim.torque_loop_matrix(single_joint, gains)
    zpred = np.array([(scipy.linalg.expm(A * t) @ w0)[0] for t in full.t])
    scale = np.abs(zpred).max()
    assert np.abs(zsim(full) - zpred).max() < 1e-6 * scale
    assert np.abs(zsim(trunc) - zpred).max() > 1e-3 * scale
