"""The campaign report: an outcome histogram, prediction against outcome over the sampled
parameters, and the worst runs with the configs that replay them (HTML, from the campaign JSON alone)."""

from __future__ import annotations

import math

import matplotlib.ticker
import numpy as np

from .figures import figure_svg, plt

__all__ = ["campaign_figures", "render_campaign_html", "replay_configs", "varied_parameter"]

_OUTCOME_COLOURS = {"stable": "#1e7b34", "growing": "#d08000", "diverged": "#b3261e"}


def _outcome(o: dict) -> str:
    return "stable" if o["observed_stable"] else ("diverged" if o["diverged"] else "growing")


def varied_parameter(d: dict) -> tuple[str, list]:
    """The sampled parameter to plot against, as ``(name, value per run)``: the first
    ``[campaign.plant]`` quantity with a distribution (the mean over joints for per-joint ones),
    else the first ``[campaign.initial]`` one, else the force magnitude, else the run index."""
    runs = [r for r in d["runs"] if r.get("parameters")]
    camp = d["campaign"]
    names = [k for k, v in camp["plant"].items() if v["kind"] != "fixed"] + \
        [k for k, v in camp["initial"].items() if v["kind"] != "fixed"]
    for name in names:
        if all(name in r["parameters"] for r in runs):
            return name, [float(np.mean(r["parameters"][name])) for r in runs]
    if camp.get("force") and runs and all(r["parameters"].get("force") for r in runs):
        return "force magnitude", [r["parameters"]["force"]["magnitude"] for r in runs]
    return "run index", [r["index"] for r in runs]


def _histogram(d):
    ctl = list(d["summary"]["controllers"])
    fig, axes = plt.subplots(1, len(ctl), figsize=(4.2 * len(ctl), 3.0), squeeze=False, constrained_layout=True)
    for ax, name in zip(axes[0], ctl):
        outs = [o for r in d["runs"] for o in r["results"] if o["controller"] == name]
        err = np.array([o["max_error"] if o["max_error"] is not None else np.nan for o in outs], dtype=float)
        finite = err[np.isfinite(err) & (err > 0)]
        if finite.size == 0:
            continue
        log = finite.max() > 10 * finite.min()           # a linear axis within a decade (readable ticks)
        bins = np.geomspace(finite.min() * 0.9, finite.max() * 1.1, 25) if log else \
            np.linspace(finite.min() * 0.9, finite.max() * 1.1, 25)
        stacks = [[e for e, o in zip(err, outs) if _outcome(o) == k and np.isfinite(e) and e > 0]
                  for k in _OUTCOME_COLOURS]
        ax.hist(stacks, bins=bins, stacked=True, color=list(_OUTCOME_COLOURS.values()),
                label=[f"{k} ({len(s)})" for k, s in zip(_OUTCOME_COLOURS, stacks)])
        if log:
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("max task error |e| (m or rad)")
        ax.set_ylabel("runs")
        ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    return fig


def _prediction(d):
    ctl = list(d["summary"]["controllers"])
    pname, pvals = varied_parameter(d)
    runs = [r for r in d["runs"] if r.get("parameters")]
    fig, axes = plt.subplots(1, len(ctl), figsize=(4.2 * len(ctl), 3.2), squeeze=False, constrained_layout=True)
    for ax, name in zip(axes[0], ctl):
        for r, x in zip(runs, pvals):
            for o in r["results"]:
                if o["controller"] != name:
                    continue
                y = o["growth_rate"] if o["growth_rate"] is not None and math.isfinite(o["growth_rate"]) else np.nan
                ax.scatter([x], [y], s=16, color=_OUTCOME_COLOURS[_outcome(o)], marker="o" if o["agrees"] else "x",
                           linewidths=1.2)
        ax.axhline(0.0, color="k", lw=0.8)
        per_joint = pname in ("stiffness_scale", "motor_inertia_scale", "torque_offset", "q0_offset") and \
            len(runs) and np.size(runs[0]["parameters"][pname]) > 1
        ax.set_xlabel(pname + (" (mean over joints)" if per_joint else ""))
        ax.set_ylabel("predicted growth rate (1/s)")
        ax.set_title(f"{name}: agreement {d['summary']['controllers'][name]['agreement']:.0%}"
                     if d['summary']['controllers'][name]['agreement'] is not None else name, fontsize=9)
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=f"observed {k}") for k, c in _OUTCOME_COLOURS.items()]
    handles.append(plt.Line2D([], [], marker="x", ls="", color="k", label="prediction disagrees"))
    axes[0][-1].legend(handles=handles, fontsize=7)
    return fig


def campaign_figures(d: dict) -> list[dict]:
    """``[{"key", "caption", "svg"}]`` of a campaign dict (``CampaignResult.to_dict()``)."""
    if not any(r.get("results") for r in d["runs"]):
        return []
    pname, _ = varied_parameter(d)
    return [
        {"key": "outcomes", "svg": figure_svg(_histogram(d)),
         "caption": "Outcome histogram: the largest task error of each run, coloured by the nonlinear outcome "
                    "(stable: settled or decaying; growing: the joint-speed envelope grows over the last two "
                    "windows; diverged: the simulation left its bounds)."},
        {"key": "prediction", "svg": figure_svg(_prediction(d)),
         "caption": f"Prediction against outcome over the sampled {pname}: the growth rate of the implemented "
                    "loop linearized at the set-point pose for each run's plant (> 0 predicts instability), "
                    "coloured by the observed outcome; × marks a run where prediction and outcome disagree."},
    ]


def replay_configs(d: dict, base_data: dict) -> dict:
    """``{index: TOML text}`` of the worst runs: the config ``flexcert simulate`` replays each with."""
    from .campaign import run_config
    from .config import Config
    from .schema import toml_dumps

    cfg = Config(base_data, None, "")
    by_index = {r["index"]: r for r in d["runs"]}
    out = {}
    for c in d["summary"]["controllers"].values():
        for w in c["worst"]:
            rec = by_index.get(w["index"])
            if rec and rec.get("parameters") and w["index"] not in out:
                out[w["index"]] = (f"# flexcert campaign run {w['index']} (seed {d['campaign']['seed']}): "
                                   f"flexcert simulate THIS.toml replays it\n" + toml_dumps(run_config(cfg, rec["parameters"])))
    return out


def render_campaign_html(d: dict, replays: dict | None = None) -> str:
    """The campaign report as one self-contained HTML page."""
    import jinja2
    from importlib import resources

    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    env.filters["num"] = lambda x, fmt="%.4g": "—" if x is None else fmt % x
    env.filters["pct"] = lambda x: "—" if x is None else f"{100 * x:.1f} %"
    template = env.from_string(resources.files("flexcert.reports.templates").joinpath("campaign.html.j2")
                               .read_text(encoding="utf-8"))
    from .campaign import SETTLED_SPEED, campaign_verdict

    return template.render(d=d, figures=campaign_figures(d), replays=replays or {}, verdict=campaign_verdict(d["summary"]),
                           settled_speed=SETTLED_SPEED)
