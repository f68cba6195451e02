"""How certification scales, side by side in one run.

(a) certify on the UR5-class arm (examples/ur5_cartesian.toml, its options: κ = 2) with N samples
    (default 10^5), the per-sample pipeline: sampling, J and M, S, σ(J), Λ bounds, the SDP by
    constraint generation (and the infimum), float re-checks, exact re-check, γ at rest, margins —
    with the box coverage given one cell (it does not depend on N; benchmarks/box_coverage.py times it)
    and accept_samples, so that every later stage runs;
    per sample: the slope between N/10 and N samples;
(b) the floor: the compiled batch evaluation of J and M at the same samples (sim.autodiff.batch_kinematics, what
    the per-sample pass calls), and bare Pinocchio from Python beside it;
(c) the all-samples SDP at 500 samples against constraint generation at 500 samples, and the
    Schur (epigraph) form of the sample LMIs (the default) against the 3n×3n blocks;
(d) peak resident memory of the same certify at 10^6 samples (in a subprocess, after a certify at 10^3 that loads
    the compiled kernels).
(e) for reference: certify as `flexcert certify examples/ur5_cartesian.toml` runs it (box coverage).
(f) the per-sample eigenvalue kernel (verify.spectra) against numpy's batched eigvalsh (LAPACK) on the
    JᵀJ of 32 768 samples of the same region: µs per matrix, one extreme and both.

Targets: (a) / the compiled floor (b) <= 5 (3 the goal), in total and per sample; (c) constraint generation >= 20x
faster; (d) < 600 MB.
Usage: python benchmarks/certify_scale.py [--samples 100000] [--memory-samples 1000000] [--no-full]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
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


def options(**extra):
    cfg = cfgmod.load_config(ROOT / "examples/ur5_cartesian.toml")
    out = cfgmod.certify_options(cfg)
    out.update(extra)
    return out


def pipeline(robot, gains, region, samples: int):
    """certify's per-sample pipeline at ``samples`` samples: (seconds, certificate)."""
    region.samples = samples
    t0 = time.perf_counter()
    cert = verify.certify(robot, gains, region, progress=False, **options(max_cells=1, accept_samples=True))
    return time.perf_counter() - t0, cert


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


def compiled_floor(robot, region):
    qs = [q for q in verify.sample_region(region)]
    batch = sim.autodiff.batch_kinematics(robot)
    if batch is None:
        return None
    batch(qs[0])
    t0 = time.perf_counter()
    for chunk in qs:
        batch(chunk)
    return time.perf_counter() - t0


def eigenvalue_kernel(robot, region):
    """(f): µs per 6×6 matrix for eigvalsh, the kernel's λ_min and its [λ_min, λ_max]; the largest difference."""
    region.samples = 32768
    qs = np.concatenate(list(verify.sample_region(region)))
    _, Js, _ = robot.kinematics_mass_batch(qs)
    G = np.swapaxes(Js, 1, 2) @ Js
    out = {}
    for name, fn in [("eigvalsh", np.linalg.eigvalsh), ("smallest", verify.smallest_eigenvalues),
                     ("range", verify.eigenvalue_range)]:
        fn(G[:10])
        t0 = time.perf_counter()
        out[name] = (fn(G), (time.perf_counter() - t0) / len(G) * 1e6)
    ref = out["eigvalsh"][0]
    diff = max(float(np.max(np.abs(out["smallest"][0] - ref[:, 0]))), float(np.max(np.abs(out["range"][0] - ref[:, [0, -1]]))))
    return {k: v[1] for k, v in out.items()}, diff / float(np.max(ref))


def memory_child(samples: int) -> None:
    robot, gains, region = load()
    pipeline(robot, gains, region, 1000)
    seconds, cert = pipeline(robot, gains, region, samples)
    print(seconds, cert.verdict)
    print(peak_resident_mb())


def peak_resident_mb() -> float:
    """This process's peak resident memory in MB: VmHWM of /proc/self/status where there is one. Linux keeps
    getrusage's ru_maxrss across fork and exec, so in a child of a large parent it reports the parent's peak."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--memory-samples", type=int, default=1_000_000)
    ap.add_argument("--memory-child", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--no-full", action="store_true", help="skip (e), the certify with box coverage")
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    robot, gains, region = load()
    pipeline(robot, gains, region, 1000)                         # compile and load once
    small = max(args.samples // 10, 1)
    t_small, _ = pipeline(robot, gains, region, small)
    t_cert, cert = pipeline(robot, gains, region, args.samples)
    t_floor, count = floor(robot, region)
    region.samples = small
    t_floor_small, count_small = floor(robot, region)
    region.samples = args.samples
    t_compiled = compiled_floor(robot, region)
    region.samples = small
    t_compiled_small = compiled_floor(robot, region)
    region.samples = args.samples
    per_sample = (t_cert - t_small) / (count - count_small)
    per_floor = (t_floor - t_floor_small) / (count - count_small)
    print(f"(a) certify UR5 Cartesian, {count} samples, the per-sample pipeline: {t_cert:.2f} s  (verdict {cert.verdict}, "
          f"{len(cert.lmi.critical)} critical samples, {cert.lmi.iterations} rounds); at {count_small}: "
          f"{t_small:.2f} s; per extra sample {per_sample * 1e6:.2f} µs")
    if t_compiled is None:
        print("(b) the compiled J, M: n/a (no compiler)")
    else:
        per_compiled = (t_compiled - t_compiled_small) / (count - count_small)
        print(f"(b) the compiled J and M of the per-sample pass at the same samples: {t_compiled:.3f} s "
              f"({per_compiled * 1e6:.2f} µs per extra sample)")
        print(f"    ratio (a)/(b) = {t_cert / t_compiled:.1f} total, {per_sample / per_compiled:.1f} per sample   "
              f"(required <= 5, goal 3)")
    print(f"    for reference, bare Pinocchio J and M from Python: {t_floor:.2f} s ({per_floor * 1e6:.2f} µs per "
          f"sample); (a) is {t_cert / t_floor:.2f}x that, {per_sample / per_floor:.2f}x per sample")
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
        lines = out.stdout.strip().splitlines()
        mb = float(lines[-1])
        print(f"(d) peak resident memory of certify at {args.memory_samples} samples: {mb:.0f} MB (target < 600 MB); "
              f"{float(lines[-2].split()[0]):.1f} s")
    times, rel = eigenvalue_kernel(robot, region)
    print(f"(f) 6×6 JᵀJ: eigvalsh {times['eigvalsh']:.2f} µs, kernel λ_min {times['smallest']:.2f} µs "
          f"({times['eigvalsh'] / times['smallest']:.1f}x), both ends {times['range']:.2f} µs; largest difference "
          f"{rel:.1e} of the largest eigenvalue")
    if not args.no_full:
        cfg = cfgmod.load_config(ROOT / "examples/ur5_cartesian.toml")
        t0 = time.perf_counter()
        full = cfgmod.certify_config(cfg, robot, gains)
        print(f"(e) flexcert certify examples/ur5_cartesian.toml ({full.region['samples']} samples, box coverage): "
              f"{time.perf_counter() - t0:.1f} s, verdict {full.verdict}, coverage {full.coverage}")


if __name__ == "__main__":
    main()
