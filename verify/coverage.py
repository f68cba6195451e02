r"""From samples to the whole box: centred Taylor bounds on J and adaptive subdivision (DESIGN §6).

For a cell with centre c and half-widths h, the task backend gives (``Plant.jacobian_cell_bounds``)
J(c), its exact first and second derivatives there and, per row block b, a bound ρ_b of the
Taylor remainder of that block over the whole cell (flexcert.sim.chain: second-order Taylor models
from the product of exponentials, the ZYX rows with a lower bound of ``cos β`` on the cell). So for
every q = c + δ of the cell

    G(q) = G(c) + L(δ) + ½ B(δ, δ) + R,   L = Σ_k δ_k ∂_kG(c),  B = Σ_ij δ_iδ_j ∂_i∂_jG(c),
    ‖R‖₂ ≤ min(‖W_R‖ Σ_b ‖W_L[:, b]‖ ρ_b, ‖|W_L| ρ_J |W_R|‖₂)   (ρ_J the entry bounds, |R_J| ≤ ρ_J),

with ``R = (Q⁻¹)_zz``, ``G(q) = W_L J(q) W_R``, ``W_L = √2 D_d^½``, ``W_R = R^−½`` (N(q) ≻ 0 ⇔
``2J(q)ᵀD_dJ(q) ≻ R`` ⇔ ``σ_min(G(q)) > 1``). The deviation is measured relative to G(c): with
X ≈ G(c)⁻¹ (any matrix; its error is accounted for by the residual ``‖XG(c) − I‖``),

    σ_min(G(q)) ≥ (1 − ‖XG(c) − I‖ − max_δ‖XL(δ)‖ − ½ Σ_ij h_ih_j ‖X ∂_i∂_jG‖ − ‖X‖‖R‖) / ‖X‖,

because ``σ_min(XG(q)) ≤ ‖X‖ σ_min(G(q))``; the same with X on the right (``G(q)X``), each cell
taking the side whose first-order triangle sum ``Σ_k h_k‖X∂_kG‖`` is smaller. ``max_δ ‖XL(δ)‖`` is attained at a vertex of the cell (a convex
function of δ). Measured relative to G(c), the bound does not depend on how the task coordinates
are scaled (W_L cancels on the left side, W_R on the right), which is what lets a six-joint arm
with metres and radians in one Jacobian be covered with cells of a few hundredths of a radian.
A second bound, exact to first order, is taken where it is larger (``_vertex_gram_lower``). With
``G₁ = G(c) + L(δ)`` and ``S = ½B(δ, δ) + R``,

    G₁ᵀG₁ = G(c)ᵀG(c) + G(c)ᵀL(δ) + L(δ)ᵀG(c) + L(δ)ᵀL(δ) ⪰ H(δ) := G(c)ᵀG(c) + G(c)ᵀL(δ) + L(δ)ᵀG(c),

and H is affine in δ, so ``λ_min(H(δ))`` is concave and its least value over the cell, μ, is taken at one of
the 2ⁿ vertices (all of them: unlike the norm, λ_min(H(δ)) is not even in δ). By Weyl,

    σ_min(G(q)) ≥ σ_min(G₁) − ‖S‖ ≥ √μ − ½ Σ_ij h_ih_j ‖∂_i∂_jG‖ − ‖R‖.

To first order √λ_min(H) moves as ``uᵀL(δ)v`` (the singular vectors of σ_min), where the relative form pays
``‖XL(δ)‖/‖X‖`` whatever direction L moves; μ is reduced by ``FLOAT_ERROR·(‖G‖² + 2‖G‖Σh_k‖∂_kG‖)`` for the
products and the eigenvalues in float.

σ_min(J) gets the larger of ``σ_min(J(c)) − ‖ΔJ‖`` (Weyl) and ``σ_min(G)/(‖W_L‖‖W_R‖)``.

Rounding: every bound is enlarged by :data:`FLOAT_ERROR` times the norms it involves (a stated
bound ≥ 10⁴ times the float64 error of these few-flop evaluations), and the float W_L, W_R are
confirmed in exact arithmetic: ``(1 + η)·2D_d − W_LᵀW_L ⪰ 0`` and ``W_R R W_R ⪯ (1 + η)I``, so
``σ_min(G) > 1 + η`` (η = :data:`WEIGHT_SLACK`) implies the exact ``2JᵀD_dJ ≻ R``.

A cell is covered when σ_min(J), σ_min(G) and the chart distance keep their thresholds over the
whole cell. Cells are refined weakest-first in batches (a priority queue on the weakest margin),
each split in half along the joint that contributes most to the binding bound. A cell centre that
fails is a violation (a configuration inside the box that fails); cells left when the budget runs
out make the coverage ``samples`` instead of ``box``.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from flexcert.sim import RobotModel, counted
from flexcert.sim.chain import taylor_deviation_bound

from .spectra import largest_eigenvalues, smallest_eigenvalues

__all__ = ["CoverageResult", "cover_box", "FLOAT_ERROR", "WEIGHT_SLACK", "coverage_weights", "share_in_parts", "PARTS"]

#: relative error bound added to every float bound of a cell
FLOAT_ERROR = 1e-9
#: η: the float weights W_L, W_R are confirmed exactly up to the factor 1 + η
WEIGHT_SLACK = 1e-8


@dataclass
class CoverageResult:
    """Outcome of :func:`cover_box`.

    Attributes
    ----------
    coverage : {"global", "box", "samples", "none"}
        ``none`` when nothing was checked (the LMI was not solved).
    covered_cells, open_cells : int
    evaluated_cells : int
        Cells whose bounds were evaluated (the work done).
    violation : dict or None
        A cell centre that fails (σ_min below the floor, N not positive definite, or the
        Euler chart below its floor).
    sigma_lower : float
        Lower bound of σ_min(J) over the covered cells.
    margin_lower : float
        Lower bound of ``σ_min(G) − 1`` over the covered cells (N ≻ 0 where > 0).
    chart_lower : float
        Lower bound of the chart distance (``|cos β|``) over the covered cells.
    elapsed : float
        Seconds.
    weights : dict or None
        ``W_L``, ``W_R`` and η, for the exact confirmation of the weights.
    reason : str
    cells : str or None
        For a ``box`` coverage, the bisection tree of the covered cells in preorder (``_cell_tree``):
        the split joint (``0``–``9``, then ``a``…) of each inner node, ``.`` for a covered leaf. A checker
        rebuilds the cells from the box and this string (``flexcert check --full``).
    evaluated_on : str
        Where the cells' bounds were evaluated: ``this process``, or the Dask cluster (``--workers``,
        ``--scheduler``); the result does not depend on it.
    """

    coverage: str
    covered_cells: int = 0
    open_cells: int = 0
    violation: dict | None = None
    sigma_lower: float = float("nan")
    margin_lower: float = float("nan")
    reason: str = ""
    open_examples: list = field(default_factory=list)
    evaluated_cells: int = 0
    chart_lower: float = float("nan")
    elapsed: float = 0.0
    weights: dict | None = None
    cells: str | None = None
    evaluated_on: str = "this process"

    def to_dict(self):
        return {"coverage": self.coverage, "covered_cells": self.covered_cells, "open_cells": self.open_cells,
                "cells": self.cells,
                "evaluated_cells": self.evaluated_cells, "violation": self.violation,
                "sigma_lower": self.sigma_lower, "margin_lower": self.margin_lower, "chart_lower": self.chart_lower,
                "elapsed": self.elapsed, "reason": self.reason, "open_examples": self.open_examples,
                "evaluated_on": self.evaluated_on}


def _sqrtm(M: np.ndarray, power: float) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * w ** power) @ V.T


def coverage_weights(Dd: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``W_L = √2 D_d^½`` and ``W_R = ((Q⁻¹)_zz)^−½`` (float), or None when not positive definite."""
    n = Q.shape[0] // 2
    R = np.linalg.inv(Q)[:n, :n]
    if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0 or np.linalg.eigvalsh(0.5 * (Dd + Dd.T)).min() <= 0:
        return None
    return math.sqrt(2.0) * _sqrtm(Dd, 0.5), _sqrtm(R, -0.5)


class _Cells:
    """Bounds of a batch of cells (centres c, half-widths h) for :func:`cover_box`."""

    def __init__(self, robot, W_L, W_R, sigma_floor, chart_floor):
        self.robot, self.W_L, self.W_R = robot, W_L, W_R
        self.sigma_floor, self.chart_floor = sigma_floor, chart_floor
        self.wr = float(np.linalg.norm(W_R, 2))
        self.wl = float(np.linalg.norm(W_L, 2))
        self.has_chart = robot.task_map.chart is not None

    def evaluate(self, c: np.ndarray, h: np.ndarray) -> dict | None:
        cb = self.robot.jacobian_cell_bounds(c, h)
        if cb is None:
            return None
        W_L, W_R = self.W_L, self.W_R
        G = W_L @ cb.J @ W_R
        dG = W_L @ cb.dJ @ W_R
        d2G = W_L @ cb.d2J @ W_R
        rem_G = self.wr * sum(float(np.linalg.norm(W_L[:, rows], 2)) * r
                              for (rows, _), r in zip(cb.blocks, cb.block_remainders()))
        if cb.entry_remainder is not None:              # ‖W_L R W_R‖₂ ≤ ‖|W_L| ρ |W_R|‖₂ for |R_ij| ≤ ρ_ij
            with np.errstate(invalid="ignore"):
                entries = _spectral_norm(np.abs(W_L) @ cb.entry_remainder @ np.abs(W_R)) * (1 + FLOAT_ERROR)
            rem_G = np.minimum(rem_G, np.where(np.isfinite(entries), entries, np.inf))
        s_G, low_G, share_G = _relative_lower(G, dG, d2G, rem_G, h)
        low_G = np.maximum(low_G, _vertex_gram_lower(G, dG, d2G, rem_G, h))
        s_J = np.linalg.svd(cb.J, compute_uv=False)[:, -1]
        ell_J = taylor_deviation_bound(cb.dJ, cb.d2J, cb.remainder(), h) * (1 + FLOAT_ERROR) + FLOAT_ERROR * s_J
        low_J = np.maximum(s_J - ell_J, low_G / (self.wl * self.wr * (1 + FLOAT_ERROR)))
        low_J = np.where(np.isnan(low_J), -np.inf, low_J)
        low_C = cb.chart_lower - FLOAT_ERROR if self.has_chart else np.full(c.shape[0], np.inf)
        keys = np.stack([(low_J - self.sigma_floor) / max(self.sigma_floor, 1e-300),
                         low_G - (1.0 + WEIGHT_SLACK), low_C - self.chart_floor], axis=1)
        binding = np.argmin(keys, axis=1)
        # split along the joint that contributes most to the binding bound (the chart: the widest joint)
        share_J = h * (np.linalg.norm(cb.dJ, axis=(2, 3)) + np.einsum("Nj,Nij->Ni", h, np.linalg.norm(cb.d2J, axis=(3, 4))))
        cont = np.where((binding == 0)[:, None], share_J, np.where((binding == 1)[:, None], share_G, h))
        cont = np.where(np.all(np.isfinite(cont), axis=1, keepdims=True), cont, h)   # unbounded: the widest joint
        fail_centre = np.where(s_J < self.sigma_floor, 1, np.where(s_G <= 1.0, 2, 0))
        if self.has_chart:
            fail_centre = np.where((fail_centre == 0) & (cb.chart_center < self.chart_floor), 3, fail_centre)
        return {"key": keys.min(axis=1), "binding": binding, "split": np.argmax(cont, axis=1), "fail": fail_centre,
                "s_J": s_J, "s_G": s_G, "chart": cb.chart_center, "low_J": low_J, "low_G": low_G,
                "low_C": low_C}


def _spectral_norm(X: np.ndarray) -> np.ndarray:
    """``‖X‖₂`` of each matrix of a batch (…, p, q): the root of the largest eigenvalue of XᵀX."""
    XtX = np.swapaxes(X, -1, -2) @ X
    top = largest_eigenvalues(XtX.reshape((-1,) + XtX.shape[-2:])).reshape(XtX.shape[:-2])
    return np.sqrt(np.maximum(top, 0.0))


def _relative_lower(M: np.ndarray, dM: np.ndarray, d2M: np.ndarray, rem: np.ndarray, h: np.ndarray):
    """``σ_min(M(c))`` and a lower bound of ``σ_min(M(q))`` over each cell from the Taylor form relative to
    M(c) (module docstring), with X on the side (left or right) whose first-order term is smaller; and
    each joint's share of the bound (to split).

    M (N, m, m), dM (N, n, m, m), d2M (N, n, n, m, m), rem (N,) ≥ ‖remainder‖₂, h (N, n).
    """
    N, n = h.shape
    s = np.linalg.svd(M, compute_uv=False)
    s_min = s[:, -1]
    with np.errstate(all="ignore"):
        X = np.linalg.inv(np.where((s_min > 0)[:, None, None], M, np.eye(M.shape[1])))
    x_norm = _spectral_norm(X) * (1 + FLOAT_ERROR)
    eye = np.eye(M.shape[1])
    Y1 = {"left": X[:, None] @ dM, "right": dM @ X[:, None]}
    y1 = {side: _spectral_norm(Y) for side, Y in Y1.items()}                # (N, n)
    left = np.sum(h * y1["left"], axis=1) < np.sum(h * y1["right"], axis=1)
    res = np.where(left, np.linalg.norm(X @ M - eye, axis=(1, 2)), np.linalg.norm(M @ X - eye, axis=(1, 2)))
    Y1s = np.where(left[:, None, None, None], Y1["left"], Y1["right"])
    y1s = np.where(left[:, None], y1["left"], y1["right"])
    iu, ju = np.triu_indices(n)
    pairs = d2M[:, iu, ju]
    Y2 = np.empty_like(pairs)
    Y2[left] = X[left, None] @ pairs[left]
    Y2[~left] = pairs[~left] @ X[~left, None]
    y2 = _spectral_norm(Y2)                                                 # (N, pairs)
    weight = np.where(iu == ju, 0.5, 1.0)                                  # ½ Σ_ij over the symmetric pairs
    lin = np.minimum(np.sum(h * y1s, axis=1), _vertex_norm(Y1s, h))
    quad = np.sum(weight * h[:, iu] * h[:, ju] * y2, axis=1)
    total = (res + lin + quad + x_norm * rem) * (1 + FLOAT_ERROR) + FLOAT_ERROR * x_norm * s[:, 0]
    with np.errstate(invalid="ignore"):
        low = (1.0 - total) / x_norm
    low = np.where((s_min > 0) & np.isfinite(low), low, -np.inf)
    pair = np.zeros((N, n, n))
    pair[:, iu, ju] = y2
    pair[:, ju, iu] = y2
    share = h * (y1s + np.einsum("Nj,Nij->Ni", h, pair))
    return s_min, low, share


@functools.lru_cache(maxsize=None)
def _corner_signs(n: int) -> np.ndarray:
    """The 2ⁿ sign patterns of a box's corners (2ⁿ, n), the first joint's sign +1 in the first half."""
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    signs.setflags(write=False)
    return signs


def _vertex_gram_lower(M: np.ndarray, dM: np.ndarray, d2M: np.ndarray, rem: np.ndarray, h: np.ndarray) -> np.ndarray:
    """A second lower bound of ``σ_min(M(q))`` over each cell, exact to first order (module docstring):
    ``√μ − ½ Σ_ij h_ih_j‖∂_i∂_jM‖ − rem`` with ``μ`` the least over the cell's 2ⁿ vertices δ of
    ``λ_min(MᵀM + MᵀL(δ) + L(δ)ᵀM)``; ``−inf`` where μ ≤ 0 or n > 10 (too many vertices).

    M (N, m, n) with m ≥ n, dM (N, n, m, n), d2M (N, n, n, m, n) symmetric in its two joint indices (the
    quadratic term is summed over i ≤ j), rem (N,) ≥ ‖remainder‖₂, h (N, n) ≥ 0 (as ``_relative_lower``).
    """
    N, n = h.shape
    if n > 10:
        return np.full(N, -np.inf)
    L = np.einsum("sk,Nk,Nkab->Nsab", _corner_signs(n), h, dM, optimize=True)        # L(δ) at each of the 2ⁿ
    cross = np.swapaxes(M, 1, 2)[:, None] @ L
    gram = (np.swapaxes(M, 1, 2) @ M)[:, None] + cross + np.swapaxes(cross, 2, 3)
    mu = smallest_eigenvalues(gram.reshape((-1,) + gram.shape[2:])).reshape(N, -1).min(axis=1)   # NaN stays
    m_norm = _spectral_norm(M)
    lin = np.sum(h * _spectral_norm(dM), axis=1)                                       # ≥ ‖L(δ)‖₂ on the cell
    mu = mu - FLOAT_ERROR * (m_norm ** 2 + 2.0 * m_norm * lin)        # the products and λ_min (within 8nε·max|H|)
    iu, ju = np.triu_indices(n)
    weight = np.where(iu == ju, 0.5, 1.0)
    quad = np.sum(weight * h[:, iu] * h[:, ju] * _spectral_norm(d2M[:, iu, ju]), axis=1)
    with np.errstate(invalid="ignore"):
        low = np.sqrt(np.maximum(mu, 0.0)) * (1 - FLOAT_ERROR) - (quad + rem) * (1 + FLOAT_ERROR)
    return np.where((mu > 0) & np.isfinite(low), low, -np.inf)


def _vertex_norm(D: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``max over |δ_k| ≤ h_k of ‖Σ_k δ_k D_k‖₂`` per cell: the norm is convex in δ, so the maximum is at a
    vertex of the box, and ``±δ`` give the same norm (2ⁿ⁻¹ sign patterns). D (N, n, m, n), h (N, n)."""
    n = h.shape[1]
    if n > 10:
        return np.full(h.shape[0], np.inf)
    signs = _corner_signs(n)[: 2 ** (n - 1)]                                     # the first joint's sign +1
    X = np.einsum("sk,Nk,Nkab->Nsab", signs, h, D, optimize=True)
    return _spectral_norm(X).max(axis=1)


_TREE_DIGITS = "0123456789abcdefghijklmnopqrstuvwxyz"


def _cell_tree(children: dict, root: int = 0) -> str:
    """The bisection tree in preorder: the split joint of each inner node (one character, ``0``–``9``,
    ``a``–``z``), ``.`` for a leaf; ``children`` maps a node to ``(joint, lower child, upper child)``."""
    out, stack = [], [root]
    while stack:
        node = stack.pop()
        if node in children:
            joint, lower, upper = children[node]
            out.append(_TREE_DIGITS[joint])
            stack += [upper, lower]
        else:
            out.append(".")
    return "".join(out)


_FAILURES = {1: "σ_min(J) below the floor", 2: "N not positive definite", 3: "the Euler chart below its floor"}


#: the bound each key component measures, the lower bound shown (its label, field and offset) and what to change
#: when it is the one that fails
_BOUNDS = {0: ("σ_min(J) ≥ the floor", "σ_min(J) ≥", "low_J", 0.0,
               "a smaller box away from singularities, or a lower [region] sigma_floor"),
           1: ("σ_min(G) > 1 + η (N(q) ≻ 0 through the LMI weights)", "σ_min(G) − 1 ≥", "low_G", 1.0,
               "[verify] region_backoff (e.g. 3: more margin at the samples to carry to the cells)"),
           2: ("|cos β| ≥ the chart floor (the Euler angles)", "|cos β| ≥", "low_C", 0.0,
               "a box farther from the Euler singularity")}


def _budget_reason(max_cells: int, covered: int, heap: list, store: dict) -> str:
    """Why the budget ran out: the open cells that already pass (popped weakest-first, they wait in the heap), the
    bound that fails at the weakest cell, and what would help."""
    passing = sum(1 for key, _ in heap if key >= 0)
    c, h, e = store[heap[0][1]]
    what, shown, field_name, offset, remedy = _BOUNDS[int(e["binding"])]
    return (f"cell budget of {max_cells} reached: {covered + passing} cells pass ({covered} covered, {passing} still "
            f"queued), {len(heap) - passing} do not; at the weakest cell (centre q = {np.round(c, 4).tolist()}, "
            f"half-widths ≤ {float(np.max(h)):.3g} rad) the bound that fails is {what}: {shown} "
            f"{float(e[field_name]) - offset:.3g} there. Try {remedy}, a larger [region] max_cells, or a smaller box")


#: the denominator of the proven share reported to ``progress``
PARTS = 1_000_000


def share_in_parts(share: float) -> int:
    """A share of a volume in parts per million, rounded down and clipped to [0, PARTS] (a share summed in float
    may exceed 1 by rounding)."""
    return int(min(PARTS, max(0, math.floor(share * PARTS))))


#: cells per chunk of a round's evaluation: the chunks are the same in one process and on Dask workers, so the
#: bounds, the cell tree and the margins are too (a chunk's floats do not depend on where it runs)
CELL_CHUNK = 128


def _evaluate_in_chunks(cells, c: np.ndarray, h: np.ndarray, cell_map) -> dict | None:
    """The bounds of the cells ``c, h`` in chunks of :data:`CELL_CHUNK`, by ``cell_map`` (None: here), joined."""
    chunks = [(c[i:i + CELL_CHUNK], h[i:i + CELL_CHUNK]) for i in range(0, c.shape[0], CELL_CHUNK)]
    parts = [cells.evaluate(*chunk) for chunk in chunks] if cell_map is None else cell_map(cells, chunks)
    if any(part is None for part in parts):
        return None
    return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}


def cover_box(robot: RobotModel, Dd: np.ndarray, Q: np.ndarray, q_min, q_max, sigma_floor: float,
              max_cells: int = 50000, chart_floor: float = 0.0, batch: int = 512, progress=None,
              cell_map=None) -> CoverageResult:
    """Carry the σ_min(J), N and chart margins from cell centres to the whole box by bisection.

    Cells are refined weakest-first in batches of ``batch`` (a priority queue on the lowest
    margin), so a failing configuration inside the box is approached directly; ``progress(
    "coverage", evaluated, max_cells)`` and ``progress("coverage-proven", ppm, 1_000_000)`` (the covered share
    of the box's volume, in parts per million, rounded down) are called after each batch. ``cell_map(cells,
    chunks)`` evaluates a round's chunks elsewhere (:class:`flexcert.verify.distributed.DaskCellMap`): the
    queue stays here, and the result is the same as without it.
    """
    start = time.perf_counter()
    weights = coverage_weights(Dd, Q)
    if weights is None:
        return CoverageResult("samples", reason="D_d or (Q⁻¹)_zz not positive definite: the box is not covered")
    cells = _Cells(robot, weights[0], weights[1], sigma_floor, chart_floor)
    lo, hi = np.asarray(q_min, float), np.asarray(q_max, float)
    c0, h0 = (0.5 * (lo + hi))[None], (0.5 * (hi - lo))[None]
    ev = _evaluate_in_chunks(cells, c0, h0, cell_map)
    if ev is None:
        return CoverageResult("samples", reason=f"no rigorous bound on J over a cell is implemented for {robot.name} "
                                                f"({robot.task} task): only the samples are checked")
    heap, store, counter, children = [], {}, 0, {}
    evaluated = 1
    low = {"J": np.inf, "G": np.inf, "C": np.inf}
    covered, covered_volume = 0, 0.0
    wide = h0[0] > 0

    def push(c, h, ev):
        nonlocal counter
        for b in range(c.shape[0]):
            store[counter] = (c[b], h[b], {k: v[b] for k, v in ev.items()})
            heapq.heappush(heap, (float(ev["key"][b]), counter))
            counter += 1

    def result(kind, violation=None, reason="", examples=()):
        return CoverageResult(kind, covered, len(heap), violation, float(low["J"]), float(low["G"] - 1.0), reason,
                              list(examples), evaluated, float(low["C"]), time.perf_counter() - start,
                              {"W_L": weights[0], "W_R": weights[1], "eta": WEIGHT_SLACK},
                              _cell_tree(children) if kind == "box" else None,
                              getattr(cell_map, "how", None) or "this process")

    push(c0, h0, ev)
    while heap:
        popped = [heapq.heappop(heap) for _ in range(min(batch, len(heap)))]
        split = []
        for key, ident in popped:
            c, h, e = store.pop(ident)
            if e["fail"]:
                what = _FAILURES[int(e["fail"])]
                heapq.heappush(heap, (key, ident))
                return result("samples", {"q": c.tolist(), "sigma_min": float(e["s_J"]),
                                          "margin": float(e["s_G"] - 1.0), "chart": float(e["chart"]), "what": what},
                              f"a configuration inside the box fails: {what} at q = {np.round(c, 6).tolist()} "
                              f"(after {covered} cells covered)")
            if key >= 0:
                covered += 1
                covered_volume += float(np.prod(h[wide] / h0[0][wide]))
                low["J"], low["G"], low["C"] = (min(low["J"], e["low_J"]), min(low["G"], e["low_G"]),
                                                min(low["C"], e["low_C"]))
            else:
                split.append((key, ident, c, h, int(e["split"]), e))
        if progress:
            progress("coverage", evaluated, max_cells)
            progress("coverage-proven", share_in_parts(covered_volume), PARTS)
        if not split:
            continue
        if evaluated + 2 * len(split) > max_cells:
            for key, ident, c, h, _, e in split:
                store[ident] = (c, h, e)
                heapq.heappush(heap, (key, ident))
            examples = [{"center": store[i][0].tolist(), "half_width": store[i][1].tolist()}
                        for _, i in heapq.nsmallest(5, heap)]
            return result("samples", None, _budget_reason(max_cells, covered, heap, store), examples)
        m = len(split)
        C = np.array([it[2] for it in split])
        Hw = np.array([it[3] for it in split])
        r = np.array([it[4] for it in split])
        Hw[np.arange(m), r] *= 0.5
        kids_c = np.concatenate([C, C])
        kids_h = np.concatenate([Hw, Hw])
        kids_c[np.arange(m), r] -= Hw[np.arange(m), r]
        kids_c[m + np.arange(m), r] += Hw[np.arange(m), r]
        for i, it in enumerate(split):
            children[it[1]] = (int(r[i]), counter + i, counter + m + i)
        ev = _evaluate_in_chunks(cells, kids_c, kids_h, cell_map)
        evaluated += kids_c.shape[0]
        push(kids_c, kids_h, ev)
    return result("box", reason=f"every point of the box is covered by {counted(covered, 'cell')} "
                                f"({evaluated} evaluated, {time.perf_counter() - start:.2f} s; "
                                f"σ_min(J) ≥ {low['J']:.4g}, σ_min(G) − 1 ≥ {low['G'] - 1.0:.3g}"
                                + (f", |cos β| ≥ {low['C']:.3g}" if cells.has_chart else "") + ")")
