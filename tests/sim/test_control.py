"""The impedance law (21) and the derivative jets of τ_d against exact references."""

import math

import numpy as np
import pytest

from flexcert import sim
from helpers import sympy_2r_states, table1_gains


def exact_single_joint_jet(m, mgl, kd, dd, xd, q, v, tau, tau_dot):
    """By hand: τ_d = mgl sin q − d v − k(q − x_d), q̈ = (τ − mgl sin q)/m."""
    qdd = (tau - mgl * math.sin(q)) / m
    qddd = (tau_dot - mgl * math.cos(q) * v) / m
    t1 = mgl * math.cos(q) * v - dd * qdd - kd * v
    t2 = -mgl * math.sin(q) * v ** 2 + mgl * math.cos(q) * qdd - dd * qddd - kd * qdd
    return t1, t2, qddd


@pytest.mark.parametrize("method, tol", [("differences", 1e-8), ("exact", 1e-13)])
@pytest.mark.parametrize("state", [(0.3, 1.2, 20.0, 300.0), (0.1745, 0.0, 8.5, 0.0), (-1.0, 4.0, -50.0, 3000.0)])
def test_single_joint_jet_matches_hand_derivatives(single_joint, state, method, tol):
    gains = table1_gains()
    q, v, tau, tau_dot = state
    jet = sim.desired_torque_jet(single_joint, gains, sim.ConstantTarget([0.2]), sim.NoForce(), 0.0,
                                 np.array([q]), np.array([v]), np.array([tau]), np.array([tau_dot]), method=method)
    t1, t2, qddd = exact_single_joint_jet(2.5, 49.05, gains.Kd[0, 0], gains.Dd[0, 0], 0.2, q, v, tau, tau_dot)
    assert abs(jet.tau_d_dot[0] - t1) <= tol * max(1.0, abs(t1))
    assert abs(jet.tau_d_ddot[0] - t2) <= tol * max(1.0, abs(t2))
    assert abs(jet.qdddot[0] - qddd) <= tol * max(1.0, abs(qddd))


def test_planar_2r_jet_matches_sympy(sympy_planar_2r_cartesian):
    f, robot, gains, xd = sympy_planar_2r_cartesian
    for q, v, tau, tau_dot, ref in sympy_2r_states(f, 8):
        jet = sim.desired_torque_jet(robot, gains, sim.ConstantTarget(xd), sim.NoForce(), 0.0, q, v, tau, tau_dot,
                                     method="differences")          # the fallback stencils (exact: test_autodiff)
        np.testing.assert_allclose(jet.tau_d, ref[0], rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(jet.tau_d_dot, ref[1], rtol=1e-8, atol=1e-8 * np.abs(ref[1]).max())
        np.testing.assert_allclose(jet.tau_d_ddot, ref[2], rtol=1e-7, atol=1e-7 * np.abs(ref[2]).max())
        err = sim.desired_torque_jet_error(robot, gains, sim.ConstantTarget(xd), sim.NoForce(), 0.0, q, v, tau, tau_dot)
        # the measured error bounds the true error (it includes round-off of the half step)
        assert np.abs(jet.tau_d_ddot - ref[2]).max() <= max(err["tau_d_ddot"], 1e-9 * np.abs(ref[2]).max())
        assert err["relative_tau_d_ddot"] < 1e-6


def test_tracking_law_equals_the_task_space_form_of_21(ur5_cartesian, ur5_tracking_state):
    """g + M q̈_r + C q̇_r − Jᵀ(Dė + Ke) equals g + Jᵀ(Λẍ_d + μẋ_d − Dė − Ke) with Λ, μ of (18)."""
    robot = ur5_cartesian
    q, v, xd_jet, gains = ur5_tracking_state
    tau_d = sim.desired_torque(robot, gains, q, v, xd_jet)
    x, J, _ = robot.kinematics(q)
    e = robot.task_error(x, xd_jet[0])
    edot = J @ v - xd_jet[1]
    expected = robot.gravity(q) + J.T @ (robot.task_inertia(q) @ xd_jet[2] + robot.task_coriolis(q, v) @ xd_jet[1]
                                         - gains.Dd @ edot - gains.Kd @ e)
    np.testing.assert_allclose(tau_d, expected, rtol=1e-10, atol=1e-9)


def test_configuration_dependent_damping_is_used(single_joint):
    base = table1_gains()
    varying = sim.GainSet(base.Kd, base.Dd, base.Ks, base.Kt, damping_of_q=lambda q: base.Dd * (1 + q[0] ** 2))
    q, v = np.array([0.5]), np.array([1.0])
    xd = sim.ConstantTarget([0.5]).jet(0)
    d_const = sim.desired_torque(single_joint, base, q, v, xd, True)
    d_var = sim.desired_torque(single_joint, varying, q, v, xd, True)
    np.testing.assert_allclose(d_const - d_var, base.Dd[0, 0] * 0.25 * v, rtol=1e-12)
