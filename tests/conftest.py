import math

import numpy as np
import pytest

from flexcert import sim
from helpers import UR5_Q0, table1_gains, torque_gains  # noqa: F401


def pytest_addoption(parser):
    parser.addoption("--exhaustive", action="store_true", default=False,
                     help="run the slow checks in full (CI runs them in a short form)")


@pytest.fixture
def exhaustive(request) -> bool:
    return bool(request.config.getoption("--exhaustive"))


@pytest.fixture
def single_joint() -> sim.SingleJoint:
    return sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)


@pytest.fixture
def ur5_cartesian() -> sim.UrdfRobot:
    return sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                         [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")


@pytest.fixture
def ur5_tracking_state(ur5_cartesian):
    """A UR5 state off the target while tracking (random ẋ_d, ẍ_d), with Cartesian gains."""
    rng = np.random.default_rng(4)
    q = np.array([0.1, -1.1, 1.3, -1.5, 1.4, -1.5])
    v = rng.normal(size=6)
    xd_jet = np.vstack([ur5_cartesian.task_position(q) + 0.01, rng.normal(size=(2, 6))])
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.0] * 6, [0.0] * 6)
    return q, v, xd_jet, gains
