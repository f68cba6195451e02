"""Everything a report shows, gathered into the certificate JSON (the JSON is the source of truth)."""

from __future__ import annotations

import dataclasses
from datetime import datetime, timezone

import numpy as np

from flexcert import sim

__all__ = ["nominal_pose", "sp_scan", "run_simulations", "default_lyapunov_matrix", "simulation_data", "report_data",
           "commanded_motor_torques", "torque_limit_hits", "velocity_limit_excursions", "SERIES_POINTS"]

#: points kept per simulated time series in the JSON
SERIES_POINTS = 400


def nominal_pose(cfg, robot) -> np.ndarray:
    """Pose for the linearizations of the report: the spec's nominal_q, else the region's centre, else zeros.

    The simulation's q0 plays no part in the certificate and its report (it may lie outside the region,
    even at a singularity).
    """
    data = cfg.data if cfg else {}
    imp, reg = data.get("impedance", {}), data.get("region", {})
    if "nominal_q" in imp:
        return np.asarray(imp["nominal_q"], dtype=float).reshape(-1)
    if "q_min" in reg and "q_max" in reg:
        return 0.5 * (np.asarray(reg["q_min"], float) + np.asarray(reg["q_max"], float))
    return np.zeros(robot.n)


def sp_scan(robot, gains, q_nom) -> dict:
    """The SP stability limit, scanning the impedance bandwidth with ξ kept (K_d·s², D_d·s)."""
    from flexcert import tuning

    lim = tuning.sp_scan(robot, gains, q_nom)
    f0 = lim.bandwidths_hz[0][0] / lim.scales[0]     # the fastest mode of these gains
    out = lim.to_dict()
    out["nominal_bandwidth_hz"] = f0
    out["summary"] = _sp_summary(lim, f0)
    out["nominal_q"] = np.asarray(q_nom).tolist()
    A = tuning.linearized_closed_loop(robot, gains, "decoupling", q_nom)
    B = tuning.linearized_closed_loop(robot, gains, "singular-perturbation", q_nom)
    out["poles_at_gains"] = {"decoupling": [[float(p.real), float(p.imag)] for p in np.linalg.eigvals(A)],
                             "singular-perturbation": [[float(p.real), float(p.imag)] for p in np.linalg.eigvals(B)],
                             "torque_loop": [[float(p.real), float(p.imag)] for p in
                                             np.linalg.eigvals(sim.torque_loop_matrix(robot, gains))]}
    return out


def _sp_summary(lim, f0: float) -> str:
    """One sentence on the SP limit, in the numbers the text and the figure legend both use."""
    return f"Singular-perturbation controller: {lim.summary()} (these gains: {f0:.4g} Hz, the fastest impedance mode)."


def run_simulations(robot, gains, scenario, controllers, P=None, progress=None, timing=None, plant=None,
                    error=None) -> list:
    """Simulate each controller; each ``SimResult`` gets the claim checks in its ``metrics``.

    ``timing`` (``[controller]``) and ``plant`` (the true robot of ``[plant]``, ``error`` its scales)
    describe the robot as implemented; the controllers keep ``robot`` as their model. Each result
    also gets the margin of the implemented loop linearized at its final pose
    (``linear_margin_final_pose``, > 0 stable), so a slow divergence within the simulated time is
    not reported as converging. ``progress(stage, done, total)``
    is called before each run (stage ``"simulate"``).
    """
    out = []
    continuous = timing is None or timing.continuous
    model_itself = plant is None or plant is robot
    ideal = continuous and (model_itself or _torque_limited_model(plant, robot))
    for k, name in enumerate(controllers):
        if progress:
            progress("simulate", k, len(controllers))
        controller = sim.make_controller(name, robot, gains, timing)
        res = sim.simulate(robot if plant is None else plant, controller, scenario)
        if P is None:
            P = default_lyapunov_matrix(robot, gains, scenario.q0)
        saturated = torque_limit_hits(robot, plant, controller, scenario, res)
        out.append(dataclasses.replace(res, metrics={
            "torque_limit_hit": saturated,
            "velocity_limit_exceeded": velocity_limit_excursions(robot, res),
            "cascade_residual": sim.cascade_residual(res, robot, gains).residual,
            "cascade_expected_to_vanish": bool(ideal and sim.has_cascade_certificate(name) and not saturated),
            "linear_margin_final_pose": _final_pose_margin(robot, gains, name, res, timing, error),
            "lyapunov_max_increase": sim.lyapunov_decrease(res, P).max_increase,
            "passivity_max_violation": sim.passivity_balance(res, P).max_violation}))
    return out


def _torque_limited_model(plant, robot) -> bool:
    """True when ``plant`` is the model with only a motor torque limit added (the URDF's effort, DESIGN §16):
    below the limit it is the model itself."""
    act = getattr(plant, "actuation", None)
    return (plant.dynamics is robot.dynamics and plant.task_map is robot.task_map and plant.sensor is None
            and np.array_equal(plant.K, robot.K) and np.array_equal(plant.B, robot.B) and act is not None
            and not np.any(np.asarray(act.viscous_friction, float)) and not np.any(np.asarray(act.coulomb_friction,
                                                                                              float)))


def commanded_motor_torques(controller, scenario, res) -> np.ndarray:
    """The commanded motor torque τ_m at the output samples of ``res`` (NaN where the controller fails): the
    law compiled where it has expressions (:func:`flexcert.sim.closed_loop.compiled_law`), else its ``output``."""
    K = controller.model.K
    out = np.zeros_like(res.q)
    from flexcert.sim import closed_loop

    law = closed_loop.compiled_law(controller, scenario)
    if law is not None:
        for k, t in enumerate(res.t):
            out[k] = law(float(t), res.q[k], res.q_dot[k], res.tau[k], K * (res.theta_dot[k] - res.q_dot[k]))
        out[~np.isfinite(out)] = np.nan
        return out
    for k, t in enumerate(res.t):
        meas = sim.Measurement(res.q[k], res.q_dot[k], res.tau[k], K * (res.theta_dot[k] - res.q_dot[k]))
        try:
            out[k] = controller.output(float(t), meas, scenario).tau_m
        except (np.linalg.LinAlgError, ValueError):
            out[k] = np.nan
    return out


def _joint_names(robot) -> list:
    limits = robot.joint_limits
    return limits.names if limits is not None else [f"q{i + 1}" for i in range(robot.n)]


def torque_limit_hits(robot, plant, controller, scenario, res, tau_m=None) -> list:
    """The joints whose commanded motor torque reached the plant's torque limit: the run's integral of
    ``max(0, |τ_m| − limit)`` (:func:`flexcert.sim.torque_limit_excess`, between the samples too) is > 0, or
    the command at an output sample is at the limit (``tau_m``: those commands, if already evaluated).

    In continuous time, where the run has the integral and ``tau_m`` is not given, the commands at the samples
    are not evaluated again (a controller call per sample, a tenth of a ``flexcert simulate``): a command above
    the limit at a sample is above it on an interval around it (τ_m is continuous in the state), so the integral
    is > 0. Sampled, a command is held, and the last one (with a delay, the last two) is never applied, so the
    commands are evaluated."""
    limit = getattr(getattr(plant, "actuation", None), "torque_limit", None)
    if limit is None:
        return []
    hit = np.zeros(robot.n, dtype=bool)
    if tau_m is None and (res.torque_limit_excess is None or not controller.timing.continuous):
        tau_m = commanded_motor_torques(controller, scenario, res)
    if tau_m is not None:
        with np.errstate(invalid="ignore"):
            hit = np.any(np.abs(tau_m) >= np.broadcast_to(np.asarray(limit, float), (robot.n,)) * (1 - 1e-12), axis=0)
    if res.torque_limit_excess is not None:
        hit = hit | (np.asarray(res.torque_limit_excess, dtype=float) > 0)
    return [name for name, h in zip(_joint_names(robot), hit) if h]


def velocity_limit_excursions(robot, res) -> list:
    """``{"joint", "max", "limit"}`` for each joint whose speed |q̇| exceeded its URDF velocity limit."""
    limits = robot.joint_limits
    if limits is None or not len(res.q_dot):
        return []
    peak = np.nanmax(np.abs(np.asarray(res.q_dot, dtype=float)), axis=0)
    return [{"joint": name, "max": float(p), "limit": float(v)}
            for name, p, v in zip(limits.names, peak, limits.velocity) if p > v]


def _final_pose_margin(robot, gains, controller, res, timing, error):
    """The implemented loop's linearized stability margin at the simulation's last pose (None if it blew up)."""
    from flexcert import tuning

    q = np.asarray(res.q[-1], dtype=float)
    if not np.all(np.isfinite(q)):
        return None
    return tuning.loop_stability(robot, gains, controller, q, timing, error).margin


def implemented_maps(robot, gains, q_nom, cfg) -> dict:
    """Stability maps of both controllers around these gains (bandwidth × rate, bandwidth × stiffness error),
    at the nominal pose, for the report (DESIGN §7)."""
    from flexcert import tuning

    from . import config as cfgmod

    make, b0 = tuning.scaled_impedance(robot, gains, q_nom)
    timing = cfgmod.controller_timing(cfg)
    maps = tuning.stability_maps(robot, make, q_nom, b0 * np.geomspace(0.1, 40.0, 28), np.geomspace(100.0, 10000.0, 17),
                                 np.linspace(0.5, 1.5, 17), timing,
                                 delay_samples=timing.delay_samples if not timing.continuous else 1)
    maps["gains_bandwidth_hz"] = b0
    maps["gains_rate_hz"] = None if timing.continuous else timing.rate_hz
    return maps


def default_lyapunov_matrix(robot, gains, q0=None):
    """P of (28) for the simulation checks: the Lyapunov solution for ``Q = q I``.

    With ``Q = qI``, N ≻ 0 at a pose iff ``2 JᵀD_dJ ≻ q⁻¹ I`` (docs/theory.md §2-4); ``q`` is
    twice the smallest value that makes N positive definite at ``q0`` (the
    start pose). The certificate (``verify``) gives the optimised P instead.
    """
    n = robot.n
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    J = robot.task_jacobian(q0)
    D = 0.5 * (gains.damping(q0) + gains.damping(q0).T)
    lam = max(float(np.min(np.linalg.eigvalsh(J.T @ D @ J))), 1e-9)
    return sim.lyapunov_matrix(robot, gains, np.eye(2 * n) * (1.0 / lam))


def _downsample(arr, k):
    arr = np.asarray(arr)
    if len(arr) <= k:
        return arr
    idx = np.unique(np.linspace(0, len(arr) - 1, k).astype(int))
    return arr[idx]


def simulation_data(robot, gains, scenario, P, progress=None, timing=None, plant=None, error=None) -> list[dict]:
    """Both controllers simulated (as implemented: ``timing``, ``plant``), with the claim checks and
    downsampled series."""
    if P is None:
        P = default_lyapunov_matrix(robot, gains, scenario.q0)
    out = []
    for res in run_simulations(robot, gains, scenario, list(sim.BUILT_IN_CONTROLLERS), P=P, progress=progress, timing=timing,
                               plant=plant, error=error):
        V = sim.lyapunov_function(res, P)
        series = {"t": res.t, "x": res.x, "x_d": res.x_d, "z": res.z, "V_c": V, "supplied_energy": res.supplied_energy}
        if res.x_ideal is not None:
            series["x_ideal"] = res.x_ideal[: len(res.t)]
        d = res.summary()
        d["series"] = {k: _downsample(v, SERIES_POINTS).tolist() for k, v in series.items()}
        out.append(d)
    return out


def report_data(cert, cfg=None, robot=None, gains=None, *, simulate: bool = True, analyses: bool = True,
                command: str | None = None, progress=None, timestamp: str | None = None) -> dict:
    """The certificate JSON with the report's extra data (provenance; with ``analyses`` the SP scan and, for a config
    with ``[controller]`` or ``[plant]``, the stability maps; with ``simulate`` the simulations of ``[simulation]``).
    Neither is part of the certificate: its verdict, guarantees and checks are the same without them."""
    import casadi
    import control
    import cvxpy
    import flint
    import pinocchio
    import scipy

    d = cert.to_dict()
    d["generated"] = timestamp or datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    d["command"] = command
    d["versions"] = {"flexcert": d["toolkit_version"], "numpy": np.__version__, "cvxpy": cvxpy.__version__,
                     "control": control.__version__, "pinocchio": pinocchio.__version__,
                     "python-flint": flint.__version__, "casadi": casadi.__version__, "scipy": scipy.__version__}
    from flexcert.verify import SDP_SOLVERS

    solver = SDP_SOLVERS.get(d["solver"].get("solver") or "clarabel")      # the SDP solver that ran, by its name
    if solver is not None:
        d["versions"][solver.name] = d["solver"].get("solver_version") or solver.version()
    if robot is not None and gains is not None:
        q_nom = nominal_pose(cfg, robot)
        if analyses:
            d["sp_scan"] = sp_scan(robot, gains, q_nom)
        if analyses and cfg is not None and ("controller" in cfg.data or "plant" in cfg.data):
            d["stability_maps"] = implemented_maps(robot, gains, q_nom, cfg)
        if simulate and cfg is not None and "simulation" in cfg.data:
            from . import config as cfgmod

            scenario = cfgmod.build_scenario(cfg, robot)
            P = None if cert.P is None else np.asarray(cert.P)
            d["simulation"] = simulation_data(robot, gains, scenario, P, progress=progress,
                                              timing=cfgmod.controller_timing(cfg), plant=cfgmod.true_plant(cfg, robot),
                                              error=cfgmod.point_plant_error(cfg, robot.n))
    from .output import plain_json

    return plain_json(d)
