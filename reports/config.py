"""Config files (TOML, SI units, radians): robot, joints, task, gains, region and scenario.

The format is DESIGN §5. Every problem raises :class:`sim.InputError` naming
the field, so the command line prints one line and exits with code 2.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexcert import sim
from flexcert.sim import InputError

__all__ = ["Config", "load_config", "parse_config", "build_robot", "build_gains", "build_scenario", "build_region",
           "certify_options"]

_MODELS = ("single-joint", "planar-2r", "planar-3r", "urdf")


@dataclass
class Config:
    """A parsed config file.

    Attributes
    ----------
    data : dict
        The TOML content.
    path : Path or None
    sha256 : str
        Hash of the file's bytes (the certificate's input hash).
    """

    data: dict
    path: Path | None
    sha256: str

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()

    def section(self, name: str, required: bool = True) -> dict:
        sec = self.data.get(name)
        if sec is None:
            if required:
                raise InputError(name, f"missing section [{name}]")
            return {}
        if not isinstance(sec, dict):
            raise InputError(name, f"expected a table [{name}]")
        return sec


def load_config(path) -> Config:
    """Read and parse a TOML config file."""
    from .output import read_input

    path = Path(path)
    return parse_config(read_input(path, "config"), path)


def parse_config(raw: bytes | str, path: Path | None = None) -> Config:
    """Parse TOML text into a :class:`Config`."""
    if isinstance(raw, str):
        raw = raw.encode()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError("config", f"not valid TOML: {str(exc).splitlines()[0]}") from None
    return Config(data, path, hashlib.sha256(raw).hexdigest())


def _number(sec: dict, key: str, field: str, default=None, positive=False, nonneg=False) -> float:
    if key not in sec:
        if default is None:
            raise InputError(field, "missing (expected a number)")
        return float(default)
    val = sec[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise InputError(field, f"expected a finite number, got {val!r}")
    if positive and not val > 0:
        raise InputError(field, f"expected a positive number, got {val!r}")
    if nonneg and val < 0:
        raise InputError(field, f"expected a number >= 0, got {val!r}")
    return float(val)


def vector(sec: dict, key: str, field: str, n: int | None = None, required: bool = True):
    """A list of finite numbers (of length n when given)."""
    if key not in sec:
        if required:
            raise InputError(field, "missing" + (f" (expected a list of {n} numbers)" if n else " (expected a list of numbers)"))
        return None
    val = sec[key]
    if isinstance(val, (int, float)) and not isinstance(val, bool):
        val = [val]
    if not isinstance(val, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in val):
        raise InputError(field, "expected a list of numbers")
    arr = np.asarray(val, dtype=float)
    if n is not None and arr.size != n:
        raise InputError(field, f"expected {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "expected finite numbers")
    return arr


def gain_matrix(sec: dict, key: str, field: str, n: int) -> np.ndarray:
    """A gain: a list is a diagonal, a list of lists a matrix."""
    if key not in sec:
        raise InputError(field, f"missing (expected {n} numbers or an {n}x{n} matrix)")
    val = sec[key]
    if isinstance(val, list) and val and all(isinstance(r, list) for r in val):
        if len(val) != n or any(len(r) != n for r in val):
            raise InputError(field, f"expected an {n}x{n} matrix")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for r in val for x in r):
            raise InputError(field, "expected numbers")
    else:
        val = vector(sec, key, field, n)
    return sim.as_matrix(val, n, field)


def build_robot(cfg: Config) -> sim.RobotModel:
    """The robot model of ``[robot]``, ``[joints]`` and ``[task]``."""
    rob = cfg.section("robot")
    model = rob.get("model")
    if model not in _MODELS:
        raise InputError("robot.model", f"expected one of {', '.join(_MODELS)}, got {model!r}")
    task = cfg.section("task", required=False).get("space", "joint")
    if task not in ("joint", "cartesian"):
        raise InputError("task.space", f"expected 'joint' or 'cartesian', got {task!r}")
    joints = cfg.section("joints")
    if model == "single-joint":
        n = 1
    elif model == "urdf":
        n = None
    else:
        n = 2 if model == "planar-2r" else 3
    if n is not None:
        K = vector(joints, "stiffness", "joints.stiffness", n)
        B = vector(joints, "motor_inertia", "joints.motor_inertia", n)
    if model == "single-joint":
        return sim.SingleJoint(_number(rob, "link_inertia", "robot.link_inertia", positive=True),
                               _number(rob, "gravity_moment", "robot.gravity_moment", nonneg=True), K, B, task)
    if model in ("planar-2r", "planar-3r"):
        lengths = vector(rob, "lengths", "robot.lengths", n)
        masses = vector(rob, "masses", "robot.masses", n)
        grav = _number(rob, "gravity", "robot.gravity", default=sim.robots.STANDARD_GRAVITY, nonneg=True)
        return sim.PlanarChain(lengths, masses, K, B, task, grav)
    urdf = rob.get("urdf")
    if not isinstance(urdf, str) or not urdf:
        raise InputError("robot.urdf", "expected the path of a URDF file (or 'builtin:ur5')")
    if not urdf.startswith("builtin:"):
        urdf = str((cfg.base_dir / urdf).resolve())
    K = vector(joints, "stiffness", "joints.stiffness")
    B = vector(joints, "motor_inertia", "joints.motor_inertia")
    tip = rob.get("tip")
    if tip is not None and not isinstance(tip, str):
        raise InputError("robot.tip", "expected a frame name")
    robot_probe = _urdf_dof(urdf)
    for name, arr in (("joints.stiffness", K), ("joints.motor_inertia", B)):
        if arr.size != robot_probe:
            raise InputError(name, f"expected {robot_probe} numbers (one per URDF joint), got {arr.size}")
    return sim.UrdfRobot(urdf, K, B, task, tip)


def _urdf_dof(urdf: str) -> int:
    import pinocchio as pin

    path = sim.builtin_urdf(urdf.split(":", 1)[1]) if urdf.startswith("builtin:") else Path(urdf)
    if not Path(path).is_file():
        raise InputError("robot.urdf", f"file not found: {path}")
    try:
        return pin.buildModelFromUrdf(str(path)).nv
    except Exception as exc:
        raise InputError("robot.urdf", f"cannot parse {Path(path).name}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def has_gain_spec(cfg: Config) -> bool:
    """True if ``[impedance]`` or ``[torque]`` holds a (ω, ξ) spec instead of gains."""
    imp = cfg.section("impedance", required=False)
    tor = cfg.section("torque", required=False)
    return "bandwidth_hz" in imp or "bandwidth_hz" in tor


def build_gains(cfg: Config, robot: sim.RobotModel) -> sim.GainSet:
    """The explicit gains of ``[impedance]`` and ``[torque]``.

    A spec (``bandwidth_hz``, ``damping_ratio``) is turned into gains by the
    ``tuning`` package.
    """
    if has_gain_spec(cfg):
        from flexcert import tuning

        return tuning.gains_from_config(cfg.data, robot)
    imp = cfg.section("impedance")
    tor = cfg.section("torque")
    m, n = robot.task_dim, robot.n
    Kd = gain_matrix(imp, "stiffness", "impedance.stiffness", m)
    damping_of_q = None
    cdd = imp.get("configuration_dependent_damping", False)
    if not isinstance(cdd, bool):
        raise InputError("impedance.configuration_dependent_damping", "expected true or false")
    if cdd:  # D_d(q) by double diagonalization with the inertia at q (as `flexcert tune` wrote it)
        from flexcert import tuning

        xi = vector(imp, "damping_ratio", "impedance.damping_ratio", m)
        if np.any(xi <= 0):
            raise InputError("impedance.damping_ratio", "expected positive numbers")

        def damping_of_q(q, _K=Kd, _xi=xi):
            return tuning.damping_for_stiffness(_K, tuning.inertia_at(robot, q), _xi)

    return sim.GainSet(Kd, gain_matrix(imp, "damping", "impedance.damping", m),
                       gain_matrix(tor, "Ks", "torque.Ks", n), gain_matrix(tor, "Kt", "torque.Kt", n),
                       damping_of_q=damping_of_q)


def _trajectory(simsec: dict, m: int):
    traj = simsec.get("trajectory")
    if traj is None:
        return sim.ConstantTarget(vector(simsec, "target", "simulation.target", m))
    if not isinstance(traj, dict):
        raise InputError("simulation.trajectory", "expected a table with a 'type'")
    kind = traj.get("type")
    f = "simulation.trajectory"
    if kind == "rest-to-rest":
        return sim.RestToRest(vector(traj, "start", f + ".start", m), vector(traj, "goal", f + ".goal", m),
                              _number(traj, "duration", f + ".duration", positive=True),
                              _number(traj, "t0", f + ".t0", default=0.0, nonneg=True))
    if kind == "sinusoid":
        return sim.Sinusoid(vector(traj, "center", f + ".center", m), vector(traj, "amplitude", f + ".amplitude", m),
                            vector(traj, "frequency_hz", f + ".frequency_hz", m),
                            vector(traj, "phase", f + ".phase", m, required=False) if "phase" in traj else 0.0)
    raise InputError(f + ".type", f"expected 'rest-to-rest' or 'sinusoid', got {kind!r}")


def _force(simsec: dict, m: int):
    force = simsec.get("force")
    if force is None:
        return sim.NoForce()
    if not isinstance(force, dict):
        raise InputError("simulation.force", "expected a table with a 'type'")
    kind = force.get("type")
    f = "simulation.force"
    if kind == "constant":
        return sim.ConstantForce(vector(force, "value", f + ".value", m))
    if kind == "random":
        seed = force.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise InputError(f + ".seed", "expected an integer")
        return sim.SmoothRandomForce(m, _number(force, "amplitude", f + ".amplitude", positive=True),
                                     _number(force, "max_frequency_hz", f + ".max_frequency_hz", default=2.0, positive=True),
                                     seed)
    if kind == "wall":
        return sim.PassiveWall(vector(force, "normal", f + ".normal", m), _number(force, "offset", f + ".offset"),
                               _number(force, "stiffness", f + ".stiffness", positive=True),
                               _number(force, "damping", f + ".damping", default=0.0, nonneg=True))
    raise InputError(f + ".type", f"expected 'constant', 'random' or 'wall', got {kind!r}")


def build_scenario(cfg: Config, robot: sim.RobotModel) -> sim.Scenario:
    """The scenario of ``[simulation]``."""
    simsec = cfg.section("simulation")
    n, m = robot.n, robot.task_dim
    samples = simsec.get("samples", 601)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 2:
        raise InputError("simulation.samples", "expected an integer >= 2")
    return sim.Scenario(_trajectory(simsec, m), vector(simsec, "q0", "simulation.q0", n),
                        _number(simsec, "duration", "simulation.duration", positive=True), _force(simsec, m),
                        vector(simsec, "v0", "simulation.v0", n, required=False), samples=samples)


def simulation_controllers(cfg: Config, override: str | None = None) -> list[str]:
    """Controllers to simulate: ``decoupling``, ``singular-perturbation`` or ``both``."""
    choice = override or cfg.section("simulation").get("controller", "both")
    if choice == "both":
        return list(sim.CONTROLLERS)
    if choice not in sim.CONTROLLERS:
        raise InputError("simulation.controller", f"expected decoupling, singular-perturbation or both, got {choice!r}")
    return [choice]


def build_region(cfg: Config, robot: sim.RobotModel):
    """The joint-space box of ``[region]`` (None when the section is absent)."""
    from flexcert import verify

    reg = cfg.section("region", required=False)
    if not reg:
        return None
    n = robot.n
    samples = reg.get("samples", 2000)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise InputError("region.samples", "expected a positive integer")
    seed = reg.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise InputError("region.seed", "expected an integer")
    return verify.Region(vector(reg, "q_min", "region.q_min", n), vector(reg, "q_max", "region.q_max", n),
                         samples=samples, seed=seed)


def certify_options(cfg: Config) -> dict:
    """Keyword options of ``verify.certify`` from ``[region]`` and ``[verify]``."""
    reg = cfg.section("region", required=False)
    ver = cfg.section("verify", required=False)
    opts = {}
    if "max_cells" in reg:
        if not isinstance(reg["max_cells"], int) or reg["max_cells"] < 1:
            raise InputError("region.max_cells", "expected a positive integer")
        opts["max_cells"] = reg["max_cells"]
    if "require_box" in reg:
        if not isinstance(reg["require_box"], bool):
            raise InputError("region.require_box", "expected true or false")
        opts["require_box"] = reg["require_box"]
    if "sigma_floor" in reg:
        opts["sigma_floor"] = _number(reg, "sigma_floor", "region.sigma_floor", positive=True)
    if "rate_hz" in ver:
        opts["rate_hz"] = _number(ver, "rate_hz", "verify.rate_hz", positive=True)
    if "margin" in ver:
        opts["margin"] = _number(ver, "margin", "verify.margin", positive=True)
    if "region_backoff" in ver:
        opts["region_backoff"] = _number(ver, "region_backoff", "verify.region_backoff", nonneg=True)
    return opts
