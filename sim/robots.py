"""Robot models of the flexible-joint plant (1)-(3).

Every model gives the rigid-body terms of (1), ``M(q)``, ``C(q, q̇)`` and
``g(q)``, the joint data ``K`` and ``B`` of (2)-(3), and the task map
``x = f(q)`` with its Jacobian ``J(q)`` and ``J̇(q, q̇)`` of (14)-(15).
For a joint-space task ``x = q`` and ``J = I``.

Built-in analytic models are the paper's single joint (§VI) and planar
chains with point masses at the link ends; any serial URDF goes through
Pinocchio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from .dynamics import PinocchioDynamics, PlanarChainDynamics, SingleJointDynamics
from .errors import InputError
from .task import JointTask, PlanarPoseTask, PositionTask, ZyxPoseTask, euler_zyx_rate_matrix, solve_jacobian

__all__ = [
    "FlexiblePlant",
    "RobotModel",
    "DynamicsTerms",
    "SingleJoint",
    "PlanarChain",
    "UrdfRobot",
    "planar_2r",
    "planar_3r",
    "builtin_urdf",
    "load_urdf",
    "UrdfModel",
    "euler_zyx_rate_matrix",
]

STANDARD_GRAVITY = 9.81


@dataclass
class DynamicsTerms:
    """Everything the impedance law (21) needs at one state (or a batch along a leading axis).

    Attributes
    ----------
    M, C : ndarray (n, n)
        Mass and Coriolis matrices of (1) (``Ṁ − 2C`` skew-symmetric).
    g : ndarray (n,)
        Gravity torque.
    x : ndarray (m,)
        Task coordinates ``f(q)``.
    J, Jdot : ndarray (m, n)
        Task Jacobian and its time derivative along ``q̇``.
    """

    M: np.ndarray | None
    C: np.ndarray | None
    g: np.ndarray
    x: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray | None


def _positive_vector(value, n: int, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) <= 1 else None
    if arr is None or arr.shape != (n,):
        raise InputError(field, f"expected a list of {n} numbers, got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "expected finite numbers")
    if np.any(arr <= 0):
        raise InputError(field, "expected positive numbers")
    return arr


class FlexiblePlant:
    """The flexible-joint robot (1)-(3): a rigid-body :class:`~flexcert.sim.dynamics.Dynamics`
    backend, a :class:`~flexcert.sim.task.Task`, and the joint data ``K`` and ``B``.

    Immutable once built. The built-in models (:class:`SingleJoint`,
    :class:`PlanarChain`, :class:`UrdfRobot`) are plants with their backend and
    task chosen; any other backend or task is plugged in here.

    Parameters
    ----------
    dynamics : Dynamics
    task : Task
    stiffness : sequence of float
        Joint stiffnesses, the diagonal of K in (3), N m/rad.
    motor_inertia : sequence of float
        Motor inertias, the diagonal of B in (2), kg m².
    """

    name = "robot"

    def __init__(self, dynamics, task, stiffness, motor_inertia, *, name: str | None = None, _freeze: bool = True):
        self.dynamics = dynamics
        self.task_map = task
        self.n = int(dynamics.n)
        self.K = _positive_vector(stiffness, self.n, "stiffness")
        self.B = _positive_vector(motor_inertia, self.n, "motor_inertia")
        if name is not None:
            self.name = name
        elif getattr(dynamics, "name", None):
            self.name = dynamics.name
        if _freeze:
            self._frozen = True

    def __setattr__(self, key, value):
        if self.__dict__.get("_frozen"):
            raise AttributeError(f"{type(self).__name__} is immutable: build a new plant instead of setting {key!r}")
        object.__setattr__(self, key, value)

    # -- what the task says ---------------------------------------------------------------------------------
    @property
    def task(self) -> str:
        """``joint`` or ``cartesian``."""
        return self.task_map.space

    @property
    def angular(self) -> tuple:
        """Indices of task coordinates that are angles."""
        return tuple(self.task_map.angular)

    @property
    def task_dim(self) -> int:
        return int(self.task_map.m)

    # -- rigid-body terms of (1) ------------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return self.dynamics.mass_matrix(np.asarray(q, dtype=float))

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.dynamics.coriolis_matrix(np.asarray(q, dtype=float), np.asarray(v, dtype=float))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.dynamics.gravity(np.asarray(q, dtype=float))

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Link acceleration ``q̈ = M⁻¹(τ − C q̇ − g)`` from (1); ``tau`` includes τ_ext."""
        return self.dynamics.aba(q, v, tau)

    def forward_dynamics_rate(self, q, v, tau, qddot, tau_rate):
        """Exact ``q⃛ = d/dt q̈`` given ``τ̇`` (including τ̇_ext), or None when the backend has no exact form."""
        return self.dynamics.aba_rate(q, v, tau, qddot, tau_rate)

    # -- task kinematics (14)-(15) -----------------------------------------------------------------------------
    def _map(self, qs, vs, need_dot):
        frame = None
        if self.task_map.space != "joint":
            frame = self.dynamics.terms(qs, vs, frozenset(("frame_dot",) if need_dot else ("frame",)))[3]
        return self.task_map.map(qs, vs, frame, need_dot)

    def kinematics(self, q: np.ndarray, v: np.ndarray | None = None, need_dot: bool = False):
        """Return ``(x, J, J̇)`` at ``q`` (``J̇`` only when ``need_dot``)."""
        q = np.asarray(q, dtype=float)
        x, J, Jdot = self._map(q[None], None if v is None else np.asarray(v, dtype=float)[None], need_dot)
        return x[0], J[0], (None if Jdot is None else Jdot[0])

    def kinematics_batch(self, qs: np.ndarray):
        """``(x, J)`` for many configurations at once: arrays (N, m) and (N, m, n)."""
        x, J, _ = self._map(np.asarray(qs, dtype=float), None, False)
        return x, J

    def mass_matrix_batch(self, qs: np.ndarray) -> np.ndarray:
        """``M(q)`` for many configurations: array (N, n, n)."""
        return np.asarray(self.dynamics.terms(np.asarray(qs, dtype=float), None, frozenset("M"))[0])

    def dynamics_terms_batch(self, qs: np.ndarray, vs: np.ndarray, full: bool = True) -> DynamicsTerms:
        """All terms of the impedance law at many states (one backend pass); ``full=False``: only g, x, J."""
        qs, vs = np.asarray(qs, dtype=float), np.asarray(vs, dtype=float)
        joint = self.task_map.space == "joint"
        need = {"g"} | ({"M", "C"} if full else set()) | (set() if joint else {"frame_dot" if full else "frame"})
        M, C, g, frame = self.dynamics.terms(qs, vs, frozenset(need))
        x, J, Jdot = self.task_map.map(qs, vs, frame, full)
        return DynamicsTerms(M, C, g, x, J, Jdot)

    def dynamics_terms(self, q: np.ndarray, v: np.ndarray, full: bool = True) -> DynamicsTerms:
        """All terms of the impedance law at one state (``full=False``: only ``g``, ``x`` and ``J``)."""
        t = self.dynamics_terms_batch(np.asarray(q, dtype=float)[None], np.asarray(v, dtype=float)[None], full)
        first = lambda a: None if a is None else a[0]  # noqa: E731
        return DynamicsTerms(first(t.M), first(t.C), t.g[0], t.x[0], t.J[0], first(t.Jdot))

    def task_position(self, q: np.ndarray) -> np.ndarray:
        """Task coordinates ``x = f(q)``."""
        return self.kinematics(q)[0]

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian ``J(q) = ∂f/∂q`` (14)."""
        return self.kinematics(q)[1]

    def task_jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J̇(q, q̇)`` of (15)."""
        return self.kinematics(q, v, need_dot=True)[2]

    def task_error(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``e_x = x − x_d`` (20), with angular task coordinates wrapped to (−π, π]."""
        return self.task_map.task_error(x, xd)

    def task_inertia(self, q: np.ndarray) -> np.ndarray:
        """``Λ = J⁻ᵀ M J⁻¹`` of (18), by solves."""
        J = self.task_jacobian(q)
        A = solve_jacobian(J, self.mass_matrix(q), transpose=True)          # J⁻ᵀ M
        return solve_jacobian(J, A.T, transpose=True).T                     # (J⁻ᵀ (J⁻ᵀ M)ᵀ)ᵀ = J⁻ᵀ M J⁻¹

    def task_coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``μ = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹`` of (18), by solves."""
        _, J, Jdot = self.kinematics(q, v, need_dot=True)
        M = self.mass_matrix(q)
        inner = self.coriolis_matrix(q, v) - M @ solve_jacobian(J, Jdot)
        A = solve_jacobian(J, inner, transpose=True)                         # J⁻ᵀ (C − M J⁻¹ J̇)
        return solve_jacobian(J, A.T, transpose=True).T

    def jacobian_lipschitz(self) -> np.ndarray | None:
        """L with ``‖ΔJ_{:,k}‖₂ ≤ Σ_r L_kr |Δq_r|`` over every configuration, or None (no rigorous bound)."""
        return self.task_map.jacobian_lipschitz(self.dynamics)

    def describe(self) -> dict:
        """Plain description for reports and certificates."""
        d = {"model": self.name, "n": self.n, "task": self.task, "stiffness": self.K.tolist(),
             "motor_inertia": self.B.tolist()}
        d.update(self.dynamics.describe())
        return d


#: the name the rest of flexcert (and its users) know the plant by
RobotModel = FlexiblePlant


def _task_for(space: str, n: int, cartesian):
    if space not in ("joint", "cartesian"):
        raise InputError("task", f"expected 'joint' or 'cartesian', got {space!r}")
    return JointTask(n) if space == "joint" else cartesian()


class SingleJoint(FlexiblePlant):
    """The paper's single flexible joint with a pendulum load (§VI).

    ``M = m``, ``C = 0``, ``g(q) = mgl sin q`` (q = 0 hangs down).

    Parameters
    ----------
    link_inertia : float
        Link-side inertia m, kg m².
    gravity_moment : float
        m g l, N m; zero for a horizontal joint.
    stiffness, motor_inertia : float
        k and b of the joint.
    """

    def __init__(self, link_inertia: float, gravity_moment: float, stiffness, motor_inertia, task: str = "joint"):
        if task != "joint":
            raise InputError("task", "single-joint supports only 'joint'")
        m = float(_positive_vector([link_inertia], 1, "link_inertia")[0])
        mgl = float(gravity_moment)
        if not math.isfinite(mgl) or mgl < 0:
            raise InputError("gravity_moment", "expected a finite number >= 0")
        super().__init__(SingleJointDynamics(m, mgl), JointTask(1), np.atleast_1d(stiffness),
                         np.atleast_1d(motor_inertia), _freeze=False)
        self.m, self.mgl = m, mgl
        self._frozen = True


class PlanarChain(FlexiblePlant):
    """Planar serial chain of revolute joints with point masses at the link ends.

    Moves in the vertical (x, y) plane with gravity along −y. The Cartesian
    task is the end-effector position (2 joints) or position and orientation
    angle φ = Σq (3 joints).

    Parameters
    ----------
    lengths, masses : sequence of float
        Link lengths (m) and the point masses at their ends (kg).
    stiffness, motor_inertia : sequence of float
        Diagonals of K and B.
    task : {"joint", "cartesian"}
    gravity : float
        Gravitational acceleration, m/s² (0 for a horizontal arm).
    """

    def __init__(self, lengths: Sequence[float], masses: Sequence[float], stiffness, motor_inertia,
                 task: str = "joint", gravity: float = STANDARD_GRAVITY):
        lengths = np.asarray(lengths, dtype=float).reshape(-1)
        n = lengths.size
        if n not in (2, 3):
            raise InputError("lengths", f"expected 2 or 3 link lengths, got {n}")
        lengths = _positive_vector(lengths, n, "lengths")
        masses = _positive_vector(masses, n, "masses")
        if not math.isfinite(gravity) or gravity < 0:
            raise InputError("gravity", "expected a finite number >= 0")
        cartesian = (lambda: PositionTask(2)) if n == 2 else PlanarPoseTask
        super().__init__(PlanarChainDynamics(lengths, masses, gravity), _task_for(task, n, cartesian), stiffness,
                         motor_inertia, _freeze=False)
        self.lengths, self.masses, self.g0 = lengths, masses, float(gravity)
        self._frozen = True


def planar_2r(lengths=(0.5, 0.4), masses=(3.0, 2.0), stiffness=(8000.0, 5000.0),
              motor_inertia=(0.4, 0.3), task="joint", gravity=STANDARD_GRAVITY) -> PlanarChain:
    """A planar two-link arm (defaults: an illustrative light-weight-arm-like 2R)."""
    return PlanarChain(lengths, masses, stiffness, motor_inertia, task, gravity)


def planar_3r(lengths=(0.5, 0.4, 0.15), masses=(3.0, 2.0, 1.0), stiffness=(8000.0, 5000.0, 3000.0),
              motor_inertia=(0.4, 0.3, 0.2), task="joint", gravity=STANDARD_GRAVITY) -> PlanarChain:
    """A planar three-link arm (task: position and orientation of the last link)."""
    return PlanarChain(lengths, masses, stiffness, motor_inertia, task, gravity)


def builtin_urdf(name: str = "ur5") -> Path:
    """Path of a URDF shipped with flexcert (``"ur5"``)."""
    ref = resources.files("flexcert.sim") / "data" / f"{name}.urdf"
    if not ref.is_file():
        raise InputError("urdf", f"no built-in URDF named {name!r} (available: ur5)")
    return Path(str(ref))


@dataclass(frozen=True)
class UrdfModel:
    """A parsed URDF: the Pinocchio model and its file (see :func:`load_urdf`)."""

    model: object
    path: Path

    @property
    def n(self) -> int:
        return int(self.model.nv)


def load_urdf(urdf) -> UrdfModel:
    """Parse a URDF file (or ``"builtin:NAME"``) with Pinocchio, once.

    Raises
    ------
    InputError
        ``urdf``: the file is missing, does not parse, or is not a serial chain of 1-DoF joints.
    """
    import pinocchio as pin

    path = builtin_urdf(str(urdf).split(":", 1)[1]) if str(urdf).startswith("builtin:") else Path(urdf)
    if not path.is_file():
        raise InputError("urdf", f"file not found: {path}")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError on bad XML
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError("urdf", f"cannot parse {path.name}: {first}") from None
    if model.nq != model.nv or model.nv == 0:
        raise InputError("urdf", "expected a serial chain of 1-DoF revolute or prismatic joints")
    return UrdfModel(model, path)


class UrdfRobot(FlexiblePlant):
    """A serial URDF robot through Pinocchio.

    The Cartesian task at frame ``tip`` is position plus ZYX Euler angles
    (``x = (p, α, β, γ)``, ``R = Rz(α) Ry(β) Rx(γ)``) with the analytic
    Jacobian ``J_a = diag(I, T⁻¹) J`` (``J`` in LOCAL_WORLD_ALIGNED) for six
    joints, or the tip position alone for three joints.

    Parameters
    ----------
    urdf : str, Path or UrdfModel
        URDF file, ``"builtin:ur5"``, or a model parsed by :func:`load_urdf`.
    tip : str
        Name of the task frame (Cartesian task only).
    stiffness, motor_inertia : sequence of float
    task : {"joint", "cartesian"}
    """

    def __init__(self, urdf, stiffness, motor_inertia, task: str = "joint", tip: str | None = None):
        loaded = urdf if isinstance(urdf, UrdfModel) else load_urdf(urdf)
        model, path = loaded.model, loaded.path
        frame = None
        if task == "cartesian":
            if not tip:
                raise InputError("tip", "a Cartesian task needs the name of the tip frame")
            if not model.existFrame(tip):
                names = ", ".join(f.name for f in model.frames if f.name != "universe")
                raise InputError("tip", f"frame {tip!r} not in the URDF (frames: {names})")
            if model.nv not in (3, 6):
                raise InputError("task", f"a Cartesian task needs 3 or 6 joints (m = n), the URDF has {model.nv}")
            frame = model.getFrameId(tip)
        cartesian = ZyxPoseTask if model.nv == 6 else (lambda: PositionTask(3))
        dynamics = PinocchioDynamics(model, frame, name=f"urdf:{path.name}")
        super().__init__(dynamics, _task_for(task, model.nv, cartesian), stiffness, motor_inertia, _freeze=False)
        self.model, self.data, self.urdf_path, self.tip = model, dynamics.data, path, tip
        self._frozen = True

    def describe(self):
        d = super().describe()
        d.update(urdf=str(self.urdf_path.name), tip=self.tip)
        return d
