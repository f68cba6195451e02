"""verify.spectra: extreme eigenvalues of batches of small symmetric matrices, against LAPACK (numpy)."""

import contextlib

import numpy as np
import pytest

from flexcert.verify import spectra
from flexcert.verify.packed import SymmetricBatch

RNG = np.random.default_rng(20261217)


def _orthogonal(n, rng=RNG):
    return np.linalg.qr(rng.standard_normal((n, n)))[0]


def _with_spectrum(values, rng=RNG):
    Q = _orthogonal(len(values), rng)
    return Q @ np.diag(values) @ Q.T


def _reference(A):
    ev = np.linalg.eigvalsh(A)
    return ev[:, 0], ev[:, -1]


def _scale(A):
    return np.abs(np.linalg.eigvalsh(A)).max(axis=1)


#: LAPACK's own bound is O(nε‖A‖); both computations carry it, so their difference is a few of those
TOL = 64 * np.finfo(float).eps


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 7, 12])
def test_random_symmetric_batches_match_lapack(n):
    B = RNG.standard_normal((500, n, n))
    A = B + np.swapaxes(B, 1, 2)
    lo, hi = _reference(A)
    scale = _scale(A)
    np.testing.assert_array_less(np.abs(spectra.smallest_eigenvalues(A) - lo), TOL * n * scale)
    np.testing.assert_array_less(np.abs(spectra.largest_eigenvalues(A) - hi), TOL * n * scale)
    both = spectra.eigenvalue_range(A)
    np.testing.assert_array_equal(both[:, 0], spectra.smallest_eigenvalues(A))
    np.testing.assert_array_equal(both[:, 1], spectra.largest_eigenvalues(A))
    # Laguerre's iteration found every end: no bisection fallback
    assert _kernel()(np.ascontiguousarray(A), np.empty((500, 2)), True, True, spectra.LAGUERRE_ITERATIONS) == 0


HARD = {
    "zero": np.zeros((6, 6)),
    "identity": np.eye(6),
    "isotropic damping 2D_d": 2.0 * 37.5 * np.eye(6),
    "negative definite": -3.0 * np.eye(6) + _with_spectrum([0, -1, -2, -3, -4, -5.0]),
    "rank one": np.outer(np.arange(1.0, 7.0), np.arange(1.0, 7.0)),
    "triple pairs": _with_spectrum([1, 1, 1, 2, 2, 2.0]),
    "cluster at the bottom": _with_spectrum([1, 1 + 1e-9, 1 + 2e-9, 5, 5 + 1e-12, 7.0]),
    "graded 1e-16..1e8": _with_spectrum([1e-16, 1, 1e8, 2, 2, -3.0]),
    "near singular S": _with_spectrum([1e-12, 0.5, 1, 2, 3, 4.0]),
    "tiny entries": 1e-200 * _with_spectrum([1, 2, 3, 4, 5, 6.0]),
    "huge entries": 1e200 * _with_spectrum([-1, 2, 3, 4, 5, 6.0]),
    "diagonal with a denormal": np.diag([1e-310, 1, 2, 3, 4, 5.0]),
    "decoupled (tridiagonal split)": np.diag(np.arange(6.0)) + np.diag(np.full(5, 1e-20), 1) + np.diag(np.full(5, 1e-20), -1),
    "Wilkinson W7+": np.diag(np.abs(np.arange(-3.0, 4.0))) + np.diag(np.ones(6), 1) + np.diag(np.ones(6), -1),
    "all ones": np.ones((6, 6)),
    # columns almost along ±e₁ below the diagonal: the Householder vector's stable branch (x₀ ∓ ‖x‖ without
    # cancellation) matters, the other branch divides by ~0
    "aligned column, positive": np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) + 0.5 * (np.eye(6, k=1) + np.eye(6, k=-1))
    + 1e-12 * (np.eye(6, k=2) + np.eye(6, k=-2)),
    "aligned column, negative": np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) - 0.5 * (np.eye(6, k=1) + np.eye(6, k=-1))
    + 1e-12 * (np.eye(6, k=2) + np.eye(6, k=-2)),
    "aligned column, small positive": np.diag([0.1, 0.2, 0.3, 0.4, 0.5, 1.0]) + 0.05 * (np.eye(6, k=1) + np.eye(6, k=-1))
    + 1e-13 * (np.eye(6, k=2) + np.eye(6, k=-2)),
}


@pytest.mark.parametrize("name", list(HARD))
def test_hard_matrices_match_lapack_and_need_no_bisection(name):
    A = HARD[name][None]
    lo, hi = _reference(A)
    scale = max(float(_scale(A)[0]), np.finfo(float).tiny)
    got = spectra.eigenvalue_range(A)[0]
    assert abs(got[0] - lo[0]) <= TOL * scale
    assert abs(got[1] - hi[0]) <= TOL * scale
    # Laguerre's iteration (not the bisection fallback) found both ends
    assert _kernel()(np.ascontiguousarray(A), np.empty((1, 2)), True, True, spectra.LAGUERRE_ITERATIONS) == 0


def _kernel():
    return spectra._jit("_extremes_kernel")


def test_a_multiple_eigenvalue_is_exact():
    """Laguerre's step is exact for a polynomial with one multiple root: c·I gives c to the last bit."""
    for c in (0.3, 75.0, -2.5e6):
        np.testing.assert_array_equal(spectra.eigenvalue_range(c * np.eye(6)[None]), [[c, c]])


def test_only_the_lower_triangle_is_read():
    B = RNG.standard_normal((200, 6, 6))                  # not symmetric: LAPACK's UPLO='L' reads the lower half
    lo, hi = _reference(B)
    got = spectra.eigenvalue_range(B)
    np.testing.assert_allclose(got[:, 0], lo, rtol=0, atol=1e-13)
    np.testing.assert_allclose(got[:, 1], hi, rtol=0, atol=1e-13)
    upper = np.triu(B, 1)
    np.testing.assert_array_equal(spectra.eigenvalue_range(B - upper), got)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_matrix_gets_nan_and_the_others_are_unaffected(bad):
    A = np.stack([np.eye(6), 2 * np.eye(6), 3 * np.eye(6)])
    A[1, 4, 2] = bad
    got = spectra.eigenvalue_range(A)
    assert np.isnan(got[1]).all()
    assert _kernel()(A, np.empty((3, 2)), True, True, spectra.LAGUERRE_ITERATIONS) == 0     # no search made
    np.testing.assert_array_equal(got[[0, 2]], [[1, 1], [3, 3]])
    assert not spectra.smallest_eigenvalues(A)[1] > 0          # every comparison on it fails


def test_the_upper_triangle_may_hold_anything():
    A = np.eye(6)[None].copy()
    A[0, 1, 4] = np.nan                                     # above the diagonal: never read, as in eigvalsh
    np.testing.assert_array_equal(spectra.eigenvalue_range(A), [[1.0, 1.0]])


@pytest.mark.parametrize("n", [2, 3, 6, 9])
def test_the_bisection_fallback_encloses_the_same_values(n):
    """With no Laguerre step the start (the Gershgorin bound) fails its Sturm enclosure; the bisection then gives
    the eigenvalues to the enclosure width, and the kernel counts each fallback. Half the batch is positive
    semidefinite of rank one (no row diagonally dominant: max(dₖ − rₖ) is below λ_min there)."""
    B = RNG.standard_normal((50, n, n))
    A = B + np.swapaxes(B, 1, 2)
    u = RNG.standard_normal((25, n, 1))
    A[25:] = u @ np.swapaxes(u, 1, 2) + 0.25
    A = np.ascontiguousarray(A)
    out = np.empty((50, 2))
    fallbacks = _kernel()(A, out, True, True, 0)
    lo, hi = _reference(A)
    scale = _scale(A)
    assert fallbacks == 100
    np.testing.assert_array_less(np.abs(out[:, 0] - lo), 32 * n * np.finfo(float).eps * 4 * scale)
    np.testing.assert_array_less(np.abs(out[:, 1] - hi), 32 * n * np.finfo(float).eps * 4 * scale)


def test_the_sturm_count_counts_eigenvalues_below():
    """The count at x of the tridiagonal form equals the number of eigenvalues of the matrix below x."""
    A = _with_spectrum([-2.0, -0.5, 0.25, 1.0, 3.0, 8.0])
    n = 6
    a = A / np.abs(A).max()
    d, e2 = np.empty(n), np.zeros(n)
    _kernel()
    spectra._tridiagonalise(a.copy(), n, np.empty(n), np.empty(n), d, e2)
    ev = np.linalg.eigvalsh(A) / np.abs(A).max()
    for x in np.linspace(-1.5, 1.5, 61):
        if np.min(np.abs(ev - x)) > 1e-9:
            assert spectra._count_below(d, e2, n, 1.0, x) == int(np.sum(ev < x))
            assert spectra._count_below(d, e2, n, -1.0, x) == int(np.sum(-ev < x))
    # the reduction is a similarity: same spectrum from (d, e)
    T = np.diag(d) + np.diag(np.sqrt(e2[:n - 1]), 1) + np.diag(np.sqrt(e2[:n - 1]), -1)
    np.testing.assert_allclose(np.linalg.eigvalsh(T), ev, rtol=0, atol=1e-14)


def test_the_uncompiled_kernel_agrees_with_the_compiled_one():
    """The kernel is plain Python that numba compiles: run as Python, it gives the same numbers."""
    B = RNG.standard_normal((20, 6, 6))
    A = np.ascontiguousarray(B @ np.swapaxes(B, 1, 2))
    with _uncompiled():
        out_py = np.empty((20, 2))
        spectra._extremes_kernel(A, out_py, True, True, spectra.LAGUERRE_ITERATIONS)
    np.testing.assert_allclose(out_py, spectra.eigenvalue_range(A), rtol=1e-15, atol=0)


@contextlib.contextmanager
def _uncompiled():
    """The kernel functions as plain Python (numba keeps them as ``py_func``)."""
    _kernel()
    saved = {name: getattr(spectra, name) for name in spectra._KERNEL_FUNCTIONS}
    try:
        for name, fn in saved.items():
            setattr(spectra, name, getattr(fn, "py_func", fn))
        yield
    finally:
        for name, fn in saved.items():
            setattr(spectra, name, fn)


@pytest.mark.parametrize("shape", [(6, 6), (3, 6, 5), (2, 2, 6, 6)])
def test_the_shape_is_checked(shape):
    with pytest.raises(ValueError, match="batch of square matrices"):
        spectra.smallest_eigenvalues(np.zeros(shape))


def test_empty_batches():
    assert spectra.smallest_eigenvalues(np.zeros((0, 6, 6))).shape == (0,)
    assert spectra.eigenvalue_range(np.zeros((0, 6, 6))).shape == (0, 2)
    # a 0×0 matrix has no eigenvalue: NaN, one per matrix of the batch
    empty = spectra.eigenvalue_range(np.zeros((3, 0, 0)))
    assert empty.shape == (3, 2) and np.isnan(empty).all()
    assert np.isnan(spectra.largest_eigenvalues(np.zeros((2, 0, 0)))).all()


def test_a_pivot_exactly_zero_counts_as_below():
    """dstebz's convention: a Sturm pivot exactly 0 is replaced by −pivmin, so an eigenvalue equal to x counts
    as below x (and the recurrence goes on without dividing by zero)."""
    _kernel()
    d = np.array([1.0, 2.0, 3.0])
    e2 = np.array([0.0, 0.0, 0.0])
    assert [spectra._count_below(d, e2, 3, 1.0, x) for x in (1.0, 2.0, 3.0, 0.5, 3.5)] == [1, 2, 3, 0, 3]
    e2 = np.array([0.25, 0.0, 0.0])                        # the next pivot divides by the replaced zero
    ev = np.linalg.eigvalsh(np.array([[1.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 3.0]]))
    assert spectra._count_below(d, e2, 3, 1.0, 1.0) == int(np.sum(ev < 1.0)) == 1


# -- the fused per-sample pass ----------------------------------------------------------------------------------------

def _pass_inputs(N=300, m=6, n=6, per_sample_D=False, rng=RNG):
    Js = rng.standard_normal((N, m, n))
    B = rng.standard_normal((N, n, n))
    Ms = B @ np.swapaxes(B, 1, 2) + 0.5 * np.eye(n)
    C = rng.standard_normal((N, m, m)) if per_sample_D else rng.standard_normal((m, m))
    Ds = C @ np.swapaxes(C, -1, -2) + np.eye(m)
    return Js, Ms, Ds


def _unpacked(S_packed, n):
    return np.asarray(SymmetricBatch(S_packed, n))


@pytest.mark.parametrize("N, m, n, per_sample_D", [(200, 6, 6, False), (200, 6, 6, True), (2, 6, 6, True),
                                                   (200, 2, 2, False), (200, 3, 7, True), (200, 7, 7, False)])
def test_the_sample_pass_matches_numpy(N, m, n, per_sample_D):
    """S = 2JᵀD_dJ, the extremes of JᵀJ, the extremes of J M⁻¹ Jᵀ over the batch and ‖X‖_F of X = JᵀD_dJM⁻¹, each
    against numpy's own product, inverse and LAPACK eigenvalues."""
    Js, Ms, Ds = _pass_inputs(N, m, n, per_sample_D)
    S_packed, J_range, G_bounds, X_norm = spectra.sample_pass(Js, Ms, Ds)
    S = _unpacked(S_packed, n)
    Jt = np.swapaxes(Js, 1, 2)
    S_ref = 2.0 * Jt @ (Ds @ Js)
    np.testing.assert_allclose(S, S_ref, rtol=0, atol=1e-12 * np.abs(S_ref).max())
    ev_J = np.linalg.eigvalsh(Jt @ Js)
    np.testing.assert_allclose(J_range, ev_J[:, [0, -1]], rtol=0, atol=1e-12 * ev_J[:, -1:].max())
    G = Js @ np.linalg.solve(Ms, Jt)
    ev_G = np.linalg.eigvalsh(0.5 * (G + np.swapaxes(G, 1, 2)))
    np.testing.assert_allclose(G_bounds, [ev_G[:, 0].min(), ev_G[:, -1].max()], rtol=1e-9,
                               atol=1e-12 * np.abs(ev_G).max())
    X_ref = np.swapaxes(np.linalg.solve(Ms, 0.5 * S_ref), 1, 2)
    np.testing.assert_allclose(X_norm, np.sqrt((X_ref ** 2).sum(axis=(1, 2))), rtol=1e-9)


@pytest.mark.parametrize("order", ["rising", "falling", "shuffled", "ties"])
def test_the_extremes_of_G_are_those_of_every_sample_whatever_the_order(order):
    """The running records of λ(G) skip a sample only when its Cholesky test puts it inside them: samples that raise
    the record at each step, that lower it, in random order, and equal up to a relative 1e-12 (a test that skipped
    on rounding would miss the last one) all give the batch's true extremes."""
    n, N = 4, 60
    rng = np.random.default_rng(5)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    scales = np.linspace(1.0, 3.0, N)
    if order == "falling":
        scales = scales[::-1]
    elif order == "shuffled":
        scales = rng.permutation(scales)
    elif order == "ties":
        scales = np.ones(N) + 1e-12 * (np.arange(N) == N - 1)        # the last one is above by 1e-12
    Js = np.stack([np.sqrt(s) * Q @ np.diag([1.0, 2.0, 3.0, 4.0]) for s in scales])
    Ms = np.broadcast_to(np.eye(n), (N, n, n)).copy()
    _, _, G_bounds, _ = spectra.sample_pass(Js, Ms, np.eye(n))
    ev = np.linalg.eigvalsh(Js @ np.swapaxes(Js, 1, 2))
    assert G_bounds[1] == pytest.approx(ev[:, -1].max(), rel=1e-14)
    assert G_bounds[0] == pytest.approx(ev[:, 0].min(), rel=1e-14)
    if order == "ties":
        assert G_bounds[1] >= 16.0 * (1 + 0.5e-12)                      # the 1e-12 above is found


@pytest.mark.parametrize("bad_M", [np.diag([1.0, 2.0, -1e-3, 1.0, 1.0, 1.0]), np.diag([1.0, 2.0, 0.0, 1.0, 1.0, 1.0])])
def test_a_mass_matrix_that_is_not_positive_definite_gives_nan(bad_M):
    Js, Ms, Ds = _pass_inputs(4)
    good = spectra.sample_pass(Js, Ms, Ds)
    Ms[1] = bad_M
    S, J_range, G_bounds, X_norm = spectra.sample_pass(Js, Ms, Ds)
    assert np.isnan(X_norm[1]) and G_bounds[0] == -np.inf            # λ_max(Λ) unbounded
    np.testing.assert_array_equal(X_norm[[0, 2, 3]], good[3][[0, 2, 3]])
    np.testing.assert_array_equal(S, good[0])                   # S and σ(J) do not need M
    np.testing.assert_array_equal(J_range, good[1])
    assert G_bounds[1] <= good[2][1]                            # the largest of the other samples


def test_the_uncompiled_sample_pass_agrees():
    Js, Ms, Ds = _pass_inputs(10, per_sample_D=True)
    S, J_range, G_bounds, X_norm = spectra.sample_pass(Js, Ms, Ds)
    out = [np.empty((10, 21)), np.empty((10, 2)), np.array([np.inf, -np.inf]), np.empty(10)]
    with _uncompiled():
        spectra._sample_pass_kernel(Js, Ms, Ds, out[0], out[1], out[2], out[3], spectra.LAGUERRE_ITERATIONS)
    for got, ref in zip(out, (S, J_range, G_bounds, X_norm)):
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-14 * np.abs(ref).max())


# -- the screened extremes over samples -------------------------------------------------------------------------------

def _random_packed(N, n, rng, spread=1.0):
    X = rng.standard_normal((N, n, n))
    A = X @ np.swapaxes(X, 1, 2) * np.exp(spread * rng.standard_normal(N))[:, None, None]
    return SymmetricBatch.from_full(A).packed, A


@pytest.mark.parametrize("k", [1, 5, 64, 200])
@pytest.mark.parametrize("transform", [False, True])
def test_the_lowest_samples_are_those_of_every_eigenvalue(k, transform):
    rng = np.random.default_rng(k + 10 * transform)
    n, N = 6, 3000
    Sp, A = _random_packed(N, n, rng)
    C = -np.diag(rng.uniform(0.1, 1.0, n))
    B = rng.standard_normal((n, n)) + 3 * np.eye(n) if transform else None
    W = (np.swapaxes(B, 0, 1)[None] @ A @ B[None] if transform else A) * 0.7 + C
    ref = np.linalg.eigvalsh(W)[:, 0]
    idx, vals = spectra.lowest_samples(Sp, n, k, C=C, a=0.7, B=B)
    order = np.argsort(ref, kind="stable")[:k]
    np.testing.assert_array_equal(np.sort(idx), np.sort(order))
    np.testing.assert_allclose(vals, ref[order], rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    assert np.all(np.diff(vals) >= 0)


def test_a_lowest_sample_far_from_the_first_guesses_is_found():
    """The worst sample has a large pivot (an eigenvector that the factorization's last pivot does not see) and is
    the last of the batch: the threshold test, not the ranking, finds it."""
    rng = np.random.default_rng(3)
    n, N = 6, 5000
    A = np.broadcast_to(np.diag([10.0, 10, 10, 10, 10, 10.0]), (N, n, n)).copy()
    A += 0.01 * np.eye(n) * rng.uniform(0, 1, N)[:, None, None]
    v = np.ones(n) / np.sqrt(n)
    A[-1] = 10 * np.eye(n) - 9.99 * np.outer(v, v)                    # λ_min 0.01, diagonal 8.3
    idx, vals = spectra.lowest_samples(SymmetricBatch.from_full(A).packed, n, 1)
    assert idx[0] == N - 1 and vals[0] == pytest.approx(0.01, rel=1e-10)


def test_near_ties_at_the_threshold_are_all_computed():
    """1000 samples within 1e-13 (relative) of the k-th value: none that is lower may be skipped."""
    n, N, k = 4, 4000, 8
    rng = np.random.default_rng(9)
    base = np.diag([1.0, 2.0, 3.0, 4.0])
    A = np.broadcast_to(base, (N, n, n)).copy()
    A[:, 0, 0] += 1e-13 * rng.uniform(-1, 1, N)
    A[: N // 4, 0, 0] += 1.0                                          # clearly above
    ref = np.linalg.eigvalsh(A)[:, 0]
    idx, vals = spectra.lowest_samples(SymmetricBatch.from_full(A).packed, n, k)
    np.testing.assert_array_equal(np.sort(idx), np.sort(np.argsort(ref, kind="stable")[:k]))


def test_a_nan_sample_is_the_lowest():
    rng = np.random.default_rng(2)
    Sp, _ = _random_packed(500, 3, rng)
    Sp[123, 2] = np.nan
    idx, vals = spectra.lowest_samples(Sp, 3, 2)
    assert idx[0] == 123 and np.isnan(vals[0]) and np.isfinite(vals[1])


def test_the_pivot_kernel_is_the_ldl_of_the_shifted_matrix():
    rng = np.random.default_rng(1)
    Sp, A = _random_packed(50, 5, rng)
    C = -0.3 * np.eye(5)
    piv = spectra.smallest_pivots(Sp, 5, C, a=2.0)
    for i in range(50):
        W = 2.0 * A[i] + C
        ref = [np.linalg.det(W[:j + 1, :j + 1]) / (np.linalg.det(W[:j, :j]) if j else 1.0) for j in range(5)]
        if min(ref) > 0:
            assert piv[i] == pytest.approx(min(ref), rel=1e-8)
        else:
            assert piv[i] <= 0
    shifted = spectra.smallest_pivots(Sp, 5, C, a=2.0, relative_shift=0.1)
    assert np.all(shifted[piv > 0] < piv[piv > 0])                     # a shift lowers every pivot
    with pytest.raises(ValueError, match=r"expected packed matrices \(N, 15\)"):
        spectra.smallest_pivots(Sp[:, :10], 5, C)


@pytest.mark.parametrize("M_shape, D_shape, match", [((5, 6, 6), (6, 6), r"expected M of shape \(4, 6, 6\)"),
                                                     ((4, 6, 6), (4, 5, 5), r"expected D_d of shape \(6, 6\) or \(4, 6, 6\)")])
def test_the_sample_pass_checks_its_shapes(M_shape, D_shape, match):
    with pytest.raises(ValueError, match=match):
        spectra.sample_pass(np.zeros((4, 6, 6)), np.zeros(M_shape), np.zeros(D_shape))


def test_without_a_writable_cache_the_kernel_compiles_in_memory(monkeypatch):
    """numba refuses ``cache=True`` where it finds no writable cache directory (a read-only install without a
    home); the kernel then compiles without one instead of failing certify."""
    import numba

    _kernel()
    saved = {name: getattr(spectra, name) for name in spectra._KERNEL_FUNCTIONS}
    saved_compiled = dict(spectra._compiled_kernels)
    real, asked = numba.njit, []

    def njit(*args, **kw):
        asked.append(kw.get("cache", False))
        if kw.get("cache"):
            raise RuntimeError("cannot cache function: no locator available")
        return real(*args, **kw)

    monkeypatch.setattr(numba, "njit", njit)
    try:
        for name, fn in saved.items():
            setattr(spectra, name, getattr(fn, "py_func", fn))
        spectra._compiled_kernels.clear()
        assert spectra.eigenvalue_range(np.diag([3.0, -1.0, 2.0])[None]).tolist() == [[-1.0, 3.0]]
        assert asked[0] is True and asked[1:] == [False] * len(spectra._KERNEL_FUNCTIONS)
        assert set(spectra._compiled_kernels) == set(spectra._KERNEL_FUNCTIONS)
    finally:
        for name, fn in saved.items():
            setattr(spectra, name, fn)
        spectra._compiled_kernels.clear()
        spectra._compiled_kernels.update(saved_compiled)


# -- a fresh-context review's attacks on the screens (its killing tests of one-line unsound edits) --------------------

#: a 6×6 matrix whose unshifted LDLᵀ succeeds although λ_min ≈ −5e-15 by both eigenvalue routines
WITNESS = [float.fromhex(h) for h in [
    '0x1.ac4f2d8e5f62bp+1', '-0x1.19e9a96f1a74ap-1', '0x1.c9e7c9bcc1db2p+1', '0x1.88532e0d7c987p-1',
    '-0x1.13bd188b4eb08p-1', '0x1.45687dcc42f86p+3', '-0x1.50c85202a2da7p-1', '0x1.19258afd4dcf0p+2',
    '0x1.708e8cbc4c64dp+2', '0x1.3e0affa685439p+3', '-0x1.c2224a53f41e5p-2', '0x1.2d49f3d550756p+1',
    '0x1.17f93c8a41670p+1', '0x1.6100e4354157ep+2', '0x1.443965ccf4b50p+2', '-0x1.a19ea05888a3dp-2',
    '0x1.63ee7f0b9d8aap+1', '-0x1.46287f97e1273p+2', '0x1.2be9f4cebb720p+0', '0x1.69717b2343d20p+0',
    '0x1.060305277977cp+3']]


def test_a_sample_that_passes_an_unshifted_cholesky_but_is_below_the_threshold_is_computed():
    n = 6
    w = np.array(WITNESS)
    assert spectra.smallest_pivots(w[None], n, np.zeros((n, n)))[0] > 0           # unshifted: "definite"
    decoy = SymmetricBatch.from_full(np.diag([0.0, 1, 2, 3, 4, 5])).packed[0]
    Sp = np.vstack([np.tile(decoy, (100, 1)), w[None]])                            # the witness last, ranked last
    every = spectra.smallest_eigenvalues(np.asarray(SymmetricBatch(Sp, n)))
    assert every[-1] < 0 and np.linalg.eigvalsh(np.asarray(SymmetricBatch(w[None], n)))[0, 0] < 0
    idx, vals = spectra.lowest_samples(Sp, n, 1)
    assert idx[0] == 100 and vals[0] == every[-1]


def _records_batch(trial_wanted=15, N=2000, n=6):
    rng = np.random.default_rng(3)
    for trial in range(trial_wanted + 1):
        U = np.linalg.qr(rng.standard_normal((N, n, n)))[0]
        d = rng.uniform(1, 4, (N, n))
        d[:, 0] = 4.0 * (1 + np.exp(rng.uniform(np.log(1e-16), np.log(1e-13), N)))
        d[0, 0] = 4.0
    return U * np.sqrt(d)[:, None, :]


def test_the_records_enclose_every_samples_own_extremes():
    Js = _records_batch()
    N, n, _ = Js.shape
    Ms = np.broadcast_to(np.eye(n), Js.shape).copy()
    G_bounds = spectra.sample_pass(Js, Ms, np.eye(n))[2]
    own = np.array([spectra.sample_pass(Js[i:i + 1], Ms[i:i + 1], np.eye(n))[2] for i in range(N)])
    assert G_bounds[1] >= own[:, 1].max() and G_bounds[0] <= own[:, 0].min()


@pytest.mark.parametrize("size", [0.05, 0.3, 3.0])
@pytest.mark.parametrize("k", [1, 8])
def test_the_lowest_samples_with_a_small_or_large_B(size, k):
    rng = np.random.default_rng(int(size * 100) + k)
    n, N = 6, 3000
    X = rng.standard_normal((N, n, n))
    A = X @ np.swapaxes(X, 1, 2) * np.exp(rng.standard_normal(N))[:, None, None] + 0.1 * np.eye(n)
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    B = size * U @ np.diag(np.linspace(0.5, 2.0, n)) @ U.T          # symmetric positive definite, like W_R
    W = np.swapaxes(B, 0, 1)[None] @ A @ B[None]
    ref = spectra.smallest_eigenvalues(W)
    idx, vals = spectra.lowest_samples(SymmetricBatch.from_full(A).packed, n, k, B=B)
    order = np.argsort(ref, kind="stable")[:k]
    np.testing.assert_array_equal(np.sort(idx), np.sort(order))
    np.testing.assert_allclose(vals, ref[order], rtol=1e-12)


def _batch(scales, n=4, seed=5):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Js = np.stack([np.sqrt(s) * Q @ np.diag([1.0, 2.0, 3.0, 4.0]) for s in scales])
    Ms = np.broadcast_to(np.eye(n), (len(scales), n, n)).copy()
    return Js, Ms


@pytest.mark.parametrize("above", [1e-14, 3e-15])
def test_a_sample_above_the_upper_record_by_less_than_the_shift_is_found(above):
    N = 60
    Js, Ms = _batch(np.ones(N) + above * (np.arange(N) == N - 1))
    _, _, G_bounds, _ = spectra.sample_pass(Js, Ms, np.eye(4))
    assert G_bounds[1] >= 16.0 * (1 + 0.5 * above)


@pytest.mark.parametrize("below", [3e-14, 1e-14])
def test_a_sample_below_the_lower_record_by_less_than_the_shift_is_found(below):
    N = 60
    Js, Ms = _batch(np.ones(N) - below * (np.arange(N) == N - 1))
    _, _, G_bounds, _ = spectra.sample_pass(Js, Ms, np.eye(4))
    assert G_bounds[0] <= 1.0 * (1 - 0.5 * below)


def test_a_nan_jacobian_with_a_good_mass_matrix_makes_the_minimum_minus_inf():
    rng = np.random.default_rng(0)
    Js = rng.standard_normal((50, 6, 6))
    Ms = np.broadcast_to(np.eye(6), (50, 6, 6)).copy()
    Js[30, 2, 3] = np.nan
    _, _, G_bounds, X_norm = spectra.sample_pass(Js, Ms, np.eye(6))
    assert G_bounds[0] == -np.inf                                        # λ₂ = ∞: not certified


def test_a_screen_that_computes_every_sample_does_it_block_by_block(monkeypatch):
    """A NaN among the first candidates makes every sample's eigenvalue computed; they are unpacked a block at a
    time (no full (N, n, n) copy of a large batch) and the result is the same."""
    rng = np.random.default_rng(6)
    Sp, A = _random_packed(700, 4, rng)
    Sp[0, 0] = np.nan
    whole = spectra.lowest_samples(Sp, 4, 5)
    monkeypatch.setattr(spectra, "_EIG_BLOCK", 64)
    blocked = spectra.lowest_samples(Sp, 4, 5)
    np.testing.assert_array_equal(whole[0], blocked[0])
    np.testing.assert_array_equal(whole[1], blocked[1])
    ref = np.linalg.eigvalsh(A[1:])[:, 0]
    assert whole[0][0] == 0 and np.isnan(whole[1][0])
    np.testing.assert_array_equal(np.sort(whole[0][1:]), np.sort(np.argsort(ref)[:4] + 1))
