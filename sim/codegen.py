"""Generated code: CasADi functions compiled to C once, cached on disk, called through ctypes (DESIGN §11).

A function is generated as C and compiled into a shared library under ``$FLEXCERT_CACHE`` (default
``~/.cache/flexcert``), named by a hash of the generated code, which holds the model's numbers but no gains.
Without a C compiler (``cc``, or ``$CC``), or with ``FLEXCERT_COMPILE=0``, CasADi's own evaluator runs it.

Building the expressions and generating the code only to find the library's name cost a second a process for
the UR5's closed loop (:func:`compiled_functions`): a set of functions is therefore also indexed by its
*definition* — the caller's description of what it is made of (the models' numbers, the law, the force kind)
with the CasADi version and the source of the modules that build expressions — and a process that finds the
index loads the libraries it names without building anything.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .settings import current_settings

__all__ = ["compiler", "cache_dir", "compiled_functions"]


def compiler() -> str | None:
    """The C compiler used for generated code (``$CC`` or ``cc``/``gcc``), or None (then no compilation), also
    when :func:`flexcert.sim.settings` turns compilation off (``compile=False``)."""
    if not current_settings().compile:
        return None
    return _find_compiler(os.environ.get("CC"), os.environ.get("PATH", ""))


@functools.lru_cache(maxsize=4)
def _find_compiler(cc: str | None, path: str) -> str | None:
    for name in (cc, "cc", "gcc"):
        if name and shutil.which(name, path=path):
            return shutil.which(name, path=path)
    return None


def cache_dir() -> Path:
    """Where compiled functions are kept: the settings' ``cache`` (default ``~/.cache/flexcert``), ``/casadi``."""
    return Path(current_settings().cache or Path.home() / ".cache" / "flexcert") / "casadi"


class _VMFunction:
    """A CasADi function run by CasADi's evaluator; dense numpy outputs (column-major flattening)."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, *args):
        import casadi as ca

        out = self.fn.call([ca.DM(np.asarray(a, dtype=float)) for a in args])
        return [np.asarray(o.full(), dtype=float).reshape(-1, order="F") for o in out]

    def bound(self, constants: dict):
        """A caller of the other inputs, in order, with the inputs at the positions of ``constants`` fixed."""
        n_in = self.fn.n_in()
        free = [i for i in range(n_in) if i not in constants]

        def call(*args):
            full = dict(constants)
            full.update(zip(free, args))
            return self(*[full[i] for i in range(n_in)])

        return call


class _CFunction:
    """A generated and compiled CasADi function called through ctypes with preallocated buffers
    (a few µs per call, against tens for a call through CasADi's Python layer)."""

    def __init__(self, lib, signature: dict, file: str):
        """``signature``: the function's ``name`` and the sizes of its inputs and outputs (``nnz_in``, ``nnz_out``;
        :func:`_signature`), so a cached library is called without building the CasADi function again. ``file``:
        where the library was loaded from (``path``: its name in the cache)."""
        import ctypes

        name = signature["name"]
        self._lib, self.signature, self.file, self.path = lib, signature, str(file), Path(file).name
        self.library = lib                  # the loaded library: the function's symbols and any appended driver's
        self._f = getattr(lib, name)
        work = getattr(lib, name + "_work")
        c_int = ctypes.c_longlong
        sizes = [c_int() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(c_int)] * 4
        if work(*[ctypes.byref(x) for x in sizes]) != 0:
            raise RuntimeError(f"{name}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (int(x.value) for x in sizes)
        self._iw = np.zeros(max(sz_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(sz_w, 1), dtype=np.float64)
        self._in = [np.zeros(k) for k in signature["nnz_in"]]
        self._out = [np.zeros(k) for k in signature["nnz_out"]]
        ptr = ctypes.POINTER(ctypes.c_double)
        self._arg = (ptr * max(sz_arg, 1))(*[b.ctypes.data_as(ptr) for b in self._in])
        self._res = (ptr * max(sz_res, 1))(*[b.ctypes.data_as(ptr) for b in self._out])
        self._f.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._f.restype = ctypes.c_int
        self._ptrs = (ctypes.addressof(self._arg), ctypes.addressof(self._res), self._iw.ctypes.data,
                      self._w.ctypes.data)

    def __call__(self, *args):
        for buf, a in zip(self._in, args):
            if getattr(a, "ndim", 0) > 1:
                a = a.ravel(order="F")
            buf[:] = a
        if self._f(*self._ptrs, 0) != 0:
            raise RuntimeError("a compiled jet function failed")
        return [o.copy() for o in self._out]

    def casadi_function(self):
        """The compiled function as a CasADi ``external`` (the library it was loaded from), for CasADi's own
        solvers: its derivatives by forward differences (enough for an implicit integrator's Newton matrix). None
        when that file is gone (a cache emptied under a running process: ctypes still holds the library, CasADi
        cannot load it)."""
        import casadi as ca

        if not os.path.isfile(self.file):
            return None
        try:
            return ca.external(self.signature["name"], self.file, {"enable_fd": True, "fd_method": "forward"})
        except RuntimeError:
            return None

    def bound(self, constants: dict):
        """A caller of the other inputs, in order, with the inputs at the positions of ``constants`` written
        once into buffers of its own (the per-call cost is then the varying inputs' copies and the C call)."""
        own = _CFunction(self._lib, self.signature, self.file)
        for i, value in constants.items():
            value = np.asarray(value, dtype=float)
            own._in[i][:] = value.ravel(order="F") if value.ndim > 1 else value
        buffers = [b for i, b in enumerate(own._in) if i not in constants]
        f, ptrs, out = own._f, own._ptrs, own._out

        def call(*args, _own=own):                  # _own keeps the buffers (and the pointers to them) alive
            for buf, a in zip(buffers, args):
                buf[:] = a
            if f(*ptrs, 0) != 0:
                raise RuntimeError("a compiled function failed")
            return [o.copy() for o in out]

        return call


def _compiled(fn, model_key: str, appended: str = ""):
    """One function generated as C, compiled to a cached shared library and called through ctypes (None
    without a compiler, or when compiling fails: then CasADi's evaluator runs). Large functions are
    compiled without optimisation (``-O0``: seconds instead of minutes, about 4× slower code). ``appended``:
    C source compiled into the same library after the generated code (a driver that calls the function)."""
    import ctypes

    import casadi as ca

    cc = compiler()
    if cc is None:
        return None
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text() + appended
    level = "-O1" if len(source) < _LARGE_SOURCE else "-O0"
    digest = hashlib.sha256((ca.__version__ + "|" + model_key + "|" + level + "|" + source).encode()).hexdigest()[:20]
    directory = cache_dir()
    lib = directory / f"{name}_{digest}.so"
    if not lib.exists():
        try:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=directory) as tmp:
                src = Path(tmp, f"{name}.c")
                src.write_text(source)
                out = Path(tmp, lib.name)
                subprocess.run([cc, level, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"], check=True,
                               capture_output=True, timeout=900)
                os.replace(out, lib)                       # atomic: a concurrent process sees all or nothing
        except (OSError, subprocess.SubprocessError):
            return None
    try:
        return _CFunction(ctypes.CDLL(str(lib)), _signature(fn), lib)
    except (OSError, AttributeError, RuntimeError):
        return None


def _signature(fn) -> dict:
    """What calling a compiled CasADi function needs: its name and the sizes of its inputs and outputs; and its
    number of instructions (0 for a function that has none of its own, e.g. a ``map``)."""
    try:
        instructions = int(fn.n_instructions())
    except RuntimeError:
        instructions = 0
    return {"name": fn.name(), "nnz_in": [int(fn.nnz_in(i)) for i in range(fn.n_in())],
            "nnz_out": [int(fn.nnz_out(i)) for i in range(fn.n_out())], "instructions": instructions}


#: generated sources above this size (bytes) are compiled with -O0 (gcc's -O1 took minutes on a 1.2 MB stage; the
#: UR5's closed loop, 0.4 MB, takes 4 s at -O1 and runs 4× faster than at -O0)
_LARGE_SOURCE = 1_000_000


@functools.lru_cache(maxsize=1)
def _expression_source() -> str:
    """A hash of the source of the sim package, where every expression is built (its backends, tasks, forces,
    laws): a change to any of them changes every definition's index."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def _casadi_version() -> str:
    """The CasADi that builds and generates the functions (already imported by the callers' expressions; the
    package metadata cost 24 ms a process)."""
    import casadi

    return casadi.__version__


def _index_path(definition: str) -> Path:
    digest = hashlib.sha256(f"{_casadi_version()}|{_expression_source()}|{definition}".encode()).hexdigest()[:24]
    return cache_dir() / f"definition_{digest}.json"


def _from_index(path: Path) -> dict | None:
    """The compiled functions an index names, or None when it is missing, unreadable or names a library that is
    not there (then the caller builds them again)."""
    import ctypes

    try:
        entries = json.loads(path.read_text())["functions"]
        return {key: _CFunction(ctypes.CDLL(str(cache_dir() / e["library"])), e, cache_dir() / e["library"])
                for key, e in entries.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RuntimeError):
        return None


def _write_index(path: Path, compiled: dict) -> None:
    entries = {key: dict(c.signature, library=c.path) for key, c in compiled.items()}
    tmp = None
    try:
        with tempfile.NamedTemporaryFile("w", dir=path.parent, suffix=".tmp", delete=False) as f:
            tmp = f.name
            json.dump({"functions": entries}, f)
        os.replace(tmp, path)                   # atomic: a concurrent process sees the whole index or none
    except OSError:                             # no index: the next process builds the expressions again
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def compiled_functions(definition: str, build, compile_code: bool = True,
                       appended: dict | None = None) -> tuple[dict, dict, str]:
    """The functions ``build()`` returns (``{key: casadi.Function}``), compiled, as callers.

    Parameters
    ----------
    definition : str
        Everything the functions are made of (the caller's key: the models' numbers and the choices that
        shape the expressions). Equal definitions must give equal functions; the index adds the CasADi version
        and the source of the sim package, so that a change of either builds them again.
    build : callable
        Builds the CasADi functions; called only when no index names compiled libraries for them.
    compile_code : bool
        False runs CasADi's evaluator (as without a compiler).
    appended : dict, optional
        ``{key: C source}`` compiled into that function's library after its generated code (its symbols are
        then in the caller's ``library``); part of the definition, so it must come from the sim package.

    Returns
    -------
    calls : dict
        ``{key: caller}``, each with ``bound(constants)`` (:class:`_CFunction` or :class:`_VMFunction`).
    sizes : dict
        ``{key: number of instructions}`` of each function.
    backend : str
        ``"casadi-compiled"`` or ``"casadi"``.
    """
    index = _index_path(definition) if compile_code and compiler() is not None else None
    if index is not None and index.exists():
        cached = _from_index(index)
        if cached is not None:
            return cached, {k: int(c.signature["instructions"]) for k, c in cached.items()}, "casadi-compiled"
    functions = build()
    sizes = {k: _signature(f)["instructions"] for k, f in functions.items()}
    if index is not None:
        compiled = {k: _compiled(f, definition, (appended or {}).get(k, "")) for k, f in functions.items()}
        if all(c is not None for c in compiled.values()):
            _write_index(index, compiled)
            return compiled, sizes, "casadi-compiled"
    return {k: _VMFunction(f) for k, f in functions.items()}, sizes, "casadi"
