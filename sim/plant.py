"""The flexible-joint plant (1)-(3): a dynamics backend, a task, and the joint data K and B.

:class:`FlexiblePlant` is the one robot object of flexcert: the simulator
integrates it (:meth:`FlexiblePlant.rhs`), a controller holds one as its model,
and the certificate evaluates its kinematics. The built-in robots of
:mod:`flexcert.sim.robots` are plants with their backend and task chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import autodiff
from .dynamics import ScaledDynamics
from .errors import InputError, counted
from .task import solve_jacobian

__all__ = ["FlexiblePlant", "RobotModel", "DynamicsTerms", "Interval", "PlantError"]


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
    try:
        arr = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) <= 1 else None
    except (TypeError, ValueError):
        raise InputError(field, f"expected a list of {counted(n, 'number')}, got {value!r:.40}") from None
    if arr is None or arr.shape != (n,):
        raise InputError(field, f"expected a list of {counted(n, 'number')}, got {np.shape(value)}")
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
    #: the joints' position, velocity and effort limits (:class:`~flexcert.sim.robots.JointLimits`), if known
    joint_limits = None

    def __init__(self, dynamics, task, stiffness, motor_inertia, *, name: str | None = None,
                 actuation: "MotorActuation | None" = None, sensor: "TorqueSensor | None" = None,
                 _freeze: bool = True):
        self.dynamics = dynamics
        self.actuation = actuation
        self.sensor = sensor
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

    def kinematics_mass_batch(self, qs: np.ndarray):
        """``(x, J, M)`` at many configurations: arrays (N, m), (N, m, n), (N, n, n). The compiled expressions of
        :func:`flexcert.sim.autodiff.batch_kinematics` where there is a compiler (built from the same model data
        and tested against the backend), else the backend."""
        qs = np.asarray(qs, dtype=float)
        fast = autodiff.batch_kinematics(self)
        if fast is None:
            x, J = self.kinematics_batch(qs)
            return x, J, self.mass_matrix_batch(qs)
        return fast(qs)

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

    def jacobian_cell_bounds(self, centres: np.ndarray, half_widths: np.ndarray, orientation_degree: int = 3):
        """J, ∂J/∂q at the cell centres and second-derivative bounds over the cells
        (:class:`~flexcert.sim.chain.CellJacobian`), or None when no rigorous bound is known;
        ``orientation_degree`` (2 or 3) reaches the task through its :class:`~flexcert.sim.chain.SerialChain`
        (the degree of the ZYX rows' Taylor models: 3 is tighter, 2 cheaper)."""
        if orientation_degree not in (2, 3):
            raise ValueError(f"orientation_degree: expected 2 or 3, got {orientation_degree!r}")
        centres = np.atleast_2d(np.asarray(centres, dtype=float))
        frame = None if self.task_map.space == "joint" else self.dynamics.terms(centres, None, frozenset(("frame",)))[3]
        chain = None if self.task_map.space == "joint" else self.dynamics.serial_chain()
        if chain is not None and chain.orientation_degree != orientation_degree:
            chain = replace(chain, orientation_degree=orientation_degree)
        return self.task_map.jacobian_cell_bounds(centres, frame, chain, np.atleast_2d(half_widths))

    def rhs(self, t: float, y: np.ndarray, tau_m: np.ndarray, tau_ext: np.ndarray,
            qddot: np.ndarray | None = None) -> np.ndarray:
        """``d/dt (q, q̇, θ, θ̇)`` of (1)-(3) under the motor torque ``τ_m`` and the external torque ``τ_ext``.

        ``qddot`` may pass the plant's own ``q̈`` when it is already known.
        """
        n = self.n
        q, v, th, thd = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]
        tau = self.K * (th - q)
        qdd = self.forward_dynamics(q, v, tau + tau_ext) if qddot is None else qddot
        if self.actuation is not None:
            tau_m = self.actuation.applied(tau_m, thd)
        return np.concatenate([v, qdd, thd, (tau_m - tau) / self.B])

    def describe(self) -> dict:
        """Plain description for reports and certificates."""
        groups = getattr(self.task_map, "coordinate_groups", None) or (("coordinates", self.task_dim),)
        d = {"model": self.name, "n": self.n, "task": self.task, "task_dim": self.task_dim,
             "angular": list(self.angular), "coordinate_groups": [[str(a), int(b)] for a, b in groups],
             "stiffness": self.K.tolist(), "motor_inertia": self.B.tolist()}
        d.update(self.dynamics.describe())
        return d


@dataclass(frozen=True)
class MotorActuation:
    """What the motors really apply (DESIGN §7 ``[plant]``): a torque limit and friction on the motor side.

    ``B θ̈ + τ = sat(τ_m) − d_v θ̇ − τ_c tanh(θ̇/ε)``, per joint.

    Parameters
    ----------
    torque_limit : float or sequence, optional
        ``|τ_m| ≤ limit`` (N m, link side: τ_m of (2) is the motor torque through the gear); None, or inf
        for a joint: no limit.
    viscous_friction : float or sequence
        d_v (N m s/rad).
    coulomb_friction : float or sequence
        τ_c (N m), smoothed by ``tanh(θ̇/ε)``.
    coulomb_smoothing : float
        ε (rad/s).
    """

    torque_limit: object = None
    viscous_friction: object = 0.0
    coulomb_friction: object = 0.0
    coulomb_smoothing: float = 1e-3

    def __post_init__(self):
        for name in ("viscous_friction", "coulomb_friction"):
            v = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise InputError(name, f"expected finite numbers >= 0, got {getattr(self, name)!r}")
        if self.torque_limit is not None:
            v = np.asarray(self.torque_limit, dtype=float)
            if np.any(np.isnan(v)) or np.any(v <= 0):
                raise InputError("torque_limit", f"expected numbers > 0 (inf: none), got {self.torque_limit!r}")
        if not (math.isfinite(self.coulomb_smoothing) and self.coulomb_smoothing > 0):
            raise InputError("coulomb_smoothing", f"expected a finite number > 0, got {self.coulomb_smoothing!r}")

    def applied(self, tau_m: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """The motor torque that acts: saturated command minus friction."""
        tau = tau_m if self.torque_limit is None else np.clip(tau_m, -np.asarray(self.torque_limit, float),
                                                              np.asarray(self.torque_limit, float))
        return (tau - np.asarray(self.viscous_friction, float) * theta_dot
                - np.asarray(self.coulomb_friction, float) * np.tanh(theta_dot / self.coulomb_smoothing))


@dataclass(frozen=True)
class TorqueSensor:
    """The joint torque sensors as the sampled controller reads them (DESIGN §7 ``[plant]``): Gaussian noise
    of standard deviation ``noise`` (N m) on τ, ``noise_rate`` (N m/s) on τ̇, then quantization to
    ``resolution`` (N m; 0: none). ``seed`` makes a run reproducible. Sampled-data simulation only."""

    noise: float = 0.0
    noise_rate: float = 0.0
    resolution: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("noise", "noise_rate", "resolution"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(name, f"expected a finite number >= 0, got {v!r}")

    def reader(self):
        """A function ``(tau, tau_dot) -> (tau_read, tau_dot_read)`` drawing from its own seeded generator."""
        rng = np.random.default_rng(self.seed)

        def read(tau, tau_dot):
            t = tau + self.noise * rng.standard_normal(np.shape(tau))
            td = tau_dot + self.noise_rate * rng.standard_normal(np.shape(tau_dot))
            if self.resolution > 0:
                t = self.resolution * np.round(t / self.resolution)
            return t, td

        return read


#: the name the rest of flexcert (and its users) know the plant by
RobotModel = FlexiblePlant


def true_plant(model: "FlexiblePlant", stiffness_scale=1.0, motor_inertia_scale=1.0,
               link_mass_scale: float = 1.0, actuation: MotorActuation | None = None,
               sensor: TorqueSensor | None = None, payload_mass: float = 0.0) -> "FlexiblePlant":
    """The robot as it is: the model × the ``[plant]`` scales, plus a point ``payload_mass`` (kg) at the
    task frame, with the motors' ``actuation`` (limit, friction) and the torque ``sensor`` (DESIGN §7).
    The controller keeps the model."""
    for name, v in (("stiffness_scale", stiffness_scale), ("motor_inertia_scale", motor_inertia_scale)):
        if np.size(v) not in (1, model.n):
            raise InputError(name, f"expected 1 or {model.n} numbers, got {np.size(v)}")
    ks = np.broadcast_to(np.asarray(stiffness_scale, dtype=float).reshape(-1), (model.n,))
    bs = np.broadcast_to(np.asarray(motor_inertia_scale, dtype=float).reshape(-1), (model.n,))
    for name, v in (("stiffness_scale", ks), ("motor_inertia_scale", bs),
                    ("link_mass_scale", np.asarray(link_mass_scale, dtype=float))):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise InputError(name, "expected positive finite scale factors")
    dyn = model.dynamics if link_mass_scale == 1.0 else ScaledDynamics(model.dynamics, link_mass_scale)
    if payload_mass:
        if not (math.isfinite(payload_mass) and payload_mass > 0):
            raise InputError("payload_mass", f"expected a finite number > 0, got {payload_mass!r}")
        carrying = getattr(dyn, "with_payload", lambda m: None)(payload_mass)
        if carrying is None:
            raise InputError("payload_mass", f"{model.name} has no task frame to carry a payload")
        dyn = carrying
    return FlexiblePlant(dyn, model.task_map, model.K * ks, model.B * bs, name=f"{model.name} (true plant)",
                         actuation=actuation, sensor=sensor)


# -- model error: how the true plant differs from the model (DESIGN §7, §13) ------------------------------------

@dataclass(frozen=True)
class Interval:
    """A closed interval ``[lo, hi]`` of a ``[plant]`` quantity: every value in it is a possible true plant
    (DESIGN §13; ``{ interval = [lo, hi] }`` in a config)."""

    lo: float
    hi: float

    def __post_init__(self):
        for name in ("lo", "hi"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
                raise InputError("interval", f"expected finite numbers [lo, hi], got {self.lo!r}, {self.hi!r}")
        if not self.lo <= self.hi:
            raise InputError("interval", f"expected lo <= hi, got [{self.lo:g}, {self.hi:g}]")
        object.__setattr__(self, "lo", float(self.lo))
        object.__setattr__(self, "hi", float(self.hi))

    @property
    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def __repr__(self) -> str:
        return f"[{self.lo:g}, {self.hi:g}]"


#: the per-joint scales and the scalar quantities of a :class:`PlantError`, with the model's own value
_PER_JOINT, _SCALAR = ("stiffness_scale", "motor_inertia_scale"), ("link_mass_scale", "payload_mass")
_NOMINAL = {"stiffness_scale": 1.0, "motor_inertia_scale": 1.0, "link_mass_scale": 1.0, "payload_mass": 0.0}


def _ends(value) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) ends of a number, an :class:`Interval` or a list of them, as flat float arrays."""
    items = value if isinstance(value, (list, tuple)) else [value]
    if isinstance(value, np.ndarray):
        items = list(value.reshape(-1))
    lo = np.array([x.lo if isinstance(x, Interval) else float(x) for x in items], dtype=float)
    hi = np.array([x.hi if isinstance(x, Interval) else float(x) for x in items], dtype=float)
    return lo, hi


@dataclass(frozen=True)
class PlantError:
    """How the true plant differs from the model: ``true = model × scale`` (DESIGN §7 ``[plant]``); its one home,
    beside :func:`true_plant`, which builds a point of it (``flexcert.tuning.PlantError`` is this class).

    ``link_mass_scale`` scales every link mass and inertia, hence M, C and g together;
    ``payload_mass`` (kg) is a point mass at the task frame. Each quantity is a number, or an
    :class:`Interval` of possible true values (DESIGN §13); the per-joint scales may also be a list
    with one number or interval per joint. An interval given once for all joints lets each joint's
    value lie anywhere in it independently of the others.
    """

    stiffness_scale: object = 1.0
    motor_inertia_scale: object = 1.0
    link_mass_scale: object = 1.0
    payload_mass: object = 0.0

    def __post_init__(self):
        for name in _PER_JOINT + _SCALAR:
            value = getattr(self, name)
            if name in _SCALAR and isinstance(value, (list, tuple, np.ndarray)) and np.size(value) != 1:
                raise InputError(name, f"expected one number or interval, got {value!r}")
            try:
                lo, hi = _ends(value)
            except (TypeError, ValueError):
                raise InputError(name, f"expected numbers or intervals, got {value!r}") from None
            bad = lo < 0 if name == "payload_mass" else lo <= 0
            if lo.size == 0 or not np.all(np.isfinite(lo) & np.isfinite(hi)) or np.any(bad):
                what = "finite masses >= 0" if name == "payload_mass" else "positive finite scale factors"
                raise InputError(name, f"expected {what}, got {value!r}")

    @property
    def is_point(self) -> bool:
        """True when no quantity is an interval of positive width (one true plant)."""
        return all(np.array_equal(*_ends(getattr(self, name))) for name in _PER_JOINT + _SCALAR)

    def ranges(self, n: int) -> dict:
        """``{name: (lower, upper)}``: per-joint arrays (n,) for the scales of K and B, one-element arrays for
        the link mass scale and the payload."""
        out = {}
        for name in _PER_JOINT + _SCALAR:
            lo, hi = _ends(getattr(self, name))
            size = n if name in _PER_JOINT else 1
            if lo.size not in (1, size):
                raise InputError(name, f"expected 1 or {size} numbers or intervals, got {lo.size}")
            out[name] = (np.broadcast_to(lo, (size,)).copy(), np.broadcast_to(hi, (size,)).copy())
        return out

    def at(self, values: dict) -> "PlantError":
        """The point plant error with ``values`` (name → number or per-joint array)."""
        return PlantError(**{name: (np.asarray(v, float).tolist() if name in _PER_JOINT else float(np.ravel(v)[0]))
                             for name, v in values.items()})

    def centre(self, n: int) -> "PlantError":
        """The plant at the centre of every interval (a number stays that number)."""
        return self.at({name: 0.5 * (lo + hi) for name, (lo, hi) in self.ranges(n).items()})

    def scaled(self, factor: float, n: int) -> "PlantError":
        """Every interval scaled by ``factor`` about the model's value (1, or 0 kg), clipped into it, so that the
        sets are nested and ``factor = 1`` is this set: ``ref + factor·([lo, hi] − ref)``."""
        out = {}
        for name, (lo, hi) in self.ranges(n).items():
            ref = np.clip(_NOMINAL[name], lo, hi)
            a, b = ref + factor * (lo - ref), ref + factor * (hi - ref)
            out[name] = [Interval(x, y) if x < y else float(x) for x, y in zip(a, b)]
            if name in _SCALAR or not isinstance(getattr(self, name), (list, tuple, np.ndarray)):
                out[name] = out[name][0]            # one value for all joints stays one value
        return PlantError(**out)

    def describe(self) -> str:
        """The set in words: ``stiffness × [0.8, 1.2], motor inertia × 1, …``."""
        labels = {"stiffness_scale": "stiffness ×", "motor_inertia_scale": "motor inertia ×",
                  "link_mass_scale": "link masses ×", "payload_mass": "payload (kg)"}
        parts = []
        for name in _PER_JOINT + _SCALAR:
            lo, hi = _ends(getattr(self, name))
            if name == "payload_mass" and not np.any(hi):
                continue
            vals = [f"[{a:g}, {b:g}]" if a < b else f"{a:g}" for a, b in zip(lo, hi)]
            parts.append(f"{labels[name]} {vals[0] if len(vals) == 1 else '(' + ', '.join(vals) + ')'}")
        text = ", ".join(parts)
        if any(isinstance(getattr(self, name), Interval) for name in _PER_JOINT):
            text += " (an interval given for all joints: each joint's value anywhere in it, independently)"
        return text

    def to_dict(self) -> dict:
        conv = lambda v: ({"interval": [v.lo, v.hi]} if isinstance(v, Interval)  # noqa: E731
                          else [conv(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(v))
        return {name: conv(getattr(self, name)) for name in _PER_JOINT + _SCALAR}

    def plant(self, model: "FlexiblePlant") -> "FlexiblePlant":
        """The true plant: :func:`flexcert.sim.true_plant` of the model with these scales (a point error only)."""
        if not self.is_point:
            raise InputError("plant", "an interval of plants has no single true plant: take its centre() or vertices")
        v = self.ranges(model.n)
        return true_plant(model, v["stiffness_scale"][0], v["motor_inertia_scale"][0], float(v["link_mass_scale"][0][0]),
                          payload_mass=float(v["payload_mass"][0][0]))
