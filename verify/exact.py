"""Exact rational re-checks (python-flint): a float matrix is taken at its exact binary value."""

from __future__ import annotations

import numpy as np
from flint import fmpq, fmpq_mat

__all__ = ["to_rational", "exact_ldl_pivots", "exact_positive_definite", "exact_lyapunov_Q", "exact_lmi_block"]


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
