"""Campaign throughput: runs per second and per CPU second in-process, with a 1-worker and a 2-worker Dask
LocalCluster, and the Dask overhead per task, all measured in the same run.

    python benchmarks/campaign_throughput.py [--runs 16] [--duration 0.5] [--noop 200]

The campaign is examples/single_joint_campaign.toml (SP and decoupling at 1 kHz with one sample of
delay) shortened to ``--duration`` seconds of simulated time. Ratios are against the in-process
run (the baseline). The overhead per task is the wall time of ``--noop`` tasks that return at
once, divided by their number, on the 2-worker cluster (cluster start-up excluded). The CPU is this
process's and its children's (``getrusage``: the workers count once their cluster has stopped and they are
reaped), so a cluster's row includes its start-up and its workers' imports.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from flexcert.reports import cli as _cli

_cli._single_threaded_blas()    # as `flexcert campaign` runs (before numpy loads): idle OpenBLAS threads spin

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "single_joint_campaign.toml"


def _noop(config_json, config_path, sha256, index, runs=None, seed=None):
    return {"index": index, "parameters": None, "results": [], "wall_time": 0.0, "error": None}


def _cpu() -> float:
    """User + system CPU seconds of this process and of its reaped children."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--noop", type=int, default=200)
    args = parser.parse_args()
    from flexcert.reports import campaign, config

    text = EXAMPLE.read_text().replace("duration = 2.0", f"duration = {args.duration}")
    cfg = config.parse_config(text, EXAMPLE)
    rows = []
    for label, workers in (("in-process (baseline)", 1), ("LocalCluster, 1 worker", None), ("LocalCluster, 2 workers", 2)):
        start, cpu = time.perf_counter(), _cpu()
        if workers is None:      # a one-worker cluster: the cost of Dask itself
            from distributed import Client, LocalCluster

            with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cl, Client(cl) as client:
                start = time.perf_counter()
                res = campaign.run_campaign(cfg, runs=args.runs, client=client)
                wall = time.perf_counter() - start
        else:
            res = campaign.run_campaign(cfg, runs=args.runs, workers=workers)
            wall = time.perf_counter() - start
        rows.append((label, wall, _cpu() - cpu, res))
    base = rows[0][1]
    print(f"{args.runs} runs of {args.duration} s simulated time, both controllers, 1 kHz + 1 delay")
    print(f"{'how':28} {'wall [s]':>9} {'runs/s':>8} {'speed-up':>9} {'CPU [s]':>9} {'runs/CPU s':>11}")
    for label, wall, cpu, res in rows:
        print(f"{label:28} {wall:9.2f} {args.runs / wall:8.2f} {base / wall:9.2f} {cpu:9.2f} {args.runs / cpu:11.2f}")
    print("(the 2-worker wall time includes starting the cluster, the 1-worker cluster's does not; the CPU of both\n"
          " cluster rows includes it)")
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cl, Client(cl) as client:
        campaign.run_campaign(cfg, runs=4, client=client, task=_noop)          # warm the workers
        start = time.perf_counter()
        campaign.run_campaign(cfg, runs=args.noop, client=client, task=_noop)
        per_task = (time.perf_counter() - start) / args.noop
    mean_run = rows[0][3].summary["mean_run_time"]
    print(f"Dask overhead per task (2 workers, no-op tasks): {1e3 * per_task:.2f} ms "
          f"= {per_task / mean_run:.4f} of one run ({mean_run:.3f} s)")


if __name__ == "__main__":
    main()
