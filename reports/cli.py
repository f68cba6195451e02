"""The ``flexcert`` command line.

Exit codes: 0 certified / ok, 1 not certified (or a simulation diverged),
2 bad input or failure, with one line on stderr and no traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np

from flexcert.sim import InputError
from flexcert.tuning import TuningWarning

from . import config as cfgmod
from .output import atomic_write, toolkit_version, write_json
from .report_data import report_data, run_simulations

__all__ = ["main"]

SIMULATION_FORMAT = "flexcert-simulation/1"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"flexcert: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flexcert", description="Stability certificates, tuning and simulation for "
                                             "decoupling-based impedance control of flexible-joint robots.")
    p.add_argument("--version", action="version", version=f"flexcert {toolkit_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    c = sub.add_parser("certify", help="certify a gain set: torque loop, region, LMI, exact re-check")
    c.add_argument("config")
    c.add_argument("--json", metavar="F", help="write the certificate JSON")
    c.add_argument("--html", metavar="F", help="write the HTML report")
    c.add_argument("--pdf", metavar="F", help="write the PDF report")
    c.add_argument("--simulate", action="store_true", help="embed the simulations of [simulation] in the JSON "
                                                           "(implied by --html and --pdf)")
    c.add_argument("--quiet", action="store_true")
    r = sub.add_parser("report", help="render the HTML/PDF report of a saved certificate JSON")
    r.add_argument("certificate")
    r.add_argument("--html", metavar="F")
    r.add_argument("--pdf", metavar="F")
    r.add_argument("--quiet", action="store_true")
    dm = sub.add_parser("demo", help="the paper's single-joint experiment end to end")
    dm.add_argument("dir", nargs="?", default="flexcert-demo")
    dm.add_argument("--quiet", action="store_true")
    t = sub.add_parser("tune", help="gains from bandwidth/damping specs; the singular-perturbation limit")
    t.add_argument("spec")
    t.add_argument("-o", "--output", metavar="GAINS.toml", help="write the config with explicit gains")
    t.add_argument("--json", metavar="F", help="write gains, achieved poles and the SP limit as JSON")
    t.add_argument("--quiet", action="store_true")
    s = sub.add_parser("simulate", help="simulate the closed loop with one or both torque controllers")
    s.add_argument("config")
    s.add_argument("--controller", choices=["decoupling", "singular-perturbation", "both"])
    s.add_argument("--json", metavar="F", help="write the results as JSON")
    s.add_argument("--plot", metavar="F", help="write x, x_ideal and z for each controller (PNG, SVG or PDF)")
    s.add_argument("--quiet", action="store_true")
    return p


def _load(path):
    """Config, robot and gains of a config file (gains checked against the robot)."""
    cfg = cfgmod.load_config(path)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    gains.check_dimensions(robot.n, robot.task_dim)
    return cfg, robot, gains


def _cmd_simulate(args) -> int:
    cfg, robot, gains = _load(args.config)
    scenario = cfgmod.build_scenario(cfg, robot)
    controllers = cfgmod.simulation_controllers(cfg, args.controller)
    results = run_simulations(robot, gains, scenario, controllers)
    if args.json:
        write_json(args.json, {"format": SIMULATION_FORMAT, "toolkit_version": toolkit_version(),
                               "input_sha256": cfg.sha256, "robot": robot.describe(), "gains": gains.to_dict(),
                               "results": [r.to_dict(series=True) for r in results]})
    if args.plot:
        from .plots import simulation_figure

        fig = simulation_figure(results)
        fmt = args.plot.rsplit(".", 1)[-1].lower() if "." in args.plot else "png"
        atomic_write(args.plot, b"", writer=lambda tmp: fig.savefig(tmp, format=fmt, dpi=120))
    if not args.quiet:
        for r in results:
            s = r.summary()
            print(f"{s['controller']:>22}: {'DIVERGED' if s['diverged'] else 'ok':8} final |e| = {s['final_error']:.3e}  "
                  f"max |z| = {s['max_torque_error']:.3e}  cascade residual = {s['cascade_residual']:.2e}  "
                  f"ideal deviation = {s['ideal_deviation']:.3e}  ({s['message']})")
    return 1 if any(r.diverged for r in results) else 0


def _cmd_certify(args) -> int:
    from flexcert import verify

    cfg, robot, gains = _load(args.config)
    region = cfgmod.build_region(cfg, robot)
    opts = cfgmod.certify_options(cfg)
    cert = verify.certify(robot, gains, region, input_sha256=cfg.sha256, progress=None if not args.quiet else False,
                          **opts)
    simulate = bool(args.simulate or args.html or args.pdf)
    data = report_data(cert, cfg, robot, gains, simulate=simulate, command=args.command_line)
    if args.json:
        write_json(args.json, data)
    _write_reports(data, args.html, args.pdf)
    if not args.quiet:
        verdict = _colour("CERTIFIED", "32") if cert.certified else _colour("NOT CERTIFIED", "31")
        gamma = f", γ = {cert.gamma:.4g}" if cert.gamma is not None else ""
        print(f"{verdict} (coverage: {cert.coverage}{gamma})")
        for cond in cert.conditions:
            mark = "ok  " if cond.passed else ("FAIL" if cond.in_verdict else "note")
            print(f"  {mark} {cond.name:34} value {cond.value:< 12.5g} threshold {cond.threshold:< 10.3g} {cond.detail}")
    if not cert.certified:
        names = ", ".join(f"{c.name} ({c.detail})" for c in cert.failed) or "see the conditions"
        print(f"flexcert: not certified: {names}", file=sys.stderr)
        return 1
    return 0


def _colour(text: str, code: str) -> str:
    """ANSI colour, only when stdout is a terminal."""
    return f"\033[{code}m{text}\033[0m" if sys.stdout.isatty() else text


def _write_reports(data: dict, html: str | None, pdf: str | None, figure_dir=None) -> None:
    from .render import render_html, render_pdf

    if html:
        atomic_write(html, render_html(data))
    if pdf:
        atomic_write(pdf, render_pdf(data, figure_dir=figure_dir))


def _cmd_report(args) -> int:
    from .render import load_certificate

    data = load_certificate(args.certificate)
    if not (args.html or args.pdf):
        raise InputError("report", "nothing to write: give --html F and/or --pdf F")
    _write_reports(data, args.html, args.pdf)
    if not args.quiet:
        for path in (args.html, args.pdf):
            if path:
                print(f"wrote {path}")
    return 0 if data["certified"] else 1


def _cmd_demo(args) -> int:
    """Table I → gains → certificate → both controllers simulated → reports, all in DIR."""
    from importlib import resources
    from pathlib import Path

    from flexcert import verify

    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    spec_text = (resources.files("flexcert.reports") / "templates" / "demo_single_joint.toml").read_bytes()
    cfg = cfgmod.parse_config(spec_text, out / "spec.toml")
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    cert = verify.certify(robot, gains, cfgmod.build_region(cfg, robot), input_sha256=cfg.sha256,
                          progress=False if args.quiet else None)
    data = report_data(cert, cfg, robot, gains, simulate=True, command=args.command_line)
    paths = {"spec": out / "spec.toml", "certificate": out / "certificate.json", "html": out / "report.html",
             "pdf": out / "report.pdf"}
    atomic_write(paths["spec"], spec_text)
    write_json(paths["certificate"], data)
    _write_reports(data, str(paths["html"]), str(paths["pdf"]), figure_dir=out)
    if not args.quiet:
        sims = {s["controller"]: s for s in data.get("simulation", [])}
        print(f"{'CERTIFIED' if cert.certified else 'NOT CERTIFIED'}: gamma = {cert.gamma:.4g}, "
              f"SP limit {data['sp_scan']['limit_hz'][0]:.3f} Hz; decoupling cascade residual "
              f"{sims['decoupling']['cascade_residual']:.1e}")
        for p in list(paths.values()) + sorted(out.glob("fig_*.svg")):
            print(p)
    return 0 if cert.certified else 1


def _cmd_tune(args) -> int:
    import copy

    import tomli_w
    from flexcert import tuning

    cfg = cfgmod.load_config(args.spec)
    robot = cfgmod.build_robot(cfg)
    if not cfgmod.has_gain_spec(cfg):
        raise InputError("impedance.bandwidth_hz", "no spec to tune: [impedance] and [torque] hold explicit gains")
    kwargs = tuning.spec_from_config(cfg.data, robot)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", tuning.TuningWarning)
        gains = tuning.tune(robot, **kwargs)
    q_nom = np.asarray(kwargs.get("nominal_q", np.zeros(robot.n)), dtype=float)
    modes = tuning.achieved_modes(robot, gains, q_nom)
    bw = kwargs.get("impedance_bandwidth_hz")
    sp = None
    if bw is not None:
        rest = {k: v for k, v in kwargs.items()
                if k not in ("impedance_bandwidth_hz", "impedance_stiffness", "configuration_dependent_damping")}

        def make(b):
            return tuning.tune(robot, impedance_bandwidth_hz=b, **rest)
        with warnings.catch_warnings():  # the scan re-tunes many times; the spec's own warnings were caught above
            warnings.simplefilter("ignore", tuning.TuningWarning)
            sp = tuning.sp_stability_limit(robot, make, np.atleast_1d(bw), q_nom)
    if args.output:
        out = copy.deepcopy(cfg.data)
        out["impedance"] = {"stiffness": gains.Kd.tolist(), "damping": gains.Dd.tolist()}
        if gains.damping_of_q is not None:  # keep D_d(q): rebuilt from K_d and ξ at every q
            out["impedance"].update(configuration_dependent_damping=True,
                                    damping_ratio=np.broadcast_to(np.asarray(kwargs["impedance_damping_ratio"], float),
                                                                  (robot.task_dim,)).tolist())
        out["torque"] = {"Ks": gains.Ks.tolist(), "Kt": gains.Kt.tolist()}
        out["tuned_from"] = {"impedance": cfg.data.get("impedance", {}), "torque": cfg.data.get("torque", {})}
        if cfg.data.get("robot", {}).get("model") == "urdf" and not str(cfg.data["robot"]["urdf"]).startswith("builtin:"):
            out["robot"]["urdf"] = str((cfg.base_dir / cfg.data["robot"]["urdf"]).resolve())
        atomic_write(args.output, tomli_w.dumps(out))
    data = {"format": "flexcert-tuning/1", "toolkit_version": toolkit_version(), "input_sha256": cfg.sha256,
            "Ks": gains.Ks.tolist(), "Kt": gains.Kt.tolist(), "Kd": gains.Kd.tolist(), "Dd": gains.Dd.tolist(),
            "spec": gains.spec, "achieved": modes,
            "sp_limit_hz": None if sp is None or sp.limit_hz is None else (sp.limit_hz[0] if len(sp.limit_hz) == 1
                                                                          else sp.limit_hz),
            "sp_scan": None if sp is None else sp.to_dict(), "warnings": [str(w.message) for w in caught]}
    if args.json:
        write_json(args.json, data)
    if not args.quiet:
        for w in caught:
            print(f"flexcert: warning: {w.message}", file=sys.stderr)
        print("achieved closed-loop modes (decoupling controller, linearized at the nominal pose):")
        for mde in modes:
            print(f"  omega = {mde['omega_hz']:10.4f} Hz   xi = {mde['damping_ratio']:.4f}")
        if sp is not None:
            lim = "none found in the scan" if sp.limit_hz is None else ", ".join(f"{h:.4f}" for h in sp.limit_hz) + " Hz"
            print(f"singular-perturbation controller: stable up to an impedance bandwidth of {lim} "
                  f"(decoupling: no limit)")
        if args.output:
            print(f"wrote {args.output}")
    return 0


def _one_line_warning(default, quiet: bool):
    """``warnings.showwarning`` that prints a tuning warning as one line (``--quiet`` drops it)."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, TuningWarning):
            if not quiet:
                print(f"flexcert: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)
    return show


_COMMANDS = {"simulate": _cmd_simulate, "certify": _cmd_certify, "tune": _cmd_tune, "report": _cmd_report,
             "demo": _cmd_demo}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexcert`` console script; returns the exit code."""
    import shlex

    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    args.command_line = "flexcert " + shlex.join(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(warnings.showwarning, quiet=args.quiet)
            return _COMMANDS[args.command](args)
    except InputError as exc:
        print(f"flexcert: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexcert: interrupted", file=sys.stderr)
        return 2
    except Exception as exc:  # a failure, not a traceback
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"flexcert: error: {type(exc).__name__}: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
