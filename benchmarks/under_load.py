"""Run a command on a loaded machine: busy processes keep the load average near a target while it runs.

    python benchmarks/under_load.py --load 9 -- python -m pytest -q -n 2

Issue 28 asks the README's test command to pass at load ~10 (tests synchronise on signals, never on sleeps
racing start-up). The busy processes are pure-Python loops at normal priority, ``load - 1`` of them besides the
command itself (a command that runs two busy processes, as the suite with ``-n 2`` does, brings the load to
``load + 1``); the script prints the command's exit code, its wall time and the 1-minute load average sampled
every 5 s while it ran (from ``/proc/loadavg``), and exits with the command's code.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import threading
import time


def _busy(stop) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def _load_average() -> float:
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load", type=int, default=10, help="target load average (busy processes + 1)")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- then the command")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command after --")
    stop = mp.Event()
    workers = [mp.Process(target=_busy, args=(stop,), daemon=True) for _ in range(max(0, args.load - 1))]
    for w in workers:
        w.start()
    samples, done = [], threading.Event()

    def sample():
        while not done.wait(5.0):
            samples.append(_load_average())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    start = time.perf_counter()
    try:
        code = subprocess.call(command, env=os.environ.copy())
    finally:
        elapsed = time.perf_counter() - start
        done.set()
        stop.set()
        for w in workers:
            w.join(5.0)
    mean = sum(samples) / len(samples) if samples else float("nan")
    print(f"under_load: exit {code} in {elapsed:.0f} s with {len(workers)} busy processes on {os.cpu_count()} cores; "
          f"1-minute load average {min(samples, default=float('nan')):.1f}–{max(samples, default=float('nan')):.1f} "
          f"(mean {mean:.1f}, {len(samples)} samples)", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
