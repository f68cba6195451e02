"""The ``flexcert`` command line: a thin layer over the public API.

Exit codes: 0 certified / ok, 1 not certified (or a simulation diverged),
2 bad input (one line on stderr naming the field, no traceback, nothing
written), 70 internal error (a bug: the traceback is shown), 130 interrupted.

Nothing but ``os`` and ``sys`` is imported with this module, and everything runs
inside :func:`main`'s handler, so an interrupt at any moment after start-up ends
with exit code 130 and one line. numpy, cvxpy and Pinocchio load when a command
needs them, so ``flexcert --help`` is fast.
"""

from __future__ import annotations

import os
import sys

__all__ = ["main", "console_main", "EXIT_CODES"]

EXIT_CODES = {0: "certified / every simulation bounded / done / check: the certificate is valid",
              1: "not certified (the failed conditions on stderr), a simulation diverged, a campaign run was "
                 "unstable or failed, or check/report: the certificate is invalid (the failed check on stderr)",
              3: "samples-only: every condition passed at the samples, but that is evidence, not a proof "
                 "([verify] accept_samples = true)",
              2: "bad input: one line on stderr naming the field; nothing is written",
              70: "internal error: a bug in flexcert (the traceback is printed; please report it)",
              130: "interrupted (Ctrl-C): no partial file is left"}

SIMULATION_FORMAT = "flexcert-simulation/1"
TUNING_FORMAT = "flexcert-tuning/1"
CHECK_FORMAT = "flexcert-check/1"


_EPILOG = "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES.items()) + \
    "\n\nThe config keys are documented in docs/configuration.md; `flexcert init` writes a starter config."


def _sub(sub, name, help_text, description):
    import argparse

    return sub.add_parser(name, help=help_text, description=description, epilog=_EPILOG,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _quiet(p):
    p.add_argument("-q", "--quiet", action="store_true",
                   help="print only the one-line verdict (no tables, progress or warnings)")


def _parser():
    """The argument parser (``argparse`` is imported here, inside :func:`main`'s interrupt handler)."""
    import argparse

    from flexcert._version import __version__

    class _Parser(argparse.ArgumentParser):
        def error(self, message):  # one line, exit 2
            self.exit(2, f"flexcert: error: {message}\n")

    p = _Parser(prog="flexcert", description="Stability certificates, tuning and simulation for decoupling-based "
                                             "impedance control of flexible-joint robots.",
                epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"flexcert {__version__}", help="print the version")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    c = _sub(sub, "certify", "certify a gain set: torque loop, region, LMI, exact re-check",
             "Certify a gain set: the torque loop, the region, the LMIs (cvxpy + Clarabel), float and exact re-checks.")
    c.add_argument("config", help="config file (TOML); see docs/configuration.md")
    c.add_argument("--json", metavar="F", help="write the certificate JSON (the source of truth of the reports)")
    c.add_argument("--html", metavar="F", help="write the HTML report (implies --simulate and --analyses)")
    c.add_argument("--pdf", metavar="F", help="write the PDF report (implies --simulate and --analyses)")
    c.add_argument("--simulate", action="store_true", help="embed the simulations of [simulation] in the JSON")
    c.add_argument("--analyses", action="store_true",
                   help="embed the report's analyses in the JSON: the singular-perturbation scan and, with "
                        "[controller] or [plant], the stability maps (not part of the certificate)")
    cw = c.add_mutually_exclusive_group()
    cw.add_argument("--workers", type=int, metavar="W", default=1,
                    help="evaluate the box coverage's cells on a local Dask cluster of W worker processes (default "
                         "1: in this process); the certificate is the same")
    cw.add_argument("--scheduler", metavar="ADDRESS", help="evaluate them on an existing Dask cluster "
                                                           "(tcp://host:8786)")
    _quiet(c)
    r = _sub(sub, "report", "render the HTML/PDF report of a saved certificate JSON",
             "Render the report of a certificate JSON written by `flexcert certify --json`, after `flexcert check` "
             "passes it (a certificate that fails the check is refused, exit 1).")
    r.add_argument("certificate", help="certificate JSON")
    r.add_argument("--html", metavar="F", help="write the HTML report")
    r.add_argument("--pdf", metavar="F", help="write the PDF report")
    r.add_argument("--config", metavar="C.toml", help="the config it was made from (default: the path it records)")
    _quiet(r)
    k = _sub(sub, "check", "re-check a saved certificate against its inputs, without trusting the prover",
             "Re-derive and re-check a certificate JSON: the inputs' SHA-256, the gains against the config, P ≻ 0, "
             "Q ≻ 0 and the LMI blocks at the critical samples in exact rationals, γ, the verdict; with --full every "
             "cell of the box coverage again by ball arithmetic. Exit 0 valid, 1 invalid (the failed check named), "
             "2 bad input.")
    k.add_argument("certificate", help="certificate JSON (flexcert certify --json)")
    k.add_argument("--config", metavar="C.toml", help="the config it was made from (default: the path it records)")
    k.add_argument("--full", action="store_true", help="also prove every cell of the box coverage again")
    k.add_argument("--json", metavar="F", help="write the check's result as JSON")
    _quiet(k)
    d = _sub(sub, "demo", "the paper's single-joint experiment end to end",
             "Tune the paper's Table I, certify, simulate both torque controllers and write the reports into DIR.")
    d.add_argument("dir", nargs="?", default="flexcert-demo", help="output folder (default: flexcert-demo)")
    d.add_argument("--force", action="store_true", help="replace the demo's files in an existing folder")
    _quiet(d)
    t = _sub(sub, "tune", "gains from bandwidth/damping specs; the singular-perturbation limit",
             "Turn the (ω, ξ) specs of [impedance] and/or [torque] into gains; print the achieved modes and the "
             "singular-perturbation stability limit.")
    t.add_argument("spec", help="config file with a spec in [impedance] and/or [torque]")
    t.add_argument("-o", "--output", metavar="GAINS.toml", help="write the same config with explicit gains")
    t.add_argument("--json", metavar="F", help="write gains, achieved poles and the SP limit as JSON")
    t.add_argument("--maps", metavar="F", help="write the stability maps of both controllers (bandwidth × rate, "
                                              "bandwidth × stiffness error; PNG, SVG or PDF)")
    _quiet(t)
    g = _sub(sub, "design", "the fastest impedance bandwidth whose full certificate holds (DESIGN §14)",
             "Search the common scale of the spec's impedance bandwidths, within [design] impedance_bandwidth_hz, "
             "for the fastest gain set certified for the robot as implemented ([controller], [plant]): a screen "
             "first (the linearized loop at the box's corners × the parameter set's vertices), the certificate "
             "last. Only a certified set is written.")
    g.add_argument("spec", help="config file with an impedance bandwidth spec and a [design] table")
    g.add_argument("-o", "--output", metavar="GAINS.toml", required=True,
                   help="write the config with the designed explicit gains (flexcert certify reproduces the "
                        "certificate)")
    g.add_argument("--json", metavar="F", help="write the design (search history, gains, certificate) as JSON")
    g.add_argument("--html", metavar="F", help="write the report: the design, its figure (the certified bandwidth "
                                              "against the parameter set's width: the design repeated at each of "
                                              "[design] width_factors) and the certificate")
    _quiet(g)
    s = _sub(sub, "simulate", "simulate the closed loop with one or both torque controllers",
             "Simulate the flexible-joint robot under the impedance law and the torque controller(s) of "
             "[simulation], and check the paper's claims along the trajectory.")
    s.add_argument("config", help="config file with a [simulation] table")
    s.add_argument("--controller", choices=["decoupling", "singular-perturbation", "both"],
                   help="override simulation.controller")
    s.add_argument("--json", metavar="F", help="write the results and time series as JSON")
    s.add_argument("--plot", metavar="F", help="write x, x_ideal and z for each controller (PNG, SVG or PDF)")
    _quiet(s)
    m = _sub(sub, "campaign", "Monte Carlo validation on Dask: many sampled robots, prediction vs outcome",
             "Run the [simulation] scenario on plants, initial states and forces drawn from [campaign.*] "
             "(docs/campaigns.md); each run sets the linearized prediction for its plant beside the nonlinear "
             "outcome. Runs execute on Dask: in-process for --workers 1, a LocalCluster, or an existing scheduler.")
    m.add_argument("config", help="config file with a [campaign] table")
    m.add_argument("--runs", type=int, metavar="N", help="override campaign.runs")
    m.add_argument("--seed", type=int, metavar="S", help="override campaign.seed")
    w = m.add_mutually_exclusive_group()
    w.add_argument("--workers", type=int, metavar="W", default=1,
                   help="worker processes of a local Dask cluster (default 1: in-process)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="join an existing Dask cluster (tcp://host:8786)")
    m.add_argument("--store", metavar="DIR", help="store each run as it finishes (DIR/runs.jsonl); the worst runs' "
                                                "replay configs go to DIR/worst/")
    m.add_argument("--resume", action="store_true", help="continue the campaign in --store: compute only missing runs")
    m.add_argument("--json", metavar="F", help="write every run and the summary as JSON")
    m.add_argument("--html", metavar="F", help="write the campaign report (HTML)")
    _quiet(m)
    i = _sub(sub, "init", "write a commented starter config",
             "Write a commented starter config for a built-in model; every key comes from the schema.")
    i.add_argument("output", nargs="?", default="flexcert.toml", help="file to write (default: flexcert.toml; - for "
                                                                      "standard output)")
    i.add_argument("--model", default="single-joint", choices=["single-joint", "planar-2r", "urdf"],
                   help="robot model of the starter (default: single-joint)")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")
    _quiet(i)
    return p


def _colour(text: str, code: str) -> str:
    """ANSI colour, only on a terminal and when NO_COLOR is not set (https://no-color.org)."""
    if os.environ.get("NO_COLOR") or not sys.stdout.isatty():
        return text
    return f"\033[{code}m{text}\033[0m"


def _Progress(quiet: bool):
    """The progress callback of a command (:class:`flexcert.reports.progress.Progress`)."""
    from .progress import Progress

    return Progress(quiet)


def _load(path, outputs: dict, figures: tuple = ()):
    """Config, robot and gains of a config file; the outputs are checked first, before any work."""
    from . import config as cfgmod
    from .output import check_outputs

    cfg = cfgmod.load_config(path)
    check_outputs(outputs, _inputs(cfg), figures)
    robot = cfgmod.build_robot(cfg)
    return cfg, robot, cfgmod.build_gains(cfg, robot)


def _inputs(cfg) -> list:
    """Files a config reads: itself and a URDF file."""
    from . import config as cfgmod

    files = [cfg.path]
    if cfg.section("robot").get("model") == "urdf" and not cfg.section("robot")["urdf"].startswith("builtin:"):
        files.append(cfgmod.urdf_path(cfg))
    return files + [str((cfg.base_dir / name).resolve()) for name in cfg.plugins]


def _cmd_simulate(args) -> int:
    from . import config as cfgmod
    from .output import toolkit_version, write_figure, write_json
    from .report_data import run_simulations

    cfg, robot, gains = _load(args.config, {"--json": args.json, "--plot": args.plot}, figures=("--plot",))
    scenario = cfgmod.build_scenario(cfg, robot)
    progress = _Progress(args.quiet)
    results = run_simulations(robot, gains, scenario, cfgmod.simulation_controllers(cfg, args.controller),
                              progress=progress, timing=cfgmod.controller_timing(cfg),
                              plant=cfgmod.true_plant(cfg, robot), error=cfgmod.plant_error(cfg))
    progress.finish()
    if args.json:
        write_json(args.json, {"format": SIMULATION_FORMAT, "toolkit_version": toolkit_version(),
                               "input_sha256": cfg.sha256, "robot": robot.describe(), "gains": gains.to_dict(),
                               "results": [r.to_dict(series=True) for r in results]})
    if args.plot:
        from .plots import simulation_figure

        write_figure(args.plot, simulation_figure(results, angular=robot.angular), "--plot")
    for r in results:
        s = r.summary()
        slow = (not s["diverged"] and s.get("linear_margin_final_pose") is not None
                and s["linear_margin_final_pose"] <= 0)
        state = _colour("DIVERGED", "31") if s["diverged"] else (_colour("UNSTABLE", "31") if slow else
                                                                 _colour("ok", "32"))
        line = f"{s['controller']}: {state}"
        if not args.quiet:
            line = (f"{s['controller']:>22}: {state:8} final |e| = {s['final_error']:.3e}  max |z| = "
                    f"{s['max_torque_error']:.3e}  cascade residual = {s['cascade_residual']:.2e}  "
                    f"ideal deviation = {s['ideal_deviation']:.3e}  ({s['message']}"
                    + (f"; linearized at the final pose: unstable, margin {s['linear_margin_final_pose']:.3g}"
                       if slow else "") + ")")
        print(line)
        if not args.quiet:
            for text in _limit_warnings(r):
                print(f"flexcert: warning: {s['controller']}: {text}", file=sys.stderr)
    unstable = [r for r in results if r.diverged or (r.metrics.get("linear_margin_final_pose") is not None
                                                       and r.metrics["linear_margin_final_pose"] <= 0)]
    return 1 if unstable else 0


def _limit_warnings(result) -> list[str]:
    """One sentence per URDF limit a simulation reached (the torque limit acts; the velocity limit is reported)."""
    out = []
    hit = result.metrics.get("torque_limit_hit") or []
    if hit:
        out.append(f"the motor torque reached its limit (the URDF's effort) at {', '.join(hit)}: the actuator "
                   "saturated, so the run is not the paper's exact cascade")
    for e in result.metrics.get("velocity_limit_exceeded") or []:
        out.append(f"joint {e['joint']!r} reached {e['max']:.3g} rad/s, above its URDF velocity limit "
                   f"{e['limit']:.3g} rad/s")
    return out


_VERDICT_EXIT = {"certified": 0, "not-certified": 1, "samples-only": 3}
_VERDICT_COLOUR = {"certified": "32", "not-certified": "31", "samples-only": "33"}


def _verdict_line(d: dict) -> str:
    """The one-line verdict of a certificate dict (``Certificate.to_dict()`` or a loaded JSON)."""
    from .render import verdict_text

    text = _colour(verdict_text(d), _VERDICT_COLOUR[d["verdict"]])
    gamma = f", γ = {d['gamma']:.4g}" if d["verdict"] == "certified" and d.get("gamma") is not None else ""
    imp = d.get("implemented")
    loop = "" if not imp else f"; implemented loop ({imp['controller']}, {imp['time']}): {imp['coverage']}"
    return f"{text} (coverage: {d['coverage']}{loop}{gamma})"


def _cmd_certify(args) -> int:
    from . import config as cfgmod
    from .output import write_json
    from .report_data import report_data

    cfg, robot, gains = _load(args.config, {"--json": args.json, "--html": args.html, "--pdf": args.pdf})
    if cfg.section("simulation", required=False):    # checked even when not simulated: a bad table is an error
        cfgmod.build_scenario(cfg, robot)
    progress = _Progress(args.quiet)
    cert = cfgmod.certify_config(cfg, robot, gains, progress, workers=args.workers, scheduler=args.scheduler)
    reports = bool(args.html or args.pdf)
    data = report_data(cert, cfg, robot, gains, simulate=bool(args.simulate or reports),
                       analyses=bool(args.analyses or reports), command=args.command_line, progress=progress)
    progress.finish()
    if args.json:
        data["inputs"]["config"]["path"] = _relative_to(args.config, args.json)
        write_json(args.json, data)
    _write_reports(data, args.html, args.pdf)
    print(_verdict_line(data))
    if not args.quiet:
        for cond in cert.conditions:
            mark = "ok  " if cond.passed else ("FAIL" if cond.in_verdict else "note")
            print(f"  {mark} {cond.name:34} value {cond.value:< 12.5g} threshold {cond.threshold:< 10.3g} "
                  f"{cond.detail if cond.passed else cond.finding}")
        for line in _summary_lines(cert):
            print(f"  {line}")
    if cert.verdict == "not-certified":
        names = ", ".join(f"{c.name} ({c.finding})" for c in cert.failed) or "see the conditions"
        print(f"flexcert: not certified: {names}", file=sys.stderr)
    return _VERDICT_EXIT[cert.verdict]


def _relative_to(path: str, output: str) -> str:
    """``path`` as seen from the folder of ``output`` (how a certificate names its config)."""
    from pathlib import Path

    return Path(os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(output)))).as_posix()


def _summary_lines(cert) -> list[str]:
    """The certificate's numbers beyond the conditions: γ at rest, margins, the region of attraction."""
    lines = []
    if cert.verdict != "certified":
        return lines
    m = cert.margins
    if cert.gamma_at_rest is not None:
        line = (f"γ = {cert.gamma:.4g} for w(0) = (z₀, 0); γ_rest = {cert.gamma_at_rest:.4g} from rest "
                f"({m['gamma_at_rest']['where']}); γ/γ* = {m['gamma_to_infimum']:.4f}")
        lmi = cert.lmi
        if lmi.backoff and lmi.gamma_samples_infimum:
            line += (f" (γ* with the back-off κ = {lmi.backoff:g}; without it γ* = "
                     f"{lmi.gamma_samples_infimum:.4g}, γ/γ* = {cert.gamma / lmi.gamma_samples_infimum:.3g})")
        lines.append(line)
    tol = m.get("tolerated_relative_change")
    if tol:
        parts = ", ".join(f"{k} ±{100 * tol[k]:.3g} %" for k in ("K", "B", "Ks", "Kt") if tol.get(k) is not None)
        lines.append(f"the certified P tolerates per-joint relative changes of {parts}; "
                     f"‖ΔJ‖₂ ≤ {m['tolerated_jacobian_change']['absolute']:.3g}")
    att = cert.attraction
    if att and att.c_star:
        lines.append(f"region of attraction around q_d = {[round(x, 4) for x in att.target_q]}: V_c(0) < c* = "
                     f"{att.c_star:.4g} J (admits ‖z₀‖ < {att.max_torque_error:.4g} N m at rest on the target, "
                     f"or ‖e(0)‖ < {att.max_position_error:.4g} with ė = 0, w = 0)")
    elif att:
        lines.append(f"region of attraction: none claimed ({att.reason})")
    return lines


def _write_reports(data: dict, html: str | None, pdf: str | None, figure_dir=None) -> None:
    from .output import atomic_write

    if not (html or pdf):
        return
    from .render import render_html, render_pdf

    if html:
        atomic_write(html, render_html(data))
    if pdf:
        atomic_write(pdf, render_pdf(data, figure_dir=figure_dir))


def _check_saved(data: dict, certificate: str, config: str | None, full: bool = False, progress=None):
    """:func:`flexcert.verify.checker.check_certificate` on a loaded certificate JSON and its inputs: the config
    given, or the one it records (relative to the certificate's folder, then to the working folder)."""
    from pathlib import Path

    from flexcert.sim import InputError
    from flexcert.verify.checker import check_certificate

    from . import config as cfgmod

    if config is None:
        recorded = ((data.get("inputs") or {}).get("config") or {}).get("path")
        if not recorded:
            raise InputError("--config", "the certificate records no config file: give --config C.toml")
        here = Path(os.path.normpath(Path(certificate).parent / recorded))
        config = str(here if here.is_file() or Path(recorded).is_absolute() else Path(recorded))
        if not Path(config).is_file():
            raise InputError("--config", f"the certificate's config {recorded} is not found (next to the "
                                         "certificate or here): give --config C.toml")
    cfg = cfgmod.load_config(config)
    robot = cfgmod.build_robot(cfg)
    return check_certificate(data, robot, cfgmod.build_gains(cfg, robot), cfgmod.input_files(cfg),
                             cfgmod.certificate_claims(cfg, robot), full=full, progress=progress)


def _cmd_check(args) -> int:
    from .output import check_outputs, write_json
    from .render import load_certificate

    check_outputs({"--json": args.json}, [args.certificate] + ([args.config] if args.config else []))
    data = load_certificate(args.certificate)
    progress = _Progress(args.quiet)
    result = _check_saved(data, args.certificate, args.config, args.full, progress)
    progress.finish()
    if args.json:
        write_json(args.json, {"format": CHECK_FORMAT, "certificate": args.certificate, **result.to_dict()})
    if not args.quiet:
        for item in result.checks:
            print(f"  {'ok  ' if item.passed else 'FAIL'} {item.name:20} {item.detail}")
    if result.valid:
        print(f"{_colour('VALID', '32')}: {data['verdict']} certificate re-checked ({result.scope})")
        return 0
    print(f"flexcert: invalid certificate: {result.message}", file=sys.stderr)
    print(_colour("INVALID", "31") + f": {result.message}")
    return 1


def _cmd_report(args) -> int:
    from flexcert.sim import InputError

    from .output import check_outputs
    from .render import load_certificate

    if not (args.html or args.pdf):
        raise InputError("report", "nothing to write: give --html F and/or --pdf F")
    check_outputs({"--html": args.html, "--pdf": args.pdf}, [args.certificate])
    data = load_certificate(args.certificate)
    result = _check_saved(data, args.certificate, args.config)
    if not result.valid:                      # a forged or stale certificate is never rendered
        print(f"flexcert: refusing to render an invalid certificate: {result.message}", file=sys.stderr)
        return 1
    _write_reports(data, args.html, args.pdf)
    print(f"{_verdict_line(data)}: wrote {', '.join(p for p in (args.html, args.pdf) if p)}")
    return _VERDICT_EXIT[data["verdict"]]


def _cmd_demo(args) -> int:
    """Table I → gains → certificate → both controllers simulated → reports, all in DIR."""
    from importlib import resources
    from pathlib import Path

    from . import config as cfgmod
    from .output import atomic_write, check_outputs, staging_folder, write_json
    from .report_data import report_data

    out = Path(args.dir)
    if out.exists() and not out.is_dir():
        raise cfgmod.InputError("dir", f"not a folder: {out}")
    names = ("spec.toml", "certificate.json", "report.html", "report.pdf")
    paths = dict(zip(("spec", "certificate", "html", "pdf"), (out / name for name in names)))
    if out.is_dir():
        check_outputs({f"{args.dir}/{p.name}": p for p in paths.values()}, [])
        present = [n for n in names if (out / n).exists()] + sorted(p.name for p in out.glob("fig_*.svg"))
        if present and not args.force:
            raise cfgmod.InputError("dir", f"{out} already holds {', '.join(present)} (use --force to replace them)")
    else:
        check_outputs({"dir": out}, [])
    spec_text = (resources.files("flexcert.reports") / "templates" / "demo_single_joint.toml").read_bytes()
    cfg = cfgmod.parse_config(spec_text, out / "spec.toml")
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    progress = _Progress(args.quiet)
    cert = cfgmod.certify_config(cfg, robot, gains, progress)       # region and options from the spec, inputs bound
    data = report_data(cert, cfg, robot, gains, simulate=True, command=args.command_line, progress=progress)
    data["inputs"]["config"]["path"] = paths["spec"].name          # next to the certificate
    progress.finish()
    with staging_folder(out) as staged:      # every file written beside, then moved in: no half folder
        atomic_write(staged / names[0], spec_text)
        write_json(staged / names[1], data)
        _write_reports(data, str(staged / names[2]), str(staged / names[3]), figure_dir=staged)
    sims = {s["controller"]: s for s in data.get("simulation", [])}
    limit = data["sp_scan"]["limit_hz"]
    print(f"{_verdict_line(data)}: SP limit {limit[0]:.4g} Hz; decoupling cascade residual "
          f"{sims['decoupling']['cascade_residual']:.1e}")
    if not args.quiet:
        for p in list(paths.values()) + sorted(out.glob("fig_*.svg")):
            print(p)
    return _VERDICT_EXIT[cert.verdict]


def _gains_toml(cfg, gains, robot, source: str, command: str, output: str) -> str:
    """The config with explicit gains, compact, with a header naming its source; a URDF file is
    referred to relative to the folder of ``output`` (no absolute, symlink-resolved paths)."""
    import copy
    from pathlib import Path

    import numpy as np

    from flexcert._version import __version__

    from .schema import toml_dumps, toml_value

    def compact(M):
        M = np.asarray(M, dtype=float)
        return np.diag(M).tolist() if np.array_equal(M, np.diag(np.diag(M))) else M.tolist()

    out = copy.deepcopy(cfg.data)
    imp = {"stiffness": compact(gains.Kd), "damping": compact(gains.Dd)}
    nominal = (gains.spec or {}).get("nominal_q") or cfg.section("impedance").get("nominal_q")
    if nominal is not None:
        imp["nominal_q"] = np.atleast_1d(nominal).tolist()
    if gains.damping_of_q is not None:  # keep D_d(q): rebuilt from K_d and ξ at every q
        imp.update(configuration_dependent_damping=True,
                   damping_ratio=np.broadcast_to(gains.damping_of_q.damping_ratio, (robot.task_dim,)).tolist())
    out["impedance"] = imp
    out["torque"] = {"Ks": compact(gains.Ks), "Kt": compact(gains.Kt)}
    rate = cfg.section("torque").get("rate_hz")
    if rate is not None:  # the spec's controller rate stays the rate the certificate checks
        out.setdefault("verify", {})["rate_hz"] = rate
    def moved(name: str) -> str:               # a file the config names, relative to the written config's folder
        path = os.path.abspath(os.path.join(str(cfg.base_dir), name))
        return Path(os.path.relpath(path, os.path.dirname(os.path.abspath(output)))).as_posix()

    if out["robot"].get("model") == "urdf" and not out["robot"]["urdf"].startswith("builtin:"):
        out["robot"]["urdf"] = moved(out["robot"]["urdf"])
    if "plugins" in out:
        out["plugins"]["modules"] = [moved(name) for name in out["plugins"]["modules"]]
    spec = {k: cfg.section(k) for k in ("impedance", "torque")}
    header = [f"# Explicit gains written by `{command}` (flexcert {__version__})",
              f"# from {source} (sha256 {cfg.sha256[:16]}…), tuned from:"]
    header += [f"#   [{k}] " + ", ".join(f"{key} = {toml_value(val)}" for key, val in v.items()) for k, v in spec.items()]
    return "\n".join(header) + "\n" + toml_dumps(out)


def _cmd_design(args) -> int:
    import dataclasses

    from flexcert import verify
    from flexcert.sim import InputError

    from . import config as cfgmod
    from .output import atomic_write, check_outputs, toolkit_version, write_json, written_through
    from .render import DESIGN_FORMAT

    cfg = cfgmod.load_config(args.spec)
    check_outputs({"--output": args.output, "--json": args.json, "--html": args.html}, _inputs(cfg))
    if args.json and written_through(args.output):
        raise InputError("--output", f"{args.output} is not a regular file: the certificate in --json names the gains "
                                     f"file it was proven for, so it must be one")
    robot = cfgmod.build_robot(cfg)
    search = _design_search(cfg, robot)
    section = cfg.section("design")
    progress = _Progress(args.quiet)
    with cfgmod._fields("design", bandwidth_range_hz="design.impedance_bandwidth_hz",
                        torque_bandwidth_range_hz="design.torque_bandwidth_hz",
                        torque_damping_range="design.torque_damping_ratio", torque_grid="design.torque_grid",
                        factors="design.width_factors"):
        result = verify.design(robot, progress=progress, input_sha256=cfg.sha256,
                               torque_grid=section.get("torque_grid", verify.TORQUE_GRID), **search)
        widths = None
        if result.success and (args.html or "width_factors" in section):
            search = {k: v for k, v in search.items() if not k.startswith("torque_")}
            widths = [w.to_dict() for w in verify.design_widths(
                robot, factors=section.get("width_factors", [0.0, 0.5, 1.0, 1.5, 2.0]), torque=result.torque,
                reuse=result, progress=progress, **search)]
    progress.finish()
    data = {"format": DESIGN_FORMAT, "toolkit_version": toolkit_version(), "input_sha256": cfg.sha256,
            "controller": search["controller"], "impedance_bandwidth_hz": list(search["bandwidth_range_hz"]),
            **result.to_dict(), "widths": widths}
    if result.success:
        text, gcfg = _designed_gains(cfg, robot, result, args)
        cert = dataclasses.replace(result.certificate, inputs=cfgmod.input_files(gcfg), input_sha256=gcfg.sha256)
        data["certificate"] = cert.to_dict()
        if args.json:
            data["certificate"]["inputs"]["config"]["path"] = _relative_to(args.output, args.json)
        atomic_write(args.output, text)
    if args.json:
        write_json(args.json, data)
    if args.html and result.success:
        from .render import design_certificate, render_html

        atomic_write(args.html, render_html(design_certificate(data)))
    for h in ([] if args.quiet else result.history):
        print(f"  {h['stage']:6} {h['bandwidth_hz']:10.5g} Hz  {'pass' if h['passed'] else 'FAIL'}  {h['detail']}")
    print(("DESIGNED: " if result.success else "NOT DESIGNED: ") + result.message)
    if result.success and not args.quiet:
        print(f"wrote {', '.join(p for p in (args.output, args.json, args.html) if p)}")
    elif args.html and not result.success:
        print(f"no report written to {args.html}: nothing certified")
    return 0 if result.success else 1


def _design_search(cfg, robot) -> dict:
    """The keyword arguments of :func:`flexcert.verify.design` from the spec and its ``[design]`` table."""
    from flexcert import sim

    from . import config as cfgmod

    spec = cfgmod.gain_spec(cfg, robot)
    if "impedance_bandwidth_hz" not in spec:
        raise sim.InputError("impedance.bandwidth_hz", "flexcert design scales an impedance bandwidth spec: give "
                                                       "[impedance] bandwidth_hz (the modes' ratios) and damping_ratio")
    section = cfg.section("design")
    free = {"torque_bandwidth_range_hz": section.get("torque_bandwidth_hz"),
            "torque_damping_range": section.get("torque_damping_ratio")}
    options = cfgmod.certify_options(cfg)
    options["controller"] = section.get("controller", "decoupling")
    make, _ = cfgmod.bandwidth_family(robot, spec)
    return {"make_gains": make, "bandwidth_range_hz": section["impedance_bandwidth_hz"],
            "region": cfgmod.build_region(cfg, robot), **free, **options}


def _designed_gains(cfg, robot, result, args):
    """The text of the designed config (explicit gains, the [controller]/[plant] it was proven for, no [design])
    and that config parsed as it will be on disk."""
    import copy
    from pathlib import Path

    from . import config as cfgmod

    out = copy.deepcopy(cfg.data)
    out.pop("design", None)
    out.setdefault("verify", {})["controller"] = cfg.section("design").get("controller", "decoupling")
    for key, value in (result.torque or {}).items():       # the torque loop the grid chose
        out["torque"][key.removeprefix("torque_")] = [value]
    text = _gains_toml(cfgmod.Config(out, cfg.path, cfg.sha256), result.gains, robot, Path(args.spec).as_posix(),
                       args.command_line, args.output)
    return text, cfgmod.parse_config(text, Path(args.output))


def _cmd_tune(args) -> int:
    import warnings
    from pathlib import Path

    import numpy as np

    from flexcert import sim, tuning

    from . import config as cfgmod
    from .output import atomic_write, check_outputs, toolkit_version, write_json

    cfg = cfgmod.load_config(args.spec)
    check_outputs({"--output": args.output, "--json": args.json, "--maps": args.maps}, _inputs(cfg), figures=("--maps",))
    robot = cfgmod.build_robot(cfg)
    if not cfgmod.has_gain_spec(cfg):
        raise sim.InputError("impedance.bandwidth_hz", "no spec to tune: [impedance] and [torque] hold explicit gains")
    kwargs = cfgmod.gain_spec(cfg, robot)
    with warnings.catch_warnings(record=True) as caught:      # the gains are tuned again for the limits and maps
        warnings.simplefilter("always", tuning.TuningWarning)
        gains = cfgmod.build_gains(cfg, robot)
        if "nominal_q" not in kwargs and robot.n > 1:
            raise sim.InputError("impedance.nominal_q", f"missing: the gains are linearized at the nominal pose (expected "
                                                        f"{robot.n} joint angles away from singularities)")
        q_nom = np.asarray(kwargs.get("nominal_q", np.zeros(robot.n)), dtype=float)
        modes = tuning.achieved_modes(robot, gains, q_nom)
        bw = kwargs.get("impedance_bandwidth_hz")
        sp = tuning.sp_scan(robot, gains, q_nom, bandwidth_hz=None if bw is None else np.broadcast_to(
            np.asarray(bw, dtype=float), (robot.task_dim,)))
        if args.output:
            atomic_write(args.output, _gains_toml(cfg, gains, robot, Path(args.spec).as_posix(), args.command_line,
                                                  args.output))
        timing, error = cfgmod.controller_timing(cfg), cfgmod.point_plant_error(cfg, robot.n)
        implemented = _implemented_limits(robot, cfg, kwargs, gains, q_nom, timing, error)
        advice = tuning.tuning_warnings(robot, gains, q_nom, implemented["sp_limit_hz"],
                                        implemented["tolerated_plant_error"])
        data = {"format": TUNING_FORMAT, "toolkit_version": toolkit_version(), "input_sha256": cfg.sha256,
                "Ks": gains.Ks.tolist(), "Kt": gains.Kt.tolist(), "Kd": gains.Kd.tolist(), "Dd": gains.Dd.tolist(),
                "spec": gains.spec, "achieved": modes, **implemented,
                "sp_scan": sp.to_dict(), "warnings": None}
        if args.maps:
            data["stability_maps"] = _write_maps(args.maps, robot, kwargs, q_nom, timing)
    for w in caught:                         # any other warning goes where it would have gone
        if not issubclass(w.category, tuning.TuningWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    data["warnings"] = list(dict.fromkeys([str(w.message) for w in caught if issubclass(w.category, tuning.TuningWarning)]
                                          + advice))   # each once
    if args.json:
        write_json(args.json, data)
    if not args.quiet:
        for text in data["warnings"]:
            print(f"flexcert: warning: {text}", file=sys.stderr)
        print("achieved closed-loop modes (decoupling controller, linearized at the nominal pose):")
        for mde in modes:
            print(f"  omega = {mde['omega_hz']:10.4f} Hz   xi = {mde['damping_ratio']:.4f}")
    if not args.quiet:
        where = implemented["implementation"]
        for name, key in (("singular-perturbation", "sp_limit_hz"), ("decoupling", "decoupling_limit_hz")):
            lim = implemented[key]
            text = (f"none below {tuning.BANDWIDTH_SCAN_HZ:g} Hz" if lim is None else
                    "0 Hz: unstable at every bandwidth scanned" if lim == 0 else f"{lim:.4g} Hz")
            print(f"{name}: impedance bandwidth limit {text} ({where})")
        tol = implemented["tolerated_plant_error"]
        print("the decoupling gains stay stable for " + "; ".join(
            f"{k} in [{_end(v['low'])}, {_end(v['high'])}]" if v["stable_at_model"] else f"{k}: unstable already"
            for k, v in tol.items()))
    if args.output:
        print(f"wrote {args.output}")
    return 0


def _write_maps(path: str, robot, kwargs, q_nom, timing) -> dict:
    """Compute the stability maps around the spec's bandwidth and write the figure atomically."""
    import numpy as np

    from flexcert import tuning
    from flexcert.sim import InputError

    from .output import write_figure
    from .plots import stability_map_figure

    bw = kwargs.get("impedance_bandwidth_hz")
    if bw is None:
        raise InputError("--maps", "needs an impedance bandwidth spec ([impedance] bandwidth_hz)")
    from . import config as cfgmod

    make, fastest = cfgmod.bandwidth_family(robot, kwargs)
    maps = tuning.stability_maps(robot, make, q_nom, np.geomspace(0.5, 150.0, 36), np.geomspace(100.0, 10000.0, 21),
                                 np.linspace(0.5, 1.5, 21), timing,
                                 delay_samples=timing.delay_samples if not timing.continuous else 1)
    maps.update(gains_bandwidth_hz=fastest, gains_rate_hz=None if timing.continuous else timing.rate_hz)
    write_figure(path, stability_map_figure(maps), "--maps")
    return maps


def _end(value) -> str:
    return "beyond the scan" if value is None else f"{value:.3g}"


def _implemented_limits(robot, cfg, kwargs, gains, q_nom, timing, error) -> dict:
    """The impedance bandwidth limits of both controllers as implemented (rate, delay, plant error), the
    largest model errors the decoupling gains tolerate, at the nominal pose (DESIGN §7)."""
    from flexcert import tuning

    from . import config as cfgmod

    bw = kwargs.get("impedance_bandwidth_hz")
    out = {"implementation": ("continuous" if timing.continuous else
                              f"{timing.rate_hz:g} Hz, delay {timing.delay_samples}") + ("" if error is None else
                                                                                         ", plant error"),
           "sp_limit_hz": None, "decoupling_limit_hz": None}
    if bw is not None:
        make, fastest = cfgmod.bandwidth_family(robot, kwargs)
    else:          # a stiffness (or explicit) impedance: scaled with its damping ratios kept (K_d s², D_d s)
        make, fastest = tuning.scaled_impedance(robot, gains, q_nom)
    for name, key in (("singular-perturbation", "sp_limit_hz"), ("decoupling", "decoupling_limit_hz")):
        out[key] = tuning.bandwidth_limit(robot, make, name, q_nom, timing, error, start_hz=min(0.5, 0.5 * fastest),
                                          stop_hz=tuning.BANDWIDTH_SCAN_HZ)
    out["tolerated_plant_error"] = tuning.tolerated_plant_error(robot, gains, "decoupling", q_nom, timing)
    return out


def _cmd_init(args) -> int:
    from pathlib import Path

    from flexcert.sim import InputError

    from .output import atomic_write, check_outputs
    from .schema import starter_config

    text = starter_config(args.model)
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    if Path(args.output).exists() and not args.force:
        raise InputError("output", f"{args.output} exists (use --force to overwrite it)")
    check_outputs({"output": args.output}, [])
    atomic_write(args.output, text)
    print(f"wrote {args.output} (model {args.model}): edit it, then `flexcert certify {args.output}`")
    return 0


def _one_line_warning(default, quiet: bool):
    """``warnings.showwarning`` that prints a tuning warning as one line, once per run however often the gains
    are tuned again (``--quiet`` drops it)."""
    shown = set()

    def show(message, category, filename, lineno, file=None, line=None):
        from flexcert.tuning import TuningWarning

        if issubclass(category, TuningWarning):
            if not quiet and str(message) not in shown:
                shown.add(str(message))
                print(f"flexcert: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)
    return show


def _cmd_campaign(args) -> int:
    from pathlib import Path

    from . import config as cfgmod
    from .campaign import run_campaign
    from .output import INTERRUPTED, atomic_write, check_outputs, write_json

    cfg = cfgmod.load_config(args.config)
    cfg.section("campaign")
    check_outputs({"--json": args.json, "--html": args.html}, _inputs(cfg))
    progress = _Progress(args.quiet)
    try:
        result = run_campaign(cfg, runs=args.runs, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                              store=args.store, resume=args.resume, progress=progress)
    except BaseException as exc:            # a Ctrl-C, or the error a library made of one
        if not (isinstance(exc, KeyboardInterrupt) or INTERRUPTED.is_set()):
            raise
        progress.finish()
        if args.store:
            print(f"flexcert: interrupted; the finished runs are in {args.store}: add --resume to continue",
                  file=sys.stderr)
        raise KeyboardInterrupt from exc
    progress.finish()
    d = result.to_dict()
    from .campaign import campaign_verdict
    from .campaign_report import render_campaign_html, replay_configs

    replays = replay_configs(d, cfg.data)
    if args.store:
        worst = Path(args.store) / "worst"
        worst.mkdir(exist_ok=True)
        for index, text in replays.items():
            atomic_write(worst / f"run-{index:05d}.toml", text)
    if args.json:
        write_json(args.json, d)
    if args.html:
        atomic_write(args.html, render_campaign_html(d, replays))
    s = d["summary"]
    for name, c in s["controllers"].items():
        agreement = "—" if c["agreement"] is None else f"{100 * c['agreement']:.1f} %"
        print(f"{name:>22}: {c['observed_stable']}/{c['runs']} observed stable ({c['growing']} growing, "
              f"{c['diverged']} diverged); predicted stable {c['predicted_stable']}; prediction agrees in "
              f"{agreement} ({c['agree']}/{c['runs']})")
    if not args.quiet:
        print(f"{len(result.records)} runs ({result.computed} computed, {result.reused} reused), {s['errors']} with an "
              f"error; {result.workers}; {result.elapsed:.1f} s")
    return 1 if campaign_verdict(s)["unstable"] else 0


_COMMANDS = {"campaign": _cmd_campaign, "simulate": _cmd_simulate, "certify": _cmd_certify, "tune": _cmd_tune, "report": _cmd_report, "check": _cmd_check,
             "demo": _cmd_demo, "init": _cmd_init, "design": _cmd_design}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcert`` console script; returns the exit code (see :data:`EXIT_CODES`)."""
    import signal
    import threading

    from .output import INTERRUPTED, cancel_deferred_interrupt, check_interrupt, interrupt_handler

    INTERRUPTED.clear()
    previous = None
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous = signal.signal(signal.SIGINT, interrupt_handler)
    try:
        code = _run(argv)
        check_interrupt()
        return code
    except KeyboardInterrupt:
        print("flexcert: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            cancel_deferred_interrupt()
            signal.signal(signal.SIGINT, previous)


#: the BLAS/OpenMP thread counts a ``flexcert`` process starts with unless the caller's environment sets them
_BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _single_threaded_blas() -> None:
    """Start the process's BLAS with one thread (:data:`_BLAS_THREADS`), unless the environment already names a
    count: flexcert's matrices are small, and the idle threads of a threaded OpenBLAS spin. Measured on this
    project's 2-core machine: ``flexcert certify examples/ur5_cartesian.toml`` 50.9 → 40.6 s of CPU, ``simulate``
    4.6 → 3.9 s. It must run before numpy is imported, so only the console script calls it (the Python API leaves
    the caller's process alone); Dask workers and other children inherit it."""
    for variable, value in _BLAS_THREADS.items():
        os.environ.setdefault(variable, value)


def console_main() -> None:
    """The console script and ``python -m flexcert``: :func:`main`, then exit with its code.

    After an interrupt the process ends with ``os._exit(130)``: CPython re-raises
    SIGINT at shutdown (exit status −2, not 130) when a KeyboardInterrupt ever
    escaped code that an extension module ran while being imported, even though
    :func:`main` caught it.
    """
    _single_threaded_blas()
    code = main()
    if code == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(code)


#: the options that name an output file (``-``: standard output)
_OUTPUT_OPTIONS = ("json", "html", "pdf", "output", "plot", "maps")


def _human_lines_to_stderr(args):
    """While a command writes an output to standard output (``-``), its human-readable lines go to stderr."""
    import contextlib

    from .output import DATA_STDOUT, STDOUT

    if args.command == "init" or not any(getattr(args, k, None) == STDOUT for k in _OUTPUT_OPTIONS):
        return contextlib.nullcontext()

    @contextlib.contextmanager
    def redirected():
        DATA_STDOUT[0] = sys.stdout
        try:
            with contextlib.redirect_stdout(sys.stderr):
                yield
        finally:
            DATA_STDOUT[0] = None
    return redirected()


def _run(argv) -> int:
    import shlex
    import warnings

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    if not argv:                     # no command: the usage and the commands, not only "COMMAND is required"
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    args.command_line = "flexcert " + shlex.join(argv)
    from flexcert.sim import FlexcertError, configured, from_environment

    from .output import INTERRUPTED

    try:
        try:                    # the environment's FLEXCERT_* settings are read here, at the boundary, and only here
            with warnings.catch_warnings(), _human_lines_to_stderr(args), configured(**from_environment()):
                warnings.showwarning = _one_line_warning(warnings.showwarning, quiet=args.quiet)
                return _COMMANDS[args.command](args)
        except BaseException as exc:
            if INTERRUPTED.is_set() and not isinstance(exc, KeyboardInterrupt):
                raise KeyboardInterrupt from exc   # an extension made an error of its own of the Ctrl-C: the interrupt
            raise
    except FlexcertError as exc:
        print(f"flexcert: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output that cannot be written, a full disk: not a bug
        print(f"flexcert: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception:  # a bug: show it, with the hint to report it
        import traceback

        traceback.print_exc()
        print("flexcert: internal error (a bug, not your input): please report it with the traceback above",
              file=sys.stderr)
        return 70


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
