r"""The plant between control samples in generated code (DESIGN §7, sampled-data control).

Between two samples the motors apply the held command τ_m; the plant (1)–(3), with its actuation
``B θ̈ + τ = sat(τ_m) − d_v θ̇ − τ_c tanh(θ̇/ε)`` and the external force, is integrated by the method of the
reference path — scipy's DOP853 (Dormand–Prince 8(5,3)), its coefficients, its error norm, its step-size
control and its initial step, restarted at every sample as ``solve_ivp`` is — with each step one call of a
generated C function: the twelve stages, the solution, the derivative at its end and the error norm.
The law stays in Python (:meth:`~flexcert.sim.controllers.Decoupling.output` at each sample).

The difference from the reference: the reference steps freely and reads the output samples from DOP853's dense
output, this path ends a step on each output sample. Both keep the same local error per step (``rtol`` and
``atol``), so the trajectories agree to what those tolerances give (tests compare them).

Supported: every plant with expressions (:func:`flexcert.sim.autodiff.symbolic_model`), motor actuation
(:class:`~flexcert.sim.plant.MotorActuation`), and the forces with an expression (none, forces of time — given
at each stage's time — and the passive wall); :func:`sampled_plant_support` says why not otherwise, and the
reference path runs.
"""

from __future__ import annotations

import math

import numpy as np

from .autodiff import _force_kind, symbolic_model
from .closed_loop import _actuation_inputs, _factor, _wall_inputs
from .codegen import compiled_functions, compiler
from .plant import MotorActuation
from .scenarios import PassiveWall

__all__ = ["sampled_plant_support", "PlantStepFunction", "plant_step_function"]

_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0         # scipy.integrate._ivp.rk
_TOO_SMALL_STEP = "the step size fell below scipy's smallest (TOO_SMALL_STEP)"
_ERROR_EXPONENT = -1.0 / 8.0                                  # DOP853: error estimator of order 7


def _coefficients():
    from scipy.integrate._ivp import dop853_coefficients as c

    n = c.N_STAGES
    return c.A[:n, :n], c.B, c.C[:n], c.E3, c.E5


def sampled_plant_support(plant, scenario) -> str | None:
    """None when :func:`plant_step_function` handles this plant and scenario, else the reason."""
    if compiler() is None:
        return "no C compiler (or FLEXCERT_COMPILE=0)"
    if _force_kind(scenario.force) is None:
        return f"the external force {type(scenario.force).__name__} has no expression"
    if plant.actuation is not None and type(plant.actuation) is not MotorActuation:
        return f"the actuation {type(plant.actuation).__name__} has no expression"
    try:
        _coefficients()
        symbolic_model(plant)
    except (ImportError, AttributeError) as exc:
        return f"scipy's DOP853 coefficients are not available ({exc})"
    except NotImplementedError as exc:
        return f"the plant: {exc}"
    return None


def _step_expressions(sym, force_kind: str, actuated: bool) -> dict:
    """``rhs(y, w, τ_m, excess, K, B, actuation, wall)`` and ``step(y, f, h, τ_m, excess, W, K, B, actuation, wall,
    tol)`` ↦ ``(y_new, f_new, error norm)``: one DOP853 step, ``W`` the stage inputs (F and ẋ_d at the times
    ``t + c_s h``, s = 1..11, and ``t + h``)."""
    import casadi as ca

    SX = ca.SX
    n, m = sym.n, sym.m
    size = 5 * n + 1
    A, B, C, E3, E5 = _coefficients()
    y, f0, h = SX.sym("y", size), SX.sym("f", size), SX.sym("h")
    tau_m, excess = SX.sym("tau_m", n), SX.sym("excess", n)
    W = SX.sym("W", 2 * m, 12)
    K, Bm, act, wall, tol = SX.sym("K", n), SX.sym("B", n), SX.sym("actuation", 3 * n + 1), SX.sym("wall", m + 4), \
        SX.sym("tol", 2)
    zero_n = SX.zeros(n)

    def rhs(yy, w):
        q, v, th, thd = yy[:n], yy[n:2 * n], yy[2 * n:3 * n], yy[3 * n:4 * n]
        tau = K * (th - q)
        J = sym.task_jacobian(q)
        if force_kind == "wall":
            F_ext = PassiveWall.force_expression(ca, sym.task_map(q), ca.mtimes(J, v), wall)
        elif force_kind == "time":
            F_ext = w[:m]
        else:
            F_ext = SX.zeros(m)
        tau_ext = ca.mtimes(J.T, F_ext)
        qdd = _factor(ca, sym.mass(q), "cholesky")(tau + tau_ext - sym.inverse_dynamics(q, v, zero_n))
        applied = tau_m
        if actuated:
            limit, viscous, coulomb, eps = act[:n], act[n:2 * n], act[2 * n:3 * n], act[3 * n]
            applied = ca.fmin(ca.fmax(tau_m, -limit), limit) - viscous * thd - coulomb * ca.tanh(thd / eps)
        power = ca.dot(v, tau_ext) - ca.dot(w[m:], F_ext) if force_kind != "none" else SX(0)
        return ca.vertcat(v, qdd, thd, (applied - tau) / Bm, power, excess)

    w_in = SX.sym("w", 2 * m)
    rhs_fn = ca.Function("plant_rhs", [y, w_in, tau_m, excess, K, Bm, act, wall],
                         [ca.cse(ca.densify(rhs(y, w_in)))])
    stages = [f0]
    for s in range(1, len(C)):
        dy = sum((float(A[s, j]) * stages[j] for j in range(s) if A[s, j] != 0), SX.zeros(size))
        stages.append(rhs(y + h * dy, W[:, s - 1]))
    y_new = y + h * sum((float(B[i]) * stages[i] for i in range(len(B)) if B[i] != 0), SX.zeros(size))
    f_new = rhs(y_new, W[:, 11])
    stages.append(f_new)
    rtol, atol = tol[0], tol[1]
    scale = atol + ca.fmax(ca.fabs(y), ca.fabs(y_new)) * rtol
    err5 = sum((float(E5[i]) * stages[i] for i in range(len(E5)) if E5[i] != 0), SX.zeros(size)) / scale
    err3 = sum((float(E3[i]) * stages[i] for i in range(len(E3)) if E3[i] != 0), SX.zeros(size)) / scale
    e5, e3 = ca.sumsqr(err5), ca.sumsqr(err3)
    norm = ca.if_else(e5 + e3 == 0, 0, ca.fabs(h) * e5 / ca.sqrt((e5 + 0.01 * e3) * size))
    step_fn = ca.Function("plant_step", [y, f0, h, tau_m, excess, W, K, Bm, act, wall, tol],
                          ca.cse([ca.densify(y_new), ca.densify(f_new), norm]))     # one graph: shared stages
    # the start of a period without inputs of time: f(t0, y) and scipy's select_initial_step (order 7)
    interval, w0 = SX.sym("interval"), SX.zeros(2 * m)
    f_start = rhs(y, w0)
    start_scale = atol + ca.fabs(y) * rtol
    rms = lambda x: ca.sqrt(ca.sumsqr(x) / size)                     # noqa: E731
    d0, d1 = rms(y / start_scale), rms(f_start / start_scale)
    h0 = ca.fmin(ca.if_else(ca.logic_or(d0 < 1e-5, d1 < 1e-5), 1e-6, 0.01 * d0 / d1), interval)
    d2 = rms((rhs(y + h0 * f_start, w0) - f_start) / start_scale) / h0
    h1 = ca.if_else(ca.logic_and(d1 <= 1e-15, d2 <= 1e-15), ca.fmax(1e-6, h0 * 1e-3),
                    (0.01 / ca.fmax(d1, d2)) ** (1.0 / 8.0))
    start_fn = ca.Function("plant_start", [y, tau_m, excess, K, Bm, act, wall, tol, interval],
                           ca.cse([ca.densify(f_start), ca.fmin(ca.fmin(100 * h0, h1), interval)]))
    return {"rhs": rhs_fn, "step": step_fn, "start": start_fn}


#: One control period's steps in C, for a plant without inputs of time (no force): the loop of
#: :meth:`PlantStepFunction.bind` line for line (scipy's step-size control, its min/max argument order so that a NaN
#: norm is rejected as there), appended to the compiled step. Returns 0, 1 (a step below scipy's smallest) or 2.
_PERIOD_C = r"""
#include <math.h>
#include <string.h>

int plant_period(double t, const double* ends, int n_ends, double* y, double* f, double h_abs,
                 const casadi_real** constants, double* outputs, casadi_int* iw, casadi_real* w, int size,
                 long long* nfev) {
  double y_new[size], f_new[size], err, h;
  const casadi_real* arg[11];
  casadi_real* res[3];
  int i, k, rejected;
  arg[0] = y; arg[1] = f; arg[2] = &h;
  for (i = 0; i < 8; i++) arg[3 + i] = constants[i];
  res[0] = y_new; res[1] = f_new; res[2] = &err;
  for (k = 0; k < n_ends; k++) {
    double end = ends[k];
    while (t < end) {
      double min_step = 10 * fabs(nextafter(t, INFINITY) - t), t_new, trial;
      if (min_step > h_abs) h_abs = min_step;                           /* max(h_abs, min_step) */
      rejected = 0;
      for (;;) {
        if (h_abs < min_step) return 1;
        trial = t + h_abs;
        t_new = end < trial ? end : trial;                              /* min(t + h_abs, end) */
        h = t_new - t;
        if (plant_step(arg, res, iw, w, 0)) return 2;
        *nfev += 12;
        if (err < 1) {
          double factor = 10.0, x;
          if (err != 0) { x = 0.9 * pow(err, -0.125); factor = x < 10.0 ? x : 10.0; }
          if (rejected && factor > 1.0) factor = 1.0;                   /* min(1, factor) */
          h_abs = fabs(h) * factor;
          break;
        }
        trial = 0.9 * pow(err, -0.125);
        h_abs = fabs(h) * (trial > 0.2 ? trial : 0.2);                  /* max(0.2, ...): 0.2 for a NaN */
        rejected = 1;
      }
      t = t_new;
      memcpy(y, y_new, size * sizeof(double));
      memcpy(f, f_new, size * sizeof(double));
    }
    if (k < n_ends - 1) memcpy(outputs + (long)k * size, y, size * sizeof(double));
  }
  return 0;
}
"""


class PlantStepFunction:
    """The compiled DOP853 step of one plant and force kind (module docstring); :meth:`bind` gives the
    integrator of one control period."""

    def __init__(self, plant, force_kind: str):
        sym = symbolic_model(plant)
        actuated = plant.actuation is not None
        self.n, self.m, self.force_kind = plant.n, plant.task_dim, force_kind
        definition = f"plant-step|dop853|{sym.key}|{force_kind}|{actuated}"
        self._calls, self.sizes, self.backend = compiled_functions(
            definition, lambda: _step_expressions(sym, force_kind, actuated),
            appended={"step": _PERIOD_C} if force_kind == "none" else None)

    def bind(self, plant, scenario, rtol: float, atol: float):
        """``period(t0, t1, y, τ_m, excess, outputs) ↦ (y at t1, [y at each output time], nfev, message)``: the
        plant from t0 to t1 under the held ``τ_m`` (``message`` None, or why the integrator stopped: a step below
        scipy's smallest; then no outputs and y where it stopped). The model's numbers are read once, here."""
        n, m = self.n, self.m
        force, traj = scenario.force, scenario.trajectory
        wall, act = _wall_inputs(force, self.force_kind, m), _actuation_inputs(plant, n)
        timed = self.force_kind != "none"
        common = {4: plant.K, 5: plant.B, 6: act, 7: wall}
        rhs_call = self._calls["rhs"].bound(common if timed else {**common, 1: np.zeros(2 * m)})
        step_constants = {6: plant.K, 7: plant.B, 8: act, 9: wall, 10: np.array([rtol, atol])}
        if not timed:
            step_constants[5] = np.zeros((2 * m, 12))
        step_call = self._calls["step"].bound(step_constants)
        start_call = self._calls["start"].bound({3: plant.K, 4: plant.B, 5: act, 6: wall, 7: np.array([rtol, atol])})
        _, _, C, _, _ = _coefficients()
        stage_times = np.append(C[1:], 1.0)
        present = self.force_kind == "time"

        def inputs(t):
            F = np.asarray(force.force(t, None, None), dtype=float) if present else np.zeros(m)
            return np.concatenate([F, traj.jet(t)[1]])

        def rhs(t, y, tau_m, excess):
            return rhs_call(y, inputs(t), tau_m, excess)[0] if timed else rhs_call(y, tau_m, excess)[0]

        def step(t, y, f, h, tau_m, excess):
            if timed:
                W = np.column_stack([inputs(t + c * h) for c in stage_times])
                return step_call(y, f, np.array([h]), tau_m, excess, W.ravel(order="F"))
            return step_call(y, f, np.array([h]), tau_m, excess)

        driver = None if timed else _period_driver(self._calls["step"], step_constants, n)

        def period(t0, t1, y, tau_m, excess, outputs):
            if timed or t1 == t0:
                f = rhs(t0, y, tau_m, excess)
                h_abs, used = _initial_step(lambda t, yy: rhs(t, yy, tau_m, excess), t0, y, t1, f, rtol, atol)
            else:
                f, h_abs = start_call(y, tau_m, excess, np.array([t1 - t0]))
                h_abs, used = float(h_abs[0]), 1
            nfev = 1 + used
            if driver is not None and t1 > t0:
                return driver(t0, t1, y, f, h_abs, tau_m, excess, outputs, nfev)
            t, ends, out = t0, list(outputs) + [t1], []
            for end in ends:
                while t < end:
                    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
                    h_abs = max(h_abs, min_step)
                    rejected = False
                    while True:
                        if h_abs < min_step:      # a failed period gives no outputs (the caller stops)
                            return y, [], nfev, _TOO_SMALL_STEP
                        t_new = min(t + h_abs, end)
                        h = t_new - t
                        y_new, f_new, err = step(t, y, f, h, tau_m, excess)
                        nfev += 12
                        err = float(err[0])
                        if err < 1:              # a NaN or inf norm (an overflow) is a rejected step, as in scipy
                            factor = _MAX_FACTOR if err == 0 else min(_MAX_FACTOR, _SAFETY * err ** _ERROR_EXPONENT)
                            h_abs = abs(h) * (min(1.0, factor) if rejected else factor)
                            break
                        h_abs = abs(h) * max(_MIN_FACTOR, _SAFETY * err ** _ERROR_EXPONENT)
                        rejected = True
                    t, y, f = t_new, y_new, f_new
                out.append(y)
            return y, out[:-1], nfev, None

        return period


def _period_driver(step, constants: dict, n: int):
    """``period(t0, t1, y, f, h_abs, τ_m, excess, outputs, nfev)`` by :data:`_PERIOD_C` in the step's library (one C
    call a period; ``f``, ``h_abs`` and ``nfev`` from the period's start), or None when the step is not compiled
    with it."""
    import ctypes

    lib = getattr(step, "library", None)
    if lib is None or not hasattr(lib, "plant_period"):
        return None
    size = 5 * n + 1
    c_int, ptr = ctypes.c_longlong, ctypes.POINTER(ctypes.c_double)
    sizes = [c_int() for _ in range(4)]
    lib.plant_step_work.argtypes = [ctypes.POINTER(c_int)] * 4
    lib.plant_step_work(*[ctypes.byref(x) for x in sizes])
    if sizes[0].value > 11 or sizes[1].value > 3:          # the C driver's arg[11] and res[3]
        return None
    iw, w = np.zeros(max(int(sizes[2].value), 1), dtype=np.int64), np.zeros(max(int(sizes[3].value), 1))
    tau_m, excess = np.zeros(n), np.zeros(n)
    fixed = [np.array(constants[i], dtype=float).ravel(order="F").copy() for i in range(5, 11)]   # read once, as bound
    inputs = [tau_m, excess] + fixed                        # the step's inputs 3..10
    table = (ptr * 8)(*[a.ctypes.data_as(ptr) for a in inputs])
    run = lib.plant_period
    run.restype = ctypes.c_int
    run.argtypes = [ctypes.c_double, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
                    ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                    ctypes.c_int, ctypes.c_void_p]
    nfev = ctypes.c_longlong()
    fixed_ptrs = (ctypes.addressof(table), iw.ctypes.data, w.ctypes.data)

    def period(t0, t1, y, f, h_abs, tau, exc, outputs, start_nfev, _keep=(inputs, table, iw, w)):
        tau_m[:], excess[:] = tau, exc
        ends = np.append(np.asarray(outputs, dtype=float), t1)
        state, rate = np.array(y, dtype=float), np.array(f, dtype=float)
        out = np.empty((len(ends) - 1, size))
        nfev.value = start_nfev
        status = run(t0, ends.ctypes.data, len(ends), state.ctypes.data, rate.ctypes.data, h_abs, fixed_ptrs[0],
                     out.ctypes.data, fixed_ptrs[1], fixed_ptrs[2], size, ctypes.byref(nfev))
        if status == 1:
            return state, [], int(nfev.value), _TOO_SMALL_STEP
        if status != 0:
            raise RuntimeError("the compiled plant step failed")
        return state, list(out), int(nfev.value), None

    return period


def _initial_step(fun, t0, y0, t_bound, f0, rtol, atol) -> tuple[float, int]:
    """scipy's ``select_initial_step`` for an error estimator of order 7, and its one evaluation of ``fun``."""
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0, 0
    scale = atol + np.abs(y0) * rtol
    rms = lambda x: math.sqrt(float(np.dot(x, x)) / x.size)          # noqa: E731
    d0, d1 = rms(y0 / scale), rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = fun(t0 + h0, y0 + h0 * f0)
    d2 = rms((f1 - f0) / scale) / h0
    h1 = max(1e-6, h0 * 1e-3) if d1 <= 1e-15 and d2 <= 1e-15 else (0.01 / max(d1, d2)) ** (1 / 8)
    return min(100 * h0, h1, interval), 1


_STEPS: dict = {}


def plant_step_function(plant, scenario) -> PlantStepFunction | None:
    """The (cached) :class:`PlantStepFunction` for a plant and a scenario's force, or None when
    :func:`sampled_plant_support` refuses."""
    if sampled_plant_support(plant, scenario) is not None:
        return None
    kind = _force_kind(scenario.force)
    key = (symbolic_model(plant).key, kind, plant.actuation is not None, compiler() is not None)
    fn = _STEPS.get(key)
    if fn is None:
        fn = _STEPS[key] = PlantStepFunction(plant, kind)
    return fn
