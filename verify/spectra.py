"""Extreme eigenvalues of many small symmetric matrices: the per-sample pass's eigenvalue kernel.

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

The kernel is compiled by numba (cached on disk); without numba the functions fall back to
``numpy.linalg.eigvalsh`` and give the same numbers to rounding. Like ``eigvalsh`` they read the lower
triangle only. A matrix with a non-finite entry gets NaN (``eigvalsh`` returns arbitrary numbers for it),
so every comparison made on it fails.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["smallest_eigenvalues", "largest_eigenvalues", "eigenvalue_range"]

_kernel = None          # the compiled kernel, or False when numba is not importable


def smallest_eigenvalues(A: np.ndarray) -> np.ndarray:
    """λ_min of each symmetric matrix of the batch ``A`` (N, n, n) (lower triangle read), shape (N,)."""
    return _extremes(A, True, False)[:, 0]


def largest_eigenvalues(A: np.ndarray) -> np.ndarray:
    """λ_max of each symmetric matrix of the batch ``A`` (N, n, n) (lower triangle read), shape (N,)."""
    return _extremes(A, False, True)[:, 1]


def eigenvalue_range(A: np.ndarray) -> np.ndarray:
    """``[λ_min, λ_max]`` of each symmetric matrix of the batch ``A`` (N, n, n), shape (N, 2)."""
    return _extremes(A, True, True)


def _extremes(A: np.ndarray, low: bool, high: bool) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2]:
        raise ValueError(f"expected a batch of square matrices (N, n, n), got shape {A.shape}")
    out = np.empty((A.shape[0], 2))
    if A.shape[0] == 0 or A.shape[1] == 0:
        return np.full((A.shape[0], 2), np.nan) if A.shape[1] == 0 else out
    kernel = _compiled()
    if kernel is False:          # pragma: no cover - numba is a dependency
        finite = np.isfinite(A).all(axis=(1, 2))
        ev = np.linalg.eigvalsh(np.where(finite[:, None, None], A, 0.0))
        out[:, 0], out[:, 1] = ev[:, 0], ev[:, -1]
        out[~finite] = np.nan
        return out
    kernel(np.ascontiguousarray(A), out, low, high, LAGUERRE_ITERATIONS)
    return out


def _compiled():
    global _kernel
    if _kernel is None:
        # numba's coloured error messages start colorama, whose exit handler writes an escape sequence to a
        # terminal even under NO_COLOR; flexcert never shows numba's messages
        os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")
        try:
            import numba
        except ImportError:      # pragma: no cover - numba is a dependency
            _kernel = False
        else:
            jit = numba.njit(cache=True, nogil=True)
            module = globals()
            for name in ("_tridiagonalise", "_count_below", "_smallest"):   # the kernel's callees first
                module[name] = jit(module[name])
            _kernel = jit(_extremes_kernel)
    return _kernel


# --- the kernel (plain Python that numba compiles; it also runs uncompiled, slowly, for the tests) ---

#: Laguerre steps before the Sturm enclosure decides (about 6 are taken on the per-sample matrices)
LAGUERRE_ITERATIONS = 60
_EPS = 2.220446049250313e-16
_PIVMIN = 1e-290


def _extremes_kernel(A, out, low, high, iterations):
    N, n, _ = A.shape
    a = np.empty((n, n))
    v = np.empty(n)
    p = np.empty(n)
    d = np.empty(n)
    e2 = np.zeros(n)
    bisected = 0
    for s in range(N):
        big = 0.0
        for i in range(n):
            for j in range(i + 1):
                x = abs(A[s, i, j])
                if x > big or x != x:
                    big = x
        if not np.isfinite(big):
            out[s, 0] = np.nan
            out[s, 1] = np.nan
            continue
        if big == 0.0:
            out[s, 0] = 0.0
            out[s, 1] = 0.0
            continue
        inv = 1.0 / big
        for i in range(n):
            for j in range(i + 1):
                a[i, j] = A[s, i, j] * inv
                a[j, i] = a[i, j]
        _tridiagonalise(a, n, v, p, d, e2)
        if low:
            x, ok = _smallest(d, e2, n, 1.0, iterations)
            bisected += 0 if ok else 1
            out[s, 0] = x * big
        if high:
            x, ok = _smallest(d, e2, n, -1.0, iterations)
            bisected += 0 if ok else 1
            out[s, 1] = -x * big
    return bisected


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
    scale = max(abs(lo), abs(hi))
    if scale == 0.0:
        return 0.0, True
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
