"""Simulated seconds per wall-clock second of the reference simulator.

Side by side, in one run:
  (1) the paper's single joint, decoupling controller, step response;
  (2) the UR5-class 6-joint arm, Cartesian impedance, decoupling controller,
      tracking a rest-to-rest motion (examples/ur5_cartesian.toml);
  (3) baseline: a plain rigid-body simulation of the same arm with Pinocchio's
      ABA (joint PD + gravity compensation), same integrator and tolerances.

Cases (1) and (2) run twice: the default (the closed loop compiled as one C function,
sim/closed_loop.py, with the exact jets) and the Python right-hand side with the difference
stencils (jets = "differences", the old path). "incl. setup" adds building the expressions
(cached .so files), the post-processing at the output samples and the jet report.

  (4) the same arm under sampled-data control at 1 kHz without delay (with one sample of delay its wrist mode,
      581 Hz, makes this example's loop unstable: it diverges at 0.03 s; the plant between
      samples in generated code, a period a C call; sim/sampled_plant.py), in CPU seconds: the integration,
      the whole simulate (with the post-processing at the 601 output samples) and with the ideal twin too;
      beside it the reference path (solve_ivp per period on the Python right-hand side).

  (5) the whole simulate of the UR5 example (its default method: CVODES on the compiled loop, sim/integrator.py;
      the post-processing at the output samples and the ideal twin included), CPU seconds, at several tolerances,
      each with its trajectory error (max |q - q_ref| over 1001 samples) against a tight reference (DOP853,
      rtol 1e-13); beside it MuJoCo on the same flexible-joint arm (benchmarks/mujoco_arm.py: the MJCF generated
      from the URDF, a rotor and a joint spring per joint, RK4): (a) the same closed loop, flexcert's decoupling law
      (its generated C) as MuJoCo's control callback; (b) a PD servo per rotor in MuJoCo's C loop (mujoco.rollout),
      a far cheaper controller. MuJoCo's errors are against its own run at a step of 1.25e-5 s (and, for (a),
      against flexcert's reference). Needs `pip install mujoco` (skipped without).

Target: (2) at least 3x real time on a 2-core machine, 10x the goal; (4) at least 5x (issue 29); (5) the whole
simulate at least 10x real time and ahead of MuJoCo at matched accuracy (issue 27).
Usage: python benchmarks/sim_speed.py [--rtol 1e-10] [--method LSODA] [--only-mujoco]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from flexcert import sim
from flexcert.reports import config as cfgmod

ROOT = Path(__file__).resolve().parents[1]


def flexible(path: Path, duration: float, method: str, rtol: float, atol: float, jets: str = "auto"):
    cfg = cfgmod.load_config(path)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    sc = cfgmod.build_scenario(cfg, robot)
    sc.duration, sc.samples = duration, 11
    with sim.configured(jets=jets):
        t0 = time.perf_counter()
        res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, method=method, rtol=rtol, atol=atol, ideal=False)
        total = time.perf_counter() - t0
    return res.wall_time, total, res.nfev, res.success


def sampled(path: Path, delay: int, reference: bool = False):
    """(integration wall s, simulate CPU s, simulate with the ideal twin CPU s, nfev, simulated s) of the UR5
    example at 1 kHz."""
    from flexcert.sim import sampled_plant

    cfg = cfgmod.load_config(path)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    sc = cfgmod.build_scenario(cfg, robot)
    controller = sim.make_controller("decoupling", robot, gains, sim.Timing(1000.0, delay))
    saved = sampled_plant.plant_step_function
    if reference:
        sampled_plant.plant_step_function = lambda p, s: None
    try:
        sim.simulate(robot, controller, sc, ideal=False)                          # build, compile, warm
        t0 = time.process_time()
        res = sim.simulate(robot, controller, sc, ideal=False)
        cpu = time.process_time() - t0
        t0 = time.process_time()
        sim.simulate(robot, controller, sc, ideal=True)
        cpu_ideal = time.process_time() - t0
    finally:
        sampled_plant.plant_step_function = saved
    assert res.success, res.message
    return res.wall_time, cpu, cpu_ideal, res.nfev, sc.duration


def rigid_aba(duration: float, method: str, rtol: float, atol: float):
    model = pin.buildModelFromUrdf(str(sim.builtin_urdf("ur5")))
    data = model.createData()
    q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    qd = q0 + 0.05
    kp, kd = np.array([900.0] * 3 + [60.0] * 3), np.array([60.0] * 3 + [3.0] * 3)

    def rhs(t, y):
        q, v = y[:6], y[6:]
        tau = pin.computeGeneralizedGravity(model, data, q) - kp * (q - qd) - kd * v
        return np.concatenate([v, pin.aba(model, data, q, v, tau)])

    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0, duration), np.concatenate([q0, np.zeros(6)]), method=method, rtol=rtol, atol=atol)
    return time.perf_counter() - t0, sol.nfev, sol.success


def whole_simulate_against_mujoco():
    """(5): rows (label, simulated s per CPU s, error against flexcert's reference, error against its own)."""
    cfg = cfgmod.load_config(ROOT / "examples/ur5_cartesian.toml")
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    sc = cfgmod.build_scenario(cfg, robot)
    sc.samples = 1001
    T = sc.duration
    controller = sim.Decoupling(robot, gains)
    ref = sim.simulate(robot, controller, sc, ideal=False, method="DOP853", rtol=1e-13, atol=1e-15)
    rows = []
    sim.simulate(robot, controller, sc)                                             # build, compile, warm
    for rtol in (1e-6, 1e-8, 1e-10, 1e-12):
        t0 = time.process_time()
        res = sim.simulate(robot, controller, sc, rtol=rtol, atol=rtol * 1e-2)
        cpu = time.process_time() - t0
        err = float(np.max(np.abs(res.q - ref.q)))
        rows.append((f"flexcert simulate (whole), rtol {rtol:g}, {res.integrator}", T / cpu, err, err))
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return rows, "mujoco is not installed (pip install mujoco): its rows skipped"
    import mujoco_arm                                              # beside this script
    from flexcert.sim import closed_loop

    urdf = sim.builtin_urdf("ur5")
    arm = mujoco_arm.MujocoArm(urdf.read_text(), pin.buildModelFromUrdf(str(urdf)), robot.K, robot.B, sc.q0,
                               ref.q[-1], 0.6)
    law = closed_loop.compiled_law(controller, sc)
    _, own = arm.run_law(1.25e-5, T, law)
    for dt in (2.5e-4, 1e-4):
        cpu, q = arm.run_law(dt, T, law)
        rows.append((f"MuJoCo RK4 dt {dt:g}, flexcert's law as its callback", T / cpu,
                     float(np.max(np.abs(q - ref.q))), float(np.max(np.abs(q - own)))))
    _, own_pd = arm.run(1.25e-5, T)
    for dt in (2e-4, 1e-4):
        cpu, q = arm.run(dt, T)
        rows.append((f"MuJoCo RK4 dt {dt:g}, PD servo, C loop (another controller)", T / cpu, float("nan"),
                     float(np.max(np.abs(q - own_pd)))))
    return rows, ""


def print_whole_simulate_against_mujoco():
    rows, note = whole_simulate_against_mujoco()
    print("UR5 example, the whole simulate (post-processing and ideal twin) against MuJoCo; simulated s per CPU s")
    print(f"{'case':72} {'sim-s/CPU-s':>11} {'err vs ref':>11} {'err vs own':>11}")
    for name, speed, err, own in rows:
        print(f"{name:72} {speed:11.2f} {err:11.2e} {own:11.2e}")
    if note:
        print(note)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only-mujoco", action="store_true", help="only (5), the whole simulate against MuJoCo")
    ap.add_argument("--method", default="LSODA")
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--duration", type=float, default=1.0)
    args = ap.parse_args()
    if args.only_mujoco:
        print_whole_simulate_against_mujoco()
        return
    T = args.duration
    rows = []
    for jets in ("auto", "differences"):
        label = "compiled loop" if jets == "auto" else "Python, differences"
        flexible(ROOT / "examples/ur5_cartesian.toml", 0.01, args.method, args.rtol, args.atol, jets)   # build, compile
        wall, total, nfev, ok = flexible(ROOT / "examples/single_joint.toml", T, args.method, args.rtol, args.atol, jets)
        rows.append((f"single joint, decoupling, {label}", T / wall, T / total, nfev, ok))
        wall, total, nfev, ok = flexible(ROOT / "examples/ur5_cartesian.toml", T, args.method, args.rtol, args.atol,
                                         jets)
        rows.append((f"UR5 6-joint, Cartesian, decoupling, {label}", T / wall, T / total, nfev, ok))
        if jets == "auto":
            arm = T / wall
    wall, nfev, ok = rigid_aba(T, args.method, args.rtol, args.atol)
    base = T / wall
    rows.append(("UR5 6-joint rigid, Pinocchio ABA (baseline)", base, base, nfev, ok))
    print(f"method {args.method}, rtol {args.rtol:g}, atol {args.atol:g}, {T:g} s simulated")
    print(f"{'case':56} {'sim-s/wall-s':>13} {'incl. setup':>12} {'nfev':>8} {'ok':>4}")
    for name, ratio, ratio_total, nfev, ok in rows:
        print(f"{name:56} {ratio:13.2f} {ratio_total:12.2f} {nfev:8d} {str(ok):>4}")
    print(f"UR5 flexible decoupling vs real time: {arm:.2f}x through solve_ivp {args.method} (required >= 3); vs "
          f"rigid ABA baseline: {arm / base:.3f}x (simulate's default, CVODES, and the goal of 10x: the last table)")
    print()
    print("UR5 example, sampled-data decoupling at 1 kHz (simulated s per CPU s; integration per wall s)")
    print(f"{'case':56} {'integration':>12} {'simulate':>9} {'+ ideal':>8} {'nfev':>8}")
    for delay in (0,):
        for reference in (False, True):
            wall, cpu, cpu_ideal, nfev, T_s = sampled(ROOT / "examples/ur5_cartesian.toml", delay, reference)
            label = "reference: solve_ivp per period" if reference else "compiled: a period a C call"
            print(f"{f'delay {delay}, {label}':56} {T_s / wall:12.2f} {T_s / cpu:9.2f} {T_s / cpu_ideal:8.2f} "
                  f"{nfev:8d}")
    print()
    print_whole_simulate_against_mujoco()


if __name__ == "__main__":
    main()
