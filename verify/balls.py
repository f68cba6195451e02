r"""Ball arithmetic for the implemented-loop proof (python-flint's ``arb``): model expressions over a cell,
matrices of balls, the zero-order hold, and positive definiteness of every matrix in a ball.

Every function here returns an enclosure: a ball (or a matrix of balls) that contains the exact value
for every input inside the input balls, rounding included (arb's semantics). Nothing here is a float
estimate, so a test built on these functions can only pass for a true statement.

- :class:`BallProgram`: a CasADi SX function evaluated instruction by instruction in ball arithmetic
  (the model's own expressions: M(q), ∂g/∂q, J(q) of :func:`flexcert.sim.autodiff.symbolic_model`).
- :func:`enclose`: the intersection of the direct evaluation over a box and the mean-value form
  ``f(c) + Df(X)(X − c)``.
- :class:`BallJet`, :class:`JetOps`: ball matrices with first derivatives in the directions of a cell (forward
  mode), enough of a 2-D array for the linearization's code (``flexcert.tuning.feedback_matrix``).
- :func:`zero_order_hold_jet`: ``(Φ, Γ)`` of ``ẋ = Ax + Bu`` held over T from the exponential of the
  augmented matrix ``[[A, B], [0, 0]]T`` (``arb_mat.exp``: a rigorous enclosure for every matrix in the ball),
  after an exact similarity by powers of two that balances the matrix, with its Fréchet derivatives.
- :func:`certainly_positive_definite`: the congruence ``Y = L⁻¹SL⁻ᵀ`` with a float Cholesky factor L of the
  midpoint (any invertible matrix: the congruence is exact in ball arithmetic) and Gershgorin discs of Y:
  ``Y_ii − Σ_{j≠i} |Y_ij| > 0`` for every i certainly ⇒ every symmetric matrix in S is positive definite.
"""

from __future__ import annotations

import math

import numpy as np
from flint import arb, arb_mat

__all__ = ["BallProgram", "enclose", "interval_ball", "ball_matrix", "to_arb_mat", "from_arb_mat", "BallJet", "ScalarJet",
           "JetOps", "diagonal_jet", "zero_order_hold_enclosure", "zero_order_hold_jet", "certainly_positive_definite",
           "gershgorin_lower", "norm_upper", "symmetric_norm_upper", "similarity", "balancing_scales", "contains",
           "midpoints", "radii", "is_finite"]


def interval_ball(lo: float, hi: float) -> arb:
    """A ball that contains the closed interval [lo, hi] (float ends): centred at the float midpoint, with the
    radius rounded up (``arb.union`` would give a ball up to twice as wide)."""
    lo, hi = float(lo), float(hi)
    if lo == hi:
        return arb(lo)
    mid = 0.5 * (lo + hi)
    reach = max((arb(hi) - arb(mid)).upper(), (arb(mid) - arb(lo)).upper())
    rad = math.nextafter(float(reach.mid()), math.inf)
    ball = arb(mid, rad)
    if not (ball.contains(arb(lo)) and ball.contains(arb(hi))):        # guard: never narrower than [lo, hi]
        ball = arb(lo).union(arb(hi))
    return ball


def _sq(a: arb) -> arb:
    """a²: for a ball around 0 the ball over [0, max a²] (arb's ``a * a`` would reach down to −max a²; ``**`` is
    looser still)."""
    if a > 0 or a < 0:
        return a * a
    u = a.abs_upper()
    return _nonnegative_ball(u * u)


def _nonnegative_ball(top: arb) -> arb:
    """A ball containing [0, top], centre and radius the same number h ≥ top/2 (its lower end is 0 up to arb's
    rounding of the radius, about 2⁻²⁹h below)."""
    x = math.nextafter(float(top.upper().mid()), math.inf) / 2
    m, e = math.frexp(x)
    h = math.ldexp(math.ceil(m * 2 ** 30) / 2 ** 30, e)
    return arb(h, h)


def _fabs(a: arb) -> arb:
    if a >= 0:
        return a
    if a <= 0:
        return -a
    return _nonnegative_ball(a.abs_upper())


def _program_source(fn, ca) -> tuple[str, list]:
    """Python source of a function ``f(x, out, consts)`` running fn's instructions on balls."""
    unary = {ca.OP_NEG: "-{0}", ca.OP_SQ: "_sq({0})", ca.OP_TWICE: "2 * {0}", ca.OP_SIN: "{0}.sin()",
             ca.OP_COS: "{0}.cos()", ca.OP_TAN: "{0}.tan()", ca.OP_SQRT: "{0}.sqrt()", ca.OP_INV: "1 / {0}",
             ca.OP_EXP: "{0}.exp()", ca.OP_LOG: "{0}.log()", ca.OP_FABS: "_fabs({0})", ca.OP_ASIN: "{0}.asin()",
             ca.OP_ACOS: "{0}.acos()", ca.OP_ATAN: "{0}.atan()", ca.OP_ASSIGN: "{0}"}
    binary = {ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
              ca.OP_ATAN2: "_atan2({0}, {1})"}
    lines, consts = ["def f(x, out, consts):"], []
    for k in range(fn.n_instructions()):
        op, i, o = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_CONST:
            consts.append(arb(float(fn.instruction_constant(k))))
            lines.append(f"    w{o[0]} = consts[{len(consts) - 1}]")
        elif op == ca.OP_INPUT:
            lines.append(f"    w{o[0]} = x[{i[1]}]")
        elif op == ca.OP_OUTPUT:
            lines.append(f"    out[{o[1]}] = w{i[0]}")
        elif op in unary:
            lines.append(f"    w{o[0]} = " + unary[op].format(f"w{i[0]}"))
        elif op in binary:
            lines.append(f"    w{o[0]} = " + binary[op].format(f"w{i[0]}", f"w{i[1]}"))
        else:
            names = {getattr(ca, a): a for a in dir(ca) if a.startswith("OP_")}
            raise NotImplementedError(f"operation {names.get(op, op)} has no ball arithmetic here")
    lines.append("    return out")
    return "\n".join(lines), consts


class BallProgram:
    """A CasADi SX function of one vector input and one output, evaluated on balls.

    The instructions are translated once into Python source (one line each) and compiled, so an
    evaluation is a straight sequence of arb operations. The output comes back dense (column-major
    ``vec``), structural zeros as exact zeros.

    Raises
    ------
    NotImplementedError
        An operation without a ball version (the caller then proves nothing: the box is not covered).
    """

    def __init__(self, fn):
        import casadi as ca

        source, self._consts = _program_source(fn, ca)
        scope = {"_sq": _sq, "_fabs": _fabs, "_atan2": arb.atan2}
        exec(compile(source, f"<ball program {fn.name()}>", "exec"), scope)   # noqa: S102 - our own translation
        self._f = scope["f"]
        rows, cols = fn.sparsity_out(0).get_triplet()
        self.shape = (fn.size1_out(0), fn.size2_out(0))
        self._dense = [c * self.shape[0] + r for r, c in zip(rows, cols)]
        self._nnz = len(rows)

    def __call__(self, x: list) -> list:
        nz = self._f(x, [None] * self._nnz, self._consts)
        out = [arb(0)] * (self.shape[0] * self.shape[1])
        for k, v in zip(self._dense, nz):
            out[k] = v
        return out


def enclose(value: BallProgram, derivative: BallProgram, lo: np.ndarray, hi: np.ndarray,
            derivative_on_box: list | None = None) -> list:
    """An enclosure of f over the box [lo, hi] (``vec`` of f): the direct evaluation on the box intersected with
    the mean-value form ``f(c) + Σ_k ∂_kf(X)(X_k − c_k)`` (c the float midpoint, which lies in the box);
    ``derivative`` is ``∂vec(f)/∂x`` (rows: entries of f, columns: x), evaluated on the box unless an enclosure of
    it there is given (``derivative_on_box``, such as this function's own result for the derivative)."""
    X = [interval_ball(a, b) for a, b in zip(lo, hi)]
    c = [float(0.5 * (a + b)) for a, b in zip(lo, hi)]
    direct = value(X)
    if all(a == b for a, b in zip(lo, hi)):
        return direct
    at_centre = value([arb(v) for v in c])
    D = derivative(X) if derivative_on_box is None else derivative_on_box
    rows = derivative.shape[0]
    offsets = [x - arb(v) for x, v in zip(X, c)]
    out = []
    for i, (d, f0) in enumerate(zip(direct, at_centre)):
        mv = f0
        for k, off in enumerate(offsets):
            mv = mv + D[k * rows + i] * off
        out.append(d.intersection(mv) if d.overlaps(mv) else d)
    return out


def ball_matrix(values, shape) -> np.ndarray:
    """A numpy object array of balls from a column-major ``vec``."""
    return np.array(values, dtype=object).reshape(shape[::-1]).T.copy()


def to_arb_mat(A) -> arb_mat:
    A = np.asarray(A, dtype=object)
    return arb_mat([[x if isinstance(x, arb) else arb(float(x)) for x in row] for row in A])


def from_arb_mat(A: arb_mat) -> np.ndarray:
    return np.array([[A[i, j] for j in range(A.ncols())] for i in range(A.nrows())], dtype=object)


def midpoints(A) -> np.ndarray:
    return np.array([[float(x.mid()) if isinstance(x, arb) else float(x) for x in row] for row in np.asarray(A)],
                    dtype=float)


def radii(A) -> np.ndarray:
    return np.array([[float(x.rad()) if isinstance(x, arb) else 0.0 for x in row] for row in np.asarray(A)],
                    dtype=float)


def contains(A, value: np.ndarray, slack: float = 0.0) -> bool:
    """Whether the float matrix lies in the ball matrix A, up to ``slack`` times its largest entry (the float
    matrix has its own rounding error)."""
    value = np.asarray(value, dtype=float)
    tol = slack * max(float(np.max(np.abs(value))), 1e-300)
    return bool(np.all(np.abs(midpoints(A) - value) <= radii(A) + tol))


def similarity(A: arb_mat, d: np.ndarray) -> arb_mat:
    """``D⁻¹AD`` for ``D = diag(d)`` with d powers of two (exact)."""
    n = A.nrows()
    return arb_mat([[A[i, j] * arb(float(d[j] / d[i])) for j in range(n)] for i in range(n)])


def balancing_scales(A: np.ndarray) -> np.ndarray:
    """Powers of two d with ``D⁻¹AD`` balanced (LAPACK's gebal through scipy; no permutation)."""
    from scipy.linalg import matrix_balance

    A = np.where(np.isfinite(A), A, 0.0)
    _, (d, _) = matrix_balance(A, permute=False, separate=True)
    return np.exp2(np.round(np.log2(d)))


def zero_order_hold_enclosure(A, B, period: arb) -> tuple[np.ndarray, np.ndarray]:
    """``(Φ, Γ)`` with ``Φ = e^{AT}``, ``Γ = ∫₀ᵀ e^{As}ds B`` for every (A, B) in the balls and T in ``period``:
    the top blocks of ``exp([[A, B], [0, 0]]T)`` (:func:`zero_order_hold_jet` without derivatives)."""
    Phi, Gamma = zero_order_hold_jet(BallJet.constant(to_arb_mat(A), 0), BallJet.constant(to_arb_mat(B), 0), period)
    return from_arb_mat(Phi.value), from_arb_mat(Gamma.value)


def certainly_positive_definite(S) -> tuple[bool, float]:
    """Whether every symmetric matrix in the ball S is positive definite, and the smallest Gershgorin lower bound
    of ``L⁻¹SL⁻ᵀ`` (a float, rounded down; > 0 when proven). Uses the lower triangle and diagonal of S."""
    S = np.asarray(S, dtype=object)
    n = S.shape[0]
    Sl = np.empty_like(S)
    for i in range(n):
        for j in range(n):
            Sl[i, j] = S[max(i, j), min(i, j)]
    mid = midpoints(Sl)
    try:
        L = np.linalg.cholesky(0.5 * (mid + mid.T))
    except np.linalg.LinAlgError:
        return False, float("-inf")
    Linv = np.linalg.inv(L)
    if not np.all(np.isfinite(Linv)):
        return False, float("-inf")
    Lm = to_arb_mat(Linv)
    low = gershgorin_lower(Lm * to_arb_mat(Sl) * Lm.transpose())     # an exact point: ``> 0`` is decided exactly
    return bool(low > 0), float(low.mid()) if low.is_finite() else float("-inf")


# -- first-order jets of ball matrices (forward mode) -----------------------------------------------------------

def _block(A: arb_mat, r0: int, r1: int, c0: int, c1: int) -> arb_mat:
    return arb_mat([[A[i, j] for j in range(c0, c1)] for i in range(r0, r1)])


def _grid(blocks: list[list[arb_mat]]) -> arb_mat:
    """One arb_mat from a grid of blocks (rows of equal height, columns of equal width)."""
    rows = []
    for brow in blocks:
        for i in range(brow[0].nrows()):
            rows.append([b[i, j] for b in brow for j in range(b.ncols())])
    return arb_mat(rows)


def _identity(n: int) -> list:
    return [[1 if i == j else 0 for j in range(n)] for i in range(n)]


def _zeros(r: int, c: int) -> arb_mat:
    return arb_mat(r, c)


class ScalarJet:
    """A ball with its derivatives in K directions (``None``: zero), for the parameters of a cell."""

    __slots__ = ("value", "derivs")

    def __init__(self, value: arb, derivs: list):
        self.value, self.derivs = value, derivs

    @classmethod
    def variable(cls, lo: float, hi: float, slot: int | None, K: int) -> "ScalarJet":
        """The coordinate over [lo, hi]: derivative 1 in its slot (None: a fixed number)."""
        return cls(interval_ball(lo, hi), [arb(1) if k == slot else None for k in range(K)])

    def __mul__(self, other):
        if isinstance(other, ScalarJet):
            d = [_add(_mul(a, other.value), _mul(self.value, b)) for a, b in zip(self.derivs, other.derivs)]
            return ScalarJet(self.value * other.value, d)
        o = arb(float(other)) if not isinstance(other, arb) else other
        return ScalarJet(self.value * o, [None if a is None else a * o for a in self.derivs])

    __rmul__ = __mul__

    def __truediv__(self, other: "ScalarJet") -> "ScalarJet":
        inv = 1 / other.value
        d = [_add(_mul(a, inv), None if b is None else -(self.value * b) * inv * inv)
             for a, b in zip(self.derivs, other.derivs)]
        return ScalarJet(self.value * inv, d)


def _mul(a, b):
    return None if a is None or b is None else a * b


def _add(a, b):
    if a is None:
        return b
    return a if b is None else a + b


class BallJet:
    """A matrix of balls V with its first derivatives D_k in K directions (``None``: zero), for the
    closed loop over a cell: every derivative enclosure holds over the whole cell (forward mode on balls).

    Behaves enough like a 2-D array for :func:`flexcert.tuning.feedback_matrix`: ``@``, ``+``, ``−``, ``.T``,
    with float arrays on either side (numpy defers: ``__array_ufunc__ = None``).
    """

    __array_ufunc__ = None

    def __init__(self, value: arb_mat, derivs: list):
        self.value, self.derivs = value, derivs

    @property
    def K(self) -> int:
        return len(self.derivs)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.value.nrows(), self.value.ncols())

    @classmethod
    def constant(cls, A, K: int) -> "BallJet":
        return cls(A if isinstance(A, arb_mat) else to_arb_mat(A), [None] * K)

    def _lift(self, other) -> "BallJet":
        return other if isinstance(other, BallJet) else BallJet.constant(np.asarray(other), self.K)

    def __add__(self, other):
        o = self._lift(other)
        return BallJet(self.value + o.value, [_add(a, b) for a, b in zip(self.derivs, o.derivs)])

    __radd__ = __add__

    def __neg__(self):
        return BallJet(-self.value, [None if a is None else -a for a in self.derivs])

    def __mul__(self, c: float):
        """Times a number (exact in ball arithmetic)."""
        k = arb(float(c))
        return BallJet(self.value * k, [None if a is None else a * k for a in self.derivs])

    __rmul__ = __mul__

    def __sub__(self, other):
        return self + (-self._lift(other))

    def __rsub__(self, other):
        return self._lift(other) + (-self)

    def __matmul__(self, other):
        o = self._lift(other)
        d = [_add(_mul(a, o.value), _mul(self.value, b)) for a, b in zip(self.derivs, o.derivs)]
        return BallJet(self.value * o.value, d)

    def __rmatmul__(self, other):
        return self._lift(other) @ self

    @property
    def T(self) -> "BallJet":
        return BallJet(self.value.transpose(), [None if a is None else a.transpose() for a in self.derivs])

    def scale(self, s: ScalarJet) -> "BallJet":
        """Times a scalar jet."""
        d = [_add(None if a is None else a * s.value, None if b is None else self.value * b)
             for a, b in zip(self.derivs, s.derivs)]
        return BallJet(self.value * s.value, d)

    def block(self, r0: int, r1: int, c0: int, c1: int) -> "BallJet":
        return BallJet(_block(self.value, r0, r1, c0, c1),
                       [None if a is None else _block(a, r0, r1, c0, c1) for a in self.derivs])


def diagonal_jet(entries: list[ScalarJet]) -> BallJet:
    n = len(entries)
    K = len(entries[0].derivs)

    def diag(vals):
        M = arb_mat(n, n)
        for i, v in enumerate(vals):
            M[i, i] = v
        return M

    derivs = []
    for k in range(K):
        col = [e.derivs[k] for e in entries]
        derivs.append(None if all(c is None for c in col) else diag([arb(0) if c is None else c for c in col]))
    return BallJet(diag([e.value for e in entries]), derivs)


class JetOps:
    """The operations of :func:`flexcert.tuning.feedback_matrix` for :class:`BallJet` (float blocks allowed)."""

    @staticmethod
    def inverse(A: BallJet) -> BallJet:
        """``V⁻¹`` and ``−V⁻¹D_kV⁻¹``; ZeroDivisionError when the ball may hold a singular matrix."""
        Vi = A.value.solve(arb_mat(_identity(A.shape[0])), algorithm="lu")
        return BallJet(Vi, [None if d is None else -(Vi * d * Vi) for d in A.derivs])

    @staticmethod
    def _stack(parts, horizontal: bool) -> BallJet:
        K = next(p.K for p in parts if isinstance(p, BallJet))
        jets = [p if isinstance(p, BallJet) else BallJet.constant(np.asarray(p), K) for p in parts]

        def join(mats):
            return _grid([mats] if horizontal else [[m] for m in mats])

        derivs = []
        for k in range(K):
            ds = [j.derivs[k] for j in jets]
            derivs.append(None if all(d is None for d in ds) else
                          join([_zeros(*j.shape) if d is None else d for j, d in zip(jets, ds)]))
        return BallJet(join([j.value for j in jets]), derivs)

    @staticmethod
    def hstack(parts) -> BallJet:
        return JetOps._stack(parts, True)

    @staticmethod
    def vstack(parts) -> BallJet:
        return JetOps._stack(parts, False)


def zero_order_hold_jet(Ap: BallJet, Bp: BallJet, period: arb) -> tuple[BallJet, BallJet]:
    """``(Φ, Γ)`` of ``ẋ = Ax + Bu`` held over T (the top blocks of ``exp([[A, B], [0, 0]]T)``, ``arb_mat.exp``: an
    enclosure for every matrix in the balls), computed as ``D exp(D⁻¹[[A, B], [0, 0]]D T) D⁻¹`` with D balancing
    powers of two, and their derivatives: the derivative of ``e^X`` along E is the top-right block of
    ``exp([[X, E], [0, X]])`` (the Fréchet derivative), in the same balanced coordinates."""
    n, m = Ap.shape[0], Bp.shape[1]
    aug = JetOps.vstack([JetOps.hstack([Ap, Bp]), np.zeros((m, n + m))])
    d = balancing_scales(midpoints(from_arb_mat(aug.value)) * float(period.mid()))
    N = n + m

    def scaled(M):
        return similarity(M, d) * period

    X = scaled(aug.value)
    value, derivs = None, []
    for D in aug.derivs:
        if D is None:
            derivs.append(None)
            continue
        E = _grid([[X, scaled(D)], [_zeros(N, N), X]]).exp()
        value = value if value is not None else _block(E, 0, N, 0, N)
        derivs.append(similarity(_block(E, 0, N, N, 2 * N), 1.0 / d))
    value = similarity(X.exp() if value is None else value, 1.0 / d)
    E = BallJet(value, derivs)
    return E.block(0, n, 0, n), E.block(0, n, n, N)


def is_finite(A: arb_mat) -> bool:
    return all(A[i, j].is_finite() for i in range(A.nrows()) for j in range(A.ncols()))


def _max_upper(xs) -> arb:
    """The largest upper end of the balls xs, as an exact point (exact points compare exactly)."""
    out = None
    for x in xs:
        if not x.is_finite():
            return arb.pos_inf()
        u = x.upper()
        out = u if out is None or u > out else out
    return arb(0) if out is None else out


def gershgorin_lower(Y: arb_mat) -> arb:
    """An exact point below the smallest eigenvalue of every symmetric matrix in Y:
    ``min_i (Y_ii − Σ_{j≠i} |Y_ij|)`` (Gershgorin), −inf when an entry is not finite."""
    n = Y.nrows()
    out = None
    for i in range(n):
        g = Y[i, i]
        for j in range(n):
            if j != i:
                g = g - _fabs(Y[i, j])
        if not g.is_finite():
            return arb.neg_inf()
        low = g.lower()
        out = low if out is None or low < out else out
    return out


def norm_upper(Y: arb_mat) -> arb:
    """An exact point above ``‖X‖₂`` for every X in the ball Y: the smaller of the Frobenius norm and
    ``sqrt(‖X‖₁‖X‖_∞)``, from the entries' upper absolute values."""
    a = [[Y[i, j].abs_upper() for j in range(Y.ncols())] for i in range(Y.nrows())]
    frob = sum((x * x for row in a for x in row), arb(0)).sqrt().upper()
    rows = _max_upper(sum(row, arb(0)) for row in a)
    cols = _max_upper(sum((a[i][j] for i in range(len(a))), arb(0)) for j in range(Y.ncols()))
    mixed = (rows * cols).sqrt().upper()
    return frob if frob < mixed else mixed


def symmetric_norm_upper(Y: arb_mat) -> arb:
    """An exact point above ``‖X‖₂`` for every symmetric X in the ball Y: also ``‖X‖₂ ≤ ‖X‖_∞`` for those."""
    a = [[Y[i, j].abs_upper() for j in range(Y.ncols())] for i in range(Y.nrows())]
    inf = _max_upper(sum(row, arb(0)) for row in a)
    general = norm_upper(Y)
    return inf if inf < general else general
