"""The command line as a user meets it: interrupts, file modes, protected inputs, --quiet, NO_COLOR, help."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexcert.reports import cli
from flexcert.reports.cli import main
from helpers import default_sigint

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
SINGLE = EXAMPLES / "single_joint.toml"


def _wait_until_loaded(proc, library: str) -> bool:
    """Poll the child's memory map until ``library`` (a shared object's name) is loaded; False if it exited.

    The synchronisation of the interrupt tests: numpy's extension loads only inside :func:`main` (the CLI
    module imports nothing but ``os`` and ``sys``), so once it appears the child is past the interpreter's
    start-up, where CPython itself makes a KeyboardInterrupt fatal (``init_import_site``) before any code of
    flexcert runs.
    """
    maps = Path(f"/proc/{proc.pid}/maps")
    while proc.poll() is None:
        try:
            if library in maps.read_text():
                return True
        except OSError:
            return False
        time.sleep(0.002)
    return False


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to synchronise on the child")
@pytest.mark.parametrize("library, after", [
    ("_multiarray_umath", 0.0),      # numpy's extension is initialising: imports in progress
    ("pinocchio_pywrap", 0.0),       # Pinocchio's extension initialising (its package runs Python code); matplotlib's
                                     # ft2font was here, but certify no longer loads matplotlib before the report
    ("clarabel", 0.0),               # the solver loaded: the region samples, the SDP
    ("clarabel", 1.5),               # well into the computation
])
def test_sigint_at_any_moment_exits_130_with_one_line_and_no_file(tmp_path, library, after):
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "flexcert", "certify", str(EXAMPLES / "ur5_cartesian.toml"),
                             "--json", str(out / "c.json"), "--html", str(out / "r.html")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    loaded = _wait_until_loaded(proc, library)
    if loaded and after:
        time.sleep(after)            # any moment after the synchronisation point is a valid moment
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0:   # finished before the signal: nothing to check on this machine
        pytest.skip("certify finished before the interrupt")
    assert loaded, stderr
    assert proc.returncode == 130, stderr
    assert stderr == "flexcert: interrupted\n"
    assert list(out.iterdir()) == []   # no partial file, no temporary file


_SELF_INTERRUPTING_IMPORT = """
import importlib, signal, sys, time
sys.path.insert(0, {folder!r})
from flexcert.reports import cli

def command(args):
    try:
        importlib.import_module("selfint")     # sends SIGINT to this process half-way through its body
        time.sleep(60)                          # the deferred interrupt arrives after the import: here, or just before
    finally:
        DONE.append(getattr(sys.modules.get("selfint"), "DONE", False))
    return 0

DONE = []
cli._COMMANDS["certify"] = command
code = cli.main(["certify", "x.toml", "-q"])
print("imported", DONE, "code", code, flush=True)
"""


def test_a_ctrl_c_during_an_import_is_raised_after_the_import_not_inside_it(tmp_path):
    """A KeyboardInterrupt raised while a module initialises breaks it (an extension's init fails with
    ImportError and can abort the interpreter at exit, exit -6 not 130): the handler defers it to just after."""
    (tmp_path / "selfint.py").write_text("import os, signal\nos.kill(os.getpid(), signal.SIGINT)\n"
                                         "x = sum(range(100000))\nDONE = True\n")
    proc = subprocess.run([sys.executable, "-c", _SELF_INTERRUPTING_IMPORT.format(folder=str(tmp_path))],
                          capture_output=True, text=True, timeout=120, preexec_fn=default_sigint)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["imported [True] code 130"]      # the module's body ran to its end
    assert proc.stderr == "flexcert: interrupted\n"


_INTERRUPT_TURNED_INTO_AN_ERROR = """
import os, signal, sys
from flexcert.reports import cli

def command(args):
    try:                                   # as an extension does with a Ctrl-C inside its own code
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(10 ** 6))
    except KeyboardInterrupt:
        raise RuntimeError("Error in Function::call: interrupted") from None
    return 0

cli._COMMANDS["certify"] = command
print("code", cli.main(["certify", "x.toml", "-q"]), flush=True)
"""


def test_an_error_an_extension_makes_of_a_ctrl_c_is_the_interrupt_not_a_bug():
    """Under load (issue 28), a Ctrl-C landed inside compiled code that reported it as its own RuntimeError: the
    run printed a traceback as a bug and then "interrupted"; an error raised after a Ctrl-C is the interrupt."""
    proc = subprocess.run([sys.executable, "-c", _INTERRUPT_TURNED_INTO_AN_ERROR], capture_output=True, text=True,
                          timeout=120, preexec_fn=default_sigint)
    assert proc.stdout.splitlines() == ["code 130"], proc.stderr
    assert proc.stderr == "flexcert: interrupted\n"


def test_the_interrupt_tests_hold_in_a_suite_that_ignores_sigint():
    """Run in the background of a non-interactive shell (``python -m pytest &``), the suite ignores SIGINT and its
    children inherit that: the interrupt tests then ran certify to its end and timed out (issue 28, at load ~10).
    Their children start with SIGINT at its default (``helpers.default_sigint``)."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        inherited = subprocess.run([sys.executable, "-c", _INTERRUPT_TURNED_INTO_AN_ERROR], capture_output=True,
                                   text=True, timeout=120)
        restored = subprocess.run([sys.executable, "-c", _INTERRUPT_TURNED_INTO_AN_ERROR], capture_output=True,
                                  text=True, timeout=120, preexec_fn=default_sigint)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert inherited.stdout.splitlines() == ["code 0"]          # the child never saw its own Ctrl-C
    assert restored.stdout.splitlines() == ["code 130"] and restored.stderr == "flexcert: interrupted\n"


def test_a_run_leaves_the_callers_alarm_handler_in_place():
    """The deferred interrupt borrows SIGALRM only while it waits, and only when an interrupt was deferred."""
    def mine(signum, frame):
        pass

    previous = signal.signal(signal.SIGALRM, mine)
    try:
        assert main(["certify", str(SINGLE), "--quiet"]) == 0
        assert signal.getsignal(signal.SIGALRM) is mine
        from flexcert.reports import output

        output.interrupt_handler(signal.SIGINT, _import_frame())      # defer, as inside an import: arms the timer
        assert signal.getsignal(signal.SIGALRM) is output.interrupt_handler
        output.cancel_deferred_interrupt()
        assert signal.getsignal(signal.SIGALRM) is mine and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    finally:
        signal.signal(signal.SIGALRM, previous)
        from flexcert.reports.output import INTERRUPTED

        INTERRUPTED.clear()


def _import_frame():
    """A frame whose caller chain holds an importlib frame (a stand-in object with the two attributes read)."""
    class Frame:
        def __init__(self, filename, back):
            self.f_code = type("Code", (), {"co_filename": filename})()
            self.f_back = back
    return Frame("module.py", Frame("<frozen importlib._bootstrap>", None))


def test_the_import_test_sees_an_import_frame_and_nothing_else():
    from flexcert.reports.output import _importing

    assert not _importing(sys._getframe())
    assert not _importing(None)
    assert _importing(_import_frame())


def outputs(tmp_path):
    return {"json": tmp_path / "c.json", "html": tmp_path / "r.html", "pdf": tmp_path / "r.pdf",
            "toml": tmp_path / "g.toml", "png": tmp_path / "s.png", "sim": tmp_path / "s.json"}


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_outputs_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        o = outputs(tmp_path)
        assert main(["certify", str(SINGLE), "--json", str(o["json"]), "--html", str(o["html"]), "--pdf",
                     str(o["pdf"]), "-q"]) == 0
        assert main(["tune", str(EXAMPLES / "single_joint_spec.toml"), "-o", str(o["toml"]), "-q"]) == 0
        assert main(["simulate", str(SINGLE), "--plot", str(o["png"]), "--json", str(o["sim"]), "-q"]) == 0
    finally:
        os.umask(old)
    for path in o.values():
        assert path.stat().st_mode & 0o777 == mode, path.name


@pytest.mark.parametrize("args, message", [
    (["certify", "{cfg}", "--json", "{cfg}"], "--json: would overwrite the input file"),
    (["certify", "{cfg}", "--json", "{dir}/x.json", "--html", "{dir}/x.json"], "--html: same file as --json"),
    (["certify", "{cfg}", "--pdf", "{dir}/no/such/folder/r.pdf"], "--pdf: folder does not exist"),
    (["certify", "{cfg}", "--json", "{dir}"], "--json: is a folder"),
    (["tune", "{cfg}", "-o", "{cfg}"], "--output: would overwrite the input file"),
    (["simulate", "{cfg}", "--plot", "{dir}/./c.toml"], "--plot: would overwrite the input file"),
    (["report", "{dir}/c.json", "--html", "{dir}/c.json"], "--html: would overwrite the input file"),
    (["simulate", "{cfg}", "--plot", "{dir}/p.xyz", "--json", "{dir}/p.json"], "--plot: unknown figure format '.xyz'"),
    (["tune", "{cfg}", "-o", "{dir}/g.toml", "--maps", "{dir}/m.xyz"], "--maps: unknown figure format '.xyz'"),
    (["certify", "{cfg}", "--json", "-", "--html", "-"], "--html: same file as --json: standard output"),
])
def test_bad_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch, args, message):
    cfg = tmp_path / "c.toml"
    cfg.write_text((EXAMPLES / "single_joint_spec.toml").read_text())
    (tmp_path / "c.json").write_text("{}")
    before = cfg.read_bytes()
    from flexcert import sim, verify

    def no_work(*a, **k):
        raise AssertionError("the computation ran before the outputs were checked")
    monkeypatch.setattr(verify, "certify", no_work)
    monkeypatch.setattr(sim, "simulate", no_work)
    argv = [a.format(cfg=cfg, dir=tmp_path) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexcert: error: ") and message in err and err.count("\n") == 1
    assert cfg.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "c.toml"]


def test_quiet_keeps_the_verdict_line(capsys):
    assert main(["certify", str(SINGLE), "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("CERTIFIED (coverage: global, γ = ") and out.out.count("\n") == 1 and out.err == ""
    assert main(["simulate", str(SINGLE), "-q"]) == 0
    assert capsys.readouterr().out == "decoupling: ok\nsingular-perturbation: ok\n"


def test_no_color_is_honoured(tmp_path):
    env = {**os.environ, "NO_COLOR": "1"}
    script = ("import pty, os, sys\n"
              "pid, fd = pty.fork()\n"
              "if pid == 0:\n"
              f"    os.execvp(sys.executable, [sys.executable, '-m', 'flexcert', 'certify', {str(SINGLE)!r}, '-q'])\n"
              "out = b''\n"
              "while True:\n"
              "    try:\n"
              "        chunk = os.read(fd, 4096)\n"
              "    except OSError:\n"
              "        break\n"
              "    if not chunk:\n"
              "        break\n"
              "    out += chunk\n"
              "os.waitpid(pid, 0)\n"
              "sys.stdout.write(repr(out))\n")
    coloured = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                              env={k: v for k, v in env.items() if k != "NO_COLOR"}).stdout
    plain = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env).stdout
    assert "\\x1b[32mCERTIFIED" in coloured          # a terminal gets colour ...
    assert "CERTIFIED" in plain and "\\x1b[" not in plain   # ... unless NO_COLOR is set


def test_every_argument_has_help_and_help_lists_the_exit_codes(capsys):
    parser = cli._parser()
    subparsers = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sub in subparsers.choices.items():
        for action in sub._actions:
            assert action.help, f"flexcert {name} {action.dest} has no help text"
        text = sub.format_help()
        for code in cli.EXIT_CODES:
            assert f"\n  {code:<4} " in text, (name, code)
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0 and "exit codes:" in capsys.readouterr().out


def test_tune_output_is_compact_and_names_its_source(tmp_path):
    spec = EXAMPLES / "single_joint_spec.toml"
    out = tmp_path / "g.toml"
    assert main(["tune", str(spec), "-o", str(out), "-q"]) == 0
    text = out.read_text()
    lines = text.splitlines()
    assert lines[0].startswith(f"# Explicit gains written by `flexcert tune {spec} -o {out} -q`")
    assert str(spec.resolve()) in lines[1]
    assert "#   [impedance] bandwidth_hz = [3.5], damping_ratio = [0.7], nominal_q = [0.1745]" in lines
    assert "[\n" not in text and len(lines) < 45
    import tomllib

    data = tomllib.loads(text)
    assert data["torque"]["Ks"] == [pytest.approx(2 * 0.2 * 2 * 3.141592653589793 * 18.0, rel=1e-12)]


def test_a_bug_shows_its_traceback_with_exit_70(monkeypatch, capsys):
    from flexcert import verify

    def broken(*a, **k):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr(verify, "certify", broken)
    assert main(["certify", str(SINGLE)]) == 70
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err and "please report it" in err


def test_report_without_output_is_bad_input(capsys):
    assert main(["report", "whatever.json"]) == 2
    assert capsys.readouterr().err == "flexcert: error: report: nothing to write: give --html F and/or --pdf F\n"


def test_certify_json_without_simulate_renders_a_report(tmp_path, capsys):
    cert = tmp_path / "c.json"
    assert main(["certify", str(SINGLE), "--json", str(cert), "-q"]) == 0
    assert "simulation" not in json.loads(cert.read_text())
    html = tmp_path / "r.html"
    assert main(["report", str(cert), "--html", str(html)]) == 0
    assert "No simulation is embedded in this certificate" in html.read_text()


def test_the_report_analyses_run_only_when_asked_for(tmp_path, capsys, monkeypatch):
    """certify computes what the certificate needs: the SP scan and the stability maps (report-only, 30 % of the CPU
    of a certify with [controller]) run with --analyses, --html or --pdf, and the certificate is the same without
    them."""
    from flexcert.reports import report_data

    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE.read_text() + "\n[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n")
    calls = []
    real_maps, real_scan = report_data.implemented_maps, report_data.sp_scan
    monkeypatch.setattr(report_data, "implemented_maps", lambda *a: calls.append("maps") or real_maps(*a))
    monkeypatch.setattr(report_data, "sp_scan", lambda *a: calls.append("scan") or real_scan(*a))
    plain, full = tmp_path / "plain.json", tmp_path / "full.json"
    assert main(["certify", str(cfg), "--json", str(plain), "-q"]) == 0
    assert calls == []
    assert main(["certify", str(cfg), "--json", str(full), "--analyses", "-q"]) == 0
    assert calls == ["scan", "maps"]
    a, b = json.loads(plain.read_text()), json.loads(full.read_text())
    assert "sp_scan" not in a and "stability_maps" not in a and b["sp_scan"]["limit_hz"] and b["stability_maps"]
    def untimed(x):                               # the details and margins state each run's CPU time ("0.12 s")
        import re

        if isinstance(x, dict):
            return {k: untimed(v) for k, v in x.items() if k not in ("seconds", "elapsed") and "time" not in k}
        if isinstance(x, str):
            return re.sub(r"\d+(\.\d+)? s\b", "_ s", x)
        return [untimed(v) for v in x] if isinstance(x, list) else x

    for key in ("verdict", "guarantees", "margins"):
        assert untimed(a[key]) == untimed(b[key]), key
    numbers = lambda d: [(c["name"], c["value"], c["threshold"], c["in_verdict"]) for c in d["conditions"]]  # noqa
    assert numbers(a) == numbers(b)
    html = tmp_path / "r.html"
    assert main(["report", str(plain), "--html", str(html)]) == 0
    assert "certify with <code>--analyses</code>" in html.read_text()
    calls.clear()
    assert main(["certify", str(cfg), "--html", str(html), "-q"]) == 0
    assert calls == ["scan", "maps"] and 'id="fig-maps"' in html.read_text()


def test_an_interrupt_that_something_swallowed_still_stops_the_run_and_writes_nothing(tmp_path, capsys,
                                                                                        monkeypatch):
    """numba's LLVM object cache runs Python inside a ctypes callback, where a KeyboardInterrupt is printed and
    ignored: the handler remembers the Ctrl-C, so the run still exits 130 and no output is committed."""
    import signal

    from flexcert.reports import output

    real_write = output.atomic_write

    def swallowing_write(path, data, writer=None):
        try:                                   # the Ctrl-C arrives inside code that swallows it
            output.interrupt_handler(signal.SIGINT, None)
        except KeyboardInterrupt:
            pass
        return real_write(path, data, writer)

    monkeypatch.setattr(output, "atomic_write", swallowing_write)
    out = tmp_path / "c.json"
    assert main(["certify", str(SINGLE), "--quiet", "--json", str(out)]) == 130
    assert capsys.readouterr().err == "flexcert: interrupted\n"
    assert list(tmp_path.iterdir()) == []
    assert main(["certify", str(SINGLE), "--quiet"]) == 0           # the next run starts clean


class _FifoReader:
    """A FIFO in a test folder and a thread that reads it to the end: a stand-in for a device output (tests never
    write to the real /dev/null or /dev/full: a regression would replace them for the whole machine)."""

    def __init__(self, path):
        import threading

        self.path, self.received = path, []
        os.mkfifo(path)
        self.thread = threading.Thread(target=lambda: self.received.append(Path(path).read_bytes()), daemon=True)
        self.thread.start()          # opening a FIFO for writing blocks until this reader has opened it

    def close(self):
        if self.path.exists() and self._is_fifo():
            try:                             # unblock the reader if the run never wrote (never blocks; harmless
                # after a write: a writer that opens and closes adds no data, and without a reader it is ENXIO)
                os.close(os.open(self.path, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
        self.thread.join(timeout=60)

    def _is_fifo(self):
        import stat

        return stat.S_ISFIFO(os.stat(self.path).st_mode)


def test_a_fifo_as_output_is_written_through_and_stays_a_fifo(tmp_path):
    """An output that exists and is not a regular file (a FIFO here; /dev/null, a terminal) is written into, never
    replaced by a regular file: the rename of an atomic write would replace the node itself."""
    fifo = _FifoReader(tmp_path / "pipe")
    try:
        code = main(["certify", str(SINGLE), "--quiet", "--json", str(fifo.path)])
    finally:
        fifo.close()
    assert code == 0
    assert fifo._is_fifo()
    assert json.loads(fifo.received[0])["format"].startswith("flexcert-certificate/")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]      # no temporary file left beside it


def test_a_symlink_to_a_device_stays_and_the_device_is_written_through(tmp_path):
    fifo = _FifoReader(tmp_path / "device")
    link = tmp_path / "out.json"
    link.symlink_to(fifo.path)
    try:
        code = main(["certify", str(SINGLE), "--quiet", "--json", str(link)])
    finally:
        fifo.close()
    assert code == 0 and link.is_symlink() and fifo._is_fifo()
    assert json.loads(fifo.received[0])["verdict"] == "certified"


def test_a_symlink_to_a_file_stays_a_link_and_its_target_gets_the_output(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "c.json"
    link.symlink_to(target)
    assert main(["certify", str(SINGLE), "--quiet", "--json", str(link)]) == 0
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert json.loads(target.read_text())["format"].startswith("flexcert-certificate/")


def test_a_device_that_refuses_the_write_is_exit_2_naming_it(tmp_path, capsys, monkeypatch):
    """/dev/full's ENOSPC comes from the write, which names no file: the message names the output."""
    import errno

    from flexcert.reports import output

    class Full:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def write(self, data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    fifo = tmp_path / "full"
    os.mkfifo(fifo)                                  # nobody opens it: the stand-in open below never blocks
    monkeypatch.setattr(output, "open", lambda path, mode: Full(), raising=False)
    assert main(["certify", str(SINGLE), "--quiet", "--json", str(fifo)]) == 2
    assert capsys.readouterr().err == f"flexcert: error: {fifo}: {os.strerror(errno.ENOSPC)}\n"


def test_dash_writes_the_json_to_stdout_and_the_verdict_to_stderr(capsys):
    assert main(["certify", str(SINGLE), "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["verdict"] == "certified"          # stdout holds the JSON and nothing else
    assert "CERTIFIED" in err and "CERTIFIED" not in out


def test_dash_for_a_figure_writes_png_bytes_to_stdout(capfdbinary, tmp_path):
    assert main(["simulate", str(SINGLE), "--quiet", "--plot", "-"]) == 0
    out = capfdbinary.readouterr().out
    assert out.startswith(b"\x89PNG\r\n\x1a\n")


def test_no_command_prints_the_usage_and_the_commands(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: flexcert") and "certify" in err and "design" in err and "exit codes" in err.lower()


def test_a_folder_given_as_the_urdf_is_named_as_a_folder(tmp_path, capsys):
    cfg = tmp_path / "arm.toml"
    cfg.write_text((EXAMPLES / "ur5_cartesian.toml").read_text().replace('urdf = "builtin:ur5"', 'urdf = "."'))
    assert main(["certify", str(cfg)]) == 2
    assert capsys.readouterr().err == f"flexcert: error: robot.urdf: is a folder, expected a URDF file: {tmp_path}\n"


def test_counts_of_one_are_singular(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE.read_text().replace("q_min = [-3.1416]", "q_min = [0.0, 1.0]"))
    assert main(["certify", str(cfg), "--quiet"]) == 2
    assert capsys.readouterr().err == "flexcert: error: region.q_min: expected 1 number, got 2\n"


def test_the_counted_wording():
    from flexcert.sim import counted

    assert [counted(k, "cell") for k in (0, 1, 2)] == ["0 cells", "1 cell", "2 cells"]


def test_certify_checks_the_simulation_table_even_without_simulate(tmp_path, capsys, monkeypatch):
    """A bad [simulation] table passed certify unchecked (exit 0) and failed only at --html or simulate."""
    from flexcert import verify

    monkeypatch.setattr(verify, "certify", lambda *a, **k: pytest.fail("certified before the config was checked"))
    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE.read_text().replace("target = [0.17453]", "target = [0.17453, 0.2]"))
    assert main(["certify", str(cfg), "--quiet", "--json", str(tmp_path / "c.json")]) == 2
    assert capsys.readouterr().err == "flexcert: error: simulation.target: expected 1 number, got 2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_a_refused_config_is_refused_before_python_control_is_imported(tmp_path):
    """Every refusal cost the whole stack's import (2–3 s on a loaded machine): a typo'd key is refused before the
    claim checks load python-control (0.8 s of flexcert.sim's import), before the simulator loads scipy.integrate
    (most of the rest), and before any solver."""
    cfg = tmp_path / "typo.toml"
    cfg.write_text(SINGLE.read_text().replace("samples = 10000", "sampels = 10000"))
    code = ("import sys\nfrom flexcert.reports.cli import main\n"
            f"code = main(['certify', {str(cfg)!r}])\n"
            "print(code, sorted(m for m in ('control', 'cvxpy', 'clarabel', 'pinocchio', 'scipy.integrate') "
            "if m in sys.modules))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stdout.strip() == "2 []", proc.stderr
    assert proc.stderr == "flexcert: error: region.sampels: unknown key (did you mean samples?)\n"


def test_the_environment_is_read_at_the_command_line_only(tmp_path, capsys, monkeypatch):
    """FLEXCERT_JETS and friends configure the `flexcert` command; the library reads its settings, not the
    environment; a bad value is refused by the variable's name, exit 2, one line."""
    from flexcert import sim

    monkeypatch.setenv("FLEXCERT_JETS", "differences")
    robot = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    step = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.05, samples=6)
    from helpers import table1_gains

    assert sim.simulate(robot, sim.Decoupling(robot, table1_gains()),
                        step).rhs.startswith("casadi")   # the API: not read
    out = tmp_path / "s.json"
    assert main(["simulate", str(SINGLE), "--controller", "decoupling", "--json", str(out), "-q"]) == 0
    assert json.loads(out.read_text())["results"][0]["rhs"].startswith("python: differences requested")
    assert sim.current_settings().jets == "auto"                     # restored after the command
    monkeypatch.setenv("FLEXCERT_JETS", "fast")
    assert main(["simulate", str(SINGLE), "-q"]) == 2
    err = capsys.readouterr().err
    assert err == "flexcert: error: FLEXCERT_JETS: expected one of auto, exact, differences, got 'fast'\n"
