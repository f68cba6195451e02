"""Start-up time of the command line and of ``import flexcert``, against a bare interpreter in the same run.

    python benchmarks/startup.py [--repeat 7]

Prints the median wall time of each command and its ratio to ``python -c pass``
(the floor no Python program beats). ``import flexcert.reports.cli`` loads only
``os`` and ``sys``; the heavy libraries (numpy, cvxpy, Pinocchio) load when a
command needs them, and the last rows show what that costs (the last one adds numba and the
cached kernels of certify's per-sample pass, ``verify.spectra``).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time


def _median_time(cmd: list[str], repeat: int) -> float:
    subprocess.run(cmd, capture_output=True, check=True)          # warm the file cache
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    py = sys.executable
    flexcert = shutil.which("flexcert") or "flexcert"
    cases = [("python -c pass (baseline)", [py, "-c", "pass"]),
             ("python -c 'import flexcert'", [py, "-c", "import flexcert"]),
             ("flexcert --version", [flexcert, "--version"]),
             ("flexcert --help", [flexcert, "--help"]),
             ("python -m flexcert --help", [py, "-m", "flexcert", "--help"]),
             ("import numpy, cvxpy, pinocchio (what a command loads)", [py, "-c", "import numpy, cvxpy, pinocchio"]),
             ("import flexcert.verify (what certify loads)", [py, "-c", "import flexcert.verify"]),
             ("... and the first calls of its numba kernels (cached code)",
              [py, "-c", "import numpy; from flexcert.verify import spectra; "
                         "spectra.sample_pass(numpy.ones((1, 6, 6)), numpy.eye(6)[None], numpy.eye(6)); "
                         "spectra.smallest_eigenvalues(numpy.eye(2)[None])"])]
    base = None
    print(f"{'command':56} {'median [ms]':>12} {'ratio':>7}")
    for name, cmd in cases:
        t = _median_time(cmd, args.repeat)
        base = base or t
        print(f"{name:56} {1e3 * t:12.1f} {t / base:7.2f}")


if __name__ == "__main__":
    main()
