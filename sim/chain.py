r"""Rigorous bounds on the task Jacobian of a serial revolute chain over a box of configurations.

The box coverage of the certificate (DESIGN §6) needs, for a cell with centre c and
half-widths h, a bound on ``‖J(q) − J(c)‖₂`` for every q of the cell. It uses a
Taylor expansion at the centre,

    ‖J(q) − J(c)‖₂ ≤ Σ_k h_k ‖∂_k J(c)‖₂ + ½ Σ_ij H_ij h_i h_j,    H_ij ≥ sup_cell ‖∂_i∂_j J‖₂,

with the first derivatives computed exactly at the centre and the second derivatives
bounded from the chain geometry.

Geometric Jacobian (world-aligned, at the task point p): column k is
``J_k = (a_k × (p − o_k), a_k)`` with a_k the unit axis of joint k and o_k a point on it.
Joint i moves every point and direction distal to it (a_k, o_k for k > i; p always), so

    ∂_i J_k = a_i × J_k                      (both parts)   for i < k,
    ∂_i J_k = (a_k × J_i^lin, 0)                             for i ≥ k,

(Jacobi identity for i < k). With the reach ``ρ_k ≥ ‖p − o_k‖`` (the sum of the link
offsets from joint k to the task frame) and ``‖∂_j a_i‖ ≤ [j < i]`` (zero when all axes are
parallel, as in a planar chain), the first derivatives are bounded by
``F^lin_ik = ρ_k`` (i < k), ``ρ_i`` (i ≥ k), ``F^ang_ik = [i < k]``, and differentiating once
more gives the second-derivative bounds of :func:`second_derivative_bounds`.

ZYX Euler angles (``R = Rz(α)Ry(β)Rx(γ)``): the analytic rows are ``E(α, β) a_k`` with
``E = T⁻¹``; ``|∂β/∂q_i| ≤ 1`` (the β row of E has unit norm), so on a cell
``|cos β| ≥ |cos β(c)| − ‖h‖₁ = c̲``, and E and its α, β derivatives are bounded by powers
of ``1/c̲`` (:func:`euler_zyx_cell_bounds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SerialChain", "CellJacobian", "spatial_jacobian", "jacobian_derivatives", "second_derivative_bounds",
           "euler_zyx_cell_bounds", "cell_remainder"]


@dataclass(frozen=True)
class SerialChain:
    """Geometry of a serial chain of revolute joints that bounds its Jacobian's derivatives.

    Attributes
    ----------
    reach : ndarray (n,)
        ``ρ_k ≥ ‖p − o_k‖`` for every configuration: the sum of the link offsets from
        joint k's origin (on its axis) to the task point.
    parallel_axes : bool
        All joint axes parallel (a planar chain): the axes do not turn, ``∂a = 0``.
    """

    reach: np.ndarray
    parallel_axes: bool = False


@dataclass(frozen=True)
class CellJacobian:
    """The task Jacobian at cell centres and the bounds that carry it over each cell.

    Attributes
    ----------
    J : ndarray (N, m, n)
        ``J(c)`` at the centres.
    dJ : ndarray (N, n, m, n)
        ``dJ[:, i] = ∂J/∂q_i (c)``.
    blocks : tuple of (list of int, ndarray (N, n, n))
        Row blocks of J with ``H_ij ≥ sup over the cell of ‖∂_i∂_j J[rows]‖₂`` for each
        (kept apart so that a weighting of the rows, such as D_d^½, weighs each block's remainder).
    chart_lower : ndarray (N,)
        Lower bound over the cell of the distance to the chart's singularity
        (``|cos β|`` for ZYX Euler angles; 1 when the chart has none).
    chart_center : ndarray (N,)
        That distance at the centre.
    """

    J: np.ndarray
    dJ: np.ndarray
    blocks: tuple
    chart_lower: np.ndarray
    chart_center: np.ndarray


def spatial_jacobian(frame) -> np.ndarray:
    """The world-aligned 6-row Jacobian (linear; angular) of a frame, (N, 6, n).

    A planar chain's 3-row Jacobian (x, y, angle) becomes (x, y, 0; 0, 0, angle).
    """
    J = np.asarray(frame.jacobian, dtype=float)
    if J.shape[1] == 6:
        return J
    N, _, n = J.shape
    out = np.zeros((N, 6, n))
    out[:, 0:2], out[:, 5] = J[:, 0:2], J[:, 2]
    return out


def jacobian_derivatives(Jg: np.ndarray) -> np.ndarray:
    """``∂J_k/∂q_i`` of the geometric Jacobian, exactly, from the Jacobian itself: (N, n(i), 6, n(k)).

    ``a_i × J_k`` for i < k; ``(a_k × J_i^lin, 0)`` for i ≥ k (module docstring).
    """
    lin, ax = Jg[:, :3, :], Jg[:, 3:, :]
    n = Jg.shape[2]
    rot_lin = np.cross(ax[:, :, :, None], lin[:, :, None, :], axis=1)      # [N, :, i, k] = a_i × lin_k
    rot_ang = np.cross(ax[:, :, :, None], ax[:, :, None, :], axis=1)       # a_i × a_k
    tip_lin = np.cross(ax[:, :, None, :], lin[:, :, :, None], axis=1)      # a_k × lin_i
    before = (np.arange(n)[:, None] < np.arange(n)[None, :])               # i < k
    d_lin = np.where(before, rot_lin, tip_lin)
    d_ang = np.where(before, rot_ang, 0.0)
    return np.concatenate([d_lin, d_ang], axis=1).transpose(0, 2, 1, 3)   # (N, i, 6, k)


def second_derivative_bounds(chain: SerialChain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Global bounds ``(H_lin, H_ang, F_ang)``: ``H[i, j, k] ≥ sup ‖∂_i∂_j J_k‖`` of the linear and angular
    parts of column k, and ``F_ang[i, k] ≥ sup ‖∂_i a_k‖``.

    From ``∂_j(a_i × J_k) = ∂_j a_i × J_k + a_i × ∂_j J_k`` (i < k) and
    ``∂_j(a_k × J_i^lin) = ∂_j a_k × J_i^lin + a_k × ∂_j J_i^lin`` (i ≥ k), with
    ``‖J_k^lin‖ ≤ ρ_k``; the smaller of the two orders (i, j), (j, i) is kept.
    """
    rho = np.asarray(chain.reach, dtype=float)
    n = rho.size
    rate = 0.0 if chain.parallel_axes else 1.0
    i, k = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    A = rate * (i < k)                                   # A[j, i] ≥ ‖∂_j a_i‖  (indices: A[first, second])
    F_lin = np.where(i < k, rho[k], rho[i])              # F_lin[i, k] ≥ ‖∂_i J_k^lin‖
    F_ang = A.copy()                                     # F_ang[i, k] ≥ ‖∂_i a_k‖
    H_lin = np.empty((n, n, n))
    H_ang = np.empty((n, n, n))
    for a in range(n):
        for b in range(n):
            for c in range(n):
                H_lin[a, b, c] = min(_lin_bound(a, b, c, A, F_lin, rho), _lin_bound(b, a, c, A, F_lin, rho))
                H_ang[a, b, c] = min(_ang_bound(a, b, c, A, F_ang), _ang_bound(b, a, c, A, F_ang))
    return H_lin, H_ang, F_ang


def _lin_bound(i, j, k, A, F_lin, rho) -> float:
    """Bound on ‖∂_j ∂_i J_k^lin‖ differentiating the formula of ∂_i J_k by q_j."""
    if i < k:
        return A[j, i] * rho[k] + F_lin[j, k]
    return A[j, k] * rho[i] + F_lin[j, i]


def _ang_bound(i, j, k, A, F_ang) -> float:
    """Bound on ‖∂_j ∂_i a_k‖: ``∂_j(a_i × a_k)`` for i < k, else 0."""
    return A[j, i] + F_ang[j, k] if i < k else 0.0


def euler_zyx_cell_bounds(angles: np.ndarray, Eul: np.ndarray, ax: np.ndarray, d_ax: np.ndarray,
                          h: np.ndarray, H_ang: np.ndarray, F_ang: np.ndarray, parallel_axes: bool):
    """The ZYX analytic rows ``E(α, β) a_k`` at the centres, their exact derivatives and second-order bounds.

    Parameters
    ----------
    angles : (N, 3) ZYX angles at the centres; Eul : (N, 3, 3) ``E = T⁻¹`` there;
    ax : (N, 3, n) joint axes; d_ax : (N, n, 3, n) ``∂a_k/∂q_i``; h : (N, n) half-widths;
    H_ang, F_ang : the global bounds of :func:`second_derivative_bounds`.

    Returns
    -------
    rows : (N, 3, n); d_rows : (N, n, 3, n); H : (N, n, n, n) bounds ``[i, j, k]``;
    c_low : (N,) lower bound of ``|cos β|`` on the cell (≤ 0 when not bounded away from 0).
    """
    al, be = angles[:, 0], angles[:, 1]
    ca, sa, cb, sb = np.cos(al), np.sin(al), np.cos(be), np.sin(be)
    rows = Eul @ ax                                                         # (α_k, β_k, γ_k) = ∂φ/∂q_k
    E_a = np.zeros_like(Eul)                                                # ∂E/∂α
    E_a[:, 0, 0], E_a[:, 0, 1] = -sa * sb / cb, ca * sb / cb
    E_a[:, 1, 0], E_a[:, 1, 1] = -ca, -sa
    E_a[:, 2, 0], E_a[:, 2, 1] = -sa / cb, ca / cb
    E_b = np.zeros_like(Eul)                                                # ∂E/∂β
    E_b[:, 0, 0], E_b[:, 0, 1] = ca / cb ** 2, sa / cb ** 2
    E_b[:, 2, 0], E_b[:, 2, 1] = ca * sb / cb ** 2, sa * sb / cb ** 2
    dE = E_a[:, None] * rows[:, 0, :, None, None] + E_b[:, None] * rows[:, 1, :, None, None]   # (N, i, 3, 3)
    d_rows = dE @ ax[:, None] + Eul[:, None] @ d_ax                          # (N, i, 3, k)
    c = np.abs(cb) - np.sum(h, axis=1)                                      # |cos β| ≥ c on the cell
    n = ax.shape[2]
    safe = np.where(c > 0, c, np.nan)[:, None, None, None]
    r2 = math.sqrt(2.0)
    eA, eB, eAA, eAB, eBB = r2 / safe, r2 / safe ** 2, r2 / safe, r2 / safe ** 2, 2 * r2 / safe ** 3
    e0 = np.sqrt(1.0 + 2.0 / safe ** 2)                                     # ‖E‖_F
    dE_sup = eA / safe + eB                                                 # ‖∂_i E‖ (|α_i| ≤ 1/c, |β_i| ≤ 1)
    rate = 0.0 if parallel_axes else 1.0
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    A = (rate * (jj < ii))[None, :, :, None]                                # ‖∂_j a_i‖ ≤ [j < i], as [i, j]
    dalpha = dE_sup + A / safe                                              # |∂_j α_i|
    dbeta = 1.0 / safe + A                                                  # |∂_j β_i|
    ddE = (eAA / safe + eAB) / safe + eA * dalpha + (eAB / safe + eBB) + eB * dbeta      # ‖∂_j ∂_i E‖, [i, j]
    Fa = F_ang[None]                                                        # [i, k]
    H = ddE + dE_sup * (Fa[:, None, :, :] + Fa[:, :, None, :]) + e0 * H_ang[None]
    H = np.minimum(H, H.transpose(0, 2, 1, 3))
    H = np.where(np.isnan(H), np.inf, H)
    return rows, d_rows, H, c


def cell_remainder(H: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``½ hᵀ H h`` per cell: the second-order Taylor remainder bound, (N,)."""
    return 0.5 * np.einsum("Ni,Nij,Nj->N", h, np.broadcast_to(H, h.shape[:1] + H.shape[-2:]), h)
