"""The compiled sampled-data loop against its reference, run by run, on a campaign: CPU and outcomes side by side.

    python benchmarks/sampled_reference.py [--runs 20] [--config examples/single_joint_campaign.toml]

Each run of the campaign is computed twice in this process: with the plant between samples and the laws in
generated code (``flexcert.sim.sampled_plant``, ``flexcert.sim.closed_loop.sampled_law_function``), and on the
reference path (``solve_ivp`` on the Python right-hand side, the controllers' Python ``output``). Prints the CPU per
run of each, the records whose verdicts differ (they must not) and the largest relative difference of each number.
The 200 runs of the example take about 9 minutes.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from flexcert.reports import cli as _cli

_cli._single_threaded_blas()      # as `flexcert campaign` runs (before numpy loads)

ROOT = Path(__file__).resolve().parents[1]
VERDICTS = ("linear_stable", "diverged", "settled", "observed_stable", "agrees", "torque_limit_hit", "force_in_window",
            "message")


def _runs(payload, indices, reference: bool) -> tuple[list, float]:
    from flexcert.reports import campaign
    from flexcert.sim import closed_loop, sampled_plant

    saved = sampled_plant.plant_step_function, closed_loop.compiled_law
    if reference:
        sampled_plant.plant_step_function = lambda plant, scenario: None
        closed_loop.compiled_law = lambda controller, scenario: None
    try:
        start = time.process_time()
        records = [campaign.campaign_run(*payload, i) for i in indices]
        return records, time.process_time() - start
    finally:
        sampled_plant.plant_step_function, closed_loop.compiled_law = saved


def _compare(fast: list, ref: list) -> tuple[list, dict]:
    mismatches, worst = [], {}
    for a, b in zip(fast, ref):
        for ra, rb in zip(a["results"], b["results"]):
            for key, value in ra.items():
                other = rb[key]
                if key in VERDICTS:
                    if value != other:
                        mismatches.append((a["index"], ra["controller"], key, value, other))
                elif isinstance(value, float) and isinstance(other, float) and math.isfinite(value) and \
                        math.isfinite(other):
                    diff = abs(value - other) / abs(other) if abs(other) > 1e-6 else abs(value - other)
                    if diff > worst.get(key, (-1.0,))[0]:
                        worst[key] = (diff, a["index"], ra["controller"])
    return mismatches, worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--config", default=str(ROOT / "examples" / "single_joint_campaign.toml"))
    args = parser.parse_args()
    from flexcert.reports import campaign, config

    payload = campaign._payload(config.load_config(args.config))
    campaign.campaign_run(*payload, 0)                       # build and load the compiled functions first
    indices = range(args.runs)
    fast, t_fast = _runs(payload, indices, reference=False)
    ref, t_ref = _runs(payload, indices, reference=True)
    errors = [r["index"] for r in fast + ref if r["error"]]
    mismatches, worst = _compare(fast, ref)
    print(f"{args.runs} runs of {Path(args.config).name}")
    print(f"{'path':44} {'CPU [s]':>9} {'per run [s]':>12} {'ratio':>7}")
    print(f"{'reference (solve_ivp, Python laws) (baseline)':44} {t_ref:9.2f} {t_ref / args.runs:12.3f} {1.0:7.2f}")
    print(f"{'compiled (plant steps and laws in C)':44} {t_fast:9.2f} {t_fast / args.runs:12.3f} {t_fast / t_ref:7.3f}")
    print(f"records with an error: {errors or 'none'}")
    print(f"verdicts that differ: {len(mismatches)}" + "".join(f"\n  {m}" for m in mismatches[:10]))
    for key, (diff, index, controller) in sorted(worst.items(), key=lambda kv: -kv[1][0]):
        print(f"  {key:22} largest relative difference {diff:.2e} (run {index}, {controller})")


if __name__ == "__main__":
    main()
