"""Cost and accuracy of the desired-torque jets τ̇_d, τ̈_d: exact (CasADi, compiled and evaluator) against
the difference stencils (the baseline), measured in the same run.

    python benchmarks/jets.py [--repeat 300]

For each model and target it prints the time of one jet, its ratio to the differences, and the
relative difference of τ̈_d to the differences beside the differences' own Richardson error
estimate (the exact jets agree with them to that estimate). The first row of a model includes no
compilation: compiled libraries are built beforehand (and cached in the cache of flexcert.sim.current_settings()).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flexcert import sim
from flexcert.sim import autodiff


def _cases():
    ur5 = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                        [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
    q6 = np.array([0.1, -1.1, 1.3, -1.5, 1.4, -1.5])
    g6 = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.0] * 6, [0.0] * 6)
    x6 = ur5.task_position(q6)
    two = sim.planar_2r(task="cartesian")
    q2 = np.array([0.2, 1.4])
    g2 = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.0, 45.0], [-7000.0, -3000.0])
    x2 = two.task_position(q2)
    wall = sim.PassiveWall([-1.0, 0.0], offset=-(x2[0] - 0.003), stiffness=5000.0, damping=200.0)
    one = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    g1 = sim.GainSet([1209.0], [76.97], [45.24], [-11209.0])
    return [("single joint, step", one, g1, sim.ConstantTarget([0.2]), sim.NoForce(), np.array([0.15])),
            ("planar 2R, wall contact", two, g2, sim.ConstantTarget(x2 + 0.01), wall, q2),
            ("planar 2R, rest-to-rest", two, g2, sim.RestToRest(x2, x2 + 0.1, 0.8), sim.NoForce(), q2),
            ("UR5, step", ur5, g6, sim.ConstantTarget(x6 + 0.02), sim.NoForce(), q6),
            ("UR5, rest-to-rest", ur5, g6, sim.RestToRest(x6, x6 + 0.05, 0.5), sim.NoForce(), q6)]


def _time(f, repeat):
    f()
    start = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - start) / repeat


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=300)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"compiler: {autodiff.compiler()}; cache: {autodiff.cache_dir()}")
    print(f"{'case':28} {'differences [us]':>17} {'compiled [us]':>14} {'ratio':>6} {'evaluator [us]':>15} "
          f"{'ratio':>6} {'|exact-diff|/|exact|':>21} {'diff. error est.':>17}")
    for name, robot, gains, traj, force, q in _cases():
        n = robot.n
        v = rng.normal(scale=0.5, size=n)
        tau, tau_dot = robot.gravity(q) + rng.normal(scale=2.0, size=n), rng.normal(scale=50.0, size=n)
        a = (robot, gains, traj, force, 0.21, q, v, tau, tau_dot)
        t_diff = _time(lambda: sim.desired_torque_jet(*a, method="differences"), args.repeat)
        exact = sim.desired_torque_jet(*a, method="exact")         # builds (and compiles) once
        t_comp = _time(lambda: sim.desired_torque_jet(*a, method="exact"), args.repeat)
        with sim.configured(compile=False):
            sim.desired_torque_jet(*a, method="exact")
            t_vm = _time(lambda: sim.desired_torque_jet(*a, method="exact"), max(10, args.repeat // 10))
        diff = sim.desired_torque_jet(*a, method="differences")
        rel = float(np.abs(exact.tau_d_ddot - diff.tau_d_ddot).max() / np.abs(exact.tau_d_ddot).max())
        est = sim.desired_torque_jet_error(*a)["relative_tau_d_ddot"]
        print(f"{name:28} {1e6 * t_diff:17.1f} {1e6 * t_comp:14.1f} {t_comp / t_diff:6.2f} {1e6 * t_vm:15.1f} "
              f"{t_vm / t_diff:6.2f} {rel:21.2e} {est:17.2e}   ({exact.backend})")


if __name__ == "__main__":
    main()
