"""The claim checks' linear-system pieces against closed forms: the torque error's solution of (13) and the P of
Lemma 2's Lyapunov equation."""

import subprocess
import sys

import numpy as np
import pytest

from flexcert import sim

SINGLE = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


def _single_joint_gains(omega: float, xi: float) -> sim.GainSet:
    """Gains that put (13) at ``z̈ + 2ξω ż + ω² z = 0`` on Table I's joint: K_s = 2ξω, K_t = ω² − k/b."""
    return sim.GainSet([100.0], [10.0], [2 * xi * omega], [omega ** 2 - 12000.0 / 0.5])


@pytest.mark.parametrize("xi", [0.2, 0.7])
def test_the_predicted_torque_error_is_the_damped_oscillation_of_13_at_any_times(xi):
    omega = 2 * np.pi * 18.0
    gains = _single_joint_gains(omega, xi)
    t = np.concatenate([np.linspace(0.0, 0.05, 101), [0.0513]])        # a terminal event's extra last sample
    z0, zd0 = 3.0, -40.0
    wd = omega * np.sqrt(1 - xi ** 2)
    exact = np.exp(-xi * omega * t) * (z0 * np.cos(wd * t) + (zd0 + xi * omega * z0) / wd * np.sin(wd * t))
    z = sim.predicted_torque_error(SINGLE, gains, t, np.array([z0, zd0]))
    assert z.shape == (t.size, 1)
    np.testing.assert_allclose(z[:, 0], exact, rtol=0, atol=1e-12 * abs(zd0 / wd + z0))
    assert abs(z[-1, 0] - exact[-1]) < 1e-12 and abs(exact[-1] - exact[-2]) > 1e-3   # the last sample is its own


def test_the_predicted_torque_error_at_a_repeated_pole():
    """ξ = 1: A has one double eigenvalue and no eigenbasis; z = (z0 + (ż0 + ωz0) t) e^{−ωt}."""
    omega = 2 * np.pi * 10.0
    t = np.linspace(0.0, 0.3, 61)
    z = sim.predicted_torque_error(SINGLE, _single_joint_gains(omega, 1.0), t, np.array([1.0, 5.0]))
    np.testing.assert_allclose(z[:, 0], (1.0 + (5.0 + omega) * t) * np.exp(-omega * t), rtol=0, atol=1e-12)


def test_the_lyapunov_matrix_solves_lemma_2_and_is_the_closed_form_of_one_joint():
    """For A = [[0, 1], [−a, −b]] and Q = I: P = [[(a² + a + b²)/(2ab), 1/(2a)], [1/(2a), (a + 1)/(2ab)]]."""
    omega, xi = 2 * np.pi * 18.0, 0.2
    gains = _single_joint_gains(omega, xi)
    a, b = omega ** 2, 2 * xi * omega
    P = sim.lyapunov_matrix(SINGLE, gains, np.eye(2))
    expected = np.array([[(a * a + a + b * b) / (2 * a * b), 1 / (2 * a)], [1 / (2 * a), (a + 1) / (2 * a * b)]])
    np.testing.assert_allclose(P, expected, rtol=1e-10)
    A = sim.torque_loop_matrix(SINGLE, gains)
    assert np.abs(A.T @ P + P @ A + np.eye(2)).max() < 1e-9 * np.abs(P).max() * np.abs(A).max()


def test_the_lyapunov_matrix_is_lemma_2s_form_not_its_transpose():
    """AᵀP + PA = −Q, not AP + PAᵀ = −Q: on a two-joint loop with unequal gains the two differ."""
    robot = sim.planar_2r(task="joint")
    gains = sim.GainSet([300.0, 200.0], [40.0, 25.0], [20.0, 30.0], [100.0, 900.0])
    Q = np.diag([1.0, 2.0, 3.0, 4.0])
    P = sim.lyapunov_matrix(robot, gains, Q)
    A = sim.torque_loop_matrix(robot, gains)
    assert np.abs(A.T @ P + P @ A + Q).max() < 1e-9 * np.abs(Q).max() * np.linalg.cond(A)
    assert np.abs(A @ P + P @ A.T + Q).max() > 1e-3
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_a_simulation_and_its_claim_checks_do_not_import_python_control(tmp_path):
    """python-control's import (about 1 s with matplotlib and scipy.signal) was a quarter of a `flexcert simulate`
    process; the simulator and its checks use scipy.linalg."""
    code = ("import sys, numpy as np\nfrom flexcert import sim\n"
            "r = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)\n"
            "g = sim.GainSet([100.0], [10.0], [45.0], [-20000.0])\n"
            "res = sim.simulate(r, sim.Decoupling(r, g), sim.Scenario(sim.ConstantTarget([0.2]), [0.0], 0.1,"
            " samples=51), ideal=False)\n"
            "print(sim.cascade_residual(res, r, g).residual < 1e-6, sim.lyapunov_matrix(r, g, np.eye(2)).shape,"
            " sorted(m for m in ('control', 'matplotlib', 'scipy.signal') if m in sys.modules))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.stdout.split("\n")[0] == "True (2, 2) []", proc.stderr
