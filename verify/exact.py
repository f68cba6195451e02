"""Exact rational re-checks (python-flint): a float matrix is taken at its exact binary value."""

from __future__ import annotations

import numpy as np
from flint import fmpq, fmpq_mat

__all__ = ["to_rational", "exact_ldl_pivots", "exact_positive_definite", "exact_lyapunov_Q", "exact_lmi_block",
           "exact_zz_inverse", "exact_lmi_block_definite", "exact_coverage_weights"]


def to_rational(M: np.ndarray) -> fmpq_mat:
    """The exact rational value of a float64 matrix."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    rows = []
    for row in M:
        rows.append([fmpq(*x.as_integer_ratio()) for x in row.tolist()])
    return fmpq_mat(rows)


def exact_ldl_pivots(M: fmpq_mat) -> list[fmpq]:
    """Pivots of the exact LDLᵀ factorization of a symmetric rational matrix.

    Stops at the first non-positive pivot (then the matrix is not positive
    definite; Sylvester's criterion).
    """
    n = M.nrows()
    A = [[M[i, j] for j in range(n)] for i in range(n)]
    pivots = []
    for k in range(n):
        d = A[k][k]
        pivots.append(d)
        if d <= 0:
            return pivots
        for i in range(k + 1, n):
            if A[i][k] == 0:
                continue
            f = A[i][k] / d
            for j in range(k + 1, i + 1):
                A[i][j] -= f * A[j][k]
        # keep the lower triangle only; symmetric updates read A[j][k] with j > k
    return pivots


def exact_positive_definite(M: fmpq_mat) -> tuple[bool, fmpq]:
    """Exact test: symmetric and all LDLᵀ pivots positive. Returns (result, smallest pivot)."""
    n = M.nrows()
    for i in range(n):
        for j in range(i):
            if M[i, j] != M[j, i]:
                return False, fmpq(0)
    piv = exact_ldl_pivots(M)
    smallest = min(piv)
    return len(piv) == n and smallest > 0, smallest


def exact_lyapunov_Q(A: fmpq_mat, P: fmpq_mat) -> fmpq_mat:
    """``Q = −(AᵀP + PA)`` in exact arithmetic."""
    return -(A.transpose() * P + P * A)


def exact_lmi_block(S: fmpq_mat, Q: fmpq_mat) -> fmpq_mat:
    """``[[S, E₁ᵀ], [E₁, Q]]`` with ``E₁ = [I; 0]`` (n = S.nrows(), Q of size 2n)."""
    n = S.nrows()
    m = n + Q.nrows()
    rows = [[fmpq(0)] * m for _ in range(m)]
    for i in range(n):
        for j in range(n):
            rows[i][j] = S[i, j]
        rows[i][n + i] = fmpq(1)
        rows[n + i][i] = fmpq(1)
    for i in range(Q.nrows()):
        for j in range(Q.nrows()):
            rows[n + i][n + j] = Q[i, j]
    return fmpq_mat(rows)


def exact_zz_inverse(Q: fmpq_mat) -> fmpq_mat:
    """``(Q⁻¹)_zz``: the leading n×n block of the exact inverse of the 2n×2n ``Q`` (Q invertible)."""
    n = Q.nrows() // 2
    R = Q.inv()
    return fmpq_mat([[R[i, j] for j in range(n)] for i in range(n)])


def exact_lmi_block_definite(S: fmpq_mat, R: fmpq_mat, Q_definite: bool, Q_smallest_pivot: fmpq) -> tuple[bool, fmpq]:
    """Exact test of ``[[S, E₁ᵀ], [E₁, Q]] ≻ 0`` given Q's own exact test and ``R = (Q⁻¹)_zz``.

    The LDLᵀ factorization of the block with Q's rows first has Q's pivots and then the pivots of the Schur
    complement ``S − E₁ᵀQ⁻¹E₁ = S − R``: the block is positive definite iff Q is and ``S − R`` is (exactly; the
    same verdict as the LDLᵀ of :func:`exact_lmi_block`, tests/verify/test_exact.py). Returns (result, the smallest
    pivot of ``S − R``: the block's own, Q's being common to every block), or (False, Q's smallest pivot) when Q is
    not positive definite.
    """
    if not Q_definite:
        return False, Q_smallest_pivot
    return exact_positive_definite(S - R)


def exact_coverage_weights(W_L: np.ndarray, W_R: np.ndarray, Dd: np.ndarray, Q: fmpq_mat, eta: float) -> dict:
    """Confirm the float weights of the box coverage exactly (docs/theory.md §4):
    ``(1 + η)·2D_d − W_LᵀW_L ≻ 0`` and ``W_Rᵀ (Q⁻¹)_zz W_R ≺ (1 + η) I``, the latter as the
    Schur complement of ``[[(1 + η)I, W_RᵀE₁ᵀ], [E₁W_R, Q]] ≻ 0`` (Q ≻ 0).

    Then ``σ_min(W_L J W_R) > 1 + η`` implies ``2JᵀD_dJ ≻ (Q⁻¹)_zz`` exactly.
    """
    scale = fmpq(*float(1.0 + eta).as_integer_ratio())
    L, R, D = to_rational(W_L), to_rational(W_R), to_rational(0.5 * (Dd + Dd.T))
    left_ok, left_piv = exact_positive_definite(scale * 2 * D - L.transpose() * L)
    n = R.nrows()
    m = n + Q.nrows()
    rows = [[fmpq(0)] * m for _ in range(m)]
    for i in range(n):
        rows[i][i] = scale
        for j in range(n):
            rows[i][n + j] = R[j, i]          # X = W_Rᵀ E₁ᵀ beside the Q block, Xᵀ below it
            rows[n + j][i] = R[j, i]
    for i in range(Q.nrows()):
        for j in range(Q.nrows()):
            rows[n + i][n + j] = Q[i, j]
    right_ok, right_piv = exact_positive_definite(fmpq_mat(rows))
    return {"left_positive_definite": bool(left_ok), "left_smallest_pivot": float(left_piv),
            "right_positive_definite": bool(right_ok), "right_smallest_pivot": float(right_piv),
            "passed": bool(left_ok and right_ok), "eta": eta}
