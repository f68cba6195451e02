"""Writing output files atomically (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

import json
import os
import stat
import sys
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_write", "write_json", "plain_json", "read_input", "toolkit_version", "check_outputs", "STDOUT",
           "FIGURE_FORMATS", "figure_format", "write_figure", "written_through", "staging_folder",
           "interrupt_handler", "cancel_deferred_interrupt", "check_interrupt", "INTERRUPTED"]

#: set by :func:`interrupt_handler`: a Ctrl-C was received in this run, even if the KeyboardInterrupt it raised
#: was swallowed (Python ignores exceptions raised inside a ctypes callback, as numba's LLVM cache uses)
INTERRUPTED = threading.Event()


#: how long a Ctrl-C that arrived while a module was being imported waits before it is raised (seconds)
_IMPORT_RETRY = 0.02


def _importing(frame) -> bool:
    """Whether ``frame`` (the frame a signal interrupted) runs inside an import.

    A KeyboardInterrupt raised there, while an extension module initialises
    (matplotlib's ``ft2font`` runs Python code while it creates its enums), turns
    into ``ImportError: initialization failed`` and can abort the interpreter at
    shutdown; a pure-Python module is left half-imported.
    """
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


def interrupt_handler(signum, frame) -> None:
    """SIGINT: remember it, then raise KeyboardInterrupt as Python's default handler does.

    Inside an import the raise is deferred: a timer (SIGALRM) retries every
    20 ms and raises once the import has finished.
    """
    INTERRUPTED.set()
    if _importing(frame):
        import signal

        if not _ALARM:                    # the caller's SIGALRM handler, restored by cancel_deferred_interrupt
            _ALARM.append(signal.signal(signal.SIGALRM, interrupt_handler))
        signal.setitimer(signal.ITIMER_REAL, _IMPORT_RETRY)
        return
    raise KeyboardInterrupt


#: the SIGALRM handler that was in place before a deferred interrupt armed the retry timer (empty: not armed)
_ALARM: list = []


def cancel_deferred_interrupt() -> None:
    """Stop the retry timer of :func:`interrupt_handler` and restore the SIGALRM handler it replaced (at the end
    of a run; nothing when no interrupt was deferred)."""
    import signal

    if _ALARM:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, _ALARM.pop())


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C arrived in this run (its first raise may have been swallowed)."""
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


#: the output name that means standard output
STDOUT = "-"

#: the figure formats an output's suffix may name (matplotlib writes each; no suffix means PNG)
FIGURE_FORMATS = ("png", "svg", "pdf")

#: where an output named ``-`` goes: the command line sets it to the real standard output while the
#: human-readable lines go to stderr (:func:`flexcert.reports.cli.main`); None means ``sys.stdout``
DATA_STDOUT = [None]


def figure_format(option: str, path) -> str:
    """The figure format named by ``path``'s suffix (no suffix: PNG); an InputError naming ``option`` otherwise."""
    from flexcert.sim import InputError

    suffix = Path(str(path)).suffix          # "" for "-" (standard output) and for a name without one: PNG
    fmt = suffix.lstrip(".").lower() or "png"
    if fmt not in FIGURE_FORMATS:
        raise InputError(option, f"unknown figure format {suffix!r} (expected a name ending in "
                                 f"{', '.join('.' + f for f in FIGURE_FORMATS)})")
    return fmt


def written_through(path) -> bool:
    """Whether an output is written through rather than replaced: ``-`` (standard output), or an existing file that
    is neither a regular file nor a folder (a device such as /dev/null, a FIFO, /dev/stdout)."""
    if str(path) == STDOUT:
        return True
    try:
        mode = os.stat(path).st_mode
        return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)
    except (FileNotFoundError, NotADirectoryError):
        return False


def toolkit_version() -> str:
    """The version of flexcert (``flexcert.__version__``)."""
    from flexcert._version import __version__

    return __version__


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b) or a.resolve() == b.resolve()
    except OSError:
        return a.resolve() == b.resolve()


def check_outputs(outputs: dict, inputs: list, figures: tuple = ()) -> None:
    """Refuse, before any work, outputs that cannot be written or would destroy an input.

    Parameters
    ----------
    outputs : dict
        Option name (``"--json"``) to path (or None when not asked for); ``-`` is
        standard output, an existing device or FIFO is written through.
    inputs : list of path
        Files the command reads (config, certificate, URDF).
    figures : tuple of str
        The options in ``outputs`` that are figures: their suffix must name one of
        :data:`FIGURE_FORMATS`.

    Raises
    ------
    InputError
        Naming the option: its folder does not exist or is not writable, it is a
        folder, it is the same file as an input, two options name one file (or
        both standard output), or a figure's format is unknown.
    """
    from flexcert.sim import InputError

    seen: dict = {}
    for option, raw in outputs.items():
        if raw is None:
            continue
        if str(raw) == STDOUT:
            for other, other_path in seen.items():
                if other_path == STDOUT:
                    raise InputError(option, f"same file as {other}: standard output ('-')")
            seen[option] = STDOUT
            continue
        path = Path(raw)
        if written_through(path):       # written through, never replaced: nothing to compare with the inputs
            seen[option] = path
            continue
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise InputError(option, f"folder does not exist: {folder}")
        if path.is_dir():
            raise InputError(option, f"is a folder, expected a file name: {path}")
        if not os.access(folder, os.W_OK):
            raise InputError(option, f"folder is not writable: {folder}")
        for inp in inputs:
            if inp is not None and _same_file(path, Path(inp)):
                raise InputError(option, f"would overwrite the input file {inp}")
        for other, other_path in seen.items():
            if other_path != STDOUT and _same_file(path, other_path):
                raise InputError(option, f"same file as {other}: {path}")
        seen[option] = path
    for option in figures:                  # after the checks that protect the inputs, which matter more
        if outputs.get(option) is not None:
            figure_format(option, outputs[option])


def read_input(path, field: str) -> bytes:
    """The bytes of an input file; an unreadable file is an input error naming ``field``."""
    from flexcert.sim import InputError

    path = Path(path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(field, f"cannot read {path}: {exc.strerror or exc}") from None


def write_figure(path, fig, option: str) -> Path:
    """Save a matplotlib figure to ``path`` in the format its suffix names (``option`` names the flag in an
    error), atomically, and close it: a figure left open stays in pyplot's memory for the whole process."""
    import matplotlib.pyplot as plt

    fmt = figure_format(option, path)
    try:
        return atomic_write(path, b"", writer=lambda tmp: fig.savefig(tmp, format=fmt, dpi=120))
    finally:
        plt.close(fig)


def atomic_write(path, data: bytes | str, writer=None) -> Path:
    """Write ``data`` (or call ``writer(tmp_path)``) to ``path`` via a temporary file and rename.

    An interrupted run leaves the old file (or none), never a half-written one.
    The file gets the mode a plain ``open`` would give it (0666 less the umask),
    not the 0600 of the temporary file. A symbolic link stays a link (its target
    is replaced); ``-`` (standard output) and an existing file that is not a
    regular file (``/dev/null``, a FIFO) are written through, never replaced.
    """
    if written_through(path):
        return _write_through(path, data, writer)
    path = Path(path)
    if path.is_symlink():            # the link stays; its target is replaced
        path = path.resolve()
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        from flexcert.sim import InputError

        raise InputError("output", f"folder does not exist: {directory}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        if writer is None:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode() if isinstance(data, str) else data)
        else:
            os.close(fd)
            writer(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        check_interrupt()                # an interrupted run writes nothing, whatever swallowed the interrupt
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _write_through(path, data: bytes | str, writer) -> Path:
    """Write the output's bytes into ``-`` or a device/FIFO (opened for writing, not replaced), all at once."""
    if writer is not None:
        fd, tmp = tempfile.mkstemp(suffix=".tmp")
        os.close(fd)
        try:
            writer(tmp)
            data = Path(tmp).read_bytes()
        finally:
            os.unlink(tmp)
    data = data.encode() if isinstance(data, str) else data
    check_interrupt()
    if str(path) == STDOUT:
        stream = DATA_STDOUT[0] or sys.stdout
        stream.flush()
        buffer = getattr(stream, "buffer", None)
        if buffer is not None:
            buffer.write(data)
            buffer.flush()
        else:
            stream.write(data.decode())
            stream.flush()
        return Path(STDOUT)
    try:
        with open(path, "wb") as fh:
            fh.write(data)
    except OSError as exc:           # /dev/full: ENOSPC from the write, which names no file
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    return Path(path)


@contextmanager
def staging_folder(out):
    """A hidden folder beside ``out`` to write a set of files into; on success they are moved into ``out`` (the
    folder renamed into place, with the mode ``mkdir`` would give it, when ``out`` does not exist), on an error or an
    interrupt the folder is removed: no half-written set of files is ever left in ``out``."""
    import shutil

    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        yield folder
        check_interrupt()
        if out.is_dir():
            for f in sorted(folder.iterdir()):
                os.replace(f, out / f.name)
        else:
            os.chmod(folder, 0o777 & ~_umask())
            os.rename(folder, out)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def plain_json(obj):
    """``obj`` as plain JSON data: numpy values converted, NaN and inf replaced by None."""
    from flexcert.sim import plain_data

    return plain_data(obj)


def write_json(path, obj) -> Path:
    """Write ``obj`` as standard JSON (NaN becomes null), atomically."""
    text = json.dumps(plain_json(obj), indent=1, allow_nan=False)
    return atomic_write(path, text + "\n")
