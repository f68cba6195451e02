"""γ as printed: the plain γ for w(0) = (z₀, 0) and γ at rest, both against exact linear solutions."""

import numpy as np
import pytest
import scipy.linalg

from flexcert import sim, verify
from helpers import table1_gains, joint_space_2r


def _peak_error(M, Dd, Kd, A_torque, z0, zdot0, t_end=3.0, steps=30000):
    """max_t ‖e(t)‖ of the exact linear closed loop M ë + D_d ė + K_d e = z, ẇ = A w, e(0) = ė(0) = 0."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    F = np.zeros((4 * n, 4 * n))
    F[:n, n:2 * n] = np.eye(n)
    F[n:2 * n, :n], F[n:2 * n, n:2 * n], F[n:2 * n, 2 * n:3 * n] = -Minv @ Kd, -Minv @ Dd, Minv
    F[2 * n:, 2 * n:] = A_torque
    x = np.concatenate([np.zeros(2 * n), z0, zdot0])
    step = scipy.linalg.expm(F * (t_end / steps))
    peak = 0.0
    for _ in range(steps):
        x = step @ x
        peak = max(peak, float(np.linalg.norm(x[:n])))
    return peak


def test_plain_gamma_is_exceeded_from_rest_and_gamma_at_rest_is_not():
    """The red team's case: k = 8000, b = 0.4, m = 3, 14 Hz impedance; the exact peak from rest is 1.14 γ."""
    robot = sim.SingleJoint(3.0, 0.0, 8000.0, 0.4)
    gains = table1_gains(wq_hz=14.0, m=3.0, k=8000.0, b=0.4)
    cert = verify.certify(robot, gains)
    assert cert.verdict == "certified" and cert.margins["gamma_at_rest"]["proven_everywhere"]
    A = sim.torque_loop_matrix(robot, gains)
    z0 = np.array([1.0])
    M, Dd = np.array([[3.0]]), gains.Dd
    peak_rest = _peak_error(M, Dd, gains.Kd, A, z0, Dd @ np.linalg.solve(M, z0))
    peak_still = _peak_error(M, Dd, gains.Kd, A, z0, np.zeros(1))
    assert peak_still <= cert.gamma                      # γ holds for w(0) = (z₀, 0) ...
    assert peak_rest > 1.1 * cert.gamma                  # ... but not from rest
    assert peak_rest <= cert.gamma_at_rest               # γ at rest does
    assert cert.gamma_at_rest < 3 * peak_rest            # and is not vacuous
    assert any(g.startswith("Torque-error gain from rest") and "every configuration" in g for g in (s.text for s in cert.guarantees))


def test_gamma_at_rest_bounds_the_2r_joint_space_linearizations():
    robot, gains = joint_space_2r()
    cert = verify.certify(robot, gains)
    assert cert.verdict == "certified" and not cert.margins["gamma_at_rest"]["proven_everywhere"]
    assert "sampled configurations" in cert.margins["gamma_at_rest"]["where"]
    A = sim.torque_loop_matrix(robot, gains)
    rng = np.random.default_rng(4)
    for q2 in (0.0, 1.2, 2.8):
        M = robot.mass_matrix(np.array([0.3, q2]))
        X = gains.Dd @ np.linalg.inv(M)
        here, _ = verify.gamma_at_rest(cert.P, X[None], gains.Kd)
        assert here <= cert.gamma_at_rest * (1 + 1e-12)
        for z0 in [np.array([1.0, 0.0]), np.array([0.0, 1.0])] + list(rng.normal(size=(2, 2))):
            peak = _peak_error(M, gains.Dd, gains.Kd, A, z0, X @ z0, t_end=2.0, steps=8000)
            assert peak <= here * np.linalg.norm(z0) * (1 + 1e-9)


def test_gamma_at_rest_formula_on_one_joint_by_hand():
    # T = [1; d/m]: TᵀPT = p11 + 2 p12 d/m + p22 (d/m)²
    P = np.array([[2.0, 0.3], [0.3, 0.5]])
    d, m, kd = 4.0, 2.0, 8.0
    value, _ = verify.gamma_at_rest(P, np.array([[[d / m]]]), np.array([[kd]]))
    assert value == pytest.approx(np.sqrt((2.0 + 2 * 0.3 * 2.0 + 0.5 * 4.0) / kd), rel=1e-14)


@pytest.mark.parametrize("n", [1, 2, 6])
def test_gamma_at_rest_is_the_largest_congruence_over_the_batch(n):
    """γ_rest = sqrt(max_i λ_max(T_iᵀPT_i) / λ_min(K_d)), T_i = [I; X_i], against the stacked product formed
    directly (X_i not symmetric, P with a full off-diagonal block), and the index of the worst X_i."""
    rng = np.random.default_rng(11 + n)
    B = rng.standard_normal((2 * n, 2 * n))
    P = B @ B.T + 0.1 * np.eye(2 * n)
    X = rng.standard_normal((40, n, n))
    C = rng.standard_normal((n, n))
    Kd = C @ C.T + np.eye(n)
    T = np.concatenate([np.broadcast_to(np.eye(n), X.shape), X], axis=1)      # (40, 2n, n)
    top = np.linalg.eigvalsh(np.swapaxes(T, 1, 2) @ P @ T)[:, -1]
    value, worst = verify.gamma_at_rest(P, X, Kd)
    assert worst == int(np.argmax(top))
    assert value == pytest.approx(np.sqrt(top.max() / np.linalg.eigvalsh(Kd).min()), rel=1e-12)
