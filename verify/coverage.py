r"""From samples to the whole box: Lipschitz bounds on J and adaptive subdivision (docs/theory.md §4).

For a cell with centre c and half-widths h, if ``‖J(q) − J(c)‖₂ ≤ ℓ`` for every q in the
cell, then for every q in the cell

- ``σ_min(J(q)) ≥ σ_min(J(c)) − ℓ`` (σ_min is 1-Lipschitz in ‖ΔJ‖₂, Weyl), and
- with ``R = (Q⁻¹)_zz``, N(q) ≻ 0 ⇔ ``2J(q)ᵀD_dJ(q) ≻ R`` ⇔ ``σ_min(G(q)) > 1`` for
  ``G(q) = √2 D_d^½ J(q) R^−½``, and ``G`` changes by at most ``√2‖D_d^½‖‖R^−½‖ ℓ``, so
  ``σ_min(G(q)) ≥ σ_min(G(c)) − √2‖D_d^½‖‖R^−½‖ ℓ``.

A cell is covered when both bounds stay above their thresholds; otherwise it is
bisected along the joint that contributes most to ℓ, up to a cell budget. A
cell centre that itself fails is a violation (a new sample that fails); cells
left when the budget runs out make the coverage ``samples`` instead of ``box``.

Lipschitz bound of the planar chain (rigorous, global). With φ_j = q_1 + … + q_j,
column k of the position Jacobian is ``Σ_{j≥k} l_j (−sin φ_j, cos φ_j)``, and

    ∂J_{:,k}/∂q_r = Σ_{j ≥ max(k, r)} l_j (−cos φ_j, −sin φ_j),   ‖·‖₂ ≤ L_kr = Σ_{j ≥ max(k,r)} l_j.

So ``‖ΔJ_{:,k}‖ ≤ Σ_r L_kr |Δq_r|`` and ``‖ΔJ‖₂ ≤ ‖ΔJ‖_F ≤ (Σ_k (Σ_r L_kr h_r)²)^½ = ℓ``.
The orientation row of the 3R task (all ones) is constant. For a joint-space
task ``J ≡ I`` and ``ℓ = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexcert.sim import RobotModel

__all__ = ["CoverageResult", "jacobian_lipschitz_matrix", "cover_box"]


def jacobian_lipschitz_matrix(robot: RobotModel) -> np.ndarray | None:
    """Matrix L (n, n) with ``‖ΔJ_{:,k}‖₂ ≤ Σ_r L_kr |Δq_r|``, or None when no rigorous bound is known.

    The task and the dynamics backend say it (:meth:`Task.jacobian_lipschitz`): zero for a
    joint-space task, the chain geometry for a planar chain, None where no bound is implemented.
    """
    return robot.jacobian_lipschitz()


@dataclass
class CoverageResult:
    """Outcome of :func:`cover_box`.

    Attributes
    ----------
    coverage : {"global", "box", "samples", "none"}
        ``none`` when nothing was checked (the LMI was not solved).
    covered_cells, open_cells : int
    violation : dict or None
        A cell centre that fails (σ_min below the floor or a non-positive LMI margin).
    sigma_lower : float
        Lower bound of σ_min(J) over the covered cells.
    margin_lower : float
        Lower bound of the LMI margin over the covered cells.
    reason : str
    """

    coverage: str
    covered_cells: int = 0
    open_cells: int = 0
    violation: dict | None = None
    sigma_lower: float = float("nan")
    margin_lower: float = float("nan")
    reason: str = ""
    open_examples: list = field(default_factory=list)

    def to_dict(self):
        return {"coverage": self.coverage, "covered_cells": self.covered_cells, "open_cells": self.open_cells,
                "violation": self.violation, "sigma_lower": self.sigma_lower, "margin_lower": self.margin_lower,
                "reason": self.reason, "open_examples": self.open_examples}


def cover_box(robot: RobotModel, Dd: np.ndarray, Q: np.ndarray, q_min, q_max, sigma_floor: float,
              max_cells: int = 50000) -> CoverageResult:
    """Carry the σ_min and N margins from cell centres to the whole box by bisection.

    Cells are refined weakest-first (a priority queue on the lower bound), so a
    singular set inside the box is approached directly.
    """
    import heapq

    L = jacobian_lipschitz_matrix(robot)
    if L is None:
        return CoverageResult("samples", reason=f"no rigorous Lipschitz bound on J is implemented for {robot.name} "
                                                f"({robot.task} task): only the samples are checked")
    n = robot.n
    R = np.linalg.inv(Q)[:n, :n]
    w, V = np.linalg.eigh(0.5 * (R + R.T))
    if w.min() <= 0:
        return CoverageResult("samples", reason="(Q⁻¹)_zz not positive definite")
    R_isqrt = V @ np.diag(w ** -0.5) @ V.T
    dw, dV = np.linalg.eigh(0.5 * (Dd + Dd.T))
    D_sqrt = dV @ np.diag(np.sqrt(np.maximum(dw, 0.0))) @ dV.T
    g_lip = np.sqrt(2.0) * float(np.linalg.norm(D_sqrt, 2)) * float(np.linalg.norm(R_isqrt, 2))
    lo, hi = np.asarray(q_min, float), np.asarray(q_max, float)
    col = np.sum(L, axis=0)
    heap, counter = [], 0
    covered, evaluated = 0, 0
    sig_low, marg_low = np.inf, np.inf

    def push(c, h):
        nonlocal counter, evaluated
        evaluated += 1
        J = robot.task_jacobian(c)
        s_J = float(np.linalg.svd(J, compute_uv=False)[-1])
        s_G = float(np.linalg.svd(np.sqrt(2.0) * D_sqrt @ J @ R_isqrt, compute_uv=False)[-1])
        ell = float(np.linalg.norm(L @ h))
        key = min(s_J - ell - sigma_floor, s_G - g_lip * ell - 1.0)
        heapq.heappush(heap, (key, counter, c, h, s_J, s_G, ell))
        counter += 1

    push(0.5 * (lo + hi), 0.5 * (hi - lo))
    while heap:
        key, _, c, h, s_J, s_G, ell = heapq.heappop(heap)
        if s_J < sigma_floor or s_G <= 1.0:
            what = "σ_min(J) below the floor" if s_J < sigma_floor else "N not positive definite"
            return CoverageResult("samples", covered, len(heap) + 1,
                                  {"q": c.tolist(), "sigma_min": s_J, "margin": s_G - 1.0, "what": what},
                                  float(min(sig_low, s_J)), float(min(marg_low, s_G - 1.0)),
                                  f"a configuration inside the box fails: {what} at q = {np.round(c, 6).tolist()}")
        if key >= 0:
            # the weakest cell is covered, hence so are all the others in the queue
            for item in [(key, 0, c, h, s_J, s_G, ell)] + heap:
                covered += 1
                sig_low = min(sig_low, item[4] - item[6])
                marg_low = min(marg_low, item[5] - g_lip * item[6] - 1.0)
            return CoverageResult("box", covered, 0, None, float(sig_low), float(marg_low),
                                  f"every point of the box is covered by {covered} cells "
                                  f"(σ_min(J) ≥ {sig_low:.4g}, σ_min(G) − 1 ≥ {marg_low:.3g})")
        if evaluated + 2 > max_cells:
            heapq.heappush(heap, (key, -1, c, h, s_J, s_G, ell))
            examples = [{"center": it[2].tolist(), "half_width": it[3].tolist()} for it in heapq.nsmallest(5, heap)]
            return CoverageResult("samples", covered, len(heap), None, float(sig_low), float(marg_low),
                                  f"cell budget of {max_cells} reached with {len(heap)} cells not covered", examples)
        r = int(np.argmax(col * h))
        h2 = h.copy()
        h2[r] *= 0.5
        for sgn in (-1.0, 1.0):
            c2 = c.copy()
            c2[r] += sgn * h2[r]
            push(c2, h2)
    return CoverageResult("box", covered, 0, None, float(sig_low), float(marg_low), "empty box")
