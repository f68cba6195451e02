"""Writing output files atomically (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

import json
import os
import tempfile
import threading
from pathlib import Path

__all__ = ["atomic_write", "write_json", "plain_json", "read_input", "toolkit_version", "check_outputs",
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

        signal.signal(signal.SIGALRM, interrupt_handler)
        signal.setitimer(signal.ITIMER_REAL, _IMPORT_RETRY)
        return
    raise KeyboardInterrupt


def cancel_deferred_interrupt() -> None:
    """Stop the retry timer of :func:`interrupt_handler` (at the end of a run)."""
    import signal

    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C arrived in this run (its first raise may have been swallowed)."""
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


def toolkit_version() -> str:
    """The version of flexcert (``flexcert.__version__``)."""
    from flexcert import __version__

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


def check_outputs(outputs: dict, inputs: list) -> None:
    """Refuse, before any work, outputs that cannot be written or would destroy an input.

    Parameters
    ----------
    outputs : dict
        Option name (``"--json"``) to path (or None when not asked for).
    inputs : list of path
        Files the command reads (config, certificate, URDF).

    Raises
    ------
    InputError
        Naming the option: its folder does not exist or is not writable, it is a
        folder, it is the same file as an input, or two options name one file.
    """
    from flexcert.sim import InputError

    seen: dict = {}
    for option, raw in outputs.items():
        if raw is None:
            continue
        path = Path(raw)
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
            if _same_file(path, other_path):
                raise InputError(option, f"same file as {other}: {path}")
        seen[option] = path


def read_input(path, field: str) -> bytes:
    """The bytes of an input file; an unreadable file is an input error naming ``field``."""
    from flexcert.sim import InputError

    path = Path(path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(field, f"cannot read {path}: {exc.strerror or exc}") from None


def atomic_write(path, data: bytes | str, writer=None) -> Path:
    """Write ``data`` (or call ``writer(tmp_path)``) to ``path`` via a temporary file and rename.

    An interrupted run leaves the old file (or none), never a half-written one.
    The file gets the mode a plain ``open`` would give it (0666 less the umask),
    not the 0600 of the temporary file.
    """
    path = Path(path)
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


def plain_json(obj):
    """``obj`` as plain JSON data: numpy values converted, NaN and inf replaced by None."""
    from flexcert.sim import plain_data

    return plain_data(obj)


def write_json(path, obj) -> Path:
    """Write ``obj`` as standard JSON (NaN becomes null), atomically."""
    text = json.dumps(plain_json(obj), indent=1, allow_nan=False)
    return atomic_write(path, text + "\n")
