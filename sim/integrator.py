r"""The compiled closed loop integrated in C: SUNDIALS' CVODES through CasADi (DESIGN §11).

The loop of a flexible-joint arm under impedance control is stiff: the impedance damping acting on a light wrist
link gives real eigenvalues of −D/M, about −10⁴ s⁻¹ on the UR5 example. An explicit method is held to steps of
that size (DOP853: 28 000 right-hand sides a simulated second at ``rtol = 1e-10``, whatever the tolerance); an
implicit one is not. :func:`grid_integration` runs CVODES' variable-order BDF (orders 1–5, Newton iterations with a
dense Newton matrix from forward differences of the compiled function) from the first output time to the last and
returns the state at each output time, with no Python between: on the UR5 example about a fifth of LSODA's time
through ``solve_ivp``.

It has no events. :func:`flexcert.sim.simulate` gives it a loop that freezes, and sets a latch state, once the state
leaves the divergence bounds (:meth:`flexcert.sim.closed_loop.ClosedLoopFunction.grid_odes`), checks the latch and
the bounds at the output samples afterwards and, where one is crossed or CVODES fails, integrates again by
``solve_ivp`` with its terminal event (the reference path), so a divergence is located and reported as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["GridSolution", "grid_integration"]

#: CVODES' limit of internal steps between two output times (its default, 500, is too few for a stiff transient
#: at tight tolerances): at least this, and more for long intervals (:data:`MAX_STEPS_PER_SECOND` of the longest)
#: or a ``max_step`` that needs more
MAX_STEPS_BETWEEN_OUTPUTS = 20_000
MAX_STEPS_PER_SECOND = 100_000


@dataclass
class GridSolution:
    """What :func:`grid_integration` returns.

    Attributes
    ----------
    t : ndarray (N,)
        The output times.
    y : ndarray (N, size)
        The state at each output time (the initial state first); NaN rows when ``success`` is False.
    success : bool
    message : str
        Why CVODES stopped, when it failed.
    nfev : int
        Right-hand sides: CVODES' own and those of the forward differences of its Newton matrices.
    stats : dict
        CVODES' counters (steps, error-test failures, Newton matrices, the order used last).
    """

    t: np.ndarray
    y: np.ndarray
    success: bool
    message: str
    nfev: int
    stats: dict = field(default_factory=dict)


def grid_integration(ode, y0: np.ndarray, times: np.ndarray, *, rtol: float, atol: float,
                     max_step: float = np.inf) -> GridSolution:
    """Integrate ``ẏ = ode(t, y)`` from ``times[0]`` with CVODES' BDF and return ``y`` at each of ``times``.

    Parameters
    ----------
    ode : casadi.Function
        ``(t, y) ↦ ẏ``, callable on CasADi's MX symbols (a compiled function through ``external``, composed with
        expressions of t).
    y0 : ndarray
        The state at ``times[0]``.
    times : ndarray
        Increasing output times, at least two.
    rtol, atol : float
        CVODES' relative and absolute tolerances (scalar, on its weighted RMS norm of the local error, as
        ``solve_ivp``'s).
    max_step : float
        The largest internal step (unbounded by default).

    Returns
    -------
    GridSolution
    """
    import casadi as ca

    times = np.asarray(times, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    if times.ndim != 1 or times.size < 2 or not np.all(np.diff(times) > 0):
        raise ValueError("times: expected at least two increasing output times")
    t, y = ca.MX.sym("t"), ca.MX.sym("y", y0.size)
    longest = float(np.max(np.diff(times)))
    steps = max(MAX_STEPS_BETWEEN_OUTPUTS, MAX_STEPS_PER_SECOND * longest,
                2.0 * longest / max_step if np.isfinite(max_step) and max_step > 0 else 0.0)
    options = {"abstol": float(atol), "reltol": float(rtol), "linear_multistep_method": "bdf",
               "max_num_steps": int(min(steps, 2 ** 31 - 1)), "disable_internal_warnings": True}
    if np.isfinite(max_step):
        options["max_step_size"] = float(max_step)
    solver = ca.integrator("closed_loop_cvodes", "cvodes", {"x": y, "t": t, "ode": ode(t, y)}, float(times[0]),
                           times[1:].tolist(), options)
    rows = np.full((times.size, y0.size), np.nan)
    rows[0] = y0
    try:
        out = solver(x0=ca.DM(y0))
    except RuntimeError as exc:
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        return GridSolution(times, rows, False, f"CVODES failed: {message}", 0, _counters(solver, y0.size))
    rows[1:] = np.asarray(out["xf"].full(), dtype=float).T
    stats = _counters(solver, y0.size)
    return GridSolution(times, rows, True, "", stats["nfev"], stats)


def _counters(solver, size: int) -> dict:
    raw = solver.stats()
    keys = ("nsteps", "nfevals", "netfails", "nlinsetups", "n_call_jacF", "nniters", "qlast")
    stats = {k: int(raw[k]) for k in keys if k in raw and np.isfinite(raw[k])}
    stats["nfev"] = stats.get("nfevals", 0) + stats.get("n_call_jacF", 0) * (size + 1)
    return stats
