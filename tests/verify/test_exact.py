"""Exact rational checks: LDLᵀ pivots by hand, and the cases that must fail (asymmetric, singular)."""

import numpy as np
import pytest
from flint import fmpq

from flexcert import verify
from flexcert.verify import exact as ex


@pytest.mark.parametrize("M,pivots", [
    ([[4, 2], [2, 3]], [4, 2]),                                   # 3 − 2·2/4 = 2
    ([[2, 1], [1, 1]], [2, fmpq(1, 2)]),                          # an off-diagonal 1 is eliminated too
    ([[4, 2, 2], [2, 5, 3], [2, 3, 6]], [4, 4, 4]),              # 5 − 2·2/4 = 4; 6 − 2·2/4 − 2·2/4 = 4
])
def test_ldl_pivots_by_hand(M, pivots):
    got = ex.exact_ldl_pivots(ex.to_rational(np.array(M, dtype=float)))
    assert got == [fmpq(p) for p in pivots]


def test_ldl_pivots_agree_with_the_float_batch_version():
    rng = np.random.default_rng(4)
    for scale in (1.0, 0.01):                                       # small pivots (below 1) too
        X = rng.normal(size=(5, 4, 4))
        W = scale * (X @ np.swapaxes(X, 1, 2) + 0.1 * np.eye(4))
        W[3] -= 0.5 * scale * np.eye(4) * 40                        # one indefinite matrix
        floats = verify.smallest_pivots(verify.SymmetricBatch.from_full(W).packed, 4, np.zeros((4, 4)))   # compiled
        for i in range(5):
            piv = ex.exact_ldl_pivots(ex.to_rational(W[i]))       # stops at the first pivot ≤ 0
            if min(piv) > 0:
                assert floats[i] == pytest.approx(float(min(piv)), rel=1e-9)
            else:
                assert floats[i] <= 0                              # the same sign: not positive definite


def test_positive_definite_must_be_symmetric_and_strict():
    ok, piv = ex.exact_positive_definite(ex.to_rational(np.array([[2.0, 1.0], [1.0, 2.0]])))
    assert ok is True and piv == fmpq(3, 2)
    ok, piv = ex.exact_positive_definite(ex.to_rational(np.array([[2.0, 1.0], [0.999, 2.0]])))   # not symmetric
    assert ok is False and piv == 0
    ok, piv = ex.exact_positive_definite(ex.to_rational(np.array([[1.0, 1.0], [1.0, 1.0]])))     # singular PSD
    assert ok is False and piv == 0
    ok, _ = ex.exact_positive_definite(ex.to_rational(np.array([[1.0, 2.0], [2.0, 1.0]])))       # indefinite
    assert ok is False


def test_ldl_stops_at_a_zero_pivot_and_calls_it_not_positive_definite():
    from flint import fmpq_mat

    M = fmpq_mat([[0, 1], [1, 0]])                         # indefinite, first pivot exactly 0
    assert ex.exact_ldl_pivots(M) == [0]
    ok, smallest = ex.exact_positive_definite(M)
    assert not ok and smallest == 0
    ok, smallest = ex.exact_positive_definite(fmpq_mat([[1, 0], [0, 0]]))   # semidefinite: not definite
    assert not ok and smallest == 0


def test_ldl_eliminates_every_row_below_a_zero_entry():
    """[[1, 0, 2], [0, 1, 0], [2, 0, 1]] has eigenvalues 1 ± 2 and 1 (numpy): not definite. The elimination must go
    on past the zero in row 2 to reach row 3 (pivots 1, 1, −3)."""
    from flint import fmpq_mat

    M = [[1, 0, 2], [0, 1, 0], [2, 0, 1]]
    assert np.linalg.eigvalsh(np.array(M, float)).min() < 0
    assert ex.exact_ldl_pivots(fmpq_mat(M)) == [1, 1, -3]
    assert not ex.exact_positive_definite(fmpq_mat(M))[0]


@pytest.mark.parametrize("seed, shift", [(0, 0.0), (1, 0.0), (2, 0.9), (3, -0.5)])
def test_the_schur_test_of_a_block_is_the_ldl_of_the_whole_block(seed, shift):
    """``[[S, E₁ᵀ], [E₁, Q]] ≻ 0`` exactly by Q's factorization and ``S − (Q⁻¹)_zz``, against the LDLᵀ of the whole
    3n×3n block: the same verdict on blocks that hold, that fail by S (shift) and whose Q is not positive definite."""
    rng = np.random.default_rng(seed)
    n = 3
    C = rng.normal(size=(2 * n, 2 * n))
    Q = C @ C.T + (0.05 if shift >= 0 else -3.0) * np.eye(2 * n)
    Qr = ex.to_rational(0.5 * (Q + Q.T))
    q_ok, q_piv = ex.exact_positive_definite(Qr)
    R = ex.exact_zz_inverse(Qr) if q_ok else None
    for _ in range(6):
        X = rng.normal(size=(n, n))
        S = X @ X.T + np.linalg.inv(Q)[:n, :n] * (1.0 - shift) + 1e-3 * np.eye(n)
        Sr = ex.to_rational(0.5 * (S + S.T))
        whole, whole_piv = ex.exact_positive_definite(ex.exact_lmi_block(Sr, Qr))
        ok, piv = ex.exact_lmi_block_definite(Sr, R, q_ok, q_piv)
        assert ok == whole
        if ok:
            assert piv > 0 and whole_piv > 0
        else:
            assert piv <= 0
    if shift == 0.9:      # S below (Q⁻¹)_zz in some direction: some blocks must fail
        S = 0.5 * np.linalg.inv(Q)[:n, :n]
        Sr = ex.to_rational(0.5 * (S + S.T))
        assert not ex.exact_lmi_block_definite(Sr, R, q_ok, q_piv)[0]
        assert not ex.exact_positive_definite(ex.exact_lmi_block(Sr, Qr))[0]
    if shift < 0:
        assert not q_ok


def test_the_exact_zz_inverse_is_the_block_of_the_inverse():
    Q = np.array([[4.0, 1.0, 0.5, 0.0], [1.0, 3.0, 0.0, 0.25], [0.5, 0.0, 2.0, 0.0], [0.0, 0.25, 0.0, 1.0]])
    R = ex.exact_zz_inverse(ex.to_rational(Q))
    np.testing.assert_allclose(np.array([[float(R[i, j]) for j in range(2)] for i in range(2)]),
                               np.linalg.inv(Q)[:2, :2], rtol=1e-15)
    product = ex.to_rational(Q) * ex.to_rational(Q).inv()
    assert all(product[i, j] == (1 if i == j else 0) for i in range(4) for j in range(4))


def _q_first_block(S, Q):
    """``[[Q, E₁], [E₁ᵀ, S]]`` in exact rationals (the LMI block with Q's rows first)."""
    from flint import fmpq_mat

    n, m = S.nrows(), Q.nrows()
    rows = [[fmpq(0)] * (m + n) for _ in range(m + n)]
    for i in range(m):
        for j in range(m):
            rows[i][j] = Q[i, j]
    for i in range(n):
        rows[i][m + i] = rows[m + i][i] = fmpq(1)
        for j in range(n):
            rows[m + i][m + j] = S[i, j]
    return fmpq_mat(rows)


@pytest.mark.parametrize("margin", [5.0, 1e-3, -0.5])
def test_the_block_pivot_is_the_schur_part_of_the_q_first_ldl(margin):
    """The pivot a block reports is the smallest of the pivots after Q's in the exact LDLᵀ of ``[[Q, E₁], [E₁ᵀ, S]]``
    (a fresh-context review: it had been Q's own smallest pivot, the same number for every block)."""
    rng = np.random.default_rng(0)
    n = 2
    C = rng.standard_normal((2 * n, 2 * n))
    Q = C @ C.T + 1e-3 * np.eye(2 * n)                          # a small pivot in Q
    R = np.linalg.inv(Q)[:n, :n]
    S = R + margin * np.eye(n)
    Qr, Sr = ex.to_rational(0.5 * (Q + Q.T)), ex.to_rational(0.5 * (S + S.T))
    q_ok, q_piv = ex.exact_positive_definite(Qr)
    ok, piv = ex.exact_lmi_block_definite(Sr, ex.exact_zz_inverse(Qr), q_ok, q_piv)
    whole = ex.exact_ldl_pivots(_q_first_block(Sr, Qr))
    assert q_ok and ok == (margin > 0) and ok == (min(whole) > 0)
    assert piv == min(whole[2 * n:]) and (piv != q_piv)
    if margin > 0:
        assert float(piv) == pytest.approx(margin, rel=1e-6)    # S − R = margin·I up to the rounding of R
