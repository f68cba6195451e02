"""Task coordinates of the impedance law (21): the :class:`Task` protocol.

A task turns the dynamics backend's frame kinematics into ``x = f(q)``, the
task Jacobian ``J`` of (14) and ``J̇`` of (15), batched over configurations; it
wraps angle errors and says how far a configuration is from the singularity of
its chart. Every use of ``J⁻¹`` goes through :func:`solve_jacobian` (a solve,
never an inverse).

Implementations: :class:`JointTask` (``x = q``), :class:`PositionTask` (the
frame's position), :class:`PlanarPoseTask` (planar position and angle),
:class:`ZyxPoseTask` (position and ZYX Euler angles, analytic Jacobian) and
:class:`ExtendedPoseTask` (the 6-D pose plus one joint angle, for seven-joint arms).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from .chain import CellJacobian, geometric_cell_jacobian, zyx_cell_jacobian
from .expressions import zyx_angles
from .errors import InputError

__all__ = ["Task", "JointTask", "PositionTask", "PlanarPoseTask", "ZyxPoseTask", "ExtendedPoseTask", "solve_jacobian",
           "euler_zyx_rate_matrix", "euler_zyx_from_rotation", "wrap_angle", "wrapped_angles", "task_difference",
           "unwrap_angles"]


@runtime_checkable
class Task(Protocol):
    """Task coordinates: ``space`` is ``joint`` or ``cartesian``; ``m`` coordinates, ``angular`` of them angles."""

    space: str
    m: int
    angular: tuple
    chart: str | None

    def map(self, qs: np.ndarray, vs: np.ndarray | None, frame, need_dot: bool = False):
        """``(x, J, J̇)`` batched: (N, m), (N, m, n), (N, m, n) or None (J̇ along ``vs``)."""

    def task_error(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``e_x = x − x_d`` (20), angles wrapped to (−π, π]."""

    def chart_margin(self, x: np.ndarray) -> np.ndarray:
        """Distance to the chart's singularity (1 when it has none), (N,)."""

    def jacobian_cell_bounds(self, qs: np.ndarray, frame, chain, h: np.ndarray):
        """:class:`~flexcert.sim.chain.CellJacobian` for cells with centres ``qs`` and half-widths ``h``
        (N, n), or None when no rigorous bound is known (``chain`` is the backend's
        :class:`~flexcert.sim.chain.SerialChain`, or None)."""

    # optional: ``expression(ca, q, frame) ↦ (x, key)``, the task's symbolic twin (an SX expression of x(q) from
    # the backend's symbolic frame, and a key of its kind), which gives it the compiled paths (flexcert.sim.autodiff)


def _chain_cell_bounds(frame, chain, h, rows):
    """Cell bounds of rows of the geometric Jacobian (linear rows 0-2, angular rows 3-5) of a serial chain."""
    if chain is None or frame is None:
        return None
    return geometric_cell_jacobian(frame, h, rows)


def solve_jacobian(J: np.ndarray, b: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``J⁻¹ b`` (or ``J⁻ᵀ b``), batched over a leading axis: a linear solve, never an inverse."""
    A = np.swapaxes(J, -1, -2) if transpose else J
    return np.linalg.solve(A, b)


def wrap_angle(a) -> np.ndarray:
    """Angles (or differences of angles) reduced modulo 2π to (−π, π].

    Parameters
    ----------
    a : array_like
        Angles, rad.

    Returns
    -------
    ndarray
        ``a − 2πk`` with the integer k that puts it in (−π, π]: ``π − ((π − a) mod 2π)``, so ±π and
        every odd multiple of π give +π.
    """
    return math.pi - np.remainder(math.pi - np.asarray(a, dtype=float), 2 * math.pi)


def wrapped_angles(task) -> tuple:
    """The task coordinates that live on the circle: wrapped in errors, unwrapped along trajectories.

    Parameters
    ----------
    task : Task

    Returns
    -------
    tuple of int
        ``task.angular`` when the task wraps its angle errors, else ``()`` (the joint task: ``q`` lives
        on ℝⁿ and its certificate is global, so ``q`` and ``q − q_d`` are taken as they are).
    """
    return tuple(task.angular) if getattr(task, "wraps", True) else ()


def task_difference(x: np.ndarray, y: np.ndarray, angles) -> np.ndarray:
    """``x − y`` of task coordinates, with the ``angles`` components wrapped to (−π, π].

    This is the error ``e_x = x − x_d`` of (20) and the deviation between two task trajectories
    (for example ``x − x_ideal``): the angles of a chart are defined modulo 2π, so two poses that
    differ by a small rotation differ by a small number whichever branch each angle was read on.

    Parameters
    ----------
    x, y : array_like (..., m)
    angles : sequence of int
        Components that are angles (:func:`wrapped_angles`).

    Returns
    -------
    ndarray (..., m)
    """
    e = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    if angles:
        cols = list(angles)
        e[..., cols] = wrap_angle(e[..., cols])
    return e


def unwrap_angles(xs: np.ndarray, angles, reference: np.ndarray | None = None) -> np.ndarray:
    """A trajectory of task coordinates with its angles made continuous along time.

    Each angle column is unwrapped (``numpy.unwrap``: a step of more than π between consecutive
    samples is taken as the same angle on the next branch), over the finite samples only (NaN rows,
    after a failure, stay NaN), and then shifted by a multiple of 2π so that its first finite sample
    lies within (−π, π] of ``reference`` (the target ``x_d(0)``, or another trajectory's first sample).

    Parameters
    ----------
    xs : array_like (N, m)
        Task coordinates at consecutive times, angles as the chart gives them (e.g. atan2 in (−π, π]).
    angles : sequence of int
        Components that are angles (:func:`wrapped_angles`).
    reference : array_like (m,), optional
        The branch to start on (default: the first sample's own).

    Returns
    -------
    ndarray (N, m)
        A copy; ``xs[:, angles]`` continuous, the other columns unchanged.
    """
    out = np.array(xs, dtype=float)
    if not angles or out.ndim != 2 or out.shape[0] == 0:
        return out
    cols = list(angles)
    finite = np.all(np.isfinite(out[:, cols]), axis=1)
    if not np.any(finite):
        return out
    series = np.unwrap(out[finite][:, cols], axis=0)
    if reference is not None:
        offset = series[0] - np.asarray(reference, dtype=float)[cols]
        turns = np.round((offset - wrap_angle(offset)) / (2 * math.pi))       # whole turns: exact zero when none
        series = series - 2 * math.pi * turns
    block = out[finite]
    block[:, cols] = series
    out[finite] = block
    return out


class _TaskBase:
    chart = None
    angular: tuple = ()

    @property
    def coordinate_groups(self) -> tuple:
        """``((label, count), ...)``: the task coordinates in named runs, in order (for the units of the gains:
        a run is angular when its coordinates are in ``angular``)."""
        return (("joints" if self.space == "joint" else "position", self.m),)

    @staticmethod
    def _frame(frame):
        if frame is None:
            raise NotImplementedError("a Cartesian task without a task frame")
        return frame

    def task_error(self, x, xd):
        return task_difference(x, xd, wrapped_angles(self))

    wraps = True

    def chart_margin(self, x):
        return np.ones(np.shape(x)[:-1])


class JointTask(_TaskBase):
    """``x = q``, ``J = I``: the joint-space impedance (its certificate can be global). Angle errors are not wrapped."""

    space = "joint"
    wraps = False

    def __init__(self, n: int):
        self.n = self.m = int(n)
        self.angular = tuple(range(self.n))

    def map(self, qs, vs, frame, need_dot=False):
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        N = qs.shape[0]
        J = np.broadcast_to(np.eye(self.n), (N, self.n, self.n)).copy()
        return qs.copy(), J, (np.zeros((N, self.n, self.n)) if need_dot else None)

    def expression(self, ca, q, frame):
        return q, "joint"

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        N, n = np.shape(qs)
        ones = np.ones(N)
        return CellJacobian(np.broadcast_to(np.eye(n), (N, n, n)).copy(), np.zeros((N, n, n, n)),
                            np.zeros((N, n, n, n, n)), ((list(range(n)), np.zeros(N)),), ones, ones)


class PositionTask(_TaskBase):
    """The task frame's position (2 joints in the plane, 3 in space): ``x = p``, ``J = J_p``."""

    space = "cartesian"

    def __init__(self, dim: int):
        self.m = int(dim)

    def map(self, qs, vs, frame, need_dot=False):
        d = self.m
        return (frame.position[:, :d].copy(), frame.jacobian[:, :d].copy(),
                None if not need_dot else frame.jacobian_dot[:, :d].copy())

    def expression(self, ca, q, frame):
        return self._frame(frame)[0][:self.m], f"position{self.m}"

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        return _chain_cell_bounds(frame, chain, h, list(range(self.m)))


class PlanarPoseTask(_TaskBase):
    """Planar position and the frame angle ``φ = Σq``: ``x = (p_x, p_y, φ)``; the angle row of J is constant."""

    space = "cartesian"
    m = 3
    angular = (2,)
    coordinate_groups = (("x, y", 2), ("φ", 1))

    def map(self, qs, vs, frame, need_dot=False):
        x = np.concatenate([frame.position, frame.angle[:, None]], axis=1)
        return x, frame.jacobian.copy(), (None if not need_dot else frame.jacobian_dot.copy())

    def expression(self, ca, q, frame):
        pos, angle = self._frame(frame)
        return ca.vertcat(pos, angle), "planar-pose"

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        return _chain_cell_bounds(frame, chain, h, [0, 1, 5])     # x, y and the angle (the z axis row)


def euler_zyx_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """``T(α, β)`` with ``ω = T [α̇, β̇, γ̇]`` for ``R = Rz(α) Ry(β) Rx(γ)``; singular where ``cos β = 0``."""
    a, b = angles[0], angles[1]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[0.0, -sa, ca * cb], [0.0, ca, sa * cb], [1.0, 0.0, -sb]])


def euler_zyx_from_rotation(Rs: np.ndarray):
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


class ZyxPoseTask(_TaskBase):
    """Position and ZYX Euler angles: ``x = (p, α, β, γ)``, analytic Jacobian ``J_a = diag(I, T⁻¹) J``.

    ``J`` is the world-aligned frame Jacobian; the chart is singular where ``cos β = 0``.
    """

    space = "cartesian"
    m = 6
    angular = (3, 4, 5)
    coordinate_groups = (("position", 3), ("orientation", 3))
    chart = "ZYX Euler angles"

    def map(self, qs, vs, frame, need_dot=False):
        angles, Tinv = euler_zyx_from_rotation(frame.rotation)
        Jw = frame.jacobian
        J = Jw.copy()
        J[:, 3:] = Tinv @ Jw[:, 3:]
        Jdot = None
        if need_dot:
            ca, sa = np.cos(angles[:, 0]), np.sin(angles[:, 0])
            cb, sb = np.cos(angles[:, 1]), np.sin(angles[:, 1])
            rates = np.einsum("pij,pj->pi", J[:, 3:], np.atleast_2d(vs))      # (α̇, β̇, γ̇)
            ra, rb = rates[:, 0], rates[:, 1]
            Tdot = np.zeros((J.shape[0], 3, 3))     # ∂T/∂α α̇ + ∂T/∂β β̇
            Tdot[:, 0, 1] = -ca * ra
            Tdot[:, 0, 2] = -sa * cb * ra - ca * sb * rb
            Tdot[:, 1, 1] = -sa * ra
            Tdot[:, 1, 2] = ca * cb * ra - sa * sb * rb
            Tdot[:, 2, 2] = -cb * rb
            Jdot = frame.jacobian_dot.copy()
            Jdot[:, 3:] = Tinv @ (frame.jacobian_dot[:, 3:] - Tdot @ J[:, 3:])
        return np.concatenate([frame.position, angles], axis=1), J, Jdot

    def chart_margin(self, x):
        return np.abs(np.cos(np.asarray(x)[..., 4]))

    def expression(self, ca, q, frame):
        pos, rot = self._frame(frame)
        return ca.vertcat(pos, zyx_angles(ca, rot)), "zyx"

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        if chain is None or frame is None:
            return None
        return zyx_cell_jacobian(frame, h, chain.orientation_degree)


class ExtendedPoseTask(ZyxPoseTask):
    """The extended task space of a seven-joint arm (DESIGN §10): the 6-D pose (position and ZYX
    Euler angles) plus the angle of one joint, ``x = (p, α, β, γ, q_k)``, so J is 7×7:

        J = [J_a; e_kᵀ],   J̇ = [J̇_a; 0].

    The extra coordinate parametrizes the self-motion: with the pose held, the arm can still
    move along a one-dimensional family of configurations, and q_k picks one of them. J is
    singular where the pose Jacobian restricted to the other six joints is (the self-motion
    cannot be described by q_k there), and where the Euler chart is (cos β = 0); the region
    check finds both like any other singularity. ``K_d`` for this coordinate is a joint-space
    stiffness, N m/rad about joint k, acting only on the self-motion.

    Parameters
    ----------
    extra_joint : int
        Joint number k, 1-based (``3``: the upper-arm rotation of a Panda-class arm, which moves
        the elbow around the shoulder-wrist line).
    n : int
        Number of joints (7).
    """

    m = 7
    angular = (3, 4, 5, 6)
    coordinate_groups = (("position", 3), ("orientation", 3), ("self-motion joint", 1))
    chart = "ZYX Euler angles"

    def __init__(self, extra_joint: int, n: int = 7):
        if isinstance(extra_joint, bool) or not isinstance(extra_joint, (int, np.integer)) or not 1 <= extra_joint <= n:
            raise InputError("extra_joint", f"expected a joint number 1..{n}, got {extra_joint!r}")
        self.extra_joint = int(extra_joint)
        self.index = self.extra_joint - 1
        self.n = int(n)

    def map(self, qs, vs, frame, need_dot=False):
        x, J, Jdot = super().map(qs, vs, frame, need_dot)
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        N = qs.shape[0]
        row = np.zeros((N, 1, self.n))
        row[:, 0, self.index] = 1.0
        x = np.concatenate([x, qs[:, self.index:self.index + 1]], axis=1)
        J = np.concatenate([J, row], axis=1)
        if Jdot is not None:
            Jdot = np.concatenate([Jdot, np.zeros((N, 1, self.n))], axis=1)
        return x, J, Jdot

    def expression(self, ca, q, frame):
        pos, rot = self._frame(frame)
        return ca.vertcat(pos, zyx_angles(ca, rot), q[self.index]), f"zyx+q{self.extra_joint}"

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        cell = super().jacobian_cell_bounds(qs, frame, chain, h)
        if cell is None:
            return None
        N, n = np.shape(qs)
        row = np.zeros((N, 1, n))
        row[:, 0, self.index] = 1.0
        J = np.concatenate([cell.J, row], axis=1)
        dJ = np.concatenate([cell.dJ, np.zeros((N, n, 1, n))], axis=2)
        d2J = np.concatenate([cell.d2J, np.zeros((N, n, n, 1, n))], axis=3)
        blocks = tuple(cell.blocks) + (([6], np.zeros(N)),)                # a constant row: no remainder
        entries = None if cell.entry_remainder is None else \
            np.concatenate([cell.entry_remainder, np.zeros((N, 1, n))], axis=1)
        return CellJacobian(J, dJ, d2J, blocks, cell.chart_lower, cell.chart_center, entries)

