"""How certification scales, side by side in one run.

(a) flexcert certify on the UR5-class arm (examples/ur5_cartesian.toml) in Cartesian
    space over its box with N samples (default 10^5);
(b) the floor: bare Pinocchio evaluation of J and M at the same samples;
(c) the all-samples SDP at 500 samples against constraint generation at 500 samples, and the
    Schur (epigraph) form of the sample LMIs (the default) against the 3n×3n blocks;
(d) peak memory of sampling + the vectorised LMI check at 10^6 samples (in a subprocess).

Targets: (a)/(b) <= 3; (c) constraint generation >= 20x faster; (d) < 1 GB.
Usage: python benchmarks/certify_scale.py [--samples 100000] [--memory-samples 1000000]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from pathlib import Path

import pinocchio as pin

from flexcert import sim
from flexcert import verify
from flexcert.reports import config as cfgmod

ROOT = Path(__file__).resolve().parents[1]


def load():
    cfg = cfgmod.load_config(ROOT / "examples/ur5_cartesian.toml")
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    return robot, gains, cfgmod.build_region(cfg, robot)


def floor(robot, region):
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.tip)
    t0 = time.perf_counter()
    count = 0
    for qs in verify.sample_region(region):
        for q in qs:
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, fid)
            pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            pin.crba(model, data, q)
            count += 1
    return time.perf_counter() - t0, count


def memory_child(samples: int) -> None:
    robot, gains, region = load()
    region.samples = samples
    s = verify.evaluate_samples(robot, gains, region, progress=False)
    A = sim.torque_loop_matrix(robot, gains)
    lmi = verify.solve_lmi(A, s.S[:2000], gains.Kd)
    verify.sample_margins(s.S, lmi.Q)
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--memory-samples", type=int, default=1_000_000)
    ap.add_argument("--memory-child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    robot, gains, region = load()
    region.samples = args.samples
    t0 = time.perf_counter()
    cert = verify.certify(robot, gains, region, progress=False)
    t_cert = time.perf_counter() - t0
    t_floor, count = floor(robot, region)
    print(f"(a) certify UR5 Cartesian, {count} samples: {t_cert:.2f} s  (certified={cert.certified}, "
          f"coverage={cert.coverage}, {len(cert.lmi['critical'])} critical samples, {cert.lmi['iterations']} rounds)")
    print(f"(b) bare Pinocchio J and M at the same samples: {t_floor:.2f} s")
    print(f"    ratio (a)/(b) = {t_cert / t_floor:.2f}   (target <= 3)")
    region.samples = 500
    s = verify.evaluate_samples(robot, gains, region, progress=False)
    A = sim.torque_loop_matrix(robot, gains)
    t0 = time.perf_counter()
    cg = verify.solve_lmi(A, s.S, gains.Kd)
    t_cg = time.perf_counter() - t0
    t0 = time.perf_counter()
    full = verify.solve_lmi(A, s.S, gains.Kd, all_samples=True)
    t_full = time.perf_counter() - t0
    print(f"(c) 500 samples: all-samples SDP {t_full:.2f} s (status {full.status}, gamma {full.gamma:.6g}); "
          f"constraint generation {t_cg:.3f} s (status {cg.status}, gamma {cg.gamma:.6g}, {len(cg.critical)} blocks)")
    print(f"    speed-up {t_full / t_cg:.1f}x (target >= 20); relative gamma difference "
          f"{abs(cg.gamma - full.gamma) / full.gamma:.2e}")
    t0 = time.perf_counter()
    blocks = verify.solve_lmi(A, s.S, gains.Kd, formulation="blocks")
    t_blocks = time.perf_counter() - t0
    print(f"    constraint generation, Schur form ({cg.formulation}) {t_cg:.3f} s vs 3n×3n blocks {t_blocks:.3f} s: "
          f"{t_blocks / t_cg:.1f}x; relative gamma difference {abs(cg.gamma - blocks.gamma) / blocks.gamma:.2e}")
    if args.memory_samples:
        out = subprocess.run([sys.executable, __file__, "--memory-child", str(args.memory_samples)],
                             capture_output=True, text=True, check=True)
        mb = float(out.stdout.strip().splitlines()[-1])
        print(f"(d) peak resident memory at {args.memory_samples} samples: {mb:.0f} MB (target < 1024 MB)")


if __name__ == "__main__":
    main()
