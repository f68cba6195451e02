"""Reference simulator of the flexible-joint robot (1)-(3) under either torque controller.

The plant is integrated in ``(q, q̇, θ, θ̇)``; the controller sees ``(q, q̇, τ, τ̇)``
with ``τ = K(θ − q)``, ``τ̇ = K(θ̇ − q̇)``, and the external torque ``τ_ext`` and
its rate (measured, as the paper assumes). A divergence never raises: the
integration stops at a bound and the result says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import autodiff, closed_loop, integrator, sampled_plant
from .control import (desired_torque, desired_torque_batch, desired_torque_jet, desired_torque_jet_error,
                      external_torque, jet_method)
from .controllers import Controller, Measurement
from .errors import InputError, counted, require_type
from .gains import GainSet
from .robots import RobotModel
from .task import solve_jacobian, task_difference, unwrap_angles, wrapped_angles
from .scenarios import Scenario, own_twin

__all__ = ["SimResult", "SIGNAL_UNITS", "simulate", "simulate_ideal", "initial_state"]

#: the time series of a SimResult and their units ("task" is m or rad per task coordinate)
SIGNAL_UNITS = {"t": "s", "q": "rad", "q_dot": "rad/s", "theta": "rad", "theta_dot": "rad/s", "tau": "N m",
                "tau_d": "N m", "tau_d_dot": "N m/s", "z": "N m", "z_dot": "N m/s", "x": "task", "x_d": "task",
                "e": "task", "e_dot": "task/s", "tau_ext": "N m", "F_ext": "N or N m", "power": "W",
                "supplied_energy": "J", "kinetic_energy": "J", "potential_energy": "J", "environment_energy": "J",
                "x_ideal": "task"}
_SERIES = tuple(k for k in SIGNAL_UNITS if k != "x_ideal")


@dataclass(frozen=True)
class SimResult:
    """Result of :func:`simulate`, in the manner of ``scipy.integrate.solve_ivp``.

    Attributes
    ----------
    controller : str
    success : bool
        True if the integration reached the end without diverging.
    status : int
        0 reached the end, 1 stopped by the divergence bound, −1 integrator failure.
    message : str
    diverged : bool
    t : ndarray (N,)
    q, q_dot, theta, theta_dot, tau, tau_d, tau_d_dot, z, z_dot, tau_ext : ndarray (N, n)
    x, x_d, e, e_dot, F_ext : ndarray (N, m)
        ``x`` with its angles (``wrapped_angles``) unwrapped along time, on the branch of ``x_d(0)``;
        ``e = x − x_d`` with the angles wrapped to (−π, π].
    power : ndarray (N,)
        Port power ``ė_xᵀ F_ext``.
    supplied_energy : ndarray (N,)
        ``∫₀ᵗ ė_xᵀ F_ext dt``, integrated with the state.
    kinetic_energy, potential_energy : ndarray (N,)
        ``½ ė_xᵀ Λ ė_x`` and ``½ e_xᵀ K_d e_x``, the first terms of V_c (28).
    environment_energy : ndarray (N,)
        Energy stored in a passive environment.
    nfev : int
    wall_time : float
        Seconds of wall-clock time for the integration.
    x_ideal : ndarray (N, m) or None
        Solution of the desired impedance (20) (``z ≡ 0``) from the same initial state, its angles
        unwrapped like ``x``'s.
    jets : dict
        How the decoupling controller's τ̇_d, τ̈_d were computed (:func:`jet_report`).
    rhs : str
        What was integrated: ``casadi-compiled`` (the closed loop as one generated C function,
        :mod:`flexcert.sim.closed_loop`), ``casadi`` (the same, CasADi's evaluator) or ``python: <reason>``
        (the controller objects called from Python, and why).
    integrator : str
        What integrated it: ``CVODES BDF`` (:mod:`flexcert.sim.integrator`), ``solve_ivp <method>`` (with why
        not CVODES: ``(after CVODES: a divergence bound crossed)`` when its run left the bounds and ``solve_ivp``'s
        event located where, ``(after CVODES: CVODES failed: …)``, or a reason it does not apply), or the
        sampled-data path's.
    wrapped_angles : tuple of int
        The task coordinates that are angles on the circle (:func:`~flexcert.sim.task.wrapped_angles`):
        differences of them (``e``, ``ideal_deviation``) are taken modulo 2π.
    """

    controller: str
    success: bool
    status: int
    message: str
    diverged: bool
    nfev: int
    wall_time: float
    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    tau_d_dot: np.ndarray
    z: np.ndarray
    z_dot: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    tau_ext: np.ndarray
    F_ext: np.ndarray
    power: np.ndarray
    supplied_energy: np.ndarray
    kinetic_energy: np.ndarray
    potential_energy: np.ndarray
    environment_energy: np.ndarray
    x_ideal: np.ndarray | None = None
    metrics: dict = field(default_factory=dict)
    jets: dict = field(default_factory=dict)
    rhs: str = "python"
    integrator: str = ""
    wrapped_angles: tuple = ()
    torque_limit_excess: np.ndarray | None = None

    def __repr__(self) -> str:
        state = "diverged" if self.diverged else ("ok" if self.success else "failed")
        return (f"SimResult({self.controller!r}, {state}, t_end={float(self.t[-1]):.4g} s, "
                f"final_error={self.final_error:.3g}, max_torque_error={self.max_torque_error:.3g}, "
                f"message={self.message!r})")

    @property
    def final_error(self) -> float:
        return float(np.linalg.norm(self.e[-1]))

    @property
    def max_error(self) -> float:
        return float(np.max(np.linalg.norm(self.e, axis=1)))

    @property
    def max_torque_error(self) -> float:
        return float(np.max(np.linalg.norm(self.z, axis=1)))

    @property
    def ideal_deviation(self) -> float | None:
        """``max_t ‖x − x_ideal‖``, the angles' differences wrapped to (−π, π]."""
        if self.x_ideal is None:
            return None
        n = min(len(self.x_ideal), len(self.x))
        deviation = task_difference(self.x[:n], self.x_ideal[:n], self.wrapped_angles)
        return float(np.max(np.linalg.norm(deviation, axis=1)))

    def summary(self) -> dict:
        """The summary fields of README (plus any metrics added by checks)."""
        out = {"controller": self.controller, "success": self.success, "status": self.status,
               "message": self.message, "diverged": self.diverged, "final_error": self.final_error,
               "max_error": self.max_error, "max_torque_error": self.max_torque_error,
               "ideal_deviation": self.ideal_deviation, "t_end": float(self.t[-1]), "nfev": self.nfev,
               "wall_time": self.wall_time, "jets": dict(self.jets), "rhs": self.rhs,
               "integrator": self.integrator}
        out.update(self.metrics)
        return out

    def to_dict(self, series: bool = True) -> dict:
        """Plain-JSON form: the summary and, if ``series``, the time series."""
        out = self.summary()
        if series:
            out["series"] = {name: np.asarray(getattr(self, name)).tolist() for name in _SERIES}
            out["units"] = dict(SIGNAL_UNITS)
            if self.x_ideal is not None:
                out["series"]["x_ideal"] = self.x_ideal.tolist()
        return out


def initial_state(robot: RobotModel, scenario: Scenario) -> np.ndarray:
    """``(q, q̇, θ, θ̇)`` at t = 0: by default at rest with ``τ(0) = g(q0)`` (+ the scenario's torque offset)."""
    n = robot.n
    if scenario.q0.shape != (n,):
        raise InputError("scenario.q0", f"expected {n} numbers, got {scenario.q0.size}")
    v0 = np.zeros(n) if scenario.v0 is None else np.asarray(scenario.v0, dtype=float).reshape(-1)
    if v0.shape != (n,):
        raise InputError("scenario.v0", f"expected {n} numbers, got {v0.size}")
    if scenario.theta0 is None:
        offset = np.zeros(n) if scenario.torque_offset is None else scenario.torque_offset
        if offset.shape != (n,):
            raise InputError("scenario.torque_offset", f"expected {n} numbers, got {offset.size}")
        theta0 = scenario.q0 + (robot.gravity(scenario.q0) + offset) / robot.K
    else:
        theta0 = np.asarray(scenario.theta0, dtype=float).reshape(-1)
    theta_dot0 = v0.copy() if scenario.theta_dot0 is None else np.asarray(scenario.theta_dot0, dtype=float).reshape(-1)
    for name, arr in (("scenario.theta0", theta0), ("scenario.theta_dot0", theta_dot0)):
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise InputError(name, f"expected {n} finite numbers")
    return np.concatenate([scenario.q0, v0, theta0, theta_dot0])


def jet_report(robot: RobotModel, gains: GainSet, scenario: Scenario, y0: np.ndarray) -> dict:
    """How the controller's jets τ̇_d, τ̈_d are computed and their measured error at the initial state.

    ``backend``: ``casadi-compiled``/``casadi`` (exact, automatic differentiation) or ``differences``
    (with the reason exact jets were not available). ``error``: for differences the Richardson
    estimate of :func:`~flexcert.sim.control.desired_torque_jet_error`; for exact jets the relative
    difference to the differences' estimate (a consistency check: the differences' own error).
    """
    n = robot.n
    q, v, th, thd = y0[:n], y0[n:2 * n], y0[2 * n:3 * n], y0[3 * n:4 * n]
    tau, tau_dot = robot.K * (th - q), robot.K * (thd - v)
    traj, force = scenario.trajectory, scenario.force
    out: dict = {}
    try:
        jet = desired_torque_jet(robot, gains, traj, force, 0.0, q, v, tau, tau_dot)
        fd = desired_torque_jet(robot, gains, traj, force, 0.0, q, v, tau, tau_dot, method="differences")
        out["backend"] = jet.backend
        if jet.backend == "differences":
            out["reason"] = (autodiff.jet_support(robot, gains, force)
                             or "differences requested (the jets setting; FLEXCERT_JETS at the command line)")
            err = desired_torque_jet_error(robot, gains, traj, force, 0.0, q, v, tau, tau_dot)
            out["relative_error_tau_d_ddot"] = err["relative_tau_d_ddot"]
        else:   # the exact jet against the differences, beside the differences' own error estimate
            scale = max(float(np.max(np.abs(jet.tau_d_ddot))), 1e-300)
            out["relative_difference_to_differences"] = float(np.max(np.abs(jet.tau_d_ddot - fd.tau_d_ddot))) / scale
            err = desired_torque_jet_error(robot, gains, traj, force, 0.0, q, v, tau, tau_dot)
            out["differences_relative_error_estimate"] = err["relative_tau_d_ddot"]
    except (np.linalg.LinAlgError, ValueError) as exc:
        out["error"] = str(exc)
    return out


def _check_inputs(robot, controller, scenario):
    if controller.model.n != robot.n or controller.model.task_dim != robot.task_dim:
        raise InputError("controller", f"its model has {controller.model.n} joints and {controller.model.task_dim} task "
                                       f"coordinates, the plant {robot.n} and {robot.task_dim}")
    if getattr(robot, "sensor", None) is not None and controller.timing.continuous:
        raise InputError("plant.sensor", "torque-sensor noise and quantization need a sampled controller "
                                         "(controller.rate_hz)")
    xd = scenario.trajectory.jet(0.0)
    if xd.shape[1] != robot.task_dim:
        raise InputError("scenario.trajectory", f"expected {robot.task_dim} task coordinates, got {xd.shape[1]}")


def _divergence_limit(robot, scenario, y0, limit):
    if limit is not None:
        return float(limit)
    n = robot.n
    xd0 = scenario.trajectory.jet(0.0)[0]
    e0 = np.linalg.norm(robot.task_error(robot.task_position(y0[:n]), xd0))
    span = max(np.linalg.norm(scenario.trajectory.jet(t)[0] - xd0) for t in np.linspace(0, scenario.duration, 21))
    return 100.0 * max(e0, span, 1e-2)


def simulate(plant: RobotModel, controller, scenario: Scenario, *, method: str = "auto", rtol: float = 1e-10,
             atol: float = 1e-12, max_step: float = np.inf, divergence_limit: float | None = None,
             torque_error_limit: float | None = None, speed_limit: float = 100.0, ideal: bool = True) -> SimResult:
    """Simulate the flexible-joint plant under a torque controller (its impedance law (21) and (10) or (11)).

    The controller (a :class:`~flexcert.sim.controllers.Controller`) holds its own model, gains and timing; the
    plant follows its own dynamics. The paper's setting, where the controller's model is the plant, is
    ``simulate(robot, Decoupling(robot, gains), scenario)``, or for a law by its name
    ``simulate(robot, make_controller(name, robot, gains), scenario)`` (:data:`~flexcert.sim.controllers.CONTROLLERS`).

    Parameters
    ----------
    plant : RobotModel
        The true robot.
    controller : Controller
    scenario : Scenario
    method : str
        Continuous time: ``"auto"`` integrates the compiled closed loop by CVODES' BDF in C
        (:func:`~flexcert.sim.integrator.grid_integration`) where :meth:`ClosedLoopFunction.grid_support
        <flexcert.sim.closed_loop.ClosedLoopFunction.grid_support>` allows, and otherwise (or to locate a
        divergence) by ``solve_ivp``'s LSODA, which switches to BDF when the problem turns stiff. A
        ``solve_ivp`` method by name (LSODA, Radau, BDF, DOP853, ...) runs ``solve_ivp`` alone. Sampled-data
        control has its own integration (DOP853 between samples).
    rtol, atol : float
        Integration tolerances (the torque is ``K(θ − q)``, so angle errors are
        amplified by K: keep ``atol`` small). CVODES runs at :data:`CVODES_TOLERANCE` times them, so that
        its global error is about LSODA's at these.
    max_step : float
    divergence_limit : float, optional
        Stop and report divergence when ‖e_x‖ exceeds this (default: 100 times
        the larger of the initial error and the trajectory's span, at least 1).
    torque_error_limit : float, optional
        Stop and report divergence when ‖z‖ exceeds this (default: 100 times
        the larger of ‖z(0)‖, ‖τ_d(0)‖ and 1 N m).
    speed_limit : float
        Stop and report divergence when a joint speed exceeds this (rad/s).
        A bound on ‖e_x‖ alone misses divergence in Cartesian tasks: the
        position error is bounded by the reach and angle errors are wrapped.
    ideal : bool
        Also integrate the desired impedance (20) for ``x_ideal``.

    Returns
    -------
    SimResult
    """
    require_type(plant, RobotModel, "plant")
    if not isinstance(controller, Controller):
        raise InputError("controller", f"expected a Controller, such as Decoupling(model, gains) or "
                                       f"make_controller(name, model, gains), got {type(controller).__name__}")
    require_type(scenario, Scenario, "scenario")
    _check_inputs(plant, controller, scenario)
    robot, gains, n = controller.model, controller.gains, plant.n
    y0 = np.concatenate([initial_state(plant, scenario), [0.0], np.zeros(plant.n)])   # + energy, limit excess
    traj, force = scenario.trajectory, scenario.force
    constant = bool(getattr(traj, "constant", False))
    K = plant.K
    limit = _divergence_limit(plant, scenario, y0, divergence_limit)
    tau0 = K * (y0[2 * n:3 * n] - y0[:n])
    tau_d0 = desired_torque(robot, gains, y0[:n], y0[n:2 * n], traj.jet(0.0), constant)
    z_limit = (100.0 * max(float(np.linalg.norm(tau0 - tau_d0)), float(np.linalg.norm(tau_d0)), 1.0)
               if torque_error_limit is None else float(torque_error_limit))
    same_model = controller.model is plant
    excess_of = _excess_function(plant)
    fast = jet_method() != "differences" and autodiff.jet_support(robot, gains, force) is None
    loop = closed_loop.closed_loop_function(plant, controller, scenario)
    stepper = sampled_law = loop_event = None
    if loop is not None:
        loop_rhs, loop_event, _ = loop.bind(plant, controller, scenario)
        rhs_backend = loop.backend
    elif not controller.timing.continuous:
        stepper = sampled_plant.plant_step_function(plant, scenario)
        law = closed_loop.sampled_law_function(plant, controller, scenario) if stepper is not None else None
        if law is not None:
            sampled_law, loop_event = law.bind(plant, controller, scenario)
        rhs_backend = (f"{stepper.backend}: the plant between samples (DOP853 steps), the law "
                       f"{'compiled' if law is not None else 'in Python'}" if stepper is not None else
                       f"python: the plant between samples ({sampled_plant.sampled_plant_support(plant, scenario)})")
    else:
        rhs_backend = "python: " + str(closed_loop.closed_loop_support(plant, controller, scenario))

    def fast_tau_d(t, q, v):
        """τ_d from the compiled expressions: the divergence event's torque error at a fraction of the cost."""
        return autodiff.exact_desired_torque(robot, gains, traj, force, t, q, v)

    def rhs(t, y):
        q, v, th, thd = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]
        out = controller.output(t, Measurement(q, v, K * (th - q), K * (thd - v)), scenario)
        tau_ext = out.tau_ext if same_model else external_torque(plant, force, t, q, v)[0]
        power = float(v @ tau_ext - traj.jet(t)[1] @ out.F_ext) if getattr(force, "present", False) else 0.0
        return np.concatenate([plant.rhs(t, y, out.tau_m, tau_ext, out.qddot if same_model else None), [power],
                               excess_of(out.tau_m)])

    def diverging(t, y, tau_d=None):
        """Positive while the state is within all bounds (a margin in units of each bound); ``tau_d``: the
        model's τ_d at the state, if already known."""
        q, v = y[:n], y[n:2 * n]
        if not np.all(np.isfinite(y)):
            return -1.0
        if loop_event is not None:
            e, z, speed = loop_event(t, y)
            return float(_margin(e, z, speed, limit, z_limit, speed_limit))
        e = float(np.linalg.norm(plant.task_error(plant.task_position(q), traj.jet(t)[0])))
        tau = K * (y[2 * n:3 * n] - q)
        if tau_d is None and fast:
            tau_d = fast_tau_d(t, q, v)
        if tau_d is None:
            tau_d = desired_torque(robot, gains, q, v, traj.jet(t), constant)
        z = float(np.linalg.norm(tau - tau_d))
        return float(_margin(e, z, float(np.max(np.abs(v))), limit, z_limit, speed_limit))

    diverging.terminal = True
    diverging.direction = -1
    from scipy.integrate import solve_ivp      # on first use: most of flexcert.sim's import time
    t_eval = np.linspace(0.0, scenario.duration, scenario.samples)
    grid_reason = None if loop is None else loop.grid_support(scenario)
    use_grid = controller.timing.continuous and method == "auto" and loop is not None and grid_reason is None
    integrated_by = "DOP853 between samples" if not controller.timing.continuous else \
        f"solve_ivp {'LSODA' if method == 'auto' else method}"
    if method == "auto" and controller.timing.continuous and loop is not None and grid_reason is not None:
        integrated_by += f" ({grid_reason})"

    def integrate(on_grid: bool):
        with np.errstate(all="ignore"):
            try:
                if on_grid:
                    return _grid_solution(odes, y0, t_eval, rtol, atol, max_step)
                if controller.timing.continuous:
                    return solve_ivp(rhs if loop is None else loop_rhs, (0.0, scenario.duration), y0,
                                     method="LSODA" if method == "auto" else method, t_eval=t_eval, rtol=rtol,
                                     atol=atol, max_step=max_step, events=diverging), ""
                return _sampled_data(plant, controller, scenario, y0, t_eval, diverging, rtol, atol,
                                     stepper.bind(plant, scenario, rtol, atol) if stepper is not None else None,
                                     sampled_law), ""
            except np.linalg.LinAlgError as exc:
                return None, f"integration failed: {exc}"

    wall = 0.0
    odes = loop.grid_odes(plant, controller, scenario, (limit, z_limit, speed_limit)) if use_grid else None
    if use_grid and odes is None:
        use_grid, integrated_by = False, integrated_by + " (CasADi cannot load the compiled loop's library)"
    for on_grid in ((True, False) if use_grid else (False,)):
        start = time.perf_counter()
        sol, failure = integrate(on_grid)
        wall += time.perf_counter() - start
        if on_grid and sol is None:          # CVODES failed or a bound was crossed: solve_ivp locates where
            integrated_by += f" (after CVODES: {failure})"
            continue
        if sol is None or sol.t.size == 0:
            return _failed_result(plant, controller.name, y0, failure if sol is None else sol.message, wall)
        hit = sol.status == 1 and len(sol.t_events[0]) > 0
        Y, times = (np.vstack([sol.y.T, sol.y_events[0][0]]), np.append(sol.t, sol.t_events[0][0])) if hit else \
            (sol.y.T, sol.t)
        signals = _post_process(plant, controller, scenario, times, Y,
                                odes[2](times, Y) if on_grid and odes[2] is not None else None)
        if on_grid and not np.all(_bound_margin(signals, limit, z_limit, speed_limit) > 0):
            integrated_by += " (after CVODES: a divergence bound crossed at an output sample)"
            continue                          # solve_ivp's event locates it
        break
    integrated_by = "CVODES BDF" if on_grid else integrated_by
    diverged = bool(hit or sol.status == -1 or not np.all(np.isfinite(sol.y)))
    if hit:
        message = (f"diverged: the state left the bounds (|e| < {limit:.3g}, |z| < {z_limit:.3g} N m, "
                   f"|q_dot| < {speed_limit:.3g} rad/s) at t = {sol.t_events[0][0]:.3f} s ({controller.name} controller)")
    elif sol.status == -1:
        message = f"diverged: the integrator failed at t = {sol.t[-1]:.3f} s ({sol.message})"
    else:
        message = "reached the end of the simulation"
    singular = int(np.sum(np.all(np.isfinite(Y), axis=1) & ~np.all(np.isfinite(signals["x"]), axis=1)))
    if singular:                 # the post-processing's NaN rows: say why, the peaks and checks are NaN too
        message += (f"; the task Jacobian is exactly singular at {counted(singular, 'output sample')} (their signals "
                    f"are NaN)")
    x_ideal = _ideal(robot, gains, scenario, times, rtol, atol, method, odes[1] if on_grid else None) \
        if ideal else None
    jets = jet_report(robot, gains, scenario, y0[:4 * n]) if getattr(controller, "needs_jets", False) else {}
    return SimResult(controller.name, not diverged, 1 if hit else (-1 if sol.status == -1 else 0), message, diverged,
                     int(sol.nfev), wall, x_ideal=x_ideal, jets=jets, rhs=rhs_backend, integrator=integrated_by,
                     wrapped_angles=wrapped_angles(plant.task_map), **signals)


def _bound_margin(signals: dict, limit: float, z_limit: float, speed_limit: float) -> np.ndarray:
    """The divergence bounds' margin at each output sample (> 0 inside; NaN where a signal is not finite), as
    :func:`simulate`'s event takes it at a state: ``min(1 − ‖e‖/limit, 1 − ‖z‖/z_limit, 1 − max|q̇|/speed_limit)``."""
    return _margin(np.linalg.norm(signals["e"], axis=1), np.linalg.norm(signals["z"], axis=1),
                   np.max(np.abs(signals["q_dot"]), axis=1), limit, z_limit, speed_limit)


def _margin(e, z, speed, limit: float, z_limit: float, speed_limit: float):
    """``min(1 − ‖e‖/limit, 1 − ‖z‖/z_limit, 1 − max|q̇|/speed_limit)``, elementwise (NaN stays NaN)."""
    return np.minimum(np.minimum(1.0 - e / limit, 1.0 - z / z_limit), 1.0 - speed / speed_limit)


#: CVODES runs at this fraction of ``simulate``'s tolerances: its global error is then about the reference path's
#: (LSODA's) at the tolerances asked for. At rtol 1e-10: a UR5 step with ‖z(0)‖ = 38 N m has a cascade residual of
#: 4.4e-10 (1.5e-9 at the full tolerances; LSODA 4e-10), for 7 % more time on the UR5 example
CVODES_TOLERANCE = 0.3


def _grid_solution(odes, y0, t_eval, rtol, atol, max_step):
    """The loop by CVODES at the output samples (:func:`~flexcert.sim.integrator.grid_integration`; ``odes`` from
    :meth:`~flexcert.sim.closed_loop.ClosedLoopFunction.grid_odes` with the divergence bounds), shaped like a
    ``solve_ivp`` result; None when CVODES failed or the state left the bounds at any time CVODES evaluated it
    (its latch; then ``solve_ivp`` with its terminal event integrates again and locates the crossing)."""
    grid = integrator.grid_integration(odes[0], np.append(y0, 0.0), t_eval, rtol=CVODES_TOLERANCE * rtol,
                                       atol=CVODES_TOLERANCE * atol, max_step=max_step)
    if not grid.success:
        return None, grid.message
    if grid.y[-1, -1] != 0.0:                               # the latch: a bound was crossed
        return None, "a divergence bound crossed"
    return _SampledSolution(grid.t, grid.y[:, :-1].T, None, None, 0, grid.nfev, ""), ""


class _SampledSolution:
    """What :func:`_sampled_data` returns, shaped like a ``solve_ivp`` result."""

    def __init__(self, t, y, t_event, y_event, status, nfev, message):
        self.t, self.y, self.status, self.nfev, self.message = t, y, status, nfev, message
        self.t_events = [np.array([] if t_event is None else [t_event])]
        self.y_events = [np.array([] if y_event is None else [y_event])]


def _sampled_data(plant, controller, scenario, y0, t_eval, diverging, rtol, atol, period=None,
                  law=None) -> _SampledSolution:
    """Sampled-data control (DESIGN §7): at each ``t_k = kT`` the controller reads the plant state (the
    torques through the plant's :class:`~flexcert.sim.plant.TorqueSensor`, if any) and computes τ_m with its
    model; the command is held (zero-order hold) over ``[t_k, t_{k+1})``, or with one sample of delay over
    ``[t_{k+1}, t_{k+2})`` (the first interval holds the first command). The plant is integrated between samples
    (DOP853), the external force evaluated continuously: by ``period``, the compiled steps of
    :mod:`flexcert.sim.sampled_plant`, or else (the reference) by ``solve_ivp`` on the plant's Python
    right-hand side. ``law(t, q, q̇, τ, τ̇) ↦ τ_m``: the controller's law compiled
    (:func:`flexcert.sim.closed_loop.sampled_law_function`), else its ``output``."""
    from scipy.integrate import solve_ivp

    n, K = plant.n, plant.K
    T = controller.timing.period
    force, traj = scenario.force, scenario.trajectory
    steps = int(np.ceil(scenario.duration / T - 1e-9))
    y, held, nfev = y0.copy(), None, 0
    ts, ys = [], []
    read = plant.sensor.reader() if getattr(plant, "sensor", None) is not None else (lambda a, b: (a, b))
    excess_of = _excess_function(plant)
    for k in range(steps):
        t0, t1 = k * T, min((k + 1) * T, scenario.duration)
        q, v, th, thd = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]
        tau_read, tau_dot_read = read(K * (th - q), K * (thd - v))
        if law is not None:
            tau_m, tau_d = law(t0, q, v, tau_read, tau_dot_read), None
        else:
            out = controller.output(t0, Measurement(q, v, tau_read, tau_dot_read), scenario)
            tau_m, tau_d = out.tau_m, getattr(out, "tau_d", None)
        applied = tau_m if (controller.timing.delay_samples == 0 or held is None) else held
        held = tau_m
        excess = excess_of(applied)          # the held command: constant over the interval
        if diverging(t0, y, tau_d) <= 0:
            return _SampledSolution(np.array(ts), np.array(ys).T, t0, y, 1, nfev,
                                    "a state bound was crossed")

        first = int(np.searchsorted(t_eval, t0, side="left"))          # t_eval is increasing
        inside = t_eval[first:int(np.searchsorted(t_eval, t1, side="left"))] if k < steps - 1 else t_eval[first:]
        if period is not None:
            y, outputs, used, failure = period(t0, t1, y, applied, excess, inside)
            nfev += used
            if failure is not None:
                return _SampledSolution(np.array(ts), np.array(ys).T, None, None, -1, nfev, failure)
            ts.extend(inside.tolist())
            ys.extend(outputs)
            continue

        def rhs(t, yy, applied=applied, excess=excess):
            qq, vv = yy[:n], yy[n:2 * n]
            tau_ext, F = external_torque(plant, force, t, qq, vv)
            power = float(vv @ tau_ext - traj.jet(t)[1] @ F) if getattr(force, "present", False) else 0.0
            return np.concatenate([plant.rhs(t, yy, applied, tau_ext), [power], excess])

        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=rtol, atol=atol, dense_output=bool(inside.size))
        nfev += int(sol.nfev)
        if sol.status == -1:
            return _SampledSolution(np.array(ts), np.array(ys).T, None, None, -1, nfev, sol.message)
        if inside.size:
            ts.extend(inside.tolist())
            ys.extend(sol.sol(inside).T.tolist())
        y = sol.y[:, -1]
    return _SampledSolution(np.array(ts), np.array(ys).T, None, None, 0, nfev, "reached the end of the simulation")


def torque_limit_excess(plant, tau_m) -> np.ndarray:
    """``max(0, |τ_m| − limit)`` per joint for the commanded motor torque: integrated along the run, it is > 0
    exactly when the command exceeded the actuator's limit for a positive time (between the output samples
    too), so a saturated run is never taken for the model's."""
    return _excess_function(plant)(tau_m)


def _excess_function(plant):
    """:func:`torque_limit_excess` of ``plant`` with its limit looked up once (the right-hand side calls it)."""
    limit = getattr(getattr(plant, "actuation", None), "torque_limit", None)
    if limit is None:
        zeros = np.zeros(plant.n)
        return lambda tau_m: zeros
    limit = np.asarray(limit, dtype=float)
    return lambda tau_m: np.maximum(np.abs(np.asarray(tau_m, dtype=float)) - limit, 0.0)


def _failed_result(robot, controller, y0, message, wall):
    n, m = robot.n, robot.task_dim
    one = lambda k: np.zeros((1, k))
    return SimResult(controller, False, -1, message, True, 0, wall, np.zeros(1), y0[None, :n], y0[None, n:2 * n],
                     y0[None, 2 * n:3 * n], y0[None, 3 * n:4 * n], one(n), one(n), one(n), one(n), one(n), one(m),
                     one(m), one(m), one(m), one(n), one(m), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1),
                     np.zeros(1))


def _post_process(plant, controller, scenario, times, Y, model_torques=None) -> dict:
    """The controller's signals at the output samples, evaluated from the states alone (its model's τ_d;
    ``model_torques``: its τ_d and τ̇_d at every sample, when the compiled loop gave them, the third function of
    :meth:`~flexcert.sim.closed_loop.ClosedLoopFunction.grid_odes`).

    By batches over the finite samples (τ_d of (21) and τ̇_d, the plant's x, J, M and the energies); per sample only
    a force's law. A sample with a non-finite state, or where the task Jacobian is exactly singular (the
    energies and a tracking τ_d need J⁻¹), gets NaN everywhere."""
    robot, gains, n = controller.model, controller.gains, plant.n
    traj, force = scenario.trajectory, scenario.force
    constant = bool(getattr(traj, "constant", False))
    K = plant.K
    times = np.asarray(times, dtype=float)
    q, v, th, thd = Y[:, :n], Y[:, n:2 * n], Y[:, 2 * n:3 * n], Y[:, 3 * n:4 * n]
    tau, tau_dot = K * (th - q), K * (thd - v)
    N = len(times)
    m = plant.task_dim
    arrays = {name: np.full((N, n), np.nan) for name in ("tau_d", "tau_d_dot", "tau_ext")}
    arrays.update({name: np.full((N, m), np.nan) for name in ("x", "x_d", "e", "e_dot", "F_ext")})
    kin, pot, env, power = (np.full(N, np.nan) for _ in range(4))
    idx = np.flatnonzero(np.all(np.isfinite(Y), axis=1))
    rates = None
    with np.errstate(all="ignore"):
        if idx.size:
            x, J, M = plant.kinematics_mass_batch(q[idx])
            keep = _invertible(J) & (_invertible(robot.kinematics_batch(q[idx])[1]) if robot is not plant else True)
            idx, x, J, M = idx[keep], x[keep], J[keep], M[keep]
        if idx.size:
            X = _trajectory_jets(traj, times[idx])                                 # (P, 5, m): x_d and its rates
            qi, vi = q[idx], v[idx]
            arrays["tau_d"][idx] = desired_torque_batch(robot, gains, qi, vi, X[:, :3], constant) \
                if model_torques is None else model_torques[0][idx]
            e = plant.task_error(x, X[:, 0])
            edot = np.einsum("pij,pj->pi", J, vi) - X[:, 1]
            joint_rate = solve_jacobian(J, edot[..., None])[..., 0]     # ½ ėᵀΛė = ½ (J⁻¹ė)ᵀ M (J⁻¹ė)
            kin[idx] = 0.5 * np.einsum("pi,pij,pj->p", joint_rate, M, joint_rate)
            pot[idx] = 0.5 * np.einsum("pi,ij,pj->p", e, gains.Kd, e)
            arrays["x"][idx], arrays["x_d"][idx], arrays["e"][idx], arrays["e_dot"][idx] = x, X[:, 0], e, edot
            rates = _torque_rates(robot, gains, traj, force, times[idx], qi, vi, tau[idx], tau_dot[idx], X) \
                if model_torques is None else model_torques[1][idx]
            if rates is not None:
                arrays["tau_d_dot"][idx] = rates
        present = bool(getattr(force, "present", False))
        if not present and idx.size:        # no force: τ_ext = F_ext = 0 and no power (external_torque's)
            arrays["tau_ext"][idx], arrays["F_ext"][idx], power[idx] = 0.0, 0.0, 0.0
            env[idx] = [force.energy(xj) for xj in x]
        for j, k in enumerate(idx if rates is None or present else ()):
            t = float(times[k])
            if rates is None:
                try:
                    jet = desired_torque_jet(robot, gains, traj, force, t, q[k], v[k], tau[k], tau_dot[k])
                    arrays["tau_d_dot"][k] = jet.tau_d_dot
                except np.linalg.LinAlgError:
                    arrays["tau_d_dot"][k] = np.nan
            if present:
                arrays["tau_ext"][k], arrays["F_ext"][k] = external_torque(plant, force, t, q[k], v[k])
                env[k] = force.energy(x[j])
                power[k] = edot[j] @ arrays["F_ext"][k]
    x = unwrap_angles(arrays["x"], wrapped_angles(plant.task_map), reference=traj.jet(0.0)[0])
    return dict(t=np.asarray(times), q=q, q_dot=v, theta=th, theta_dot=thd, tau=tau, tau_d=arrays["tau_d"],
                tau_d_dot=arrays["tau_d_dot"], z=tau - arrays["tau_d"], z_dot=tau_dot - arrays["tau_d_dot"],
                x=x, x_d=arrays["x_d"], e=arrays["e"], e_dot=arrays["e_dot"], tau_ext=arrays["tau_ext"],
                F_ext=arrays["F_ext"], power=power, supplied_energy=Y[:, 4 * n], kinetic_energy=kin,
                potential_energy=pot, environment_energy=env,
                torque_limit_excess=Y[-1, 4 * n + 1:4 * n + 1 + n].copy() if Y.shape[1] > 4 * n + 1 else None)


def _trajectory_jets(trajectory, times) -> np.ndarray:
    """The trajectory's ``jet`` at each of ``times``, shape (P, 5, m): its own batch ``jets(times)`` where it has
    one (the built-in trajectories; not one inherited by a class that overrides ``jet``), else one ``jet`` call a
    time."""
    batch = own_twin(trajectory, "jets")
    if batch is not None:
        return np.asarray(batch(np.asarray(times, dtype=float)), dtype=float)
    return np.array([trajectory.jet(float(t)) for t in times])


def _invertible(J: np.ndarray) -> np.ndarray:
    """Which of the square matrices J (P, m, m) LAPACK's LU inverts: a batch solve fails as a whole on one exactly
    singular matrix. ``det`` comes from the same LU, so only its zeros (a zero pivot, or an underflowed product)
    are tried one by one."""
    ok = np.ones(len(J), dtype=bool)
    if J.ndim != 3 or J.shape[-1] != J.shape[-2]:
        return ok
    for k in np.flatnonzero(np.linalg.det(J) == 0):
        try:
            np.linalg.solve(J[k], np.ones(J.shape[-1]))
        except np.linalg.LinAlgError:
            ok[k] = False
    return ok


def _torque_rates(robot, gains, traj, force, times, qs, vs, taus, tau_dots, X):
    """τ̇_d at the samples in one batch (:func:`flexcert.sim.autodiff.exact_torque_rates`) where the per-sample jet
    would be the exact one of the expressions; None where the per-sample jet decides (the differences, a backend
    with its own jets at any sample, a singular Jacobian)."""
    if jet_method() == "differences" or len(times) == 0:
        return None
    own = robot.dynamics.torque_jet
    if any(own(gains, traj, force, float(t), q, v, tau, tau_dot) is not None
           for t, q, v, tau, tau_dot in zip(times, qs, vs, taus, tau_dots)):
        return None
    try:
        return autodiff.exact_torque_rates(robot, gains, traj, force, times, qs, vs, taus, X)
    except np.linalg.LinAlgError:
        return None


def simulate_ideal(robot: RobotModel, gains: GainSet, scenario: Scenario, times: np.ndarray, *,
                   rtol: float = 1e-10, atol: float = 1e-12, method: str = "auto") -> np.ndarray:
    """Task trajectory of the desired impedance (20), i.e. the loop with ``z ≡ 0``.

    Integrates the rigid robot ``M q̈ + C q̇ + g = τ_d + τ_ext`` under the same
    impedance law (21) from the same ``(q0, q̇0)``, which in task coordinates
    is (20). Returns ``x_ideal`` at ``times`` (NaN after a failure), its angles unwrapped along time on
    the branch of ``x_d(0)`` (as :func:`simulate` stores ``x``). The compiled rigid loop by CVODES' BDF
    (:func:`~flexcert.sim.integrator.grid_integration`) where it applies and ``method`` is ``"auto"``, else
    LSODA (which switches to a stiff method where the problem is stiff: a wall contact, stiff impedance gains; on
    the UR5 example 12× faster than DOP853, the same trajectory to 3e-11).
    """
    return _ideal(robot, gains, scenario, times, rtol, atol, method)


def _ideal(robot, gains, scenario, times, rtol, atol, method, ode=None) -> np.ndarray:
    """:func:`simulate_ideal`; ``ode``: the rigid loop's CasADi function when the caller has it."""
    n = robot.n
    traj = scenario.trajectory
    y0 = initial_state(robot, scenario)[:2 * n]
    times = np.asarray(times, dtype=float)
    out = np.full((len(times), robot.task_dim), np.nan)
    on_grid = method == "auto" and times.size > 1 and times[0] == 0.0 and bool(np.all(np.diff(times) > 0))
    if on_grid and ode is None:
        ode = closed_loop.rigid_loop_ode(robot, gains, scenario)
    with np.errstate(all="ignore"):
        states = None
        if on_grid and ode is not None:
            grid = integrator.grid_integration(ode, y0, times, rtol=CVODES_TOLERANCE * rtol,
                                               atol=CVODES_TOLERANCE * atol)
            states = grid.y if grid.success else None
        if states is None:
            states = _rigid_by_solve_ivp(robot, gains, scenario, times, y0, rtol, atol)
        finite = np.flatnonzero(np.all(np.isfinite(states), axis=1))
        if finite.size:
            out[finite] = robot.kinematics_batch(states[finite, :n])[0]
    return unwrap_angles(out, wrapped_angles(robot.task_map), reference=traj.jet(0.0)[0])


def _rigid_by_solve_ivp(robot, gains, scenario, times, y0, rtol, atol) -> np.ndarray:
    """The rigid loop's states at ``times`` by LSODA (the compiled right-hand side where it applies); NaN rows
    from where it failed."""
    n = robot.n
    traj, force = scenario.trajectory, scenario.force
    constant = bool(getattr(traj, "constant", False))
    compiled = closed_loop.rigid_loop_function(robot, gains, scenario)

    def rhs(t, y):
        q, v = y[:n], y[n:]
        tau_ext, _ = external_torque(robot, force, t, q, v)
        tau_d = desired_torque(robot, gains, q, v, traj.jet(t), constant)
        return np.concatenate([v, robot.forward_dynamics(q, v, tau_d + tau_ext)])

    from scipy.integrate import solve_ivp

    states = np.full((len(times), 2 * n), np.nan)
    try:
        sol = solve_ivp(rhs if compiled is None else compiled, (0.0, float(times[-1])), y0, method="LSODA",
                        t_eval=times, rtol=rtol, atol=atol)
    except np.linalg.LinAlgError:
        return states
    states[:sol.t.size] = sol.y.T
    return states
