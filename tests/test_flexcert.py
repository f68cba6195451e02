"""The one ``flexcert`` namespace: imports beside a user's own modules, ``python -m flexcert``, lazy re-exports."""

import subprocess
import sys
import textwrap

import pytest

import flexcert


def run_python(code: str, cwd, *args):
    return subprocess.run([sys.executable, *args, "-c", textwrap.dedent(code)] if not args else
                          [sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_namespace_imports_beside_modules_that_shadow_the_old_names(tmp_path):
    for name in ("sim", "verify", "tuning", "reports"):
        (tmp_path / f"{name}.py").write_text("raise ImportError('this is the user\\'s own module')\n")
    proc = run_python("""
        import flexcert
        from flexcert import sim, tuning, verify, reports
        from flexcert.reports import cli
        robot = flexcert.SingleJoint(2.5, 49.05, 12000.0, 0.5)
        gains = flexcert.GainSet([1209.0], [76.97], [45.24], [-11209.0])
        cert = flexcert.certify(robot, gains)
        print(cert.certified, sim.__name__, verify.__name__, flexcert.__version__)
    """, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "flexcert.sim", "flexcert.verify", flexcert.__version__]


def test_python_dash_m_flexcert_and_version(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "flexcert", "--version"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"flexcert {flexcert.__version__}"
    cli = subprocess.run(["flexcert", "--version"], cwd=tmp_path, capture_output=True, text=True)
    assert cli.stdout == proc.stdout


def test_the_version_has_one_home():
    """flexcert._version is read by the facade, the packages (certificates, gains files) and the build."""
    import importlib.metadata

    from flexcert import _version
    from flexcert.reports import output

    assert flexcert.__version__ == _version.__version__ == output.toolkit_version()
    assert importlib.metadata.version("flexcert") == _version.__version__


def test_import_flexcert_loads_no_heavy_library(tmp_path):
    proc = run_python("""
        import sys, flexcert
        heavy = [m for m in ("numpy", "scipy", "cvxpy", "pinocchio", "control", "matplotlib") if m in sys.modules]
        print(heavy)
        flexcert.certify
        print("flexcert.verify.certificate" in sys.modules, "numpy" in sys.modules,
              [m for m in ("cvxpy", "control", "matplotlib") if m in sys.modules])
    """, tmp_path)
    assert proc.returncode == 0, proc.stderr
    # certify's default path needs neither cvxpy (the blocks form of the SDP only) nor python-control
    assert proc.stdout.splitlines() == ["[]", "True True []"]


def test_public_names_resolve_and_unknown_names_raise():
    for name in flexcert.__all__:
        assert getattr(flexcert, name) is not None
    assert flexcert.simulate is flexcert.sim.simulate and flexcert.tune is flexcert.tuning.tune
    with pytest.raises(AttributeError, match="no attribute 'frobnicate'"):
        flexcert.frobnicate  # noqa: B018
    assert {"certify", "tune", "simulate", "Certificate", "SimResult"} <= set(dir(flexcert))


@pytest.mark.parametrize("package", ["sim", "tuning", "verify"])
def test_every_package_exports_what_it_lists(package):
    import importlib

    mod = importlib.import_module(f"flexcert.{package}")
    missing = [name for name in mod.__all__ if not hasattr(mod, name)]
    assert missing == []


def test_errors_form_one_tree():
    from flexcert.sim import FlexcertError, InputError

    assert issubclass(InputError, FlexcertError) and issubclass(InputError, ValueError)
    err = InputError("stiffness", "expected positive numbers")
    assert str(err) == "stiffness: expected positive numbers" and err.field == "stiffness"


def test_the_package_declares_the_python_it_needs():
    """reports.config reads TOML with tomllib (Python 3.11): an older interpreter must be refused by pip, not
    fail at the first config with `No module named 'tomllib'`."""
    import tomllib
    from pathlib import Path

    from packaging.specifiers import SpecifierSet

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    spec = SpecifierSet(project["requires-python"])
    assert "3.10.14" not in spec and "3.11.0" in spec and "3.13.1" in spec


def test_the_classifiers_name_only_pythons_the_package_accepts():
    import tomllib
    from pathlib import Path

    from packaging.specifiers import SpecifierSet

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    spec = SpecifierSet(project["requires-python"])
    versions = [c.rsplit(" :: ", 1)[1] for c in project["classifiers"] if c.startswith("Programming Language :: Python :: 3.")]
    assert versions and all(f"{v}.0" in spec for v in versions)
    assert any(c.startswith("License") for c in project["classifiers"]) is False      # the SPDX license field says it
    assert project["license"] == "BSD-3-Clause"


_BLAS_THREADS = """
    def blas_threads():
        import ctypes
        import numpy  # noqa: F401
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and ".so" in line})
        for path in paths:
            for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_", "openblas_get_num_threads"):
                try:
                    return getattr(ctypes.CDLL(path), name)()
                except AttributeError:
                    continue
        return None
"""


def _blas_threads_here():
    namespace = {}
    exec(textwrap.dedent(_BLAS_THREADS), namespace)
    return namespace["blas_threads"]()


def test_the_suite_runs_blas_on_the_threads_its_environment_names():
    # conftest sets the count before numpy loads; had numpy loaded first, OpenBLAS would run on every core
    import os

    threads = _blas_threads_here()
    if threads is None:
        pytest.skip("numpy is not linked to OpenBLAS here")
    assert threads == int(os.environ["OPENBLAS_NUM_THREADS"])


@pytest.mark.parametrize("given, expected", [(None, 1), ("2", 2)])
def test_the_console_script_starts_blas_on_one_thread_unless_the_environment_names_a_count(tmp_path, given, expected):
    import os

    if _blas_threads_here() is None:
        pytest.skip("numpy is not linked to OpenBLAS here")
    from flexcert.reports.cli import _BLAS_THREADS as command_defaults

    env = {k: v for k, v in os.environ.items() if k not in command_defaults}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    # numpy loads after the console script has run (at exit), as it does inside a command
    code = textwrap.dedent(_BLAS_THREADS) + textwrap.dedent("""
        import atexit, sys
        atexit.register(lambda: print("threads", blas_threads()))
        sys.argv = ["flexcert", "--version"]
        from flexcert.reports.cli import console_main
        console_main()
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == f"threads {expected}"


def test_the_packages_are_attributes_of_the_namespace(tmp_path):
    """``import flexcert; flexcert.sim`` (it raised AttributeError unless a subpackage had been imported by name);
    each package loads on first use, so ``import flexcert`` alone stays light."""
    proc = run_python("""
        import sys, flexcert
        print("flexcert.sim" in sys.modules, "numpy" in sys.modules)
        print(flexcert.sim.__name__, flexcert.sim.simulate is flexcert.simulate, flexcert.tuning.__name__,
              flexcert.verify.__name__, flexcert.reports.__name__)
        print({"sim", "tuning", "verify", "reports"} <= set(dir(flexcert)))
    """, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["False False", "flexcert.sim True flexcert.tuning flexcert.verify flexcert.reports",
                                        "True"]
