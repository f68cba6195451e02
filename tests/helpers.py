"""Shared test data: the paper's Table I gains, the UR5 test pose, torque-loop gains."""

import math

import numpy as np

from flexcert import sim


def table1_gains(wq_hz=3.5, xi_q=0.7, wz_hz=18.0, xi_z=0.2, m=2.5, k=12000.0, b=0.5) -> sim.GainSet:
    """The paper's §VI formulas, written out independently of the tuning package."""
    wq, wz = 2 * math.pi * wq_hz, 2 * math.pi * wz_hz
    return sim.GainSet([m * wq ** 2], [2 * m * xi_q * wq], [2 * xi_z * wz], [wz ** 2 - k / b])


UR5_Q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])


def torque_gains(robot, wz_hz=20.0, xi_z=0.3) -> tuple[np.ndarray, np.ndarray]:
    wz = 2 * math.pi * wz_hz
    return np.full(robot.n, 2 * xi_z * wz), wz ** 2 - robot.K / robot.B


def joint_space_2r():
    """The planar 2R in joint space with coupled K_d, D_d and an 18 Hz torque loop: a global case."""
    robot = sim.planar_2r(task="joint")
    wz = 2 * math.pi * 18
    gains = sim.GainSet([[300.0, 20.0], [20.0, 200.0]], [[40.0, 5.0], [5.0, 25.0]], [2 * 0.2 * wz] * 2,
                        wz ** 2 - robot.K / robot.B)
    return robot, gains


def sympy_2r_states(f, count: int, seed: int = 2):
    """Random states ``(q, v, τ, τ̇)`` of the Cartesian 2R of the ``sympy_planar_2r_cartesian`` fixture with
    the reference ``(τ_d, τ̇_d, τ̈_d)`` of its symbolic law ``f`` at each."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform([-0.5, 0.5], [0.8, 2.0])
        v = rng.normal(scale=1.5, size=2)
        tau, tau_dot = rng.normal(scale=20, size=2), rng.normal(scale=500, size=2)
        ref = [np.asarray(a, dtype=float).reshape(-1) for a in f(*q, *v, *tau, *tau_dot)]
        yield q, v, tau, tau_dot, ref
