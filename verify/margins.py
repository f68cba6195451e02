"""How far a certified P is from failing: the parameter changes it still tolerates (DESIGN §6).

With P fixed, a change of the joint stiffness K, the motor inertia B or the torque gains K_s, K_t
changes the torque-loop matrix A to A', hence ``Q' = −(A'ᵀP + PA')``. The certificate still holds
with the same P if Q' ≻ 0 and N(q) ≻ 0 on the claimed set, i.e. ``S(q) ≻ (Q'⁻¹)_zz``. The
certificate proved ``S(q) ⪰ c·(Q⁻¹)_zz`` on that set (``c`` from the coverage), so it suffices that

    [[c·(Q⁻¹)_zz, E₁ᵀ], [E₁, Q']] ≻ 0       (Schur complement, Q' ≻ 0).

Both conditions are linear matrix inequalities in Q', and Q' is affine in the relative changes
δ_i of each joint's row (``K' = diag(1 + δ)K``, ``(B')⁻¹ = diag(1 + δ)⁻¹B⁻¹`` affine in
``u_i = 1/(1 + δ_i)``, ``K_s' = diag(1 + δ)K_s``, ``K_t' = diag(1 + δ)K_t``), so they hold for
every ``|δ_i| ≤ ρ`` iff they hold at the 2ⁿ vertices. The largest such ρ is found by bisection.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["tolerated_changes", "PARAMETER_GROUPS"]

#: the parameter groups whose tolerated relative change is reported
PARAMETER_GROUPS = ("K", "B", "Ks", "Kt")


def _perturbed_A(K, B, Ks, Kt, group: str, deltas: np.ndarray) -> np.ndarray:
    """The torque-loop matrices A' for each row of relative changes ``deltas`` (V, n) of one group: (V, 2n, 2n)
    (one matrix for one row (n,))."""
    single = np.ndim(deltas) == 1
    deltas = np.atleast_2d(np.asarray(deltas, dtype=float))
    V, n = deltas.shape
    k = np.broadcast_to(K, (V, n)) * (1.0 + deltas) if group == "K" else np.broadcast_to(K, (V, n))
    binv = 1.0 / (np.broadcast_to(B, (V, n)) * (1.0 + deltas)) if group == "B" else np.broadcast_to(1.0 / B, (V, n))
    ks = (1.0 + deltas)[:, :, None] * Ks if group == "Ks" else np.broadcast_to(Ks, (V, n, n))
    kt = (1.0 + deltas)[:, :, None] * Kt if group == "Kt" else np.broadcast_to(Kt, (V, n, n))
    A = np.zeros((V, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -kt
    idx = np.arange(n)
    A[:, n + idx, idx] -= k * binv
    A[:, n:, n:] = -ks
    return A[0] if single else A


def _holds(A2, P, lower_blocks) -> bool:
    """Q' ≻ 0 and ``[[L, E₁ᵀ], [E₁, Q']] ≻ 0`` for every L, at every A' of the batch A2 (float64 Cholesky)."""
    n = lower_blocks[0].shape[0]
    Q2 = -(np.swapaxes(A2, 1, 2) @ P + P @ A2)
    Q2 = 0.5 * (Q2 + np.swapaxes(Q2, 1, 2))
    V = Q2.shape[0]
    stacks = [Q2]
    for L in lower_blocks:
        blk = np.zeros((V, 3 * n, 3 * n))
        blk[:, :n, :n] = L
        blk[:, :n, n:2 * n] = np.eye(n)
        blk[:, n:2 * n, :n] = np.eye(n)
        blk[:, n:, n:] = Q2
        stacks.append(blk)
    try:
        for M in stacks:
            np.linalg.cholesky(M)                   # raises when any matrix of the batch is not positive definite
    except np.linalg.LinAlgError:
        return False
    return True


def tolerated_changes(K, B, Ks, Kt, P: np.ndarray, Q: np.ndarray, c: float, *, blocks=None, max_joints: int = 8,
                      iterations: int = 30) -> dict:
    """The largest ρ per group (``K``, ``B``, ``Ks``, ``Kt``) such that every relative change
    ``|δ_i| ≤ ρ`` of that group's joints keeps Q' ≻ 0 and N ≻ 0 with the same P (module docstring).

    Parameters
    ----------
    K, B : (n,) joint stiffness and motor inertia; Ks, Kt : (n, n) torque gains
    P, Q : the certified P and Q = −(AᵀP + PA)
    c : float
        ``S(q) ⪰ c (Q⁻¹)_zz`` holds on the claimed set (c ≥ 1 when N ≻ 0 there).
    blocks : list of (n, n) arrays, optional
        Every ``S`` of the claimed set, when it is finite (joint space: one block ``2D_d``):
        then ``[[S, E₁ᵀ], [E₁, Q']] ≻ 0`` is checked for each instead of the ``c`` bound (exact, not
        conservative).

    Returns
    -------
    dict : group → ρ (a float in [0, 0.99]; None when n > ``max_joints``, too many vertices),
    plus ``"method"``.
    """
    K, B = np.asarray(K, float).reshape(-1), np.asarray(B, float).reshape(-1)
    Ks, Kt = np.atleast_2d(np.asarray(Ks, float)), np.atleast_2d(np.asarray(Kt, float))
    n = K.size
    R = np.linalg.inv(Q)[:n, :n]
    lower = [c * 0.5 * (R + R.T)] if blocks is None else [0.5 * (S + S.T) for S in blocks]
    out = {}
    for group in PARAMETER_GROUPS:
        if n > max_joints:
            out[group] = None
            continue
        vertices = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))

        def ok(rho):
            return _holds(_perturbed_A(K, B, Ks, Kt, group, rho * vertices), P, lower)

        lo, hi = 0.0, 0.99
        if not ok(lo):
            out[group] = 0.0
            continue
        if ok(hi):
            out[group] = hi
            continue
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        out[group] = lo
    out["method"] = ("largest ρ with Q' ≻ 0 and " + ("[[c(Q⁻¹)_zz, E₁ᵀ], [E₁, Q']] ≻ 0" if blocks is None else
                                                   "[[S, E₁ᵀ], [E₁, Q']] ≻ 0 for every block S") +
                     " at every vertex |δ_i| = ρ of the joints' relative changes (float64 Cholesky), same P")
    return out
