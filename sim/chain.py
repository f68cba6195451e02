r"""Rigorous bounds on the task Jacobian of a serial revolute chain over a box of configurations.

The box coverage of the certificate (DESIGN §6) needs, for a cell with centre c and
half-widths h, the task Jacobian at every q = c + δ (|δ_k| ≤ h_k) of the cell. It gets a
second-order Taylor model of every entry,

    J(c + δ) = J(c) + Σ_k δ_k ∂_kJ(c) + ½ Σ_ij δ_iδ_j ∂_i∂_jJ(c) + R(δ),   |R_entry(δ)| ≤ ρ_entry,

with the polynomial part exact at the centre and ρ a rigorous bound over the cell of everything
of third order and above.

Kinematics over the cell, product of exponentials around the centre: every joint i turns the
links after it about its axis at the centre, a line with unit direction a_i and a point o_i, so

    p(c + δ) = e^{δ_1 S_1} ⋯ e^{δ_n S_n} p(c),   a_k(c + δ) = R_1(δ_1) ⋯ R_{k−1}(δ_{k−1}) a_k(c),

with ``R_i(δ) v = v + sin δ (a_i × v) + (1 − cos δ) a_i × (a_i × v)`` and the screw motion
``e^{δ S_i} x = o_i + R_i(δ)(x − o_i)``; a_i, o_i and p(c) come from the frame Jacobian at the
centre (``o_i = p − J_i^lin × a_i``, the foot of the perpendicular from p on axis i). Rigid
motions keep cross products, so column k of the geometric Jacobian is

    J_k^lin(c + δ) = R_1 ⋯ R_{k−1} (a_k × (e^{δ_k S_k} ⋯ e^{δ_n S_n} p(c) − o_k)),   J_k^ang = a_k(c + δ).

These are evaluated in Taylor-model arithmetic (``_TaylorModel``): ``sin δ = δ + r``,
``|r| ≤ h³/6`` and ``1 − cos δ = δ²/2 + r``, ``|r| ≤ h⁴/24``; a product keeps its terms up to
degree two and bounds the others over the cell by the absolute values of their coefficients, so
the bound knows which joints an entry depends on and how strongly, and it shrinks like h³.

ZYX Euler angles (``R = Rz(α)Ry(β)Rx(γ)``): with ``x = (cα cβ, sα cβ, −sβ)`` the task frame's
x axis (turned like the axes) and ``u = 1 − x_2² = cos²β``, the analytic rows of column k are

    α_k = a_z − x_2 w/u,   β_k = (x_0 a_y − x_1 a_x)/√u,   γ_k = w/u,   w = x_0 a_x + x_1 a_y,

for ``a = a_k``; ``1/u`` and ``u^−½`` are composed with their next derivative bounded on the range of u
over the cell, which also gives the chart's lower bound ``cos β ≥ √(min u)``. These rows are computed in
Taylor models of degree three (the axes and the x axis too): a degree-two model bounds the cubic terms of
every product and of the composition by absolute values, and their cancellations are lost — on the UR5
example's cells that made the Euler block's remainder 8–12× the true one (h = 0.05–0.1 rad), against
2.5–4.8× with the cubic terms kept exactly and the remainders of 1/u and u^−½ from their series. The rows are then truncated to degree two (``_TaylorModel.truncated``:
the cubic part, ``Σ_m |c3_m| h_ih_jh_k`` per entry, joins the remainder), so a ``CellJacobian`` is of degree two
with a remainder of third order whatever the model's degree.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SerialChain", "CellJacobian", "spatial_jacobian", "chain_taylor_models", "euler_zyx_taylor_models",
           "geometric_cell_jacobian", "zyx_cell_jacobian", "taylor_deviation_bound"]


@dataclass(frozen=True)
class SerialChain:
    """A serial chain of revolute joints ending at the task frame, for which the bounds hold.

    Attributes
    ----------
    reach : ndarray (n,)
        ``ρ_k ≥ ‖p − o_k‖`` for every configuration: the sum of the link offsets from
        joint k's origin (on its axis) to the task point.
    parallel_axes : bool
        All joint axes parallel (a planar chain).
    orientation_degree : int
        The degree (2 or 3) of the Taylor models of the ZYX Euler rows over a cell (:func:`zyx_cell_jacobian`):
        three is tighter (the box coverage) and about 1.7× the cost of two; what needs only J's deviation over a
        cell (the region of attraction's branch and bound) asks for two.
    """

    reach: np.ndarray
    parallel_axes: bool = False
    orientation_degree: int = 3


@dataclass(frozen=True)
class CellJacobian:
    """The task Jacobian at cell centres and the bounds that carry it over each cell.

    Attributes
    ----------
    J : ndarray (N, m, n)
        ``J(c)`` at the centres.
    dJ : ndarray (N, n, m, n)
        ``dJ[:, i] = ∂J/∂q_i (c)``.
    d2J : ndarray (N, n, n, m, n)
        ``d2J[:, i, j] = ∂²J/∂q_i∂q_j (c)``.
    blocks : tuple of (list of int, ndarray (N,))
        Row blocks of J with a bound on ``‖J_b(q) − J_b(c) − Σδ_k∂_kJ_b − ½Σδ_iδ_j∂_i∂_jJ_b‖₂`` over
        the cell (inf where none is known), kept apart so that a weighting of the rows, such as
        D_d^½, weighs each block's remainder. The bound is of the exact function: where the exact remainder
        is 0 (the last joint alone turning, the tip on its axis) a float evaluation of J differs from the
        Taylor polynomial by its rounding (~1e-16 relative), which the coverage's ``FLOAT_ERROR`` covers.
    chart_lower : ndarray (N,)
        Lower bound over the cell of the distance to the chart's singularity
        (``|cos β|`` for ZYX Euler angles; 1 when the chart has none).
    chart_center : ndarray (N,)
        That distance at the centre.
    entry_remainder : ndarray (N, m, n) or None
        Bounds of the remainder's entries, ``|R_ij| ≤ ρ_ij`` over the cell (inf where none is known), from
        which the block bounds come; None when only the blocks are known. A weighted remainder
        ``‖W_L R W_R‖₂ ≤ ‖|W_L| ρ |W_R|‖₂`` follows from it.
    """

    J: np.ndarray
    dJ: np.ndarray
    d2J: np.ndarray
    blocks: tuple
    chart_lower: np.ndarray
    chart_center: np.ndarray
    entry_remainder: np.ndarray | None = None

    def block_remainders(self) -> list:
        """Each row block's remainder bound (N,), with a bound that is not a number taken as infinite."""
        return [np.where(np.isnan(r), np.inf, r) for _, r in self.blocks]

    def remainder(self) -> np.ndarray:
        """The remainder bound of the whole J (N,): ``‖[R_1; R_2; …]‖₂ ≤ (Σ_b ‖R_b‖₂²)^½``."""
        return np.sqrt(sum(r ** 2 for r in self.block_remainders()))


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


def _spatial_position(frame) -> np.ndarray:
    p = np.asarray(frame.position, dtype=float)
    return p if p.shape[1] == 3 else np.concatenate([p, np.zeros((p.shape[0], 3 - p.shape[1]))], axis=1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` over the last axis, with broadcasting (faster than numpy.cross on small trailing axes)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


class _TaylorModel:
    """Taylor models of degree two or three in the cell offsets δ (|δ_k| ≤ h_k), batched over cells:
    ``c0 + c1·δ + δᵀc2δ (+ Σ_m c3_m δ_iδ_jδ_k)`` (c2 symmetric; c3 one coefficient per monomial m = (i ≤ j ≤ k),
    in lexicographic order, :func:`_cubic_tables`) plus a remainder ``|r| ≤ rem``, for arrays of shape S:
    c0 (N, *S), c1 (N, n, *S), c2 (N, n, n, *S), c3 (N, n(n+1)(n+2)/6, *S) or None
    (degree two), rem (N, *S), h (N, n). A product or a composition keeps the terms up to the model's degree
    and bounds the others over the cell."""

    __slots__ = ("c0", "c1", "c2", "c3", "rem", "h", "_bounds")

    def __init__(self, c0, c1, c2, rem, h, c3=None):
        self.c0, self.c1, self.c2, self.rem, self.h, self.c3 = c0, c1, c2, rem, h, c3
        self._bounds = None

    @property
    def degree(self) -> int:
        return 2 if self.c3 is None else 3

    @classmethod
    def constant(cls, value: np.ndarray, h: np.ndarray, degree: int = 2) -> "_TaylorModel":
        N, n = h.shape
        value = np.asarray(value, dtype=float)
        S = value.shape[1:]
        c3 = np.zeros((N, len(_cubic_tables(n).triples)) + S) if degree == 3 else None
        return cls(value, np.zeros((N, n) + S), np.zeros((N, n, n) + S), np.zeros(value.shape), h, c3)

    def degree_bounds(self):
        """``Σ|c1|h``, ``Σ|c2|hh`` and ``Σ_m |c3_m| h_ih_jh_k`` (bounds of the homogeneous parts over the cell; the
        last is 0 for a model of degree two). Kept once computed: a model's coefficients are not changed after it
        is made."""
        if self._bounds is None:
            b3 = 0.0 if self.c3 is None else _cubic_abs_sum(self.c3, self.h)
            self._bounds = (_weighted_abs_sum(self.c1, self.h, 1), _weighted_abs_sum(self.c2, self.h, 2), b3)
        return self._bounds

    def box(self) -> np.ndarray:
        """A bound of |value| over the cell."""
        b1, b2, b3 = self.degree_bounds()
        return np.abs(self.c0) + b1 + b2 + b3 + self.rem

    def truncated(self) -> "_TaylorModel":
        """The same function as a model of degree two: the cubic part moves into the remainder."""
        if self.c3 is None:
            return self
        return _TaylorModel(self.c0, self.c1, self.c2, self.rem + self.degree_bounds()[2], self.h)

    def _cubic(self) -> np.ndarray:
        """c3, zeros for a model of degree two."""
        if self.c3 is not None:
            return self.c3
        return np.zeros(self.c1.shape[:1] + (len(_cubic_tables(self.h.shape[1]).triples),) + self.c1.shape[2:])

    def __add__(self, o):
        c3 = None if self.c3 is None and o.c3 is None else self._cubic() + o._cubic()
        return _TaylorModel(self.c0 + o.c0, self.c1 + o.c1, self.c2 + o.c2, self.rem + o.rem, self.h, c3)

    def __sub__(self, o):
        c3 = None if self.c3 is None and o.c3 is None else self._cubic() - o._cubic()
        return _TaylorModel(self.c0 - o.c0, self.c1 - o.c1, self.c2 - o.c2, self.rem + o.rem, self.h, c3)

    def scale(self, f: np.ndarray) -> "_TaylorModel":
        """Times an array f (N, *S) that does not depend on δ."""
        c3 = None if self.c3 is None else self.c3 * f[:, None]
        return _TaylorModel(self.c0 * f, self.c1 * f[:, None], self.c2 * f[:, None, None], self.rem * np.abs(f),
                            self.h, c3)

    def shift(self, v: np.ndarray) -> "_TaylorModel":
        return _TaylorModel(self.c0 + v, self.c1, self.c2, self.rem, self.h, self.c3)

    def __mul__(self, o):
        a0, a1, a2, b0, b1, b2 = self.c0, self.c1, self.c2, o.c0, o.c1, o.c2
        A1, A2, A3 = self.degree_bounds()
        B1, B2, B3 = o.degree_bounds()
        c2 = a2 * b0[:, None, None] + a0[:, None, None] * b2 \
            + 0.5 * (a1[:, :, None] * b1[:, None, :] + a1[:, None, :] * b1[:, :, None])
        if self.c3 is None and o.c3 is None:
            c3 = None
            high = A1 * B2 + A2 * B1 + A2 * B2                                   # degrees 3 and 4
        else:
            c3 = self._cubic() * b0[:, None] + a0[:, None] * o._cubic() + _linear_times_quadratic(a1, b2) \
                + _linear_times_quadratic(b1, a2)
            high = A1 * B3 + A2 * B2 + A3 * B1 + A2 * B3 + A3 * B2 + A3 * B3      # degrees 4 to 6
        pa, pb = np.abs(a0) + A1 + A2 + A3, np.abs(b0) + B1 + B2 + B3
        rem = high + pa * o.rem + pb * self.rem + self.rem * o.rem
        return _TaylorModel(a0 * b0, a1 * b0[:, None] + a0[:, None] * b1, c2, rem, self.h, c3)

    def cross(self, a: np.ndarray) -> "_TaylorModel":
        """``a × self`` over the last axis (3 components) for a constant a (broadcast to c0's shape)."""
        if a.ndim == 2 or (a.ndim == 3 and a.shape[1] == 1):         # one axis per cell: a product by [a]×
            K = _skew(a.reshape(-1, 3))
            turn = lambda X: np.matmul(X.reshape(X.shape[0], -1, 3), np.swapaxes(K, 1, 2)).reshape(X.shape)
            rem = np.matmul(self.rem.reshape(self.rem.shape[0], -1, 3), np.abs(K).swapaxes(1, 2)).reshape(self.rem.shape)
        else:
            turn = lambda X: _cross(a[(slice(None),) + (None,) * (X.ndim - self.c0.ndim)], X)
            ab = np.abs(a)
            r = self.rem
            rem = np.stack([ab[..., 1] * r[..., 2] + ab[..., 2] * r[..., 1],
                            ab[..., 0] * r[..., 2] + ab[..., 2] * r[..., 0],
                            ab[..., 0] * r[..., 1] + ab[..., 1] * r[..., 0]], axis=-1)
        c3 = None if self.c3 is None else turn(self.c3)
        return _TaylorModel(turn(self.c0), turn(self.c1), turn(self.c2), rem, self.h, c3)

    def times_univariate(self, j: int, s1: float, s2: float, rs: np.ndarray, s3: float = 0.0,
                         plus: "_TaylorModel | None" = None) -> "_TaylorModel":
        """Times ``s(δ_j) = s1 δ_j + s2 δ_j² + s3 δ_j³ + r``, ``|r| ≤ rs`` (N,), plus the model ``plus`` (of the
        same degree and shape) if given; a model of degree two takes ``s3 = 0`` (its cubic part belongs in rs)."""
        k = self.c0.ndim - 1
        hj = self.h[:, j].reshape((-1,) + (1,) * k)
        rs = rs.reshape((-1,) + (1,) * k)
        V1, V2, V3 = self.degree_bounds()
        start = (lambda name: np.zeros_like(getattr(self, name))) if plus is None else \
            (lambda name: getattr(plus, name).copy())
        c0, c1, c2 = start("c0"), start("c1"), start("c2")
        c1[:, j] += s1 * self.c0
        c2[:, j, :] += 0.5 * s1 * self.c1
        c2[:, :, j] += 0.5 * s1 * self.c1
        c2[:, j, j] += s2 * self.c0
        if self.c3 is None:
            if s3:
                raise ValueError("a model of degree two is multiplied by a quadratic s(δ_j): s3 must be 0")
            c3 = None
            high = abs(s1) * hj * V2 + abs(s2) * hj ** 2 * (V1 + V2)
        else:
            t = _cubic_tables(self.h.shape[1])
            c3 = start("c3")
            c3[:, t.times_pair[j]] += s1 * _quadratic_coefficients(self.c2)      # s1 δ_j · δᵀc2δ
            c3[:, t.times_linear[j]] += s2 * self.c1                            # s2 δ_j² · c1·δ
            c3[:, t.cube[j]] += s3 * self.c0
            high = abs(s1) * hj * V3 + abs(s2) * hj ** 2 * (V2 + V3) + abs(s3) * hj ** 3 * (V1 + V2 + V3)
        s_box = abs(s1) * hj + abs(s2) * hj ** 2 + abs(s3) * hj ** 3 + rs
        rem = high + rs * (np.abs(self.c0) + V1 + V2 + V3) + s_box * self.rem
        if plus is not None:
            rem = rem + plus.rem
        return _TaylorModel(c0, c1, c2, rem, self.h, c3)

    def rotate(self, j: int, a: np.ndarray) -> "_TaylorModel":
        """``R_j(δ_j) v`` about the constant unit axis a (N, 3) (vectors on the last axis), with
        ``sin δ = δ + r`` (degree two) or ``δ − δ³/6 + r`` (degree three) and ``1 − cos δ = δ²/2 + r``."""
        hj = self.h[:, j]
        av = self.cross(a)
        aav = av.cross(a)
        if self.c3 is None:
            turned = av.times_univariate(j, 1.0, 0.0, hj ** 3 / 6.0, plus=self)
        else:
            turned = av.times_univariate(j, 1.0, 0.0, hj ** 5 / 120.0, s3=-1.0 / 6.0, plus=self)
        return aav.times_univariate(j, 0.0, 0.5, hj ** 4 / 24.0, plus=turned)

    def __getitem__(self, idx):
        """A component over the last axis."""
        c3 = None if self.c3 is None else self.c3[..., idx]
        return _TaylorModel(self.c0[..., idx], self.c1[..., idx], self.c2[..., idx], self.rem[..., idx], self.h, c3)

    def compose(self, derivatives, remainder_factor) -> "_TaylorModel":
        """``φ(self)`` from ``derivatives``, φ and its derivatives at c0 up to the model's degree d − 1, and
        ``remainder_factor(lower, upper)``, a K with ``|φ(c0 + Δ) − Σ_{k<d} φ⁽ᵏ⁾Δᵏ/k!| ≤ K|Δ|ᵈ/d!`` for
        ``|Δ| ≤ D`` on ``[lower, upper] = [c0 − D, c0 + D]`` (the sup of |φ⁽ᵈ⁾| there is one, by Lagrange)."""
        d = self.degree + 1
        if len(derivatives) != d:
            raise ValueError(f"a model of degree {self.degree} composes with {d} derivatives, got {len(derivatives)}")
        delta = _TaylorModel(np.zeros_like(self.c0), self.c1, self.c2, self.rem, self.h, self.c3)
        D = delta.box()
        power, out = delta, delta.scale(derivatives[1])
        for k in range(2, d):
            power = power * delta
            out = out + power.scale(derivatives[k] / math.factorial(k))
        out = out.shift(derivatives[0])
        out.rem = out.rem + remainder_factor(self.c0 - D, self.c0 + D) * D ** d / math.factorial(d)
        return out


def _skew(a: np.ndarray) -> np.ndarray:
    """``[a]×`` (N, 3, 3) for axes a (N, 3): ``[a]× v = a × v``."""
    K = np.zeros(a.shape[:1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return K


def _weighted_abs_sum(c: np.ndarray, h: np.ndarray, degree: int) -> np.ndarray:
    """``Σ |c_i…| h_i⋯`` over the ``degree`` offset indices after the cell axis of c (N, n, …, n, *S), (N, *S)."""
    N, n = h.shape
    weights = h
    for _ in range(degree - 1):
        weights = (weights[:, :, None] * h[:, None, :]).reshape(N, -1)
    flat = np.abs(c).reshape(N, n ** degree, -1)
    return np.matmul(weights[:, None, :], flat).reshape((N,) + c.shape[1 + degree:])


@dataclass(frozen=True)
class _CubicTables:
    """Index tables of the cubic monomials δ_iδ_jδ_k (i ≤ j ≤ k, lexicographic) in n offsets: ``triples`` (M, 3);
    ``pairs`` (P, 2) the quadratic monomials (a ≤ b); ``times_pair[j, p]`` the monomial of δ_j times pair p,
    ``times_linear[j, a]`` that of δ_j²δ_a, ``cube[j]`` that of δ_j³; ``split_linear``, ``split_pair`` and
    ``split_valid`` (M, 3) the ways of writing a monomial as one offset times a pair (up to three, padded)."""

    triples: np.ndarray
    pairs: np.ndarray
    times_pair: np.ndarray
    times_linear: np.ndarray
    cube: np.ndarray
    split_linear: np.ndarray
    split_pair: np.ndarray
    split_valid: np.ndarray


@functools.lru_cache(maxsize=None)
def _cubic_tables(n: int) -> _CubicTables:
    triples = [(i, j, k) for i in range(n) for j in range(i, n) for k in range(j, n)]
    pairs = [(a, b) for a in range(n) for b in range(a, n)]
    monomial = {t: m for m, t in enumerate(triples)}
    pair = {p: q for q, p in enumerate(pairs)}
    of = lambda *ijk: monomial[tuple(sorted(ijk))]                                  # noqa: E731
    split = np.zeros((len(triples), 3, 3))
    for m, t in enumerate(triples):
        for slot, single in enumerate(sorted(set(t))):            # each distinct offset once: δ_s · (the rest)
            rest = list(t)
            rest.remove(single)
            split[m, slot] = (single, pair[tuple(rest)], 1.0)
    return _CubicTables(np.array(triples), np.array(pairs),
                        np.array([[of(j, a, b) for a, b in pairs] for j in range(n)]),
                        np.array([[of(j, j, a) for a in range(n)] for j in range(n)]),
                        np.array([of(j, j, j) for j in range(n)]),
                        split[:, :, 0].astype(int), split[:, :, 1].astype(int), split[:, :, 2])


def _quadratic_coefficients(c2: np.ndarray) -> np.ndarray:
    """The coefficients of δᵀc2δ per quadratic monomial δ_aδ_b (a ≤ b): c2_aa, and 2c2_ab for a < b; (N, P, *S)."""
    pairs = _cubic_tables(c2.shape[1]).pairs
    factor = np.where(pairs[:, 0] == pairs[:, 1], 1.0, 2.0).reshape((-1,) + (1,) * (c2.ndim - 3))
    return c2[:, pairs[:, 0], pairs[:, 1]] * factor


def _linear_times_quadratic(c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
    """The cubic coefficients of ``(c1·δ)(δᵀc2δ)`` per monomial, (N, M, *S)."""
    t = _cubic_tables(c1.shape[1])
    q = _quadratic_coefficients(c2)
    valid = t.split_valid.reshape(t.split_valid.shape + (1,) * (c1.ndim - 2))
    return np.sum(c1[:, t.split_linear] * q[:, t.split_pair] * valid, axis=2)


def _cubic_abs_sum(c3: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``Σ_m |c3_m| h_ih_jh_k`` (N, *S) for cubic coefficients per monomial c3 (N, M, *S)."""
    t = _cubic_tables(h.shape[1]).triples
    weights = h[:, t[:, 0]] * h[:, t[:, 1]] * h[:, t[:, 2]]
    flat = np.abs(c3).reshape(c3.shape[:2] + (-1,))
    return np.matmul(weights[:, None, :], flat).reshape(c3.shape[:1] + c3.shape[2:])


def _axes_and_points(frame):
    """Axes a_k, points o_k on them and the task point p at the centres: (N, n, 3), (N, n, 3), (N, 3)."""
    Jg = spatial_jacobian(frame)
    A = np.ascontiguousarray(Jg[:, 3:].transpose(0, 2, 1))
    L = np.ascontiguousarray(Jg[:, :3].transpose(0, 2, 1))
    p = _spatial_position(frame)
    o = p[:, None, :] - _cross(L, A)
    return A, o, p


def _proximal_rotations(tm: _TaylorModel, A: np.ndarray, first_column: int = 1) -> _TaylorModel:
    """Column k of ``tm`` (columns on axis 1, vectors last) turned by ``R_1 ⋯ R_{k−1}`` (module docstring)."""
    n = A.shape[1]
    for j in range(min(n, tm.c0.shape[1] - 1) - 1, -1, -1):
        turned = _take_columns(tm, slice(j + 1, None)).rotate(j, A[:, j])
        kept = _take_columns(tm, slice(0, j + 1))
        tm = _TaylorModel(*(np.concatenate([getattr(kept, f), getattr(turned, f)], axis=axis)
                            for f, axis in (("c0", 1), ("c1", 2), ("c2", 3), ("rem", 1))), tm.h,
                          None if tm.c3 is None else np.concatenate([kept.c3, turned.c3], axis=2))
    return tm


def chain_taylor_models(frame, h: np.ndarray, orientation_degree: int = 2):
    """Taylor models of the geometric Jacobian's columns over the cells: (linear part, axes, x axis of the
    task frame or None), each a ``_TaylorModel`` of shape (N, n, 3) (the x axis (N, 1, 3)); the axes and the x
    axis of degree ``orientation_degree`` (three for the Euler rows, whose division by cos²β a degree-two model
    bounds loosely)."""
    h = np.asarray(h, dtype=float)
    A, o, p = _axes_and_points(frame)
    N, n, _ = A.shape
    # p̃_k = e^{δ_k S_k} ⋯ e^{δ_n S_n} p(c), from the tip inwards
    pt = _TaylorModel.constant(p, h)
    levers = [None] * n
    for k in range(n - 1, -1, -1):
        rel = pt.shift(-o[:, k])
        pt = rel.rotate(k, A[:, k]).shift(o[:, k])
        levers[k] = pt.shift(-o[:, k])
    rel = _TaylorModel(*(np.stack([getattr(lv, f) for lv in levers], axis=1 if f in ("c0", "rem") else
                                  (2 if f == "c1" else 3)) for f in ("c0", "c1", "c2", "rem")), h)
    lin = _proximal_rotations(rel.cross(A), A)
    rot = getattr(frame, "rotation", None)
    cols = A if rot is None else np.concatenate([A, np.asarray(rot, float)[:, None, :, 0]], axis=1)
    ang = _proximal_rotations(_TaylorModel.constant(cols, h, orientation_degree), A)
    if rot is None:
        return lin, ang, None
    return lin, _take_columns(ang, slice(0, n)), _take_columns(ang, slice(n, n + 1))


def _take_columns(tm: _TaylorModel, sl) -> _TaylorModel:
    return _TaylorModel(tm.c0[:, sl], tm.c1[:, :, sl], tm.c2[:, :, :, sl], tm.rem[:, sl], tm.h,
                        None if tm.c3 is None else tm.c3[:, :, sl])


def _inverse_third(lo, hi):
    """sup |d³/du³ u⁻¹| = 6/u⁴ on [lo, hi] (inf unless lo > 0)."""
    with np.errstate(all="ignore"):
        return np.where(lo > 0, 6.0 / np.where(lo > 0, lo, 1.0) ** 4, np.inf)


def _rsqrt_third(lo, hi):
    """sup |d³/du³ u^−½| = (15/8) u^−7/2 on [lo, hi] (inf unless lo > 0)."""
    with np.errstate(all="ignore"):
        return np.where(lo > 0, 1.875 / np.where(lo > 0, lo, 1.0) ** 3.5, np.inf)


def _inverse_series_factor(lo, hi):
    """K with ``|1/(u₀ + Δ) − Σ_{k≤3} (−Δ)^k/u₀^{k+1}| ≤ K Δ⁴/4!`` for |Δ| ≤ D, [lo, hi] = [u₀ − D, u₀ + D]: the
    remainder is exactly ``Δ⁴/(u₀⁴(u₀ + Δ))``, so K = 24/(u₀⁴ lo) (inf unless lo > 0); the sup of the fourth
    derivative, 24/lo⁵, is larger by (u₀/lo)⁴."""
    with np.errstate(all="ignore"):
        u0 = 0.5 * (lo + hi)
        return np.where(lo > 0, 24.0 / (u0 ** 4 * np.where(lo > 0, lo, 1.0)), np.inf)


def _rsqrt_series_factor(lo, hi):
    """K with ``|(u₀ + Δ)^−½ − (its cubic Taylor polynomial)| ≤ K Δ⁴/4!`` for |Δ| ≤ D, [lo, hi] = [u₀ − D, u₀ + D]:
    with e = Δ/u₀ the remainder is ``u₀^−½ Σ_{k≥4} C(−½, k) e^k`` and |C(−½, k)| ≤ C(−½, 4) = 35/128, so it is at
    most ``u₀^−½ (35/128)|e|⁴/(1 − |e|)``: K = (105/16)/(u₀^3.5 lo) (inf unless lo > 0), against the fourth
    derivative's sup (105/16)/lo^4.5."""
    with np.errstate(all="ignore"):
        u0 = 0.5 * (lo + hi)
        return np.where(lo > 0, 6.5625 / (u0 ** 3.5 * np.where(lo > 0, lo, 1.0)), np.inf)


def _inverse_derivatives(u0):
    """1/u and its first three derivatives at u0."""
    return 1.0 / u0, -1.0 / u0 ** 2, 2.0 / u0 ** 3, -6.0 / u0 ** 4


def _rsqrt_derivatives(u0):
    """u^−½ and its first three derivatives at u0."""
    return u0 ** -0.5, -0.5 * u0 ** -1.5, 0.75 * u0 ** -2.5, -1.875 * u0 ** -3.5


#: the remainder factor of the composition with 1/u and u^−½, by the number of derivatives taken (the degree + 1)
INVERSE_REMAINDER = {3: _inverse_third, 4: _inverse_series_factor}
RSQRT_REMAINDER = {3: _rsqrt_third, 4: _rsqrt_series_factor}


def euler_zyx_taylor_models(ang: _TaylorModel, x_axis: _TaylorModel):
    """Taylor models of the ZYX rows (α, β, γ), each of shape (N, n) and of the degree of the models given, and
    ``(cos β lower, cos β centre)``."""
    x0, x1, x2 = x_axis[0], x_axis[1], x_axis[2]                            # (N, 1)
    ax, ay, az = ang[0], ang[1], ang[2]                                     # (N, n)
    u = (x2 * x2).scale(-np.ones_like(x2.c0)).shift(1.0)                   # cos²β = 1 − x_2² (x is a unit vector)
    u0 = u.c0
    lower = u0 - (u.box() - np.abs(u0))
    ok = (u0 > 0) & (lower > 0)
    safe = np.where(u0 > 0, u0, 1.0)
    d = u.degree + 1                                                       # derivatives the composition takes
    inv = u.compose(_inverse_derivatives(safe)[:d], INVERSE_REMAINDER[d])
    rsq = u.compose(_rsqrt_derivatives(safe)[:d], RSQRT_REMAINDER[d])
    w = x0 * ax + x1 * ay
    v = x0 * ay - x1 * ax
    gam = w * inv
    beta = v * rsq
    alpha = az - x2 * gam
    rows = []
    for tm in (alpha, beta, gam):
        tm.rem = np.where(ok, tm.rem, np.inf)
        rows.append(tm)
    c_low = np.sqrt(np.maximum(lower[:, 0], 0.0))
    return rows, c_low, np.sqrt(np.maximum(u0[:, 0], 0.0))


def _matrix(rows_tm: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(J, dJ, d2J, rem) from Taylor models of rows (each (N, n)): (N, r, n), (N, n, r, n), (N, n, n, r, n)."""
    J = np.stack([t.c0 for t in rows_tm], axis=1)
    dJ = np.stack([t.c1 for t in rows_tm], axis=2)
    d2J = 2.0 * np.stack([t.c2 for t in rows_tm], axis=3)
    rem = np.stack([t.rem for t in rows_tm], axis=1)
    return J, dJ, d2J, rem


def _block_remainder(rem: np.ndarray) -> np.ndarray:
    """``‖R‖₂ ≤ ‖R‖_F ≤ ‖rem‖_F`` per cell for entry bounds rem (N, r, n)."""
    with np.errstate(invalid="ignore"):
        out = np.sqrt(np.sum(rem ** 2, axis=(1, 2)))
    return np.where(np.isnan(out), np.inf, out) * (1 + 1e-12)


def _entry_remainder(rem: np.ndarray) -> np.ndarray:
    """Entry bounds with one that is not a number taken as infinite."""
    return np.where(np.isnan(rem), np.inf, rem)


def geometric_cell_jacobian(frame, h: np.ndarray, rows: list[int]) -> CellJacobian:
    """:class:`CellJacobian` of rows of the 6-row geometric Jacobian (0-2 linear, 3-5 angular) over cells
    with half-widths h (N, n), one block for the linear rows and one for the angular rows."""
    lin, ang, _ = chain_taylor_models(frame, h)
    J, dJ, d2J, rem = _matrix([lin[r] if r < 3 else ang[r - 3] for r in rows])
    groups = [[i for i, r in enumerate(rows) if r < 3], [i for i, r in enumerate(rows) if r >= 3]]
    blocks = tuple((g, _block_remainder(rem[:, g])) for g in groups if g)
    ones = np.ones(J.shape[0])
    return CellJacobian(J, dJ, d2J, blocks, ones, ones, _entry_remainder(rem))


def zyx_cell_jacobian(frame, h: np.ndarray, orientation_degree: int = 3) -> CellJacobian:
    """:class:`CellJacobian` of the position + ZYX Euler analytic Jacobian over cells with half-widths h (N, n):
    blocks position and Euler rows, chart distance ``cos β``; the Euler rows computed in Taylor models of degree
    ``orientation_degree`` (2 or 3)."""
    with np.errstate(invalid="ignore", over="ignore"):            # unbounded cells carry inf (or nan → inf)
        lin, ang, x_axis = chain_taylor_models(frame, h, orientation_degree=orientation_degree)
        eul, c_low, c_centre = euler_zyx_taylor_models(ang, x_axis)
    J, dJ, d2J, rem = _matrix([lin[0], lin[1], lin[2]] + [row.truncated() for row in eul])
    blocks = (([0, 1, 2], _block_remainder(rem[:, :3])), ([3, 4, 5], _block_remainder(rem[:, 3:])))
    return CellJacobian(J, dJ, d2J, blocks, c_low, c_centre, _entry_remainder(rem))


def taylor_deviation_bound(dJ: np.ndarray, d2J: np.ndarray, remainder: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``Σ_k h_k‖∂_kJ‖ + ½ Σ_ij h_ih_j‖∂_i∂_jJ‖ + remainder ≥ ‖J(q) − J(c)‖₂`` on each cell (the triangle form), (N,)."""
    lin = np.sum(h * np.linalg.norm(dJ, 2, axis=(2, 3)), axis=1)
    quad = 0.5 * np.einsum("Ni,Nj,Nij->N", h, h, np.linalg.norm(d2J, axis=(3, 4)))       # Frobenius ≥ ‖·‖₂
    return lin + quad + remainder
