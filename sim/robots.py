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
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from .dynamics import PinocchioDynamics, PlanarChainDynamics, SingleJointDynamics
from .errors import InputError
from .plant import DynamicsTerms, FlexiblePlant, RobotModel, _positive_vector
from .task import ExtendedPoseTask, JointTask, PlanarPoseTask, PositionTask, ZyxPoseTask, euler_zyx_rate_matrix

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
    "JointLimits",
    "euler_zyx_rate_matrix",
]

STANDARD_GRAVITY = 9.81
#: the position range given to a continuous joint (rad): no limit in practice
CONTINUOUS_RANGE = 1e4
#: relative tolerance of the URDF inertia checks (rounding of published values), times the sum of the moments
TRIANGLE_TOLERANCE = 1e-6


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
        try:
            mgl = float(gravity_moment)
        except (TypeError, ValueError):
            raise InputError("gravity_moment", f"expected a finite number >= 0, got {gravity_moment!r:.40}") from None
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
    """Path of a URDF shipped with flexcert (``"ur5"``, ``"panda"``)."""
    ref = resources.files("flexcert.sim") / "data" / f"{name}.urdf"
    if not ref.is_file():
        raise InputError("urdf", f"no built-in URDF named {name!r} (available: ur5, panda)")
    return Path(str(ref))


@dataclass(frozen=True)
class JointLimits:
    """The ``<limit>`` of each arm joint of a URDF, in the order of q (DESIGN §16).

    ``±inf`` where the URDF states no limit: a continuous joint has no position range; a ``<limit>``
    with ``lower = upper = 0`` (the URDF default) states none (any other ``lower ≥ upper`` is refused);
    ``velocity`` or ``effort`` ≤ 0 or absent states none.

    Attributes
    ----------
    names : list of str
    lower, upper : ndarray
        Position range (rad, or m for a prismatic joint).
    velocity : ndarray
        Largest |q̇| (rad/s).
    effort : ndarray
        Largest joint torque (N m). The plant's motor torque τ_m of (2) is reflected to the link side
        through the gear (θ in link units), so ``|τ_m| ≤ effort`` is the actuator's limit.
    """

    names: list
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def box_violation(self, q_min, q_max) -> tuple[str, str] | None:
        """The first joint whose position range does not hold the box ``[q_min, q_max]``: (sentence, the
        corner that lies outside, ``"q_min"`` or ``"q_max"``), or None."""
        for i, name in enumerate(self.names):
            if q_min[i] < self.lower[i]:
                return (f"joint {name!r} (q{i + 1}): {q_min[i]:.10g} is below its URDF lower limit "
                        f"{self.lower[i]:.10g}", "q_min")
            if q_max[i] > self.upper[i]:
                return (f"joint {name!r} (q{i + 1}): {q_max[i]:.10g} is above its URDF upper limit "
                        f"{self.upper[i]:.10g}", "q_max")
        return None


def _joint_limits(element, path: Path) -> tuple[float, float, float, float]:
    """(lower, upper, velocity, effort) of one URDF joint element, ±inf where none is stated (:class:`JointLimits`)."""
    name, limit = element.get("name"), element.find("limit")

    def get(key: str) -> float:
        text = "0" if limit is None else limit.get(key, "0")
        try:
            return float(text)
        except ValueError:
            raise InputError("urdf", f"{path.name}: joint {name!r} <limit> {key}={text!r} is not one number") from None

    lower, upper = get("lower"), get("upper")
    if element.get("type") == "continuous" or lower == upper == 0.0:      # none stated (0/0 is the URDF default)
        lower, upper = -math.inf, math.inf
    elif not lower < upper:
        raise InputError("urdf", f"{path.name}: joint {name!r} <limit> lower={lower:.10g} ≥ upper={upper:.10g}: an "
                                 "empty range (lock the joint with [robot] locked_joints if it does not move)")
    velocity, effort = get("velocity"), get("effort")
    return lower, upper, velocity if velocity > 0 else math.inf, effort if effort > 0 else math.inf


#: the URDF joint types a value can lock (one coordinate each)
_LOCKABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfModel:
    """A parsed URDF: the Pinocchio model (locked joints removed) and its file (see :func:`load_urdf`)."""

    model: object
    path: Path
    locked: dict = None
    limits: JointLimits | None = None

    @property
    def n(self) -> int:
        return int(self.model.nv)

    @property
    def joint_names(self) -> list:
        """The arm's joints, in the order of q."""
        return list(self.model.names)[1:]


def load_urdf(urdf, locked_joints: dict | None = None) -> UrdfModel:
    """Parse a URDF file (or ``"builtin:NAME"``) with Pinocchio, once (DESIGN §16).

    Continuous joints become revolute joints without position limits (q is their angle; Pinocchio would
    give them the pair (cos q, sin q)). Joints named in ``locked_joints`` are held at their value
    (Pinocchio's reduced model: a gripper's fingers, a tool changer); a ``<mimic>`` joint must be locked.

    Raises
    ------
    InputError
        ``urdf``: the file is missing, does not parse, holds a number that describes no rigid body, or is not a
        serial chain of 1-DoF joints (the joints are named); ``locked_joints``: a name that is no joint, or a
        mimic joint left free.
    """
    import xml.etree.ElementTree as ET

    import pinocchio as pin

    path = builtin_urdf(str(urdf).split(":", 1)[1]) if str(urdf).startswith("builtin:") else Path(urdf)
    if not path.is_file():
        raise InputError("urdf", f"is a folder, expected a URDF file: {path}" if path.is_dir() else
                         f"file not found: {path}")
    root = _parse_urdf_xml(path)
    _validate_urdf(path, root)
    locked = dict(locked_joints or {})
    joints = {j.get("name"): j for j in root.findall("joint")}      # not the <transmission>s' joint names
    unknown = [name for name in locked if name not in joints or joints[name].get("type") == "fixed"]
    if unknown:
        movable = [n for n, j in joints.items() if j.get("type") != "fixed"]
        raise InputError("locked_joints", f"no movable joint {unknown[0]!r} in {path.name} (joints: "
                                          f"{', '.join(movable)})")
    limits = {name: _joint_limits(j, path) for name, j in joints.items() if j.get("type") != "fixed"}
    for name, value in locked.items():
        if joints[name].get("type") not in _LOCKABLE:
            raise InputError(f"locked_joints.{name}", f"a {joints[name].get('type')} joint has more than one "
                                                      "coordinate: only revolute, continuous and prismatic joints "
                                                      "can be locked at a value")
        lower, upper = limits[name][:2]
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            raise InputError(f"locked_joints.{name}", f"expected a finite number, got {value!r}")
        if not lower <= value <= upper:
            raise InputError(f"locked_joints.{name}", f"{value:.10g} is outside the joint's URDF range "
                                                      f"[{lower:.10g}, {upper:.10g}]")
    _check_mimic_locked(joints, locked, path)
    aliases = _rename_locked(root, locked)
    for j in joints.values():                        # a continuous joint is a revolute joint without limits
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            limit = j.find("limit")
            if limit is None:
                limit = ET.SubElement(j, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", f"{-CONTINUOUS_RANGE:g}")
            limit.set("upper", f"{CONTINUOUS_RANGE:g}")
    try:
        with _captured_stderr() as warnings:
            model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError on bad XML
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError("urdf", f"cannot parse {path.name}: {first}") from None
    if warnings.text.strip():
        raise InputError("urdf", f"{path.name}: the URDF parser warned: {warnings.text.strip().splitlines()[0]}")
    if locked:
        q_ref = pin.neutral(model)
        for name, value in locked.items():
            q_ref[model.joints[model.getJointId(aliases[name])].idx_q] = float(value)
        model = pin.buildReducedModel(model, [model.getJointId(aliases[name]) for name in locked], q_ref)
    bad = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nq != 1 or model.joints[j].nv != 1]
    if bad or model.nv == 0:
        raise InputError("urdf", f"{path.name}: expected a serial chain of 1-DoF revolute or prismatic joints"
                                 + (f"; not 1-DoF: {', '.join(bad)}" if bad else "; it has no movable joint"))
    names = list(model.names)[1:]
    table = np.array([limits[name] for name in names], dtype=float).reshape(-1, 4)
    return UrdfModel(model, path, locked, JointLimits(names, *table.T.copy()))


def _rename_locked(root, locked: dict) -> dict:
    """Give each locked joint a name no link or joint has (Pinocchio's reduction looks the joints up among the
    frames, where a link of the same name, or Pinocchio's own ``universe``, is ambiguous); the ``<mimic>``
    references follow. Returns {URDF name: name in the model}. The locked joints leave the model, so the names
    are never seen."""
    taken = {e.get("name") for e in root.iter() if e.get("name")}
    aliases = {}
    for k, name in enumerate(locked):
        alias = f"flexcert_locked_{k}"
        while alias in taken:
            alias += "_"
        aliases[name] = alias
    for j in root.findall("joint"):
        if j.get("name") in aliases:
            j.set("name", aliases[j.get("name")])
        mimic = j.find("mimic")
        if mimic is not None and mimic.get("joint") in aliases:
            mimic.set("joint", aliases[mimic.get("joint")])
    return aliases


def _check_mimic_locked(joints: dict, locked: dict, path: Path) -> None:
    """A movable ``<mimic>`` joint follows another (q_f = multiplier·q_l + offset), which the reduced model
    cannot express: both must be locked, at values that obey the relation. (A fixed joint follows nothing: its
    ``<mimic>`` is ignored, as TALOS' gripper has it.)"""
    for name, j in joints.items():
        mimic = j.find("mimic")
        if mimic is None or j.get("type") == "fixed":
            continue
        leader = mimic.get("joint")
        if leader not in joints or joints[leader].get("type") == "fixed":
            raise InputError("urdf", f"{path.name}: joint {name!r} mimics {leader!r}, which is no movable joint of "
                                     "the file")
        if name not in locked or leader not in locked:
            raise InputError("locked_joints", f"{path.name}: {name} mimics {leader}; lock both ([robot] "
                                              f"locked_joints = {{ {leader} = 0.0, {name} = 0.0 }})")
        try:
            multiplier, offset = float(mimic.get("multiplier", "1")), float(mimic.get("offset", "0"))
        except ValueError:
            raise InputError("urdf", f"{path.name}: joint {name!r} <mimic> multiplier/offset is not a number") \
                from None
        expected = multiplier * float(locked[leader]) + offset
        if abs(float(locked[name]) - expected) > 1e-9 * max(1.0, abs(expected)):
            raise InputError(f"locked_joints.{name}", f"{locked[name]!r}, but it mimics {leader}: "
                                                      f"{multiplier:g}·{locked[leader]!r} + {offset:g} = {expected:g}")


class _Captured:
    text = ""


@contextmanager
def _captured_stderr():
    """Collect what C++ code (the URDF parser) writes to file descriptor 2 while the block runs."""
    import os
    import sys
    import tempfile

    out = _Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.text = tmp.read().decode("utf-8", "replace")


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _numbers(element, attribute: str, where: str, path: Path) -> list[float]:
    try:
        values = [float(x) for x in element.get(attribute, "0").split()]
    except ValueError:
        raise InputError("urdf", f"{path.name}: {where}: {attribute}={element.get(attribute)!r} is not a "
                                 "number") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError("urdf", f"{path.name}: {where}: {attribute}={element.get(attribute)!r} is not finite")
    return values


def _parse_urdf_xml(path: Path):
    """The URDF's XML tree (parsed once: validated, then edited for Pinocchio)."""
    import xml.etree.ElementTree as ET

    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError("urdf", f"cannot parse {path.name}: {exc}") from None


def _validate_urdf(path: Path, root) -> None:
    """Refuse a URDF whose numbers cannot describe a rigid body (DESIGN §15).

    Every ``origin``/``axis``/``limit``/``mass``/``inertia`` number must be finite. On each link
    moved by a non-fixed joint, the mass must be > 0 with a positive semidefinite inertia whose
    principal moments satisfy the triangle inequality ``I₁ ≤ I₂ + I₃`` (both up to
    :data:`TRIANGLE_TOLERANCE` times the sum of the moments), or the link is a massless frame (mass 0
    and inertia 0). Semidefinite, not definite: shipped arms (TIAGo, SO-101, TALOS) model tool links as
    point masses, a rigid body's limit that keeps M(q) ≻ 0. A link no joint moves (the root and
    what is welded to it) is not part of the dynamics and only needs finite numbers.

    Raises
    ------
    InputError
        ``urdf``: a number of a link or joint is invalid (named).
    """
    for joint in root.iter("joint"):
        for tag in ("origin", "axis", "limit"):
            for el in joint.findall(tag):
                for attribute in el.attrib:
                    if attribute in ("xyz", "rpy", "lower", "upper", "effort", "velocity"):
                        _numbers(el, attribute, f"joint {joint.get('name')!r} <{tag}>", path)
    moved = _moved_links(root)
    for link in root.iter("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link {name!r}"
        for el in inertial.findall("origin"):
            for attribute in ("xyz", "rpy"):
                _numbers(el, attribute, where + " <inertial><origin>", path)
        mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
        mass = _numbers(mass_el, "value", where + " <mass>", path)[0] if mass_el is not None else 0.0
        I = [(_numbers(inertia_el, k, where + " <inertia>", path) or [0.0])[0] if inertia_el is not None else 0.0
             for k in _INERTIA_KEYS]
        if name not in moved:
            continue
        _check_rigid_body(mass, np.array([[I[0], I[1], I[2]], [I[1], I[3], I[4]], [I[2], I[4], I[5]]]), where, path)


def _moved_links(root) -> set:
    """Names of the links below a non-fixed joint."""
    children: dict = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children.setdefault(parent.get("link"), []).append((child.get("link"), joint.get("type") != "fixed"))
    moved, stack = set(), [(link.get("name"), False) for link in root.iter("link")]
    while stack:
        name, below = stack.pop()
        for child, moving in children.get(name, []):
            if (below or moving) and child not in moved:
                moved.add(child)
                stack.append((child, True))
    return moved


def _check_rigid_body(mass: float, I: np.ndarray, where: str, path: Path) -> None:
    if mass == 0.0 and not np.any(I):
        return                                          # a massless frame
    if not mass > 0.0:
        raise InputError("urdf", f"{path.name}: {where}: mass {mass:g} must be > 0 (or 0 with a zero inertia)")
    moments = np.linalg.eigvalsh(I)
    text = ", ".join(f"{m:.6g}" for m in moments)
    tol = TRIANGLE_TOLERANCE * float(np.sum(np.abs(moments))) + 1e-15
    if moments[0] < -tol:
        raise InputError("urdf", f"{path.name}: {where}: the inertia is not positive semidefinite (principal moments "
                                 f"{text})")
    if moments[2] > moments[0] + moments[1] + tol:
        raise InputError("urdf", f"{path.name}: {where}: the principal moments {text} violate the triangle "
                                 "inequality I₁ ≤ I₂ + I₃ (no rigid body has them)")


def _task_frame(model, tip: str, path: Path) -> int:
    """The frame named ``tip``; where a joint and a link share the name (Unitree's Z1 ``gripperStator``), the link's."""
    import pinocchio as pin

    ids = [i for i, f in enumerate(model.frames) if f.name == tip]
    if len(ids) > 1:
        ids = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    if len(ids) != 1:
        raise InputError("tip", f"{path.name}: {len(ids)} frames named {tip!r} (none of them a single link)")
    return ids[0]


class UrdfRobot(FlexiblePlant):
    """A serial URDF robot through Pinocchio.

    The Cartesian task at frame ``tip`` is position plus ZYX Euler angles
    (``x = (p, α, β, γ)``, ``R = Rz(α) Ry(β) Rx(γ)``) with the analytic
    Jacobian ``J_a = diag(I, T⁻¹) J`` (``J`` in LOCAL_WORLD_ALIGNED) for six
    joints, the tip position alone for three joints, and for seven joints the
    extended task ``(p, α, β, γ, q_k)`` of :class:`~flexcert.sim.task.ExtendedPoseTask`
    with ``k = extra_joint``.

    Parameters
    ----------
    urdf : str, Path or UrdfModel
        URDF file, ``"builtin:ur5"``, or a model parsed by :func:`load_urdf`.
    tip : str
        Name of the task frame (Cartesian task only).
    stiffness, motor_inertia : sequence of float
    task : {"joint", "cartesian"}
    extra_joint : int, optional
        Seven joints, Cartesian task: the joint number (1-based) whose angle is the seventh task
        coordinate (required there, refused elsewhere).
    """

    def __init__(self, urdf, stiffness, motor_inertia, task: str = "joint", tip: str | None = None,
                 extra_joint: int | None = None):
        loaded = urdf if isinstance(urdf, UrdfModel) else load_urdf(urdf)
        model, path = loaded.model, loaded.path
        frame = None
        if task == "cartesian":
            if not tip:
                raise InputError("tip", "a Cartesian task needs the name of the tip frame")
            if not model.existFrame(tip):
                names = ", ".join(f.name for f in model.frames if f.name != "universe")
                raise InputError("tip", f"frame {tip!r} not in the URDF (frames: {names})")
            prismatic = [model.names[j] for j in range(1, model.njoints)
                         if model.joints[j].shortname().startswith("JointModelP")]
            if prismatic:
                raise InputError("locked_joints", f"{path.name}: the Cartesian task needs revolute joints; "
                                                  f"{', '.join(prismatic)} {'is' if len(prismatic) == 1 else 'are'} "
                                                  "prismatic: lock "
                                                  f"{'it' if len(prismatic) == 1 else 'them'} ([robot] locked_joints "
                                                  f"= {{ {', '.join(f'{p} = 0.0' for p in prismatic)} }})")
            if model.nv not in (3, 6, 7):
                raise InputError("task", f"a Cartesian task needs 3, 6 or 7 joints (m = n), the URDF has {model.nv}")
            if model.nv == 7 and extra_joint is None:
                raise InputError("extra_joint", "a Cartesian task on 7 joints needs the joint whose angle is the "
                                                "seventh task coordinate (1..7)")
            frame = _task_frame(model, tip, path)
        if extra_joint is not None and not (task == "cartesian" and model.nv == 7):
            raise InputError("extra_joint", "only for a Cartesian task on a 7-joint arm")
        cartesian = {6: ZyxPoseTask, 7: lambda: ExtendedPoseTask(extra_joint, 7)}.get(model.nv, lambda: PositionTask(3))
        dynamics = PinocchioDynamics(model, frame, name=f"urdf:{path.name}")
        super().__init__(dynamics, _task_for(task, model.nv, cartesian), stiffness, motor_inertia, _freeze=False)
        self.model, self.data, self.urdf_path, self.tip = model, dynamics.data, path, tip
        self.joint_limits = loaded.limits
        self._frozen = True

    def describe(self):
        d = super().describe()
        d.update(urdf=str(self.urdf_path.name), tip=self.tip)
        extra = getattr(self.task_map, "extra_joint", None)           # the 7-joint pose task's redundancy joint
        if extra is not None:
            d["extra_joint"] = extra
        return d
