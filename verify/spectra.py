"""Extreme eigenvalues of many small symmetric matrices: the kernels of certify's per-sample pass.

Every per-sample quantity certify prints or decides on is an extreme eigenvalue of a small symmetric
matrix: σ_min(J) and ‖J‖ (of JᵀJ), the bounds of Λ (of J M⁻¹ Jᵀ), the float re-check's margin
λ_min(S − (Q⁻¹)_zz), the proven ratio λ_min(W_RᵀSW_R) and γ at rest (λ_max(TᵀPT)). LAPACK's full
eigenvalue routine (``numpy.linalg.eigvalsh``) costs about 2.3 µs on a 6×6 matrix, most of it in the
iterations that find the four eigenvalues nobody reads. Here each matrix is reduced to tridiagonal form
by Householder reflections (Golub & Van Loan, *Matrix Computations*, Algorithm 8.3.1, the first step of
LAPACK's ``dsyevd``), and each wanted extreme is found by Laguerre's iteration on the characteristic
polynomial from the Gershgorin bound (monotone and without overshoot for a polynomial with real roots,
exact in one step for a single multiple root), then **enclosed by two Sturm counts** (the count of
eigenvalues below ``x − τ`` must be 0 and below ``x + τ`` at least 1, τ = 8nε times the matrix's scale).
A matrix whose enclosure fails is bisected on Sturm counts instead (LAPACK ``dstebz``'s method). So the
result carries LAPACK's backward error, O(nε‖A‖), and never rests on an iteration's convergence
unchecked.

The kernels are compiled by numba (a dependency; cached on disk, in memory where no cache directory is
writable) and agree with ``numpy.linalg.eigvalsh`` to rounding (tests/verify/test_spectra.py). Like
``eigvalsh`` they read the lower triangle only. :func:`sample_pass` forms the per-sample matrices
themselves (S, JᵀJ, J M⁻¹Jᵀ, X) in the same compiled loop. A matrix with a non-finite entry gets NaN (``eigvalsh`` returns arbitrary numbers for it),
so every comparison made on it fails.
"""

from __future__ import annotations

import os

import numpy as np

from .packed import SymmetricBatch, packed_size

__all__ = ["smallest_eigenvalues", "largest_eigenvalues", "eigenvalue_range", "sample_pass", "smallest_pivots",
           "lowest_samples", "SCREEN_CANDIDATES"]

_compiled_kernels: dict = {}


def smallest_eigenvalues(A: np.ndarray) -> np.ndarray:
    """λ_min of each symmetric matrix of the batch ``A`` (N, n, n) (lower triangle read), shape (N,)."""
    return _extremes(A, True, False)[:, 0]


def largest_eigenvalues(A: np.ndarray) -> np.ndarray:
    """λ_max of each symmetric matrix of the batch ``A`` (N, n, n) (lower triangle read), shape (N,)."""
    return _extremes(A, False, True)[:, 1]


def eigenvalue_range(A: np.ndarray) -> np.ndarray:
    """``[λ_min, λ_max]`` of each symmetric matrix of the batch ``A`` (N, n, n), shape (N, 2)."""
    return _extremes(A, True, True)


def sample_pass(Js: np.ndarray, Ms: np.ndarray, Ds: np.ndarray):
    """The per-sample data of certify's region pass in one compiled loop, no batch temporaries.

    Parameters
    ----------
    Js : ndarray (N, m, n)
        Task Jacobians J(q_i).
    Ms : ndarray (N, n, n)
        Joint inertia matrices M(q_i) (symmetric positive definite; read by a Cholesky factor).
    Ds : ndarray (m, m) or (N, m, m)
        Cartesian damping D_d (constant or per sample).

    Returns
    -------
    S : ndarray (N, n(n+1)/2)
        ``2JᵀD_dJ`` (the LMI's data), its lower triangle row by row (:class:`~flexcert.verify.packed.SymmetricBatch`).
    J_range : ndarray (N, 2)
        ``[λ_min, λ_max]`` of JᵀJ per sample.
    G_bounds : ndarray (2,)
        ``[min_i λ_min(G_i), max_i λ_max(G_i)]`` of ``G = J M⁻¹ Jᵀ`` (= ``BᵀB``, ``B = L⁻¹Jᵀ``, ``M = LLᵀ``) over the
        batch: the extremes are kept as running records, and a sample's eigenvalue is computed only where a
        Cholesky test of ``G_i − record·I`` (shifted by the test's rounding bound) does not show it inside the
        records. −inf for the minimum where some M is not positive definite to working precision (its Cholesky
        factor fails) or an entry is not finite.
    X_norm : ndarray (N,)
        ``‖X_i‖_F`` of ``X = JᵀD_dJM⁻¹ = ½SM⁻¹`` (the start at rest's ż(0) = Xz₀, DESIGN §6), by the same factor;
        NaN where the factor fails.
    """
    Js, Ms = np.ascontiguousarray(Js, dtype=float), np.ascontiguousarray(Ms, dtype=float)
    N, m, n = Js.shape
    if Ms.shape != (N, n, n):
        raise ValueError(f"expected M of shape {(N, n, n)}, got {Ms.shape}")
    Ds = np.ascontiguousarray(Ds, dtype=float)
    Ds = Ds[None] if Ds.shape == (m, m) else Ds            # one D_d for all samples: (1, m, m)
    if Ds.shape not in ((1, m, m), (N, m, m)):
        raise ValueError(f"expected D_d of shape {(m, m)} or {(N, m, m)}, got {Ds.shape}")
    S = np.empty((N, packed_size(n)))
    J_range, G_bounds, X_norm = np.empty((N, 2)), np.array([np.inf, -np.inf]), np.empty(N)
    _jit("_sample_pass_kernel")(Js, Ms, Ds, S, J_range, G_bounds, X_norm, LAGUERRE_ITERATIONS)
    return S, J_range, G_bounds, X_norm


def smallest_pivots(S_packed: np.ndarray, n: int, C: np.ndarray, a: float = 1.0,
                    relative_shift: float = 0.0) -> np.ndarray:
    """Smallest LDLᵀ pivot of ``W_i = a·S_i + C − ρ·max|W_i|·I`` per sample (ρ the relative shift), from packed
    lower triangles ``S_packed`` (N, n(n+1)/2). A pivot that is not positive is kept and replaced by 1 to carry on (so
    the result is the factorization's smallest); all positive iff W_i ≻ 0 in floating point. NaN for a matrix with
    a NaN pivot."""
    S_packed = np.ascontiguousarray(S_packed, dtype=float)
    C = np.ascontiguousarray(C, dtype=float)
    if S_packed.ndim != 2 or S_packed.shape[1] != packed_size(n) or C.shape != (n, n):
        raise ValueError(f"expected packed matrices (N, {packed_size(n)}) and C of shape {(n, n)}")
    out = np.empty(S_packed.shape[0])
    _jit("_pivot_kernel")(S_packed, float(a), C, float(relative_shift), out)
    return out


def _screen_shift(n: int) -> float:
    """Relative shift of a screening test: a Cholesky factorization that succeeds in floating point shows the matrix
    positive definite to within this times its largest entry (the factorization's backward error, ~n²ε)."""
    return 8.0 * n * n * _EPS


#: samples whose eigenvalue is computed before the threshold of the screening pass is set
SCREEN_CANDIDATES = 64

#: matrices unpacked at a time where the screen computes eigenvalues
_EIG_BLOCK = 32768


def lowest_samples(S_packed: np.ndarray, n: int, k: int, C: np.ndarray | None = None, a: float = 1.0,
                   B: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` samples with the smallest ``λ_min(W_i)``, ``W_i = a·BᵀS_iB + C`` (B = I when None; an invertible
    B), and those eigenvalues, ascending.

    The same samples and values (to rounding) as the eigenvalue of every sample, at about one LDLᵀ factorization per
    sample. ``λ_min(W_i) > t`` iff ``a·S_i + B⁻ᵀ(C − tI)B⁻¹ ≻ 0``, a test without the congruence. A first pass ranks
    the samples by the smallest LDLᵀ pivot of that matrix at ``t₀`` (the smallest eigenvalue among the region's first
    samples), and the eigenvalues of the :data:`SCREEN_CANDIDATES` lowest set the threshold t, their k-th smallest.
    Every sample is then tested at t by a Cholesky factorization shifted by its rounding bound, and the eigenvalue
    is computed where that does not succeed: a sample that passes has λ_min(W_i) > t, so the k smallest are among
    those computed. NaN counts as the lowest.
    """
    S_packed = np.ascontiguousarray(S_packed, dtype=float)
    N = S_packed.shape[0]
    C = np.zeros((n, n)) if C is None else np.asarray(C, dtype=float)
    if N == 0 or k <= 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    k = min(k, N)
    Binv = np.eye(n) if B is None else np.linalg.inv(B)

    def eig(indices):                                      # block by block: no full copy of a large batch
        out = np.empty(len(indices))
        for start in range(0, len(indices), _EIG_BLOCK):
            batch = SymmetricBatch(S_packed[indices[start:start + _EIG_BLOCK]], n)[:]
            W = a * (batch if B is None else np.swapaxes(B, 0, 1)[None] @ batch @ B[None]) + C
            out[start:start + _EIG_BLOCK] = smallest_eigenvalues(W)
        return out

    def test_matrix(t):
        T = Binv.T @ (C - t * np.eye(n)) @ Binv
        return 0.5 * (T + T.T)

    first_count = max(SCREEN_CANDIDATES, 2 * k)
    if N <= first_count:
        indices = np.arange(N)
        values = eig(indices)
    else:
        t0 = float(np.min(_lowest_first(eig(np.arange(SCREEN_CANDIDATES)))))
        piv = smallest_pivots(S_packed, n, test_matrix(t0) if np.isfinite(t0) else C, a)
        first = np.argpartition(np.where(np.isnan(piv), -np.inf, piv), first_count - 1)[:first_count]
        first_values = eig(first)
        t = float(np.partition(_lowest_first(first_values), k - 1)[k - 1])
        if not np.isfinite(t):                             # a non-finite sample: every one is computed
            others = np.setdiff1d(np.arange(N), first)
        else:
            passed = smallest_pivots(S_packed, n, test_matrix(t), a, _screen_shift(n)) > 0
            others = np.setdiff1d(np.flatnonzero(~passed), first)
        indices = np.concatenate([first, others])
        values = np.concatenate([first_values, eig(others) if len(others) else np.zeros(0)])
    order = np.argsort(_lowest_first(values), kind="stable")[:k]
    return indices[order], values[order]


def _lowest_first(values: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(values), -np.inf, values)


def _extremes(A: np.ndarray, low: bool, high: bool) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2]:
        raise ValueError(f"expected a batch of square matrices (N, n, n), got shape {A.shape}")
    if A.shape[1] == 0:                                    # a 0×0 matrix has no eigenvalue
        return np.full((A.shape[0], 2), np.nan)
    out = np.empty((A.shape[0], 2))
    _jit("_extremes_kernel")(np.ascontiguousarray(A), out, low, high, LAGUERRE_ITERATIONS)
    return out


#: the kernel's functions, callees first (numba compiles each once, cached on disk; the cache of a function
#: is invalidated by a change of this file, which holds all of them)
_KERNEL_FUNCTIONS = ("_tridiagonalise", "_count_below", "_smallest", "_symmetric_extremes", "_gram",
                     "_forward_substitution", "_definite", "_clear_of", "_ldl_smallest_pivot", "_extremes_kernel",
                     "_sample_pass_kernel", "_pivot_kernel")


def _jit(name: str):
    """The compiled kernel function ``name``; compiles the module's kernel functions on the first call."""
    if not _compiled_kernels:
        # numba's coloured error messages start colorama, whose exit handler writes an escape sequence to a
        # terminal even under NO_COLOR; flexcert never shows numba's messages
        os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")
        import numba

        module = globals()
        try:
            compiled = {fn: numba.njit(cache=True, nogil=True)(module[fn]) for fn in _KERNEL_FUNCTIONS}
        except RuntimeError:     # no writable cache location (numba's own message): compile in memory
            compiled = {fn: numba.njit(nogil=True)(module[fn]) for fn in _KERNEL_FUNCTIONS}
        module.update(compiled)
        _compiled_kernels.update(compiled)
    return _compiled_kernels[name]


# --- the kernel (plain Python that numba compiles; it also runs uncompiled, slowly, for the tests) ---

#: Laguerre steps before the Sturm enclosure decides (about 6 are taken on the per-sample matrices)
LAGUERRE_ITERATIONS = 60
_EPS = 2.220446049250313e-16
_PIVMIN = 1e-290


def _extremes_kernel(A, out, low, high, iterations):
    N, n, _ = A.shape
    a = np.empty((n, n))
    work = np.empty((4, n))
    bisected = 0
    for s in range(N):
        for i in range(n):
            for j in range(i + 1):
                a[i, j] = A[s, i, j]
                a[j, i] = A[s, i, j]
        lo, hi, fallbacks = _symmetric_extremes(a, n, work, low, high, iterations)
        out[s, 0] = lo
        out[s, 1] = hi
        bisected += fallbacks
    return bisected


def _symmetric_extremes(a, n, work, low, high, iterations):
    """(λ_min, λ_max, bisections) of the symmetric ``a`` (both triangles filled; overwritten); NaN for an end
    not asked for or a matrix with a non-finite entry. ``work`` is scratch (4, n)."""
    big = 0.0
    for i in range(n):
        for j in range(i + 1):
            x = abs(a[i, j])
            if x > big or x != x:
                big = x
    if not np.isfinite(big):
        return np.nan, np.nan, 0
    if big == 0.0:
        return (0.0 if low else np.nan), (0.0 if high else np.nan), 0
    inv = 1.0 / big
    for i in range(n):
        for j in range(n):
            a[i, j] *= inv
    v, p, d, e2 = work[0], work[1], work[2], work[3]
    _tridiagonalise(a, n, v, p, d, e2)
    lo, hi, bisected = np.nan, np.nan, 0
    if low:
        x, ok = _smallest(d, e2, n, 1.0, iterations)
        bisected += 0 if ok else 1
        lo = x * big
    if high:
        x, ok = _smallest(d, e2, n, -1.0, iterations)
        bisected += 0 if ok else 1
        hi = -x * big
    return lo, hi, bisected


def _gram(A, rows, cols, out):
    """``out = AᵀA`` for the ``rows × cols`` matrix A (both triangles filled)."""
    for i in range(cols):
        for j in range(i + 1):
            acc = 0.0
            for k in range(rows):
                acc += A[k, i] * A[k, j]
            out[i, j] = acc
            out[j, i] = acc


def _forward_substitution(L, Linv, R, X, n, cols):
    """``X = L⁻¹R`` for the lower-triangular ``L`` (its diagonal's reciprocals ``Linv``) and the n × cols ``R``."""
    for c in range(cols):
        for i in range(n):
            acc = R[i, c]
            for k in range(i):
                acc -= L[i, k] * X[k, c]
            X[i, c] = acc * Linv[i]


def _definite(W, n, L):
    """True when the Cholesky factorization of the symmetric ``W`` (lower triangle read) succeeds into ``L``."""
    for j in range(n):
        acc = W[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return False
        L[j, j] = np.sqrt(acc)
        inv = 1.0 / L[j, j]
        for i in range(j + 1, n):
            acc = W[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc * inv
    return True


def _clear_of(g, m, sign, record, shift, h, L):
    """True when ``sign·(g − record·I) − shift·I ≻ 0`` factors (``h``, ``L`` scratch): every eigenvalue of ``g`` is
    above the record (sign 1) or below it (sign −1) by more than the factorization's rounding ``shift``."""
    for i in range(m):
        for j in range(i + 1):
            h[i, j] = sign * g[i, j]
        h[i, i] -= sign * record + shift
    return _definite(h, m, L)


def _ldl_smallest_pivot(W, n):
    """Smallest pivot of the LDLᵀ factorization of the symmetric ``W`` (lower triangle; overwritten); a pivot that
    is not positive is kept as the result and divided by 1 to carry on; NaN when one is NaN."""
    piv = np.inf
    for k in range(n):
        d = W[k, k]
        if d != d:
            return np.nan
        if d < piv:
            piv = d
        inv = 1.0 / d if d > 0.0 else 1.0
        for i in range(k + 1, n):
            f = W[i, k] * inv
            for j in range(k + 1, i + 1):
                W[i, j] -= f * W[j, k]
    return piv


def _pivot_kernel(Sp, a, C, rel, out):
    N = Sp.shape[0]
    n = C.shape[0]
    W = np.empty((n, n))
    for s in range(N):
        p = 0
        big = 0.0
        for i in range(n):
            for j in range(i + 1):                          # W = a·S + C, lower triangle
                x = a * Sp[s, p] + C[i, j]
                W[i, j] = x
                if abs(x) > big:
                    big = abs(x)
                p += 1
        if rel > 0.0:
            for i in range(n):
                W[i, i] -= rel * big
        out[s] = _ldl_smallest_pivot(W, n)


def _sample_pass_kernel(Js, Ms, Ds, Sp, J_range, G_bounds, X_norm, iterations):
    N, m, n = Js.shape
    J = np.empty((m, n))
    D = Ds[0].copy()
    DJ = np.empty((m, n))
    S = np.empty((n, n))
    L = np.zeros((n, n))
    Linv = np.empty(n)
    B = np.empty((n, m))
    W = np.empty((n, n))
    a, work_n = np.empty((n, n)), np.empty((4, n))
    g, h, Lg, work_m = np.empty((m, m)), np.empty((m, m)), np.zeros((m, m)), np.empty((4, m))
    rel = 8.0 * m * m * _EPS
    g_lo, g_hi = G_bounds[0], G_bounds[1]
    for s in range(N):
        J[:, :] = Js[s]
        if Ds.shape[0] > 1:
            D[:, :] = Ds[s]
        # S = 2Jᵀ(D_dJ), its lower triangle packed row by row
        for i in range(m):
            for j in range(n):
                acc = 0.0
                for k in range(m):
                    acc += D[i, k] * J[k, j]
                DJ[i, j] = acc
        p = 0
        for i in range(n):
            for j in range(i + 1):
                acc = 0.0
                for k in range(m):
                    acc += J[k, i] * DJ[k, j]
                S[i, j] = 2.0 * acc
                S[j, i] = 2.0 * acc
                Sp[s, p] = 2.0 * acc
                p += 1
        _gram(J, m, n, a)                                  # JᵀJ
        lo, hi, _ = _symmetric_extremes(a, n, work_n, True, True, iterations)
        J_range[s, 0] = lo
        J_range[s, 1] = hi
        if not _definite(Ms[s], n, L):
            g_lo = -np.inf
            X_norm[s] = np.nan
            continue
        for i in range(n):
            Linv[i] = 1.0 / L[i, i]
        _forward_substitution(L, Linv, J.T, B, n, m)        # B = L⁻¹Jᵀ, G = BᵀB
        _gram(B, n, m, g)
        # the records of λ(G): a sample is inside them when record·I − G (above) and G − record·I (below) factor,
        # with the shift of the factorization's rounding bound; otherwise its eigenvalues are computed
        big = 0.0
        for i in range(m):
            if g[i, i] > big or g[i, i] != g[i, i]:
                big = g[i, i]
        inside_hi = g_hi > -np.inf and _clear_of(g, m, -1.0, g_hi, rel * max(big, abs(g_hi)), h, Lg)
        inside_lo = g_lo == -np.inf or (g_lo < np.inf and _clear_of(g, m, 1.0, g_lo, rel * max(big, abs(g_lo)), h, Lg))
        if not (inside_hi and inside_lo):
            lo, hi, _ = _symmetric_extremes(g, m, work_m, not inside_lo, not inside_hi, iterations)
            if not inside_lo:
                if lo != lo:
                    g_lo = -np.inf
                elif lo < g_lo:
                    g_lo = lo
            if not inside_hi and hi == hi and hi > g_hi:
                g_hi = hi
        # ‖X‖_F of X = ½SM⁻¹ = (½M⁻¹S)ᵀ: W = L⁻¹S, then LᵀV = W (back substitution)
        _forward_substitution(L, Linv, S, W, n, n)
        total = 0.0
        for c in range(n):
            for i in range(n - 1, -1, -1):
                acc = W[i, c]
                for k in range(i + 1, n):
                    acc -= L[k, i] * W[k, c]
                W[i, c] = acc * Linv[i]
                total += W[i, c] * W[i, c]
        X_norm[s] = 0.5 * np.sqrt(total)
    G_bounds[0] = g_lo
    G_bounds[1] = g_hi


def _tridiagonalise(a, n, v, p, d, e2):
    """Householder reduction of the symmetric ``a`` (overwritten) to diagonal ``d`` and squared
    off-diagonal ``e2`` (``e2[k]`` couples ``d[k]`` and ``d[k + 1]``)."""
    for k in range(n - 2):
        m = n - k - 1
        sig = 0.0
        for i in range(1, m):
            sig += a[k + 1 + i, k] * a[k + 1 + i, k]
        x0 = a[k + 1, k]
        if sig == 0.0:
            e2[k] = x0 * x0
            continue
        mu = np.sqrt(x0 * x0 + sig)
        v0 = x0 - mu if x0 <= 0.0 else -sig / (x0 + mu)
        beta = 2.0 * v0 * v0 / (sig + v0 * v0)
        v[0] = 1.0
        for i in range(1, m):
            v[i] = a[k + 1 + i, k] / v0
        pv = 0.0
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += a[k + 1 + i, k + 1 + j] * v[j]
            p[i] = beta * acc
            pv += p[i] * v[i]
        h = 0.5 * beta * pv
        for i in range(m):
            p[i] -= h * v[i]
        for i in range(m):
            for j in range(i + 1):
                a[k + 1 + i, k + 1 + j] -= v[i] * p[j] + p[i] * v[j]
                a[k + 1 + j, k + 1 + i] = a[k + 1 + i, k + 1 + j]
        e2[k] = mu * mu
    for i in range(n):
        d[i] = a[i, i]
    if n >= 2:
        e2[n - 2] = a[n - 1, n - 2] * a[n - 1, n - 2]


def _count_below(d, e2, n, sign, x):
    """Sturm count: the number of eigenvalues of the tridiagonal ``sign·(d, e)`` below ``x``."""
    count = 0
    q = sign * d[0] - x
    if abs(q) < _PIVMIN:
        q = -_PIVMIN
    if q < 0.0:
        count += 1
    for k in range(1, n):
        q = sign * d[k] - x - e2[k - 1] / q
        if abs(q) < _PIVMIN:
            q = -_PIVMIN
        if q < 0.0:
            count += 1
    return count


def _smallest(d, e2, n, sign, iterations):
    """λ_min of the tridiagonal ``sign·(d, e)``: Laguerre from the Gershgorin bound, enclosed by Sturm
    counts, bisection where the enclosure fails. Returns (value, enclosure held)."""
    lo = np.inf
    hi = -np.inf
    for k in range(n):
        r = 0.0
        if k > 0:
            r += np.sqrt(e2[k - 1])
        if k < n - 1:
            r += np.sqrt(e2[k])
        lo = min(lo, sign * d[k] - r)
        hi = max(hi, sign * d[k] + r)
    scale = max(abs(lo), abs(hi))          # > 0: the matrix was scaled to a largest entry of 1
    tau = 8.0 * n * _EPS * scale
    x = lo
    for _ in range(iterations):
        # f(x) = det(xI − T) and its first two derivatives by the three-term recurrence
        f0, f = 1.0, x - sign * d[0]
        g0, g = 0.0, 1.0
        h0, h = 0.0, 0.0
        for k in range(1, n):
            t = x - sign * d[k]
            c = e2[k - 1]
            f0, f, g0, g, h0, h = f, t * f - c * f0, g, f + t * g - c * g0, h, 2.0 * g + t * h - c * h0
        if f == 0.0:
            break
        G = g / f
        H = G * G - h / f
        disc = (n - 1) * (n * H - G * G)
        root = np.sqrt(disc) if disc > 0.0 else 0.0
        den = G - root if G < 0.0 else G + root
        if den == 0.0:
            break
        step = n / den
        if step >= 0.0:          # from the left every step moves right; a step left means x is past the root
            break
        x -= step
        if -step <= _EPS * scale:
            break
    if _count_below(d, e2, n, sign, x - tau) == 0 and _count_below(d, e2, n, sign, x + tau) >= 1:
        return x, True
    a, b = lo - tau, hi + tau
    for _ in range(200):
        if b - a <= tau:
            break
        mid = 0.5 * (a + b)
        if _count_below(d, e2, n, sign, mid) >= 1:
            b = mid
        else:
            a = mid
    return 0.5 * (a + b), False
