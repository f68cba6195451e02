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

from .errors import InputError

__all__ = [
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
    """Everything the impedance law (21) needs at one state.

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


class RobotModel:
    """Base class of the flexible-joint robot models.

    Subclasses implement the rigid-body terms and, for a Cartesian task,
    the task kinematics; the joint-space task (``x = q``) is handled here.

    Parameters
    ----------
    n : int
        Number of joints.
    stiffness : sequence of float
        Joint stiffnesses, the diagonal of K in (3), N m/rad.
    motor_inertia : sequence of float
        Motor inertias, the diagonal of B in (2), kg m².
    task : {"joint", "cartesian"}
        Task coordinates of the impedance law.
    """

    name = "robot"
    #: indices of task coordinates that are angles (wrapped in the task error)
    angular: tuple[int, ...] = ()

    def __init__(self, n: int, stiffness, motor_inertia, task: str = "joint"):
        self.n = int(n)
        self.K = _positive_vector(stiffness, self.n, "stiffness")
        self.B = _positive_vector(motor_inertia, self.n, "motor_inertia")
        if task not in ("joint", "cartesian"):
            raise InputError("task", f"expected 'joint' or 'cartesian', got {task!r}")
        self.task = task
        if task == "joint":
            self.angular = tuple(range(self.n))

    # -- rigid-body terms of (1) -------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def gravity(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Link acceleration ``q̈ = M⁻¹(τ − C q̇ − g)`` from (1); ``tau`` includes τ_ext."""
        rhs = tau - self.coriolis_matrix(q, v) @ v - self.gravity(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    # -- task kinematics (14)-(15) ---------------------------------------------
    def _cartesian_kinematics(self, q, v, need_dot):  # pragma: no cover - abstract
        raise NotImplementedError

    def kinematics(self, q: np.ndarray, v: np.ndarray | None = None, need_dot: bool = False):
        """Return ``(x, J, J̇)`` at ``q`` (``J̇`` only when ``need_dot``)."""
        if self.task == "joint":
            return np.array(q, dtype=float), np.eye(self.n), (np.zeros((self.n, self.n)) if need_dot else None)
        return self._cartesian_kinematics(q, v, need_dot)

    def dynamics_terms_batch(self, qs: np.ndarray, vs: np.ndarray, full: bool = True) -> DynamicsTerms:
        """:meth:`dynamics_terms` at many states, stacked along a leading axis."""
        terms = [self.dynamics_terms(q, v, full) for q, v in zip(qs, vs)]
        stack = lambda name: None if getattr(terms[0], name) is None else np.array([getattr(t, name) for t in terms])  # noqa: E731
        return DynamicsTerms(stack("M"), stack("C"), stack("g"), stack("x"), stack("J"), stack("Jdot"))

    def forward_dynamics_rate(self, q, v, tau, qddot, tau_rate):
        """Exact ``q⃛ = d/dt q̈`` given ``τ̇`` (including τ̇_ext), or None when the model has no analytic form."""
        return None

    def kinematics_batch(self, qs: np.ndarray):
        """``(x, J)`` for many configurations at once: arrays (N, m) and (N, m, n)."""
        kin = [self.kinematics(q) for q in qs]
        return np.array([k[0] for k in kin]), np.array([k[1] for k in kin])

    def mass_matrix_batch(self, qs: np.ndarray) -> np.ndarray:
        """``M(q)`` for many configurations: array (N, n, n)."""
        return np.array([self.mass_matrix(q) for q in qs])

    def task_position(self, q: np.ndarray) -> np.ndarray:
        """Task coordinates ``x = f(q)``."""
        return self.kinematics(q)[0]

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian ``J(q) = ∂f/∂q`` (14)."""
        return self.kinematics(q)[1]

    def task_jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J̇(q, q̇)`` of (15)."""
        return self.kinematics(q, v, need_dot=True)[2]

    @property
    def task_dim(self) -> int:
        return self.n

    def task_error(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``e_x = x − x_d`` (20), with angular coordinates wrapped to (−π, π]."""
        e = np.asarray(x, dtype=float) - np.asarray(xd, dtype=float)
        if self.angular and self.task == "cartesian":
            idx = list(self.angular)
            e[..., idx] = np.remainder(e[..., idx] + math.pi, 2 * math.pi) - math.pi
        return e

    def dynamics_terms(self, q: np.ndarray, v: np.ndarray, full: bool = True) -> DynamicsTerms:
        """All terms of the impedance law at one state.

        With ``full=False`` only ``g``, ``x`` and ``J`` are computed (enough for
        a constant target).
        """
        x, J, Jdot = self.kinematics(q, v, need_dot=full)
        if not full:
            return DynamicsTerms(None, None, self.gravity(q), x, J, None)
        return DynamicsTerms(self.mass_matrix(q), self.coriolis_matrix(q, v), self.gravity(q), x, J, Jdot)

    def task_inertia(self, q: np.ndarray) -> np.ndarray:
        """``Λ = J⁻ᵀ M J⁻¹`` of (18)."""
        J = self.task_jacobian(q)
        Jinv = np.linalg.inv(J)
        return Jinv.T @ self.mass_matrix(q) @ Jinv

    def task_coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``μ = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹`` of (18)."""
        _, J, Jdot = self.kinematics(q, v, need_dot=True)
        Jinv = np.linalg.inv(J)
        M = self.mass_matrix(q)
        return Jinv.T @ (self.coriolis_matrix(q, v) - M @ Jinv @ Jdot) @ Jinv

    def describe(self) -> dict:
        """Plain description for reports and certificates."""
        return {"model": self.name, "n": self.n, "task": self.task,
                "stiffness": self.K.tolist(), "motor_inertia": self.B.tolist()}


class SingleJoint(RobotModel):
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

    name = "single-joint"

    def __init__(self, link_inertia: float, gravity_moment: float, stiffness, motor_inertia, task: str = "joint"):
        if task != "joint":
            raise InputError("task", "single-joint supports only 'joint'")
        super().__init__(1, np.atleast_1d(stiffness), np.atleast_1d(motor_inertia), task)
        self.m = float(_positive_vector([link_inertia], 1, "link_inertia")[0])
        mgl = float(gravity_moment)
        if not math.isfinite(mgl) or mgl < 0:
            raise InputError("gravity_moment", "expected a finite number >= 0")
        self.mgl = mgl
        self._M = np.array([[self.m]])

    def mass_matrix(self, q):
        return self._M

    def coriolis_matrix(self, q, v):
        return np.zeros((1, 1))

    def gravity(self, q):
        return np.array([self.mgl * math.sin(q[0])])

    def forward_dynamics(self, q, v, tau):
        return np.array([(tau[0] - self.mgl * math.sin(q[0])) / self.m])

    def describe(self):
        d = super().describe()
        d.update(link_inertia=self.m, gravity_moment=self.mgl)
        return d


class PlanarChain(RobotModel):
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
        super().__init__(n, stiffness, motor_inertia, task)
        self.lengths = _positive_vector(lengths, n, "lengths")
        self.masses = _positive_vector(masses, n, "masses")
        if not math.isfinite(gravity) or gravity < 0:
            raise InputError("gravity", "expected a finite number >= 0")
        self.g0 = float(gravity)
        self.name = f"planar-{n}r"
        if task == "cartesian" and n == 3:
            self.angular = (2,)
        elif task == "cartesian":
            self.angular = ()
        idx = np.arange(n)
        # mask[i, k, j] = 1 if k <= j <= i : link j contributes to column k of mass i's Jacobian
        self._mask = ((idx[None, :, None] <= idx[None, None, :]) & (idx[None, None, :] <= idx[:, None, None])).astype(float)
        # after[r, j] = 1 if r <= j : angle phi_j depends on q_r
        self._after = (idx[:, None] <= idx[None, :]).astype(float)

    def _point_jacobians(self, q):
        phi = np.cumsum(q)
        c, s = np.cos(phi), np.sin(phi)
        U = self.lengths[:, None] * np.stack([-s, c], axis=1)          # (n, 2) d p / d phi_j
        W = self.lengths[:, None] * np.stack([-c, -s], axis=1)         # (n, 2) d U / d phi_j
        Jp = np.einsum("ikj,jd->idk", self._mask, U)                   # (n, 2, n)
        return phi, c, s, Jp, W

    def _point_jacobian_derivatives(self, W):
        # dJp[i, d, k, r] = d Jp[i, d, k] / d q_r = sum_j mask[i,k,j] after[r,j] W[j,d]
        return np.einsum("ikj,rj,jd->idkr", self._mask, self._after, W)

    def mass_matrix(self, q):
        _, _, _, Jp, _ = self._point_jacobians(np.asarray(q, dtype=float))
        return np.einsum("i,idk,idl->kl", self.masses, Jp, Jp)

    def coriolis_matrix(self, q, v):
        _, _, _, Jp, W = self._point_jacobians(np.asarray(q, dtype=float))
        dJp = self._point_jacobian_derivatives(W)
        dM = np.einsum("i,idkr,idl->klr", self.masses, dJp, Jp)
        dM = dM + dM.transpose(1, 0, 2)                                  # dM[k, l, r] = d M_kl / d q_r
        # Christoffel symbols of the first kind: C_kl = sum_r 1/2 (dM_kl/dq_r + dM_kr/dq_l - dM_lr/dq_k) v_r
        gam = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 0, 1))       # [k,l,r]: dM[k,l,r] + dM[k,r,l] - dM[l,r,k]
        return np.einsum("klr,r->kl", gam, v)

    def gravity(self, q):
        _, _, _, Jp, _ = self._point_jacobians(np.asarray(q, dtype=float))
        return self.g0 * np.einsum("i,ik->k", self.masses, Jp[:, 1, :])

    def _cartesian_kinematics(self, q, v, need_dot):
        q = np.asarray(q, dtype=float)
        phi, c, s, Jp, W = self._point_jacobians(q)
        p = np.array([np.sum(self.lengths * c), np.sum(self.lengths * s)])
        J = Jp[-1]
        Jdot = None
        if need_dot:
            dJp = self._point_jacobian_derivatives(W)[-1]              # (2, n, n)
            Jdot = dJp @ v
        if self.n == 3:
            x = np.array([p[0], p[1], phi[-1]])
            J = np.vstack([J, np.ones(3)])
            if need_dot:
                Jdot = np.vstack([Jdot, np.zeros(3)])
            return x, J, Jdot
        return p, J, Jdot

    def dynamics_terms(self, q, v, full=True):
        q = np.asarray(q, dtype=float)
        phi, c, s, Jp, W = self._point_jacobians(q)
        g = self.g0 * np.einsum("i,ik->k", self.masses, Jp[:, 1, :])
        x, J, Jdot = self.kinematics(q, v, need_dot=full)
        if not full:
            return DynamicsTerms(None, None, g, x, J, None)
        M = np.einsum("i,idk,idl->kl", self.masses, Jp, Jp)
        return DynamicsTerms(M, self.coriolis_matrix(q, v), g, x, J, Jdot)

    def describe(self):
        d = super().describe()
        d.update(lengths=self.lengths.tolist(), masses=self.masses.tolist(), gravity=self.g0)
        return d


def planar_2r(lengths=(0.5, 0.4), masses=(3.0, 2.0), stiffness=(8000.0, 5000.0),
              motor_inertia=(0.4, 0.3), task="joint", gravity=STANDARD_GRAVITY) -> PlanarChain:
    """A planar two-link arm (defaults: an illustrative light-weight-arm-like 2R)."""
    return PlanarChain(lengths, masses, stiffness, motor_inertia, task, gravity)


def planar_3r(lengths=(0.5, 0.4, 0.15), masses=(3.0, 2.0, 1.0), stiffness=(8000.0, 5000.0, 3000.0),
              motor_inertia=(0.4, 0.3, 0.2), task="joint", gravity=STANDARD_GRAVITY) -> PlanarChain:
    """A planar three-link arm (task: position and orientation of the last link)."""
    return PlanarChain(lengths, masses, stiffness, motor_inertia, task, gravity)


def euler_zyx_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """``T(α, β)`` with ``ω = T [α̇, β̇, γ̇]`` for ``R = Rz(α) Ry(β) Rx(γ)``.

    Singular where ``cos β = 0`` (the Euler-angle singularity).
    """
    a, b = angles[0], angles[1]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[0.0, -sa, ca * cb], [0.0, ca, sa * cb], [1.0, 0.0, -sb]])


def _euler_zyx_rate_matrix_inverse(angles):
    """Closed-form ``T⁻¹`` (valid for ``cos β ≠ 0``)."""
    a, b = angles[0], angles[1]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[ca * sb / cb, sa * sb / cb, 1.0], [-sa, ca, 0.0], [ca / cb, sa / cb, 0.0]])


def _euler_zyx_rate_matrix_dot(angles, rates):
    a, b = angles[0], angles[1]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    dTa = np.array([[0.0, -ca, -sa * cb], [0.0, -sa, ca * cb], [0.0, 0.0, 0.0]])
    dTb = np.array([[0.0, 0.0, -ca * sb], [0.0, 0.0, -sa * sb], [0.0, 0.0, -cb]])
    return dTa * rates[0] + dTb * rates[1]


def _euler_zyx_batch(Rs: np.ndarray):
    """ZYX angles (α, β, γ) of rotation matrices (N, 3, 3), ``R = Rz(α)Ry(β)Rx(γ)``, and ``T⁻¹`` at each."""
    beta = -np.arcsin(np.clip(Rs[:, 2, 0], -1.0, 1.0))
    alpha = np.arctan2(Rs[:, 1, 0], Rs[:, 0, 0])
    gamma = np.arctan2(Rs[:, 2, 1], Rs[:, 2, 2])
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    Tinv = np.zeros((Rs.shape[0], 3, 3))
    Tinv[:, 0, 0], Tinv[:, 0, 1], Tinv[:, 0, 2] = ca * sb / cb, sa * sb / cb, 1.0
    Tinv[:, 1, 0], Tinv[:, 1, 1] = -sa, ca
    Tinv[:, 2, 0], Tinv[:, 2, 1] = ca / cb, sa / cb
    return np.stack([alpha, beta, gamma], axis=1), Tinv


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


class UrdfRobot(RobotModel):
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
        import pinocchio as pin

        self._pin = pin
        loaded = urdf if isinstance(urdf, UrdfModel) else load_urdf(urdf)
        model, path = loaded.model, loaded.path
        self.model = model
        self.data = model.createData()
        self._lower = np.tril_indices(model.nv, -1)
        self.urdf_path = path
        super().__init__(model.nv, stiffness, motor_inertia, task)
        self.name = f"urdf:{path.name}"
        self.tip = tip
        self._frame = None
        if task == "cartesian":
            if not tip:
                raise InputError("tip", "a Cartesian task needs the name of the tip frame")
            if not model.existFrame(tip):
                names = ", ".join(f.name for f in model.frames if f.name != "universe")
                raise InputError("tip", f"frame {tip!r} not in the URDF (frames: {names})")
            if self.n == 6:
                self.angular = (3, 4, 5)
            elif self.n == 3:
                self.angular = ()
            else:
                raise InputError("task", f"a Cartesian task needs 3 or 6 joints (m = n), the URDF has {self.n}")
            self._frame = model.getFrameId(tip)

    def mass_matrix(self, q):
        M = self._pin.crba(self.model, self.data, np.asarray(q, dtype=float)).copy()
        M[self._lower] = M.T[self._lower]  # crba fills the upper triangle
        return M

    def coriolis_matrix(self, q, v):
        return self._pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, dtype=float), np.asarray(v, dtype=float)).copy()

    def gravity(self, q):
        return self._pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()

    def forward_dynamics(self, q, v, tau):
        return self._pin.aba(self.model, self.data, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                             np.asarray(tau, dtype=float)).copy()

    def _cartesian_kinematics(self, q, v, need_dot):
        pin = self._pin
        q = np.asarray(q, dtype=float)
        if need_dot:  # also computes the joint Jacobians and the forward kinematics
            pin.computeJointJacobiansTimeVariation(self.model, self.data, q, np.asarray(v, dtype=float))
        else:
            pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self._frame)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        Jw = pin.getFrameJacobian(self.model, self.data, self._frame, frame)
        oMf = self.data.oMf[self._frame]
        p = oMf.translation.copy()
        Jwdot = pin.getFrameJacobianTimeVariation(self.model, self.data, self._frame, frame) if need_dot else None
        if self.n == 3:
            return p, Jw[:3].copy(), (Jwdot[:3].copy() if need_dot else None)
        angles = pin.rpy.matrixToRpy(oMf.rotation)[::-1].copy()        # (α, β, γ) for Rz Ry Rx
        Tinv = _euler_zyx_rate_matrix_inverse(angles)
        J = Jw.copy()
        J[3:] = Tinv @ Jw[3:]
        Jdot = None
        if need_dot:
            rates = J[3:] @ v
            Tdot = _euler_zyx_rate_matrix_dot(angles, rates)
            Jdot = Jwdot.copy()
            Jdot[3:] = Tinv @ (Jwdot[3:] - Tdot @ J[3:])
        return np.concatenate([p, angles]), J, Jdot

    def kinematics_batch(self, qs):
        """Vectorised over configurations: the Pinocchio calls in a loop, the Euler conversion in numpy."""
        if self.task == "joint":
            return super().kinematics_batch(qs)
        pin, model, data, fid = self._pin, self.model, self.data, self._frame
        N = qs.shape[0]
        Jw = np.empty((N, 6, self.n))
        Rs = np.empty((N, 3, 3))
        p = np.empty((N, 3))
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, q in enumerate(qs):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, fid)
            Jw[i] = pin.getFrameJacobian(model, data, fid, frame)
            oMf = data.oMf[fid]
            Rs[i] = oMf.rotation
            p[i] = oMf.translation
        if self.n == 3:
            return p, Jw[:, :3].copy()
        angles, Tinv = _euler_zyx_batch(Rs)
        J = Jw.copy()
        J[:, 3:] = Tinv @ Jw[:, 3:]
        return np.concatenate([p, angles], axis=1), J

    def forward_dynamics_rate(self, q, v, tau, qddot, tau_rate):
        """``q⃛ = ∂q̈/∂q q̇ + ∂q̈/∂q̇ q̈ + M⁻¹ τ̇`` from Pinocchio's analytic ABA derivatives."""
        pin = self._pin
        pin.computeABADerivatives(self.model, self.data, np.asarray(q, float), np.asarray(v, float), np.asarray(tau, float))
        return self.data.ddq_dq @ v + self.data.ddq_dv @ qddot + self.data.Minv @ tau_rate

    def dynamics_terms_batch(self, qs, vs, full=True):
        """Pinocchio at each state into preallocated arrays, then the Euler conversion vectorised."""
        if self.task == "joint":
            return super().dynamics_terms_batch(qs, vs, full)
        pin, model, data, fid = self._pin, self.model, self.data, self._frame
        P, n = qs.shape[0], self.n
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        Jw, Rs, p, g = np.empty((P, 6, n)), np.empty((P, 3, 3)), np.empty((P, 3)), np.empty((P, n))
        M = C = Jwd = None
        if full:
            M, C, Jwd = np.empty((P, n, n)), np.empty((P, n, n)), np.empty((P, 6, n))
        for i in range(P):
            q = qs[i]
            if full:
                pin.computeJointJacobiansTimeVariation(model, data, q, vs[i])
            else:
                pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, fid)
            Jw[i] = pin.getFrameJacobian(model, data, fid, frame)
            oMf = data.oMf[fid]
            Rs[i], p[i] = oMf.rotation, oMf.translation
            g[i] = pin.computeGeneralizedGravity(model, data, q)
            if full:
                Jwd[i] = pin.getFrameJacobianTimeVariation(model, data, fid, frame)
                M[i] = pin.crba(model, data, q)
                C[i] = pin.computeCoriolisMatrix(model, data, q, vs[i])
        if full:
            iu = np.triu_indices(n, 1)
            M[:, iu[1], iu[0]] = M[:, iu[0], iu[1]]
        if n == 3:
            return DynamicsTerms(M, C, g, p, Jw[:, :3].copy(), None if Jwd is None else Jwd[:, :3].copy())
        angles, Tinv = _euler_zyx_batch(Rs)
        ca, sa, cb, sb = np.cos(angles[:, 0]), np.sin(angles[:, 0]), np.cos(angles[:, 1]), np.sin(angles[:, 1])
        J = Jw.copy()
        J[:, 3:] = Tinv @ Jw[:, 3:]
        Jdot = None
        if full:
            rates = np.einsum("pij,pj->pi", J[:, 3:], vs)
            ra, rb = rates[:, 0], rates[:, 1]
            Tdot = np.zeros((P, 3, 3))   # ∂T/∂α α̇ + ∂T/∂β β̇, see _euler_zyx_rate_matrix_dot
            Tdot[:, 0, 1] = -ca * ra
            Tdot[:, 0, 2] = -sa * cb * ra - ca * sb * rb
            Tdot[:, 1, 1] = -sa * ra
            Tdot[:, 1, 2] = ca * cb * ra - sa * sb * rb
            Tdot[:, 2, 2] = -cb * rb
            Jdot = Jwd.copy()
            Jdot[:, 3:] = Tinv @ (Jwd[:, 3:] - Tdot @ J[:, 3:])
        return DynamicsTerms(M, C, g, np.concatenate([p, angles], axis=1), J, Jdot)

    def mass_matrix_batch(self, qs):
        M = np.empty((qs.shape[0], self.n, self.n))
        for i, q in enumerate(qs):
            M[i] = self._pin.crba(self.model, self.data, q)
        iu = np.triu_indices(self.n, 1)
        M[:, iu[1], iu[0]] = M[:, iu[0], iu[1]]
        return M

    def dynamics_terms(self, q, v, full=True):
        x, J, Jdot = self.kinematics(q, v, need_dot=full)
        g = self.gravity(q)
        if not full:
            return DynamicsTerms(None, None, g, x, J, None)
        return DynamicsTerms(self.mass_matrix(q), self.coriolis_matrix(q, v), g, x, J, Jdot)

    def describe(self):
        d = super().describe()
        d.update(urdf=str(self.urdf_path.name), tip=self.tip)
        return d
