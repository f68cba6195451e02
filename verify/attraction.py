r"""A region of attraction inside the box R (DESIGN §6).

For a set point ``x_d = f(q_d)`` with q_d inside R and the task error e(q) continuous on R, V_c of
(28) satisfies ``V_c ≥ ½ e(q)ᵀK_d e(q)``, and V̇_c ≤ 0 while q ∈ R (N ≻ 0 on R). With

    c* ≤ min over the boundary ∂R of ½ e(q)ᵀ K_d e(q),

a trajectory with q(0) ∈ R and V_c(0) < c* can never reach ∂R (there V_c ≥ c* > V_c(0)), so it
stays in R, and by LaSalle it converges to an equilibrium ``ė = 0, z = ż = 0, f(q) = x_d`` in R —
the target q_d itself when f is one-to-one on R.

c* is a rigorous lower bound by branch and bound on the 2n faces of R. On a face cell with centre c
and half-widths h, with ``y = K_d^½e(c)/‖K_d^½e(c)‖`` (any unit vector would do) and
``e(c + δ) − e(c) = ∫₀¹ J(c + tδ)δ dt`` expanded with the cell's Taylor model of J,

    ‖K_d^½e(q)‖ ≥ yᵀK_d^½e(q) ≥ ‖K_d^½e(c)‖ − Σ_k h_k|yᵀK_d^½J_k| − ½Σ_ij h_ih_j|yᵀK_d^½∂_iJ_j|
                  − ‖K_d^½‖(⅙ Σ_ijk h_ih_jh_k‖∂_i∂_jJ_k‖ + ρ‖h‖₂),

(J_k the columns of J(c), ρ the remainder of the Taylor model of J on the cell): only the change of
e along its own direction counts to first and second order. Cells are refined weakest-first until
the lower bound is at least half the smallest value found (c* within a factor 2 of the minimum) or the
budget (the region's ``max_cells``) is spent.

Continuity of the wrapped angle errors: on a cell, ``|e_a(q)| ≤ |e_a(c)| + (‖J(c)‖₂ + ℓ_J)‖h‖₂``
for an angular coordinate a; R is refused when that cannot be kept below π (the wrapped error could
jump, e.g. an orientation box crossing ±π away from the target). One-to-one: if
``sup_R ‖J(q) − J(c₀)‖ < σ_min(J(c₀))`` at the centre c₀ then ``f(q₁) − f(q₂) = (J(c₀) + E)(q₁ − q₂) ≠ 0``.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from flexcert.sim.chain import taylor_deviation_bound

from .lmi import gamma_at_rest
from .region import rest_rates

__all__ = ["AttractionResult", "region_of_attraction"]


@dataclass(frozen=True)
class AttractionResult:
    """Outcome of :func:`region_of_attraction`.

    Attributes
    ----------
    c_star : float or None
        Rigorous lower bound of min over ∂R of ½eᵀK_de (None: no region of attraction is claimed).
    c_upper : float or None
        The smallest value found on ∂R (c* ≤ the true minimum ≤ c_upper).
    target_q, target_x : list
    max_position_error : float or None
        ``sqrt(2c*/λ_max(K_d))``: a start with ė = 0, w = 0 and ‖e(0)‖ below it (q(0) ∈ R) is admitted.
    max_torque_error : float or None
        ``sqrt(2c*/λ_max(TᵀPT))`` at q_d: a start at rest on the target with ‖z₀‖ below it is admitted.
    one_to_one : bool
        f proven one-to-one on R (then the limit is q_d).
    cells : int
    reason : str
    """

    c_star: float | None
    c_upper: float | None
    target_q: list
    target_x: list
    max_position_error: float | None = None
    max_torque_error: float | None = None
    one_to_one: bool = False
    cells: int = 0
    reason: str = ""
    error_continuous: bool | None = None

    def to_dict(self) -> dict:
        return {"c_star": self.c_star, "c_upper": self.c_upper, "target_q": self.target_q, "target_x": self.target_x,
                "max_position_error": self.max_position_error, "max_torque_error": self.max_torque_error,
                "one_to_one": self.one_to_one, "cells": self.cells, "reason": self.reason,
                "error_continuous": self.error_continuous}


def _cell_spread(robot, c: np.ndarray, h: np.ndarray, weight: np.ndarray | None = None):
    """``ℓ_J`` and the bound ``(‖W J(c)‖₂ + ‖W‖ℓ_J)‖h‖₂`` of how far ``W e`` moves over each cell (W = I default)."""
    cb = robot.jacobian_cell_bounds(c, h, orientation_degree=2)     # J's deviation only: degree two suffices
    W = np.eye(cb.J.shape[1]) if weight is None else weight
    Jn = np.linalg.norm(W @ cb.J, 2, axis=(1, 2))
    ell = taylor_deviation_bound(cb.dJ, cb.d2J, cb.remainder(), h)
    ell = np.where(cb.chart_lower > 0, ell, np.inf) * (1 + 1e-9)
    return ell, (Jn + float(np.linalg.norm(W, 2)) * ell) * np.linalg.norm(h, axis=1) * (1 + 1e-9)


def _halves(c: np.ndarray, h: np.ndarray):
    """The two halves of a cell, split across its widest side: [(centre, half-widths), ...]."""
    k = int(np.argmax(h))
    hh = h.copy()
    hh[k] *= 0.5
    out = []
    for sgn in (-1.0, 1.0):
        cc = c.copy()
        cc[k] += sgn * hh[k]
        out.append((cc, hh))
    return out


def _errors(robot, qs, xd):
    x, _ = robot.kinematics_batch(qs)
    return robot.task_error(x, np.broadcast_to(xd, x.shape))


def _angles_continuous(robot, lo, hi, xd, max_cells) -> tuple[bool, int, str]:
    """Prove ``|e_a(q)| < π`` on R for every wrapped angular coordinate a (bisection)."""
    task = robot.task_map
    angular = list(task.angular) if getattr(task, "wraps", True) else []
    if not angular:
        return True, 0, "no wrapped angle in the task"
    cells = [(0.5 * (lo + hi), 0.5 * (hi - lo), None, np.inf)]      # centre, half-widths, parent error, spread
    evaluated = 0
    jump = ("the wrapped angle error jumps by about 2π inside R (the orientation box crosses the branch cut ±π away "
            "from the target): e(q) and V_c are discontinuous there")
    while cells:
        c = np.array([a[0] for a in cells])
        h = np.array([a[1] for a in cells])
        evaluated += len(cells)
        if evaluated > max_cells:
            return False, evaluated, "the wrapped angle error could not be kept below π on R within the cell budget"
        _, spread = _cell_spread(robot, c, h)
        e = _errors(robot, c, xd)[:, angular]
        for (_, _, e_parent, s_parent), e_here in zip(cells, e):
            # continuity would keep a child's error within the parent's spread of the parent's error
            if e_parent is not None and np.any(np.abs(e_here - e_parent) > s_parent + 1e-9):
                return False, evaluated, jump
        worst = np.max(np.abs(e), axis=1)
        open_ = worst + spread >= math.pi
        cells = []
        for ci, hi_, ei, si in zip(c[open_], h[open_], e[open_], spread[open_]):
            cells += [(cc, hh, ei, si) for cc, hh in _halves(ci, hi_)]
    return True, evaluated, "every wrapped angle error stays below π on R"


def _directional_lower(robot, c: np.ndarray, h: np.ndarray, xd, K_half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``‖K_d^½e(c)‖`` and a lower bound of ``‖K_d^½e(q)‖`` on each cell (module docstring), (N,) each."""
    cb = robot.jacobian_cell_bounds(c, h, orientation_degree=2)     # J's deviation only: degree two suffices
    a = _errors(robot, c, xd) @ K_half.T                                   # K_d^½ e(c)
    norm = np.linalg.norm(a, axis=1)
    y = a / np.where(norm > 0, norm, 1.0)[:, None]
    KJ = K_half @ cb.J                                                      # (N, m, n)
    first = np.sum(h * np.abs(np.einsum("Nm,Nmk->Nk", y, KJ)), axis=1)
    second = 0.5 * np.einsum("Ni,Nj,Nij->N", h, h, np.abs(np.einsum("Nm,Nimj->Nij", y, K_half @ cb.dJ)))
    third = np.einsum("Ni,Nj,Nk,Nijk->N", h, h, h, np.linalg.norm(cb.d2J, axis=3)) / 6.0
    rho = cb.remainder()
    loss = first + second + float(np.linalg.norm(K_half, 2)) * (third + rho * np.linalg.norm(h, axis=1))
    return norm, norm - loss * (1 + 1e-9)


def _boundary_minimum(robot, Kd, lo, hi, xd, max_cells, rel_gap=0.5):
    """Branch and bound of min over ∂R of ½eᵀK_de: (lower bound, best value found, cells)."""
    w, V = np.linalg.eigh(0.5 * (Kd + Kd.T))
    K_half = (V * np.sqrt(w)) @ V.T
    n = lo.size
    heap, counter, evaluated = [], 0, 0
    best = np.inf

    def push(c, h):
        nonlocal counter, evaluated, best
        norm, lower = _directional_lower(robot, c, h, xd, K_half)
        val = 0.5 * norm ** 2
        best = min(best, float(val.min()))
        low = 0.5 * np.maximum(np.where(np.isnan(lower), -np.inf, lower), 0.0) ** 2
        evaluated += c.shape[0]
        for b in range(c.shape[0]):
            heapq.heappush(heap, (float(low[b]), counter, c[b], h[b]))
            counter += 1

    faces_c, faces_h = [], []
    for k in range(n):
        for side in (lo[k], hi[k]):
            c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
            c[k], h[k] = side, 0.0
            faces_c.append(c)
            faces_h.append(h)
    push(np.array(faces_c), np.array(faces_h))
    while heap:
        low = heap[0][0]
        if low >= (1 - rel_gap) * best or evaluated >= max_cells:
            return low, best, evaluated
        batch = [heapq.heappop(heap) for _ in range(min(256, len(heap)))]
        kids_c, kids_h = [], []
        for _, _, c, h in batch:
            for cc, hh in _halves(c, h):
                kids_c.append(cc)
                kids_h.append(hh)
        push(np.array(kids_c), np.array(kids_h))
    return best, best, evaluated


def region_of_attraction(robot, gains, region, P: np.ndarray, target_q=None, max_cells: int = 20000) -> AttractionResult:
    """The sublevel set ``{V_c < c*}`` that provably stays in R and converges (module docstring).

    ``target_q`` is the set point's configuration (default: the centre of R); it must lie inside R.
    Returns an :class:`AttractionResult` with ``c_star`` None (and the reason) when no region of
    attraction is claimed: a fixed coordinate (R has no interior), a target outside R, a wrapped
    angle error that can reach ±π, or no cell bound on J for this task.
    """
    lo, hi = region.bounds()
    qd = 0.5 * (lo + hi) if target_q is None else np.asarray(target_q, dtype=float).reshape(-1)
    xd = robot.kinematics_batch(qd[None])[0][0]
    base = {"target_q": qd.tolist(), "target_x": xd.tolist()}
    if np.any(hi <= lo):
        return AttractionResult(None, None, **base, reason="a fixed coordinate: R has no interior, so no trajectory "
                                                           "provably stays in it")
    if np.any(qd <= lo) or np.any(qd >= hi):
        return AttractionResult(None, None, **base, reason="the target configuration is not inside R")
    if robot.jacobian_cell_bounds(qd[None], np.zeros((1, robot.n))) is None:
        return AttractionResult(None, None, **base, reason="no cell bound on J for this task")
    ok, cells, why = _angles_continuous(robot, lo, hi, xd, max_cells)
    cells_angles = cells
    if not ok:
        return AttractionResult(None, None, **base, cells=cells, reason=why, error_continuous=False)
    c_low, c_up, more = _boundary_minimum(robot, gains.Kd, lo, hi, xd, max_cells)
    cells += more
    centre = (0.5 * (lo + hi))[None]
    ellJ, _ = _cell_spread(robot, centre, (0.5 * (hi - lo))[None])
    sJ = float(np.linalg.svd(robot.kinematics_batch(centre)[1][0], compute_uv=False)[-1])
    one_to_one = bool(np.isfinite(ellJ[0]) and ellJ[0] < sJ)
    X = rest_rates(robot, gains, qd[None])
    g_rest, _ = gamma_at_rest(P, X, gains.Kd)
    kd = np.linalg.eigvalsh(0.5 * (gains.Kd + gains.Kd.T))
    top_rest = g_rest ** 2 * kd.min()                                    # λ_max(T_dᵀ P T_d)
    c = float(c_low)
    if not c > 0:
        return AttractionResult(None, float(c_up), **base, cells=cells, error_continuous=True if cells_angles else None,
                                reason=f"no positive lower bound of min over ∂R of ½eᵀK_de was proven within "
                                       f"{max_cells} cells (the smallest value found is {c_up:.6g})")
    return AttractionResult(c, float(c_up), **base, max_position_error=math.sqrt(2 * c / kd.max()),
                            max_torque_error=math.sqrt(2 * c / top_rest) if top_rest > 0 else None,
                            one_to_one=one_to_one, cells=cells,
                            reason=f"c* = {c:.6g} ≤ min over ∂R of ½eᵀK_de ≤ {c_up:.6g}; {why}",
                            error_continuous=True if cells_angles else None)
