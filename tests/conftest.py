import importlib.util
import math
import os
import sys
from pathlib import Path


def _mutated_packages_first():
    """Under mutmut (``MUTANT_UNDER_TEST`` set, run from ``mutants/``) import ``flexcert.tuning`` and
    ``flexcert.verify`` from the mutated copies there instead of the editable install. mutmut names
    a mutant by its file path (``verify.lmi.…``), so the copies are imported as ``tuning``/``verify``
    and every ``flexcert.<pkg>[.<module>]`` name is an alias of the same module object."""
    if "MUTANT_UNDER_TEST" not in os.environ:
        return
    import flexcert

    for pkg in ("tuning", "verify"):
        init = Path.cwd() / pkg / "__init__.py"
        if not init.exists() or f"flexcert.{pkg}" in sys.modules:
            continue
        sys.path.insert(0, str(Path.cwd()))
        package = importlib.import_module(pkg)
        sys.modules[f"flexcert.{pkg}"] = package
        setattr(flexcert, pkg, package)
        for source in sorted(init.parent.glob("*.py")):
            if source.stem != "__init__":
                sys.modules[f"flexcert.{pkg}.{source.stem}"] = importlib.import_module(f"{pkg}.{source.stem}")


_mutated_packages_first()

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from flexcert import sim  # noqa: E402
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
