"""Rigorous box coverage (DESIGN §6): cells, time and the worst margin, side by side with a baseline.

For each case the script certifies with coverage and prints the cells evaluated and covered, the
coverage time, the proven lower bounds (σ_min(J), σ_min(G) − 1 for N ≻ 0, |cos β| for the Euler
chart), and the ratio of the coverage time to the baseline measured in the same run: evaluating
the same number of configurations as plain samples (J, M, S at each point), i.e. what a
samples-only check of that many points costs.

Cases: the planar 2R Cartesian box of examples/planar_2r.toml; the UR5-class arm (builtin:ur5,
ZYX pose task) on boxes of half-width 0.03 and 0.06 rad around the example's q0, and the shipped
example's full box (half-widths 0.3 rad) at the back-offs κ = 1 and 2 (the example uses 2); the
Panda example (±0.1 rad) and its box doubled (±0.2 rad).

Workers: the same coverage (the certified Q of a box) in this process and on a warm local Dask cluster of W worker
processes (verify/distributed.py, as `flexcert certify --workers W` runs it): cells per second, the speedup, and
whether the cell tree and margins are the same (they must be). The cluster's start and the workers' first imports
are timed apart (a command pays them once). Each worker is one process on one thread (Dask sets its BLAS to one
thread); run the script with OMP_NUM_THREADS=1 for a one-core baseline (else this process's BLAS already uses
every core for the batched matrix products, and a 2-core machine has nothing left to spread).

Usage: python benchmarks/box_coverage.py [--full-budget 300000] [--quick] [--workers 2] [--scaling-only]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from flexcert import sim, verify
from flexcert.reports import config as cfgmod

ROOT = Path(__file__).resolve().parents[1]


def _example(name):
    cfg = cfgmod.load_config(ROOT / "examples" / name)
    robot = cfgmod.build_robot(cfg)
    return robot, cfgmod.build_gains(cfg, robot), cfgmod.build_region(cfg, robot), cfgmod.certify_options(cfg)


def _baseline(robot, gains, region, count):
    """Seconds to evaluate ``count`` plain samples of the box (the per-point work of a samples-only check)."""
    rng = np.random.default_rng(0)
    qs = rng.uniform(region.q_min, region.q_max, (max(count, 1), robot.n))
    start = time.perf_counter()
    for chunk in np.array_split(qs, max(1, count // 4096)):
        verify.evaluate_chunk(robot, gains, chunk)
    return time.perf_counter() - start


def run(label, robot, gains, region, **options):
    cert = verify.certify(robot, gains, region, **options)
    cov = cert.region["coverage"]
    base = _baseline(robot, gains, region, cov["evaluated_cells"])
    print(f"{label}: verdict {cert.verdict}, coverage {cert.coverage}; {cov['evaluated_cells']} cells evaluated, "
          f"{cov['covered_cells']} covered in {cov['elapsed']:.2f} s "
          f"({cov['elapsed'] / max(base, 1e-9):.1f}x the {base:.2f} s of as many plain samples)")
    print(f"    σ_min(J) ≥ {cov['sigma_lower']:.4g}, σ_min(G) − 1 ≥ {cov['margin_lower']:.4g}, "
          f"|cos β| ≥ {cov['chart_lower']:.4g}; γ = {cert.gamma:.4g}"
          + (f", c* = {cert.attraction.c_star:.4g}" if cert.attraction and cert.attraction.c_star else "")
          + f"; {cov['reason']}")
    return cert


def scaling(label, robot, gains, region, workers, **options) -> None:
    """Cells per second of one coverage in this process and on ``workers`` Dask workers, side by side."""
    from flexcert.verify import coverage
    from flexcert.verify.distributed import DaskCellMap, dask_client

    cert = verify.certify(robot, gains, region, **dict(options, max_cells=1, accept_samples=True))
    args = (robot, gains.Dd, cert.Q, region.q_min, region.q_max, cert.region["sigma_floor"],
            options.get("max_cells", 50000))
    start = time.perf_counter()
    here = coverage.cover_box(*args)
    t_here = time.perf_counter() - start
    print(f"{label}: {here.evaluated_cells} cells evaluated ({here.coverage}); this process {t_here:.2f} s, "
          f"{here.evaluated_cells / t_here:.0f} cells/s")
    for w in workers:
        start = time.perf_counter()
        with dask_client(workers=w) as (client, how):
            cells = DaskCellMap(client, how)
            coverage.cover_box(robot, gains.Dd, cert.Q, region.q_min, region.q_max, cert.region["sigma_floor"], 2)
            warm = time.perf_counter() - start            # the cluster's start and the workers' first imports
            start = time.perf_counter()
            there = coverage.cover_box(*args, cell_map=cells)
            t = time.perf_counter() - start
        same = (there.cells, there.covered_cells, there.evaluated_cells, there.margin_lower, there.sigma_lower) == \
            (here.cells, here.covered_cells, here.evaluated_cells, here.margin_lower, here.sigma_lower)
        print(f"    {how}: {t:.2f} s, {there.evaluated_cells / t:.0f} cells/s, {t_here / t:.2f}x this process "
              f"(start and first imports {warm:.1f} s apart); same cells and margins: {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full-budget", type=int, default=300000, help="cell budget of the full UR5 and Panda boxes")
    ap.add_argument("--quick", action="store_true", help="only the small boxes")
    ap.add_argument("--workers", type=int, nargs="*", default=[2], help="Dask worker counts of the scaling rows")
    ap.add_argument("--scaling-only", action="store_true", help="only the workers' rows")
    args = ap.parse_args()
    robot, gains, region, opts = _example("ur5_cartesian.toml")
    q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    scaling("UR5 ±0.2 rad box, workers", robot, gains, verify.Box(q0 - 0.2, q0 + 0.2, samples=2000), args.workers,
            **dict(opts, region_backoff=2.0))
    if not args.quick:
        scaling("UR5 example box (±0.3 rad), workers", robot, gains, region, args.workers,
                **dict(opts, max_cells=args.full_budget))
    if args.scaling_only:
        return
    robot, gains, region, opts = _example("planar_2r.toml")
    run("planar 2R example box", robot, gains, region, **opts)
    robot, gains, region, opts = _example("ur5_cartesian.toml")
    q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    for half, backoff in ((0.03, 1.0), (0.06, 3.0)):
        run(f"UR5 ±{half} rad box (region_backoff {backoff})", robot, gains,
            verify.Box(q0 - half, q0 + half, samples=200), region_backoff=backoff)
    if args.quick:
        return
    for backoff in (2.0, 1.0):
        run(f"UR5 example box (±0.3 rad, region_backoff {backoff:g})", robot, gains, region,
            **dict(opts, region_backoff=backoff, max_cells=args.full_budget))
    robot, gains, region, opts = _example("panda_cartesian.toml")
    run("Panda example box (±0.1 rad)", robot, gains, region, **opts)
    c, h = 0.5 * (region.q_min + region.q_max), 0.5 * (region.q_max - region.q_min)
    run("Panda box doubled (±0.2 rad)", robot, gains, verify.Box(c - 2 * h, c + 2 * h, samples=region.samples),
        **dict(opts, max_cells=args.full_budget))


if __name__ == "__main__":
    main()
