import importlib.util
import math
import os
import sys
from pathlib import Path

# One BLAS thread, as the flexcert command runs, set before numpy loads (here and, through the environment, in
# every child a test starts; the CLI module imports nothing but os and sys): the suite's matrices are small, and
# OpenBLAS's idle threads spin. Measured on tests/verify/test_coverage.py and test_implemented.py: 79 s of CPU with
# the default threads against 49 s with one, and on a machine at load 10, 619 s of wall time against 309 s. A
# value the caller sets is kept.
from flexcert.reports.cli import _single_threaded_blas  # noqa: E402

_single_threaded_blas()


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
import sympy as sp  # noqa: E402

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


@pytest.fixture(scope="module")
def sympy_planar_2r_cartesian():
    """An independent symbolic 2R (point masses at the link ends, gravity −y), Cartesian
    regulation law τ_d = g − Jᵀ(D J q̇ + K (f − x_d)) and its exact time derivatives."""
    l1, l2, m1, m2, g0 = 0.5, 0.4, 3.0, 2.0, 9.81
    q1, q2, v1, v2, t1, t2, td1, td2 = sp.symbols("q1 q2 v1 v2 t1 t2 td1 td2")
    q, v, tau, taud = sp.Matrix([q1, q2]), sp.Matrix([v1, v2]), sp.Matrix([t1, t2]), sp.Matrix([td1, td2])
    p1 = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    p2 = p1 + sp.Matrix([l2 * sp.cos(q1 + q2), l2 * sp.sin(q1 + q2)])
    J1, J2 = p1.jacobian(q), p2.jacobian(q)
    M = m1 * J1.T * J1 + m2 * J2.T * J2
    U = g0 * (m1 * p1[1] + m2 * p2[1])
    g = sp.Matrix([sp.diff(U, s) for s in q])
    C = sp.zeros(2, 2)
    for k in range(2):
        for j in range(2):
            C[k, j] = sum(sp.Rational(1, 2) * (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j]) - sp.diff(M[i, j], q[k])) * v[i]
                          for i in range(2))
    Kd, Dd, xd = sp.diag(900, 700), sp.Matrix([[60, 5], [5, 40]]), sp.Matrix([0.5, 0.45])
    tau_d = g - J2.T * (Dd * J2 * v + Kd * (p2 - xd))
    qdd = M.LUsolve(tau - C * v - g)

    def ddt(expr):  # d/dt along q̇ = v, v̇ = q̈, τ̇ = td
        return expr.jacobian(q) * v + expr.jacobian(v) * qdd + expr.jacobian(tau) * taud

    d1 = ddt(tau_d)
    d2 = ddt(d1)
    args = (q1, q2, v1, v2, t1, t2, td1, td2)
    f = sp.lambdify(args, [tau_d, d1, d2], "numpy")
    robot = sim.PlanarChain([l1, l2], [m1, m2], [8000.0, 5000.0], [0.4, 0.3], "cartesian", g0)
    gains = sim.GainSet(np.diag([900.0, 700.0]), np.array([[60.0, 5.0], [5.0, 40.0]]), [45.0, 45.0], [-7000.0, -3000.0])
    return f, robot, gains, np.array([0.5, 0.45])
