"""Symbolic twins of the models, as CasADi SX expressions (DESIGN §17): the tools the variants build theirs with.

Each dynamics backend's ``expressions(ca, q, v)`` (:mod:`flexcert.sim.dynamics`) and each task's
``expression(ca, q, frame)`` (:mod:`flexcert.sim.task`) are written with these: inverse dynamics from the kinetic
and potential energy or by the recursive Newton-Euler algorithm on a Pinocchio model, the forward kinematics of a
frame, ZYX Euler angles, and the key of a model's numbers (what its compiled code is made of). Pure functions of
``ca`` (the casadi module, passed in: nothing here imports it at load time) and numbers.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["energy_inverse_dynamics", "rotation", "zyx_angles", "revolute_axes", "pinocchio_frame",
           "rnea_inverse_dynamics", "numbers_key"]


def energy_inverse_dynamics(ca, T, U, q, v):
    """ID from the kinetic and potential energy (the symbols q, v of T and U): a builder for :class:`SymbolicModel`."""
    p = ca.gradient(T, v)                                               # M(q) v
    c = ca.jtimes(p, q, v) - ca.gradient(T, q)                          # C(q, v) v
    g = ca.gradient(U, q) if not isinstance(U, (int, float)) else ca.SX.zeros(q.numel())
    inertial = ca.Function("inertial", [q, v], [p, c])
    grav = ca.Function("grav", [q], [ca.densify(g)])

    def build(qq, vv, aa, gravity):
        Ma = inertial(qq, aa)[0]
        out = Ma + inertial(qq, vv)[1]
        return out + grav(qq) if gravity else out

    return build


def rotation(ca, axis, angle):
    """Rotation matrix about a unit axis (Rodrigues), as an SX expression of the angle."""
    x, y, z = (float(a) for a in axis)
    c, s = ca.cos(angle), ca.sin(angle)
    C = 1 - c
    return ca.vertcat(ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
                      ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
                      ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C))


def zyx_angles(ca, R):
    """ZYX Euler angles of R (as :func:`flexcert.sim.task.euler_zyx_from_rotation`)."""
    return ca.vertcat(ca.atan2(R[1, 0], R[0, 0]), -ca.asin(R[2, 0]), ca.atan2(R[2, 1], R[2, 2]))


_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def revolute_axes(model) -> list:
    """The unit axis of each joint of a Pinocchio model (revolute joints only), index 0 for the universe."""
    axes = [None]
    for j in range(1, model.njoints):
        jm = model.joints[j]
        kind = jm.shortname()
        if kind == "JointModelRevoluteUnaligned":
            axes.append(np.asarray(jm.axis, dtype=float).reshape(3))
        elif kind in _AXES:
            axes.append(np.array(_AXES[kind]))
        else:
            raise NotImplementedError(f"joint {model.names[j]} is {kind} (revolute joints only)")
    return axes


def pinocchio_frame(ca, model, frame: int | None, q):
    """The frame's (position, rotation) in the world for a Pinocchio model (revolute joints), or None without a
    frame."""
    if frame is None:
        return None
    axes = revolute_axes(model)
    R, p = [ca.SX.eye(3)], [ca.SX.zeros(3)]
    for j in range(1, model.njoints):
        parent, place = model.parents[j], model.jointPlacements[j]
        p.append(p[parent] + ca.mtimes(R[parent], ca.DM(place.translation)))
        R.append(ca.mtimes([R[parent], ca.DM(place.rotation), rotation(ca, axes[j], q[model.joints[j].idx_q])]))
    f = model.frames[frame]
    j = f.parentJoint
    return p[j] + ca.mtimes(R[j], ca.DM(f.placement.translation)), ca.mtimes(R[j], ca.DM(f.placement.rotation))


def rnea_inverse_dynamics(model):
    """ID of a Pinocchio model (a tree of revolute joints) by the recursive Newton-Euler algorithm, in each
    joint's frame: velocities and accelerations outward from the base (gravity as the base's acceleration
    ``−g``), each body's force ``f = m a_c`` and moment ``I_c α + ω × I_c ω + c × f`` about its joint, summed
    inward; ``τ_j = a_jᵀ n_j``. A builder ``(q, v, a, gravity) ↦ SX`` for :class:`SymbolicModel`."""
    import casadi as ca

    axes = revolute_axes(model)
    nj = model.njoints
    children = [[] for _ in range(nj)]
    for j in range(1, nj):
        children[model.parents[j]].append(j)
    grav = -np.asarray(model.gravity.linear, dtype=float)

    def build(q, v, a, gravity):
        zero = ca.SX.zeros(3)
        R, w, alpha, acc = [None] * nj, [zero] * nj, [zero] * nj, [ca.SX(grav) if gravity else zero] + [None] * (nj - 1)
        force, moment = [None] * nj, [None] * nj
        for j in range(1, nj):
            jm, parent, place = model.joints[j], model.parents[j], model.jointPlacements[j]
            S, pj = ca.DM(axes[j]), ca.DM(place.translation)
            R[j] = ca.mtimes(ca.DM(place.rotation), rotation(ca, axes[j], q[jm.idx_q]))
            wp = w[parent]
            w_in = ca.mtimes(R[j].T, wp)
            w[j] = w_in + S * v[jm.idx_v]
            alpha[j] = ca.mtimes(R[j].T, alpha[parent]) + ca.cross(w_in, S * v[jm.idx_v]) + S * a[jm.idx_v]
            acc[j] = ca.mtimes(R[j].T, acc[parent] + ca.cross(alpha[parent], pj) + ca.cross(wp, ca.cross(wp, pj)))
            inertia = model.inertias[j]
            c, Ic = ca.DM(np.asarray(inertia.lever, dtype=float)), ca.DM(np.asarray(inertia.inertia, dtype=float))
            force[j] = float(inertia.mass) * (acc[j] + ca.cross(alpha[j], c) + ca.cross(w[j], ca.cross(w[j], c)))
            moment[j] = ca.mtimes(Ic, alpha[j]) + ca.cross(w[j], ca.mtimes(Ic, w[j])) + ca.cross(c, force[j])
        tau = [None] * model.nv
        for j in range(nj - 1, 0, -1):
            for k in children[j]:
                fk = ca.mtimes(R[k], force[k])
                force[j] = force[j] + fk
                moment[j] = moment[j] + ca.mtimes(R[k], moment[k]) + ca.cross(ca.DM(model.jointPlacements[k].translation), fk)
            tau[model.joints[j].idx_v] = ca.dot(ca.DM(axes[j]), moment[j])
        return ca.vertcat(*tau)

    return build


def numbers_key(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(np.int64(a.size).tobytes() + a.tobytes())          # sizes too: no two layouts hash alike
    return h.hexdigest()[:16]
