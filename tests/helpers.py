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
