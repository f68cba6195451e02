r"""Exact jets of the desired torque by automatic differentiation (CasADi), compiled when a C compiler is present.

The decoupling controller (11) needs ``τ̇_d`` and ``τ̈_d``, the first two time derivatives of
``τ_d(q(t), q̇(t), x_d(t))`` of (21), and so ``q̈`` from (1) and ``q⃛``. This module builds CasADi
expressions of the robot model — M(q), g(q) and the task map x = f(q) — and differentiates
them exactly (DESIGN §11):

- link side: the single joint and the planar chains from their parameters; URDF arms from
  Pinocchio's model data (joint placements, axes, inertias, the task frame's placement),
  with ``M = ∂²T/∂q̇²`` of the kinetic energy and ``g = ∂U/∂q``; ``C(q, q̇)w`` by the
  Christoffel symbols, ``½ ∂_q(Mw) q̇ + ½ ∂_q(Mq̇) w − ½ ∇_q(wᵀMq̇)``, which is Pinocchio's C
  (a test pins it) and the planar chains' C;
- ``q̈ = M⁻¹(τ + JᵀF_ext − C q̇ − g)`` and ``q⃛`` as the derivative at ``s = 0`` of ``q̈`` along
  the first-order arc ``(q + q̇s, q̇ + q̈s, τ + τ̇s, F_ext(s))``;
- ``τ̇_d, τ̈_d`` as the first two derivatives at ``s = 0`` of ``τ_d`` along the second-order arcs
  ``q + q̇s + q̈s²/2``, ``q̇ + q̈s + q⃛s²/2`` and ``x_d^{(k)} + x_d^{(k+1)}s + x_d^{(k+2)}s²/2``.
  The arcs agree with the motion to the order each derivative needs, so the jets are exact
  (up to rounding), not differences.

External forces: none; a force of time alone (``ConstantForce``, ``ForcePulse``,
``SmoothRandomForce``: ``F`` and ``Ḟ`` are inputs); the passive wall (its force law in the
expression graph, ``if_else`` on the contact pieces). The gains ``K_d, D_d`` (constant) are inputs,
so the code does not depend on them. Anything else — a configuration-dependent D_d, another
force, a backend this module does not know — is not supported (:func:`jet_support` says why),
and the controllers fall back to the difference stencils of
:func:`flexcert.sim.control.desired_torque_jet`, reported as such.

Compilation (:mod:`flexcert.sim.codegen`): with a C compiler (``cc``, or ``$CC``) the function is generated as C
and compiled into a shared library once, cached under ``$FLEXCERT_CACHE`` (default ``~/.cache/flexcert``) by a
hash of the generated code (which holds the model's numbers but no gains) and found again by its definition
without building the expressions; otherwise, or with ``FLEXCERT_COMPILE=0``, CasADi's own evaluator runs it.
"""

from __future__ import annotations


import numpy as np

from .codegen import cache_dir, compiled_functions, compiler
from .scenarios import PassiveWall
from .torque_jet import TorqueJet

__all__ = ["casadi_available", "jet_support", "SymbolicModel", "symbolic_model", "TorqueJetFunction",
           "torque_jet_function", "exact_torque_jet", "exact_torque_rates", "exact_desired_torque", "compiler",
           "cache_dir", "JET_OUTPUTS",
           "BatchKinematics", "batch_kinematics"]

#: outputs of the jet function, in order
JET_OUTPUTS = ("tau_d", "tau_d_dot", "tau_d_ddot", "qddot", "qdddot", "tau_ext", "F_ext")


def casadi_available() -> bool:
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


# -- the model as expressions ----------------------------------------------------------------------------------

class SymbolicModel:
    """CasADi functions of one robot model: its inverse dynamics ``ID(q, q̇, q̈) = M(q)q̈ + C(q, q̇)q̇ + g(q)``
    and its task map x(q) (unwrapped angles).

    URDF arms get ID by the recursive Newton-Euler algorithm on Pinocchio's model data (about 500
    operations for six joints, a tenth of the same from the kinetic energy); the single joint and the
    planar chains from their kinetic energy ``T(q, q̇) = ½q̇ᵀM(q)q̇`` and potential energy U(q):
    ``ID = ∂_q(∇_q̇T)q̇ − ∇_qT + ∇_q̇T|_{q̇ = q̈} + ∇U``. Everything else is ID evaluated:
    ``M(q) = ∂ID₀(q, 0, u)/∂u`` (ID₀: without gravity) and, the Christoffel symbols
    being symmetric in their two velocity indices, ``C(q, v)w = ¼[ID₀(q, v + w, 0) − ID₀(q, v − w, 0)]``,
    which is Pinocchio's C (a test pins it).

    Attributes
    ----------
    n, m : int
    inverse_dynamics : casadi.Function
        ``(q, q̇, q̈) ↦ M q̈ + C q̇ + g``.
    mass : casadi.Function
        ``M(q)`` (for the numeric solves).
    coriolis_product : casadi.Function
        ``(q, v, w) ↦ C(q, v)w``.
    gravity, task_map, task_jacobian : casadi.Function
        ``g(q)``, ``x(q)``, ``J(q) = ∂x/∂q``.
    key : str
        What the functions are made of (for the compile cache).
    """

    def __init__(self, n: int, m: int, q, v, inverse_dynamics, x, key: str):
        """``inverse_dynamics(q, v, a, gravity)``: SX expressions of ID (with or without the gravity term)."""
        import casadi as ca

        self.n, self.m, self.key = n, m, key
        a, u, w = (ca.SX.sym(k, n) for k in ("a", "u", "w"))
        zero = ca.SX.zeros(n)
        self.inverse_dynamics = ca.Function("ID", [q, v, a], [inverse_dynamics(q, v, a, True)])
        inertial = ca.Function("ID0", [q, v, a], [inverse_dynamics(q, v, a, False)])
        self.gravity = ca.Function("g", [q], [ca.densify(inverse_dynamics(q, zero, zero, True))])
        self.mass = ca.Function("M", [q], [ca.densify(ca.jacobian(inertial(q, zero, u), u))])
        self.coriolis_product = ca.Function("Cw", [q, u, w],
                                            [0.25 * (inertial(q, u + w, zero) - inertial(q, u - w, zero))])
        self.task_map = ca.Function("x", [q], [x])
        self.task_jacobian = ca.Function("J", [q], [ca.jacobian(x, q)])


def _model_expressions(ca, robot, q, v):
    """``(inverse_dynamics, x, key)`` from the robot's dynamics backend and task, each its own symbolic twin
    (``expressions``, ``expression``); NotImplementedError naming the one without."""
    dyn, task = robot.dynamics, robot.task_map
    expressions = getattr(dyn, "expressions", None)
    if expressions is None:
        raise NotImplementedError(f"no expressions for the dynamics backend {type(dyn).__name__}")
    inverse_dynamics, frame, key = expressions(ca, q, v)
    expression = getattr(task, "expression", None)
    if expression is None:
        raise NotImplementedError(f"no expressions for the task {type(task).__name__}")
    x, task_key = expression(ca, q, frame)
    return inverse_dynamics, x, f"{key}|{task_key}"


_SYMBOLIC: dict = {}


def symbolic_model(robot) -> SymbolicModel:
    """The :class:`SymbolicModel` of a robot (built once per dynamics and task object)."""
    import casadi as ca

    cache_key = (id(robot.dynamics), id(robot.task_map))
    hit = _SYMBOLIC.get(cache_key)
    if hit is not None and hit[0] is robot.dynamics and hit[1] is robot.task_map:
        return hit[2]
    n = robot.n
    q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    inverse_dynamics, x, key = _model_expressions(ca, robot, q, v)
    model = SymbolicModel(n, int(robot.task_dim), q, v, inverse_dynamics, x, key)
    _SYMBOLIC[cache_key] = (robot.dynamics, robot.task_map, model)
    return model


# -- the jet function ----------------------------------------------------------------------------------------

def _force_kind(force) -> str | None:
    """The force's declared symbolic twin (``expression_kind``): ``none``, ``time`` (F given at each time) or
    ``wall`` (:meth:`~flexcert.sim.PassiveWall.force_expression` of the state); None for a force without one."""
    if force is None or not getattr(force, "present", False):
        return "none"
    return getattr(force, "expression_kind", None)


def jet_support(robot, gains, force) -> str | None:
    """None when :func:`exact_torque_jet` handles this robot, gains and force; else the reason it does not."""
    if not casadi_available():
        return "CasADi is not installed"
    if gains.damping_of_q is not None:
        return "a configuration-dependent D_d(q) (its double diagonalization is not in the expression graph)"
    if _force_kind(force) is None:
        return f"the external force {type(force).__name__} has no expression"
    try:
        symbolic_model(robot)
    except NotImplementedError as exc:
        return str(exc)
    return None


def _jet_stages(sym: SymbolicModel, force_kind: str, tracking: bool, model_rate: bool) -> dict:
    """The stage functions of :class:`TorqueJetFunction` (CasADi SX, common subexpressions eliminated), by
    name: ``task``, ``force``/``force_rate`` (wall), ``rate`` (unless ``model_rate``), ``track`` (tracking),
    ``torque``."""
    import casadi as ca

    n, m = sym.n, sym.m
    SX = ca.SX
    q, v, qdd, qddd, w = (SX.sym(k, n) for k in ("q", "v", "qdd", "qddd", "w"))
    wall = SX.sym("wall", m + 4)
    s = SX.sym("s")

    def fn(name, ins, outs):
        outs = ca.cse([ca.densify(o) for o in outs])
        return ca.Function(name, ins, outs)

    def wall_force(qq, vv):
        xx, JJ = sym.task_map(qq), sym.task_jacobian(qq)
        return PassiveWall.force_expression(ca, xx, ca.mtimes(JJ, vv), wall)

    F_in = SX.sym("F", m)
    q1 = q + v * s
    functions = {"task": fn("stage_task", [q, v, F_in],
                            [sym.task_map(q), sym.task_jacobian(q),
                             ca.substitute(ca.jacobian(ca.mtimes(sym.task_jacobian(q1).T, F_in), s), s, 0)])}
    if force_kind == "wall":
        F = wall_force(q, v)
        functions["force"] = fn("stage_force", [q, v, wall], [F, ca.mtimes(sym.task_jacobian(q).T, F)])
        q1, v1 = q + v * s, v + qdd * s
        ext = ca.mtimes(sym.task_jacobian(q1).T, wall_force(q1, v1))
        functions["force_rate"] = fn("stage_force_rate", [q, v, qdd, wall],
                                     [ca.substitute(ca.jacobian(ext, s), s, 0)])
    if not model_rate:
        q1, v1 = q + v * s, v + qdd * s
        inertial = sym.inverse_dynamics(q1, v1, w)
        functions["rate"] = fn("stage_rate", [q, v, qdd],
                               [ca.substitute(ca.substitute(ca.jacobian(inertial, s), s, 0), w, qdd),
                                sym.mass(q)])
    if tracking:
        q3 = q + v * s + 0.5 * qdd * s ** 2 + qddd * s ** 3 / 6
        Jw = ca.mtimes(sym.task_jacobian(q3), w)
        d1 = ca.jacobian(Jw, s)
        d2 = ca.jacobian(d1, s)
        d3 = ca.jacobian(d2, s)
        functions["track"] = fn("stage_track", [q, v, qdd, qddd, w], [ca.substitute(d, s, 0) for d in (d1, d2, d3)])
    X = SX.sym("X", 5 * m)
    r, a, ad, add = (SX.sym(k, n) for k in ("r", "a", "ad", "add"))
    shift, Kd, Dd = SX.sym("shift", m), SX.sym("Kd", m, m), SX.sym("Dd", m, m)
    xd = [X[k * m:(k + 1) * m] for k in range(5)]
    qs = q + v * s + 0.5 * qdd * s ** 2
    vs = v + qdd * s + 0.5 * qddd * s ** 2
    x0 = xd[0] + xd[1] * s + 0.5 * xd[2] * s ** 2
    x1 = xd[1] + xd[2] * s + 0.5 * xd[3] * s ** 2
    Js = sym.task_jacobian(qs)
    e = sym.task_map(qs) - x0 + shift
    edot = ca.mtimes(Js, vs) - x1
    impedance = -ca.mtimes(Js.T, ca.mtimes(Dd, edot) + ca.mtimes(Kd, e))
    if tracking:        # g + M q̈_r + C(q, q̇) q̇_r along the arcs
        rs = r + a * s + 0.5 * ad * s ** 2
        as_ = a + ad * s + 0.5 * add * s ** 2
        tau_d = sym.inverse_dynamics(qs, SX.zeros(n), as_) + sym.coriolis_product(qs, vs, rs) + impedance
    else:
        tau_d = sym.gravity(qs) + impedance
    t1 = ca.jacobian(tau_d, s)
    t2 = ca.jacobian(t1, s)
    functions["torque"] = fn("stage_torque", [q, v, qdd, qddd, X, r, a, ad, add, shift, Kd, Dd],
                             [ca.substitute(t, s, 0) for t in (tau_d, t1, t2)])
    return functions


class TorqueJetFunction:
    """The exact jets of one model, a force kind and tracking or set-point targets (module docstring).

    Solve-free CasADi SX functions (common subexpressions eliminated), called between the
    backend's own forward dynamics and a few numeric solves:

    - ``q̈`` from the backend (ABA); the wall's ``F_ext, τ_ext`` by ``stage_force(q, v, wall)`` and its
      ``τ̇_ext`` by ``stage_force_rate(q, v, q̈, wall)``; a force of time: ``τ_ext = JᵀF``,
      ``τ̇_ext = J̇ᵀF + JᵀḞ``;
    - ``q⃛`` from the backend's exact ABA derivatives when it has them (Pinocchio, the single joint),
      else ``q⃛ = M⁻¹(τ̇ + τ̇_ext − d/dt[M w + h]|_{w = q̈})`` with ``stage_rate(q, v, q̈)``;
    - tracking: ``stage_track(q, v, q̈, q⃛, w) ↦ (J̇w, J̈w, J⃛w)`` along the cubic arc of q; the
      reference velocity ``r = q̇_r = J⁻¹ẋ_d`` and its derivatives ``a = ṙ = q̈_r``, ``ȧ``, ``ä`` from
      ``J r⁽ᵏ⁾ = x_d⁽ᵏ⁺¹⁾ − Σ_{i<k} C(k, i) J⁽ᵏ⁻ⁱ⁾ r⁽ⁱ⁾`` (Leibniz), each a solve with J;
    - ``stage_torque(q, v, q̈, q⃛, X, r, a, ȧ, ä, shift, K_d, D_d) ↦ (τ_d, τ̇_d, τ̈_d)``: (21) as
      ``g + M a + C(q, q̇) r − Jᵀ(D_d ė + K_d e)`` on the second-order arcs, differentiated twice in s.
    """

    def __init__(self, sym: SymbolicModel, force_kind: str, tracking: bool, compile_code: bool = True,
                 model_rate: bool = False):
        """``model_rate``: the backend has exact ABA derivatives (q⃛), so ``stage_rate`` is not built."""
        n, m = sym.n, sym.m
        self.n, self.m, self.force_kind, self.tracking = n, m, force_kind, tracking
        definition = f"torque-jet|{sym.key}|{force_kind}|{tracking}|{model_rate}"
        self._calls, _, self.backend = compiled_functions(
            definition, lambda: _jet_stages(sym, force_kind, tracking, model_rate), compile_code)

    def __call__(self, robot, q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd):
        """:data:`JET_OUTPUTS` at one state (numpy arrays); ``robot`` gives q̈, q⃛ (when it can) and the
        wrapping of the task error; ``X`` is (5, m): x_d and its first four derivatives."""
        n, m = self.n, self.m
        calls = self._calls
        zeros_n = np.zeros(n)
        x, J, JdotF = calls["task"](q, v, F)
        J = J.reshape(m, n, order="F")
        shift = robot.task_error(x, X[0]) - (x - X[0])
        if self.force_kind == "wall":
            F_ext, tau_ext = calls["force"](q, v, wall)
        elif self.force_kind == "time":
            F_ext, tau_ext = np.asarray(F, dtype=float), J.T @ F
        else:
            F_ext, tau_ext = np.zeros(m), zeros_n
        qdd = robot.forward_dynamics(q, v, tau + tau_ext)
        if self.force_kind == "wall":
            ext_rate = calls["force_rate"](q, v, qdd, wall)[0]
        elif self.force_kind == "time":
            ext_rate = JdotF + J.T @ F_dot
        else:
            ext_rate = zeros_n
        qddd = robot.forward_dynamics_rate(q, v, tau + tau_ext, qdd, tau_dot + ext_rate)
        if qddd is None:
            inertial_rate, M = calls["rate"](q, v, qdd)
            qddd = np.linalg.solve(M.reshape(n, n, order="F"), tau_dot + ext_rate - inertial_rate)
        r = a = ad = add = zeros_n
        if self.tracking:
            solve = _factor(J)
            track = calls["track"]
            r = solve(X[1])
            d_r = track(q, v, qdd, qddd, r)                              # J⁽ᵏ⁾ r, k = 1..3
            a = solve(X[2] - d_r[0])
            d_a = track(q, v, qdd, qddd, a)
            ad = solve(X[3] - 2 * d_a[0] - d_r[1])
            d_ad = track(q, v, qdd, qddd, ad)
            add = solve(X[4] - 3 * d_ad[0] - 3 * d_a[1] - d_r[2])
        tau_d, d1, d2 = calls["torque"](q, v, qdd, qddd, X.reshape(-1), r, a, ad, add, shift, Kd, Dd)
        return [tau_d, d1, d2, qdd, qddd, tau_ext, F_ext]

    def torque_rates(self, robot, qs, vs, taus, Xs, Fs, wall, Kd, Dd) -> np.ndarray:
        """``τ̇_d`` of (21) at many states (``(P, n)``; ``Xs`` (P, 5, m), ``Fs`` (P, m) a force of time's values):
        the jet's second output without what only ``τ̈_d`` needs. ``τ̇_d`` is the first derivative along the arcs,
        so ``q⃛`` and ``ä`` enter with weight zero (the torque stage's ``τ̇_d`` does not depend on them, a test
        pins it) and the Jacobian solves run for all states at once. Raises ``LinAlgError`` when a Jacobian is
        singular."""
        n, m = self.n, self.m
        calls = self._calls
        P = qs.shape[0]
        zeros_n = np.zeros(n)
        x, J = np.empty((P, m)), np.empty((P, m, n))
        tau_ext, qdd = np.zeros((P, n)), np.empty((P, n))
        for k in range(P):
            xk, Jk, _ = calls["task"](qs[k], vs[k], Fs[k])
            x[k], J[k] = xk, Jk.reshape(m, n, order="F")
            if self.force_kind == "wall":
                tau_ext[k] = calls["force"](qs[k], vs[k], wall)[1]
            elif self.force_kind == "time":
                tau_ext[k] = J[k].T @ Fs[k]
            qdd[k] = robot.forward_dynamics(qs[k], vs[k], taus[k] + tau_ext[k])
        shift = robot.task_error(x, Xs[:, 0]) - (x - Xs[:, 0])
        r = a = ad = np.zeros((P, n))
        if self.tracking:
            track = calls["track"]

            def solve(b):
                return np.linalg.solve(J, b[..., None])[..., 0]

            def rates(w):
                return np.array([track(qs[k], vs[k], qdd[k], zeros_n, w[k])[:2] for k in range(P)])

            r = solve(Xs[:, 1])
            d_r = rates(r)
            a = solve(Xs[:, 2] - d_r[:, 0])
            ad = solve(Xs[:, 3] - 2 * rates(a)[:, 0] - d_r[:, 1])
        torque = calls["torque"]
        return np.array([torque(qs[k], vs[k], qdd[k], zeros_n, Xs[k].reshape(-1), r[k], a[k], ad[k], zeros_n,
                                shift[k], Kd, Dd)[1] for k in range(P)])


def _desired_torque_only(fn, robot, q, v, X, Kd, Dd):
    """τ_d of (21) alone at one state (the s = 0 output of the torque stage; no q̈, q⃛ needed)."""
    n, m = fn.n, fn.m
    calls = fn._calls
    zeros_n = np.zeros(n)
    x, J, _ = calls["task"](q, v, np.zeros(m))
    shift = robot.task_error(x, X[0]) - (x - X[0])
    r = a = zeros_n
    if fn.tracking:
        solve = _factor(J.reshape(m, n, order="F"))
        r = solve(X[1])
        a = solve(X[2] - calls["track"](q, v, zeros_n, zeros_n, r)[0])    # J̇ r needs q̇ only
    return calls["torque"](q, v, zeros_n, zeros_n, X.reshape(-1), r, a, zeros_n, zeros_n, shift, Kd, Dd)[0]


def _factor(A: np.ndarray):
    """Solves with A, LU-factorized once (LAPACK getrf/getrs directly: microseconds for small A)."""
    from scipy.linalg.lapack import dgetrf, dgetrs

    lu, piv, info = dgetrf(A)
    if info > 0:
        raise np.linalg.LinAlgError("singular matrix in a jet solve (the task Jacobian)")
    return lambda b: dgetrs(lu, piv, b)[0]


_JETS: dict = {}
_MODEL_RATE: dict = {}


def torque_jet_function(robot, force_kind: str, tracking: bool) -> TorqueJetFunction:
    """The (cached) :class:`TorqueJetFunction` of a robot model."""
    sym = symbolic_model(robot)
    model_rate = _MODEL_RATE.get(sym.key)
    if model_rate is None:       # does the backend give q⃛ itself (once per model: a probe at rest)
        zero = np.zeros(robot.n)
        model_rate = _MODEL_RATE[sym.key] = robot.forward_dynamics_rate(zero, zero, zero, zero, zero) is not None
    key = (sym.key, force_kind, bool(tracking), model_rate, compiler() is not None)
    fn = _JETS.get(key)
    if fn is None:
        fn = _JETS[key] = TorqueJetFunction(sym, force_kind, bool(tracking), model_rate=model_rate)
    return fn


class BatchKinematics:
    """``x(q), J(q), M(q)`` at many configurations: the model's expressions as one compiled function mapped over
    blocks of ``block`` configurations (CasADi ``map``, serial), for the certificate's per-sample pass. About
    0.3 µs per configuration for the UR5, a tenth of Pinocchio's J and M called from Python."""

    def __init__(self, sym: SymbolicModel, call, block: int):
        self.n, self.m, self.block, self._call = sym.n, sym.m, block, call

    def __call__(self, qs: np.ndarray):
        """``(x, J, M)``: arrays (N, m), (N, m, n), (N, n, n) for the configurations ``qs`` (N, n)."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        N, n, m, B = qs.shape[0], self.n, self.m, self.block
        xs, Js, Ms = np.empty((N, m)), np.empty((N, m, n)), np.empty((N, n, n))
        padded = np.zeros((B, n))
        for start in range(0, N, B):
            k = min(B, N - start)
            padded[:k] = qs[start:start + k]
            x, J, M = self._call(padded.ravel())             # column-major (m, B), (m, nB), (n, nB)
            xs[start:start + k] = x.reshape(B, m)[:k]
            Js[start:start + k] = J.reshape(B, n, m)[:k].transpose(0, 2, 1)
            Ms[start:start + k] = M.reshape(B, n, n)[:k].transpose(0, 2, 1)
        return xs, Js, Ms


_BATCH: dict = {}


def batch_kinematics(robot, block: int = 256) -> BatchKinematics | None:
    """The (cached) compiled :class:`BatchKinematics` of a robot, or None without CasADi, a compiler or expressions
    for its backend (then the backend itself evaluates)."""
    if not casadi_available() or compiler() is None:
        return None
    try:
        sym = symbolic_model(robot)
    except NotImplementedError:
        return None
    key = (sym.key, block)
    hit = _BATCH.get(key)
    if hit is None:
        def build():
            import casadi as ca

            q = ca.SX.sym("q", sym.n)
            f = ca.Function("sample_terms", [q], [ca.densify(sym.task_map(q)), ca.densify(sym.task_jacobian(q)),
                                                  sym.mass(q)])
            return {"batch": f.map(block, "serial")}

        calls, _, backend = compiled_functions(f"sample-terms|{sym.key}|{block}", build)
        hit = _BATCH[key] = BatchKinematics(sym, calls["batch"], block) if backend == "casadi-compiled" else False
    return hit or None


def exact_desired_torque(robot, gains, trajectory, force, t: float, q, v):
    """τ_d of (21) at one state from the compiled expressions (the simulator's divergence event), or None
    when :func:`jet_support` refuses."""
    if jet_support(robot, gains, force) is not None:
        return None
    fn = torque_jet_function(robot, _force_kind(force), not bool(getattr(trajectory, "constant", False)))
    return _desired_torque_only(fn, robot, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                                np.asarray(trajectory.jet(t), dtype=float), gains.Kd, gains.damping(q))


def exact_torque_rates(robot, gains, trajectory, force, times, qs, vs, taus, Xs):
    """``τ̇_d`` of (21) at many states ``(P, n)`` at once (:meth:`TorqueJetFunction.torque_rates`; ``Xs`` (P, 5, m)
    the trajectory's jets at ``times``), or None when :func:`jet_support` refuses. Raises ``LinAlgError`` at a
    singular Jacobian."""
    if jet_support(robot, gains, force) is not None:
        return None
    kind = _force_kind(force)
    fn = torque_jet_function(robot, kind, not bool(getattr(trajectory, "constant", False)))
    m = fn.m
    Fs = np.zeros((len(times), m))
    wall = np.zeros(m + 4)
    if kind == "time":
        Fs = np.array([np.asarray(force.force(float(t), None, None), dtype=float) for t in times]).reshape(-1, m)
    elif kind == "wall":
        wall = force.expression_parameters()
    qs, vs = np.asarray(qs, dtype=float), np.asarray(vs, dtype=float)
    return fn.torque_rates(robot, qs, vs, np.asarray(taus, dtype=float), np.asarray(Xs, dtype=float), Fs, wall,
                           gains.Kd, gains.damping(qs[0]))


def exact_torque_jet(robot, gains, trajectory, force, t: float, q, v, tau, tau_dot):
    """The exact :class:`~flexcert.sim.TorqueJet` at one state, or None when not supported
    (:func:`jet_support`)."""
    if jet_support(robot, gains, force) is not None:
        return None
    kind = _force_kind(force)
    fn = torque_jet_function(robot, kind, not bool(getattr(trajectory, "constant", False)))
    m = fn.m
    F = Fdot = np.zeros(m)
    wall = np.zeros(m + 4)
    if kind == "time":
        F = np.asarray(force.force(t, None, None), dtype=float)
        Fdot = np.asarray(force.derivative(t), dtype=float) if hasattr(force, "derivative") else np.zeros(m)
    elif kind == "wall":
        wall = force.expression_parameters()
    out = fn(robot, np.asarray(q, dtype=float), np.asarray(v, dtype=float), np.asarray(tau, dtype=float),
             np.asarray(tau_dot, dtype=float), np.asarray(trajectory.jet(t), dtype=float), F, Fdot, wall, gains.Kd,
             gains.damping(q))
    return TorqueJet(*out, 0.0, fn.backend)
