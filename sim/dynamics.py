"""Rigid-body dynamics backends of the link side (1): the :class:`Dynamics` protocol.

A backend gives, for the link side ``M(q)q̈ + C(q, q̇)q̇ + g(q) = τ``, the terms
``M``, ``C``, ``g`` (one configuration, or batched over a leading axis), the
forward dynamics (ABA), its time derivative when it has an exact one, the
gravity Jacobian ``∂g/∂q``, and the forward kinematics of the task frame that a
:class:`~flexcert.sim.task.Task` turns into task coordinates. What a backend
cannot do it says (``None``), so nothing is sniffed from the robot's type.

Implementations: :class:`SingleJointDynamics` and :class:`PlanarChainDynamics`
(analytic, vectorised), :class:`PinocchioDynamics` (any serial URDF).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .chain import SerialChain
from .expressions import energy_inverse_dynamics, numbers_key, pinocchio_frame, revolute_axes, rnea_inverse_dynamics

__all__ = ["Dynamics", "FrameKinematics", "SingleJointDynamics", "PlanarChainDynamics", "PinocchioDynamics",
           "ScaledDynamics"]


@dataclass(frozen=True)
class FrameKinematics:
    """Forward kinematics of the task frame at a batch of configurations (leading axis N).

    Attributes
    ----------
    position : ndarray (N, d)
        Frame origin (d = 2 for a planar chain, 3 in space).
    jacobian : ndarray (N, r, n)
        Linear rows (d) then angular rows (1 planar, 3 in space), world-aligned.
    jacobian_dot : ndarray (N, r, n) or None
        Its time derivative along q̇.
    rotation : ndarray (N, 3, 3) or None
        Frame orientation in space.
    angle : ndarray (N,) or None
        Frame angle of a planar chain.
    """

    position: np.ndarray
    jacobian: np.ndarray
    jacobian_dot: np.ndarray | None = None
    rotation: np.ndarray | None = None
    angle: np.ndarray | None = None


@runtime_checkable
class Dynamics(Protocol):
    """What the controllers, the simulator and the certificate need from a rigid-body model."""

    n: int
    name: str
    # optional capabilities, read with getattr: ``mass_matrix_is_constant = True`` when M does not
    # depend on q (then γ at rest is proven for every configuration); ``expressions(ca, q, v)``, the backend's
    # symbolic twin (``(inverse_dynamics, frame, key)``: a builder ``(q, q̇, q̈, gravity) ↦ SX`` of ID, the task
    # frame's (position, rotation or planar angle) or None, and a key of the numbers it is made of), which gives
    # it the compiled closed loop and the exact jets (flexcert.sim.autodiff); without it the Python paths run

    def mass_matrix(self, q: np.ndarray) -> np.ndarray: ...
    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray: ...
    def gravity(self, q: np.ndarray) -> np.ndarray: ...

    def terms(self, qs: np.ndarray, vs: np.ndarray | None, need: frozenset):
        """``(M, C, g, frame)`` batched over configurations; entries not in ``need`` may be None.

        ``need`` holds any of ``"M"``, ``"C"``, ``"g"``, ``"frame"``, ``"frame_dot"``.
        """

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈ = M⁻¹(τ − C q̇ − g)``, with ``τ`` including ``τ_ext``."""

    def aba_rate(self, q, v, tau, qddot, tau_rate) -> np.ndarray | None:
        """Exact ``q⃛`` given ``τ̇``, or None when the backend has no exact form."""

    def gravity_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``∂g/∂q`` (n, n)."""

    def serial_chain(self):
        """The :class:`~flexcert.sim.chain.SerialChain` geometry that bounds the frame Jacobian's
        derivatives (revolute serial chains), or None: then no box coverage is claimed."""

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        """Exact ``τ_d, τ̇_d, τ̈_d`` (a :class:`~flexcert.sim.control.TorqueJet`), or None: then differences are used."""

    def describe(self) -> dict: ...


def _as_batch(q) -> np.ndarray:
    return np.atleast_2d(np.asarray(q, dtype=float))


class SingleJointDynamics:
    """The paper's pendulum joint (§VI): ``M = m``, ``C = 0``, ``g(q) = mgl sin q``. No task frame."""

    mass_matrix_is_constant = True

    name = "single-joint"
    n = 1

    def __init__(self, link_inertia: float, gravity_moment: float):
        self.m = float(link_inertia)
        self.mgl = float(gravity_moment)
        self._M = np.array([[self.m]])

    def mass_matrix(self, q):
        return self._M

    def coriolis_matrix(self, q, v):
        return np.zeros((1, 1))

    def gravity(self, q):
        return np.array([self.mgl * math.sin(q[0])])

    def terms(self, qs, vs, need):
        qs = _as_batch(qs)
        N = qs.shape[0]
        M = np.broadcast_to(self._M, (N, 1, 1)) if "M" in need else None
        C = np.zeros((N, 1, 1)) if "C" in need else None
        return M, C, self.mgl * np.sin(qs), None

    def aba(self, q, v, tau):
        return np.array([(tau[0] - self.mgl * math.sin(q[0])) / self.m])

    def aba_rate(self, q, v, tau, qddot, tau_rate):
        return np.array([(tau_rate[0] - self.mgl * math.cos(q[0]) * v[0]) / self.m])

    def gravity_jacobian(self, q):
        return np.array([[self.mgl * math.cos(q[0])]])

    def serial_chain(self):
        return None

    def with_payload(self, mass: float):
        """Not defined: the single joint has no task frame to carry a payload (give its inertia and moment)."""
        return None

    def expressions(self, ca, q, v):
        """ID from ``T = ½ m q̇²`` and ``U = −mgl cos q`` (no task frame)."""
        builder = energy_inverse_dynamics(ca, 0.5 * self.m * v[0] ** 2, -self.mgl * ca.cos(q[0]), q, v)
        return builder, None, f"single:{self.m!r}:{self.mgl!r}"

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        return None

    def describe(self):
        return {"link_inertia": self.m, "gravity_moment": self.mgl}


class PlanarChainDynamics:
    """Planar serial chain of revolute joints with point masses at the link ends, vectorised over configurations.

    Moves in the vertical (x, y) plane with gravity along −y; the task frame is
    the end of the last link, at angle ``φ = Σq``.
    """

    def __init__(self, lengths, masses, gravity: float):
        self.lengths = np.asarray(lengths, dtype=float)
        self.masses = np.asarray(masses, dtype=float)
        self.g0 = float(gravity)
        self.n = self.lengths.size
        self.name = f"planar-{self.n}r"
        idx = np.arange(self.n)
        # mask[i, k, j] = 1 if k <= j <= i : link j contributes to column k of mass i's Jacobian
        self._mask = ((idx[None, :, None] <= idx[None, None, :]) & (idx[None, None, :] <= idx[:, None, None])).astype(float)
        # after[r, j] = 1 if r <= j : angle phi_j depends on q_r
        self._after = (idx[:, None] <= idx[None, :]).astype(float)

    def _point_jacobians(self, qs):
        """Batched: angles φ (N, n), the point-mass Jacobians (N, n, 2, n) and ∂U/∂φ (N, n, 2)."""
        phi = np.cumsum(qs, axis=1)
        c, s = np.cos(phi), np.sin(phi)
        U = self.lengths[None, :, None] * np.stack([-s, c], axis=2)          # (N, n, 2): d p_j / d phi_j
        W = self.lengths[None, :, None] * np.stack([-c, -s], axis=2)          # (N, n, 2): d U / d phi_j
        Jp = np.einsum("ikj,Njd->Nidk", self._mask, U)                        # (N, n, 2, n)
        return phi, c, s, Jp, W

    def _point_jacobian_rates(self, W):
        # dJp[N, i, d, k, r] = d Jp[i, d, k] / d q_r = sum_j mask[i,k,j] after[r,j] W[j,d]
        return np.einsum("ikj,rj,Njd->Nidkr", self._mask, self._after, W)

    def terms(self, qs, vs, need):
        qs = _as_batch(qs)
        phi, c, s, Jp, W = self._point_jacobians(qs)
        g = self.g0 * np.einsum("i,Nik->Nk", self.masses, Jp[:, :, 1, :]) if "g" in need else None
        M = np.einsum("i,Nidk,Nidl->Nkl", self.masses, Jp, Jp) if "M" in need else None
        C = frame = None
        dJp = self._point_jacobian_rates(W) if ("C" in need or "frame_dot" in need) else None
        if "C" in need:
            vs = _as_batch(vs)
            dM = np.einsum("i,Nidkr,Nidl->Nklr", self.masses, dJp, Jp)
            dM = dM + dM.transpose(0, 2, 1, 3)                                # dM[k, l, r] = d M_kl / d q_r
            # Christoffel symbols of the first kind: C_kl = sum_r 1/2 (dM_kl/dq_r + dM_kr/dq_l - dM_lr/dq_k) v_r
            gam = 0.5 * (dM + dM.transpose(0, 1, 3, 2) - dM.transpose(0, 3, 1, 2))
            C = np.einsum("Nklr,Nr->Nkl", gam, vs)
        if "frame" in need or "frame_dot" in need:
            J = np.concatenate([Jp[:, -1], np.ones((qs.shape[0], 1, self.n))], axis=1)   # (N, 3, n)
            Jdot = None
            if "frame_dot" in need:
                Jd = np.einsum("Ndkr,Nr->Ndk", dJp[:, -1], _as_batch(vs))
                Jdot = np.concatenate([Jd, np.zeros((qs.shape[0], 1, self.n))], axis=1)
            pos = np.stack([np.sum(self.lengths * c, axis=1), np.sum(self.lengths * s, axis=1)], axis=1)
            frame = FrameKinematics(pos, J, Jdot, angle=phi[:, -1])
        return M, C, g, frame

    def mass_matrix(self, q):
        return self.terms(q, None, frozenset("M"))[0][0]

    def coriolis_matrix(self, q, v):
        return self.terms(q, v, frozenset("C"))[1][0]

    def gravity(self, q):
        return self.terms(q, None, frozenset("g"))[2][0]

    def aba(self, q, v, tau):
        M, C, g, _ = self.terms(q, v, frozenset(("M", "C", "g")))
        return np.linalg.solve(M[0], tau - C[0] @ v - g[0])

    def aba_rate(self, q, v, tau, qddot, tau_rate):
        return None

    def gravity_jacobian(self, q):
        h = 1e-6
        return np.column_stack([(self.gravity(q + h * e) - self.gravity(q - h * e)) / (2 * h) for e in np.eye(self.n)])

    def with_payload(self, mass: float) -> "PlanarChainDynamics":
        """The same chain with a point mass ``mass`` added at the end of the last link (the task frame)."""
        masses = self.masses.copy()
        masses[-1] += float(mass)
        return PlanarChainDynamics(self.lengths, masses, self.g0)

    def serial_chain(self):
        """All axes along z; joint k's origin is ``Σ_{j<k} l_j`` along the chain, so ``ρ_k = Σ_{j≥k} l_j``."""
        return SerialChain(np.array([float(np.sum(np.abs(self.lengths[k:]))) for k in range(self.n)]),
                           parallel_axes=True)

    def expressions(self, ca, q, v):
        """ID from the kinetic and potential energy of the point masses; the frame is the tip and ``φ = Σq``."""
        phi = ca.cumsum(q)
        pos = []
        x = y = 0
        for i in range(self.n):
            x = x + self.lengths[i] * ca.cos(phi[i])
            y = y + self.lengths[i] * ca.sin(phi[i])
            pos.append(ca.vertcat(x, y))
        T = U = 0
        for i in range(self.n):
            vel = ca.jtimes(pos[i], q, v)
            T = T + 0.5 * self.masses[i] * ca.dot(vel, vel)
            U = U + self.masses[i] * self.g0 * pos[i][1]
        key = "planar:" + numbers_key(self.lengths, self.masses, [self.g0])
        return energy_inverse_dynamics(ca, T, U, q, v), (pos[-1], phi[self.n - 1]), key

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        return None

    def describe(self):
        return {"lengths": self.lengths.tolist(), "masses": self.masses.tolist(), "gravity": self.g0}


class PinocchioDynamics:
    """Any serial URDF chain through Pinocchio (one loop of Pinocchio calls per batch).

    Parameters
    ----------
    model : pinocchio.Model
    frame : int, optional
        Id of the task frame (needed for a Cartesian task).
    """

    def __init__(self, model, frame: int | None = None, name: str = "urdf"):
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.frame = frame
        self.n = int(model.nv)
        self.name = name
        self._upper = np.triu_indices(self.n, 1)

    def __getstate__(self) -> dict:
        """Pickled as its Pinocchio model (which pickles), its frame and its name: a worker process rebuilds the
        data and the module reference."""
        return {"model": self.model, "frame": self.frame, "name": self.name}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["model"], state["frame"], state["name"])

    def _symmetric(self, M):
        M[..., self._upper[1], self._upper[0]] = M[..., self._upper[0], self._upper[1]]  # crba fills the upper triangle
        return M

    def mass_matrix(self, q):
        return self._symmetric(self._pin.crba(self.model, self.data, np.asarray(q, dtype=float)).copy())

    def coriolis_matrix(self, q, v):
        return self._pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, dtype=float),
                                               np.asarray(v, dtype=float)).copy()

    def gravity(self, q):
        return self._pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()

    def terms(self, qs, vs, need):
        pin, model, data, fid = self._pin, self.model, self.data, self.frame
        qs = _as_batch(qs)
        P, n = qs.shape[0], self.n
        want_frame = ("frame" in need or "frame_dot" in need) and fid is not None
        M = np.empty((P, n, n)) if "M" in need else None
        C = np.empty((P, n, n)) if "C" in need else None
        g = np.empty((P, n)) if "g" in need else None
        Jw = np.empty((P, 6, n)) if want_frame else None
        Jwd = np.empty((P, 6, n)) if want_frame and "frame_dot" in need else None
        Rs, p = (np.empty((P, 3, 3)), np.empty((P, 3))) if want_frame else (None, None)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i in range(P):
            q = qs[i]
            if want_frame:
                if Jwd is not None:
                    pin.computeJointJacobiansTimeVariation(model, data, q, vs[i])
                else:
                    pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacement(model, data, fid)
                Jw[i] = pin.getFrameJacobian(model, data, fid, world)
                oMf = data.oMf[fid]
                Rs[i], p[i] = oMf.rotation, oMf.translation
                if Jwd is not None:
                    Jwd[i] = pin.getFrameJacobianTimeVariation(model, data, fid, world)
            if g is not None:
                g[i] = pin.computeGeneralizedGravity(model, data, q)
            if M is not None:
                M[i] = pin.crba(model, data, q)
            if C is not None:
                C[i] = pin.computeCoriolisMatrix(model, data, q, vs[i])
        if M is not None:
            self._symmetric(M)
        return M, C, g, (FrameKinematics(p, Jw, Jwd, rotation=Rs) if want_frame else None)

    def aba(self, q, v, tau):
        return self._pin.aba(self.model, self.data, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                             np.asarray(tau, dtype=float)).copy()

    def aba_rate(self, q, v, tau, qddot, tau_rate):
        """``q⃛ = ∂q̈/∂q q̇ + ∂q̈/∂q̇ q̈ + M⁻¹ τ̇`` from Pinocchio's analytic ABA derivatives."""
        pin = self._pin
        pin.computeABADerivatives(self.model, self.data, np.asarray(q, float), np.asarray(v, float),
                                  np.asarray(tau, float))
        return self.data.ddq_dq @ v + self.data.ddq_dv @ qddot + self.data.Minv @ tau_rate

    def gravity_jacobian(self, q):
        return np.array(self._pin.computeGeneralizedGravityDerivatives(self.model, self.data, np.asarray(q, float)))

    def with_payload(self, mass: float) -> "PinocchioDynamics | None":
        """The same model with a point mass ``mass`` at the task frame's origin, added to the inertia of the
        frame's parent joint (None without a task frame)."""
        pin = self._pin
        if self.frame is None:
            return None
        model = self.model.copy()
        frame = model.frames[self.frame]
        point = pin.Inertia(float(mass), frame.placement.translation.copy(), np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + point
        return PinocchioDynamics(model, self.frame, f"{self.name}+{float(mass):g} kg")

    def serial_chain(self):
        """Revolute joints in one serial chain ending at the task frame: ``ρ_k`` is the sum of the norms of
        the fixed placements from joint k to the frame (each joint's origin lies on its axis)."""
        model, fid = self.model, self.frame
        if fid is None or model.nq != model.nv:
            return None
        joints = range(1, model.njoints)
        revolute = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
        if any(model.parents[j] != j - 1 or model.joints[j].shortname() not in revolute for j in joints):
            return None
        frame = model.frames[fid]
        if frame.parentJoint != model.njoints - 1:
            return None
        offsets = [float(np.linalg.norm(model.jointPlacements[j].translation)) for j in joints]
        tip = float(np.linalg.norm(frame.placement.translation))
        reach = np.array([sum(offsets[k + 1:]) + tip for k in range(self.n)])
        return SerialChain(reach * (1.0 + 1e-12))       # rounding of the sums, outward

    def expressions(self, ca, q, v):
        """ID by the recursive Newton-Euler algorithm on the model's data; the frame by its forward kinematics."""
        model = self.model
        nums = []
        for j in range(1, model.njoints):
            nums += [model.jointPlacements[j].homogeneous, [model.inertias[j].mass], model.inertias[j].lever,
                     model.inertias[j].inertia, [model.parents[j]]]
        axes = revolute_axes(model)              # the joints' axes and kinds shape the expressions too
        nums += [np.asarray(a, dtype=float) for a in axes[1:]]
        if self.frame is not None:
            nums += [model.frames[self.frame].placement.homogeneous, [model.frames[self.frame].parentJoint]]
        key = "pinocchio-rnea:" + numbers_key(*[np.ravel(a) for a in nums], model.gravity.linear)
        return rnea_inverse_dynamics(model), pinocchio_frame(ca, model, self.frame, q), key

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        return None

    def describe(self):
        return {}


class ScaledDynamics:
    """Another backend with every link mass and inertia scaled by ``s``: M, C and g scale by s
    (they are linear in the inertial parameters), the kinematics do not (the ``[plant]`` table's
    ``link_mass_scale``, DESIGN §7)."""

    def __init__(self, base, scale: float):
        self.base, self.scale = base, float(scale)
        self.n, self.name = base.n, f"{base.name}×{self.scale:g}"
        if getattr(base, "mass_matrix_is_constant", False):
            self.mass_matrix_is_constant = True

    def mass_matrix(self, q):
        return self.scale * self.base.mass_matrix(q)

    def coriolis_matrix(self, q, v):
        return self.scale * self.base.coriolis_matrix(q, v)

    def gravity(self, q):
        return self.scale * self.base.gravity(q)

    def terms(self, qs, vs, need):
        M, C, g, frame = self.base.terms(qs, vs, need)
        s = self.scale
        return (None if M is None else s * M, None if C is None else s * C, None if g is None else s * g, frame)

    def aba(self, q, v, tau):
        # M_s q̈ + C_s q̇ + g_s = τ  ⇔  M q̈ + C q̇ + g = τ / s
        return self.base.aba(q, v, np.asarray(tau, dtype=float) / self.scale)

    def aba_rate(self, q, v, tau, qddot, tau_rate):
        rate = self.base.aba_rate(q, v, np.asarray(tau, dtype=float) / self.scale, qddot,
                                  np.asarray(tau_rate, dtype=float) / self.scale)
        return rate

    def gravity_jacobian(self, q):
        return self.scale * np.asarray(self.base.gravity_jacobian(q), dtype=float)

    def serial_chain(self):
        return self.base.serial_chain()

    def with_payload(self, mass: float):
        base = getattr(self.base, "with_payload", lambda m: None)(mass / self.scale)
        return None if base is None else ScaledDynamics(base, self.scale)

    def expressions(self, ca, q, v):
        """The base's, with ID scaled by s (a base without expressions has none: NotImplementedError)."""
        expressions = getattr(self.base, "expressions", None)
        if expressions is None:
            raise NotImplementedError(f"no expressions for the dynamics backend {type(self.base).__name__}")
        base, frame, key = expressions(ca, q, v)
        scale = self.scale
        return (lambda qq, vv, aa, gravity: scale * base(qq, vv, aa, gravity)), frame, f"{key}*{scale!r}"

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        return None

    def describe(self):
        return {"scaled": self.base.describe(), "link_mass_scale": self.scale}
