import math

import numpy as np
import pytest

import sim


def pytest_addoption(parser):
    parser.addoption("--exhaustive", action="store_true", default=False,
                     help="run the slow checks in full (CI runs them in a short form)")


@pytest.fixture
def exhaustive(request) -> bool:
    return bool(request.config.getoption("--exhaustive"))


def table1_gains(wq_hz=3.5, xi_q=0.7, wz_hz=18.0, xi_z=0.2, m=2.5, k=12000.0, b=0.5) -> sim.GainSet:
    """The paper's §VI formulas, written out independently of the tuning package."""
    wq, wz = 2 * math.pi * wq_hz, 2 * math.pi * wz_hz
    return sim.GainSet([m * wq ** 2], [2 * m * xi_q * wq], [2 * xi_z * wz], [wz ** 2 - k / b])


@pytest.fixture
def single_joint() -> sim.SingleJoint:
    return sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


@pytest.fixture
def ur5_cartesian() -> sim.UrdfRobot:
    return sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                         [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")


UR5_Q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])


def torque_gains(robot, wz_hz=20.0, xi_z=0.3) -> tuple[np.ndarray, np.ndarray]:
    wz = 2 * math.pi * wz_hz
    return np.full(robot.n, 2 * xi_z * wz), wz ** 2 - robot.K / robot.B


@pytest.fixture
def ur5_tracking_state(ur5_cartesian):
    """A UR5 state off the target while tracking (random ẋ_d, ẍ_d), with Cartesian gains."""
    rng = np.random.default_rng(4)
    q = np.array([0.1, -1.1, 1.3, -1.5, 1.4, -1.5])
    v = rng.normal(size=6)
    xd_jet = np.vstack([ur5_cartesian.task_position(q) + 0.01, rng.normal(size=(2, 6))])
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.0] * 6, [0.0] * 6)
    return q, v, xd_jet, gains
