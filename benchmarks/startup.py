"""Start-up time of the command line and of ``import flexcert``, against a bare interpreter in the same run;
then the CPU of whole commands on the examples, split into the imports they need and the rest.

    python benchmarks/startup.py [--repeat 7] [--baseline-python OTHER/bin/python]

``--baseline-python``: an interpreter with another flexcert installed (an older main, e.g. a clone in a venv made
with ``--system-site-packages`` and ``pip install --no-deps -e``): the CPU rows are measured with both,
side by side, in the same run.

Prints the median wall time of each command and its ratio to ``python -c pass``
(the floor no Python program beats). ``import flexcert.reports.cli`` loads only
``os`` and ``sys``; the heavy libraries (numpy, cvxpy, Pinocchio) load when a
command needs them, and the last rows show what that costs (the last one adds numba and the
cached kernels of certify's per-sample pass, ``verify.spectra``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _median_time(cmd: list[str], repeat: int) -> float:
    subprocess.run(cmd, capture_output=True, check=True)          # warm the file cache
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _median_cpu(cmd: list[str], repeat: int, codes=(0,)) -> float:
    """Median user + system CPU seconds of a child process (``os.wait4``: that child alone)."""
    cpu = []
    for _ in range(repeat + 1):                                    # the first run warms caches, not counted
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in codes:
            raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}")
        cpu.append(usage.ru_utime + usage.ru_stime)
    return statistics.median(cpu[1:])


def _cpu_rows(py: str, typo: Path) -> list:
    sim = ROOT / "examples" / "ur5_cartesian.toml"
    return [("python -c pass", [py, "-c", "pass"], (0,)),
            ("import numpy, scipy.integrate, casadi, pinocchio (simulate's floor)",
             [py, "-c", "import numpy, scipy.integrate, casadi, pinocchio"], (0,)),
            ("flexcert simulate examples/ur5_cartesian.toml", [py, "-m", "flexcert", "simulate", str(sim)], (0,)),
            ("flexcert certify, a config with a typo'd key (exit 2)", [py, "-m", "flexcert", "certify", str(typo)], (2,))]


def cpu_table(repeat: int, baseline: str | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        typo = Path(tmp, "typo.toml")
        typo.write_text((ROOT / "examples" / "single_joint.toml").read_text().replace("samples", "sampels", 1))
        print(f"\n{'CPU of a whole process (user + sys)':72} {'this [s]':>9}" + (f" {'baseline [s]':>13} {'ratio':>6}"
                                                                                if baseline else ""))
        for (name, cmd, codes), other in zip(_cpu_rows(sys.executable, typo),
                                              _cpu_rows(baseline, typo) if baseline else [None] * 4):
            this = _median_cpu(cmd, repeat, codes)
            line = f"{name:72} {this:9.2f}"
            if other is not None:
                old = _median_cpu(other[1], repeat, codes)
                line += f" {old:13.2f} {this / old:6.2f}"
            print(line)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline-python", metavar="PYTHON", help="an interpreter with another flexcert installed")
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
    cpu_table(args.repeat, args.baseline_python)


if __name__ == "__main__":
    main()
