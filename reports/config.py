"""Config files (TOML, SI units, radians): robot, joints, task, gains, region and scenario.

A file is first checked against the one schema (:mod:`flexcert.reports.schema`):
unknown tables and keys, types, bounds and conflicting keys. The builders here
then check the lengths that depend on the robot and call the public API. The
API names its Python parameters in its errors (``stiffness``, ``q0``); the
builders map them to the TOML field (``joints.stiffness``, ``simulation.q0``),
so every problem is one :class:`~flexcert.sim.InputError` naming the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import sys
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexcert import sim
from flexcert.sim import InputError

from .schema import SCHEMA, impedance_mode, plugin_modules, torque_mode, validate

__all__ = ["Config", "load_config", "parse_config", "build_robot", "build_gains", "bandwidth_family", "build_scenario", "build_region",
           "certify_options", "simulation_controllers", "input_files", "certificate_claims", "has_gain_spec", "gain_spec", "urdf_path",
           "ROBOT_MODELS", "load_plugins", "config_from_data"]


@dataclass
class Config:
    """A parsed and schema-checked config file.

    Attributes
    ----------
    data : dict
        The TOML content.
    path : Path or None
    sha256 : str
        Hash of the file's bytes (the certificate's input hash).
    plugins : dict
        The ``[plugins]`` files as the config writes them, with the SHA-256 of their content.
    """

    data: dict
    path: Path | None
    sha256: str
    plugins: dict = dataclasses.field(default_factory=dict)

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()

    def section(self, name: str, required: bool = True) -> dict:
        sec = self.data.get(name)
        if sec is None:
            if required:
                raise InputError(name, f"missing table [{name}]")
            return {}
        return sec


def load_config(path) -> Config:
    """Read, parse and validate a TOML config file."""
    from .output import read_input

    path = Path(path)
    return parse_config(read_input(path, "config"), path)


def parse_config(raw: bytes | str, path: Path | None = None) -> Config:
    """Parse TOML text into a :class:`Config`, checked against the schema."""
    if isinstance(raw, str):
        raw = raw.encode()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError("config", f"not valid TOML: {str(exc).splitlines()[0]}") from None
    return config_from_data(data, path, hashlib.sha256(raw).hexdigest())


def config_from_data(data: dict, path: Path | None, sha256: str) -> Config:
    """A :class:`Config` of parsed TOML data: its plugins imported (:func:`load_plugins`), then checked against the
    schema with the names they register (a campaign's worker rebuilds its config this way)."""
    plugins = load_plugins(plugin_modules(data), path.parent if path else Path.cwd())
    validate(data, {"laws": tuple(sim.CONTROLLERS), "robot_models": tuple(ROBOT_MODELS)})
    return Config(data, path, sha256, plugins)


#: the plugin files imported so far, by resolved path: (SHA-256 of the content, module); a file is imported once
_PLUGINS: dict = {}


def load_plugins(modules: list[str], base_dir: Path) -> dict:
    """Import the ``[plugins] modules`` files (relative to ``base_dir``), each once: their registrations
    (:data:`flexcert.sim.CONTROLLERS`, :data:`ROBOT_MODELS`) make their names usable in the config.

    Returns ``{file as the config writes it: SHA-256 of its content}``, part of the certificate's inputs. A
    plugin runs as the user's own code (as a conftest.py does): a config names only files its author trusts.
    """
    out = {}
    for name in modules:
        path = (base_dir / name).resolve()
        if not path.is_file() or path.suffix != ".py":
            raise InputError("plugins.modules", f"{name}: expected a Python file (.py) relative to the config, "
                                                f"{'not found' if not path.exists() else 'got something else'}: {path}")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if path not in _PLUGINS:
            _PLUGINS[path] = (digest, _import_keeping_names(path, name))
        elif _PLUGINS[path][0] != digest:
            raise InputError("plugins.modules", f"{name}: changed since it was imported in this process")
        out[name] = digest
    return out


def _import_keeping_names(path: Path, name: str):
    """Import a plugin; a name already registered (a built-in law or model, or another plugin's) may not be given
    another meaning: its law would be certified under the name the config and the certificate print."""
    registries = {"law": sim.CONTROLLERS, "robot model": ROBOT_MODELS}
    before = {kind: dict(registry) for kind, registry in registries.items()}
    module = _import_file(path, name)
    for kind, registry in registries.items():
        changed = [key for key, value in before[kind].items() if registry.get(key) is not value]
        if changed:
            registry.clear()
            registry.update(before[kind])           # as it was: the plugin's other registrations are undone too
            raise InputError("plugins.modules", f"{name}: redefines the {kind} {changed[0]!r}, which is already "
                                                f"registered (a plugin adds names, it does not change them)")
    return module


def _import_file(path: Path, name: str):
    module_name = f"flexcert_plugin_{hashlib.sha256(str(path).encode()).hexdigest()[:12]}_{path.stem}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except KeyboardInterrupt:
        del sys.modules[module_name]
        raise
    except BaseException as exc:                 # the user's code (a sys.exit too): one line naming the file
        del sys.modules[module_name]
        first = (str(exc).splitlines() or [""])[0]
        raise InputError("plugins.modules", f"{name}: {type(exc).__name__}: {first}") from None
    return module


@contextmanager
def _fields(table: str, **mapping):
    """Re-raise an API error about a Python parameter as an error about its TOML field.

    ``mapping`` maps parameter names to TOML fields; another parameter ``p``
    maps to ``table.p``; an error that already names a TOML field passes.
    """
    try:
        yield
    except InputError as exc:
        if exc.field in mapping:
            field_name = mapping[exc.field]
        elif exc.field.split(".")[0] in SCHEMA:
            raise
        else:
            field_name = f"{table}.{exc.field}"
        raise InputError(field_name, exc.reason) from None


def vector(sec: dict, key: str, field: str, n: int | None = None, required: bool = True, names=None):
    """A validated number or list of numbers as an array (of length n when given; ``names``: the joints
    counted, listed in a length error)."""
    counted = f" (joints {', '.join(names)})" if names else ""
    if key not in sec:
        if required:
            raise InputError(field, "missing" + (f" (expected {sim.counted(n, 'number')}{counted})" if n else ""))
        return None
    arr = np.atleast_1d(np.asarray(sec[key], dtype=float))
    if n is not None and arr.size != n:
        raise InputError(field, f"expected {sim.counted(n, 'number')}{counted}, got {arr.size}")
    return arr


def gain_matrix(sec: dict, key: str, field: str, n: int) -> np.ndarray:
    """A gain: a list is a diagonal, a list of lists a matrix."""
    if key not in sec:
        raise InputError(field, f"missing (expected {sim.counted(n, 'number')} or a matrix of {n}×{n})")
    val = sec[key]
    if isinstance(val, list) and val and all(isinstance(r, list) for r in val):
        if len(val) != n or any(len(r) != n for r in val):
            raise InputError(field, f"expected a matrix of {n}×{n} (a list of {sim.counted(n, 'row')} of {n})")
    else:
        val = vector(sec, key, field, n)
    return sim.as_matrix(val, n, field)


def input_files(cfg: Config) -> dict:
    """The files a certificate (or a campaign) is about, each with the SHA-256 of its content (DESIGN §15).

    ``config``: the path as given and the hash of its bytes; ``urdf`` (URDF models): the path as the
    config writes it (relative to the config's folder, or ``builtin:NAME``) and the hash of the file's
    content, so a changed link mass is a different input; ``sha256``: one hash of them all.
    """
    out = {"config": {"path": None if cfg.path is None else str(cfg.path), "sha256": cfg.sha256}}
    rob = cfg.data.get("robot", {})
    if rob.get("model") == "urdf":
        out["urdf"] = {"path": rob["urdf"], "sha256": hashlib.sha256(_urdf_file(cfg).read_bytes()).hexdigest()}
    if cfg.plugins:
        out["plugins"] = [{"path": name, "sha256": digest} for name, digest in cfg.plugins.items()]
    hashes = [out[k]["sha256"] for k in ("config", "urdf") if k in out] + [p["sha256"] for p in out.get("plugins", [])]
    out["sha256"] = hashlib.sha256(" ".join(hashes).encode()).hexdigest()
    return out


def certificate_claims(cfg: Config, robot: sim.RobotModel):
    """What a certificate of this config must be about (``flexcert check``): the controller, whether the loop as
    implemented is part of the verdict (as :func:`certify_config` decides it), and the region's box."""
    from flexcert.verify.checker import Claims

    opts = certify_options(cfg)
    controller = opts.get("controller", "decoupling")
    timing, error = controller_timing(cfg), opts.get("plant")
    region = build_region(cfg, robot)
    return Claims(controller, timing.rate_hz is not None or error is not None or
                  not sim.has_cascade_certificate(controller),
                  timing, error, None if region is None else region.q_min.tolist(),
                  None if region is None else region.q_max.tolist())


def _urdf_file(cfg: Config) -> Path:
    urdf = cfg.section("robot")["urdf"]
    if urdf.startswith("builtin:"):
        return sim.builtin_urdf(urdf.split(":", 1)[1])
    path = cfg.base_dir / urdf
    if not path.is_file():
        raise InputError("robot.urdf", f"is a folder, expected a URDF file: {path}" if path.is_dir() else
                         f"file not found: {path}")
    return path


def urdf_path(cfg: Config) -> str:
    """The URDF of ``[robot]``: ``builtin:NAME`` as is, a file resolved against the config's folder."""
    urdf = cfg.section("robot")["urdf"]
    return urdf if urdf.startswith("builtin:") else str((cfg.base_dir / urdf).resolve())


#: Python parameters of the robot models -> TOML fields
_ROBOT_FIELDS = {"stiffness": "joints.stiffness", "motor_inertia": "joints.motor_inertia", "task": "task.space",
                 "extra_joint": "task.extra_joint"}


def _single_joint(cfg: Config, task: str):
    rob = cfg.section("robot")
    return 1, None, lambda K, B: sim.SingleJoint(rob["link_inertia"], rob["gravity_moment"], K, B, task)


def _planar_chain(n: int):
    def prepare(cfg: Config, task: str):
        rob = cfg.section("robot")
        lengths, masses = vector(rob, "lengths", "robot.lengths", n), vector(rob, "masses", "robot.masses", n)
        gravity = float(rob.get("gravity", sim.robots.STANDARD_GRAVITY))
        return n, None, lambda K, B: sim.PlanarChain(lengths, masses, K, B, task, gravity)
    return prepare


def _urdf_robot(cfg: Config, task: str):
    rob, task_sec = cfg.section("robot"), cfg.section("task", required=False)
    with _fields("robot"):
        urdf = sim.load_urdf(urdf_path(cfg), rob.get("locked_joints"))   # parsed once: joint count and model
    return urdf.n, urdf.joint_names, lambda K, B: sim.UrdfRobot(urdf, K, B, task, rob.get("tip"),
                                                                task_sec.get("extra_joint"))


#: robot models by the name ``[robot] model`` gives: ``prepare(cfg, task) -> (n, joint names or None,
#: build(K, B) -> RobotModel)``. A plugin registers its own (docs/extending.md); its ``[robot] parameters`` are
#: its to read (``cfg.section("robot").get("parameters", {})``)
ROBOT_MODELS: dict = {"single-joint": _single_joint, "planar-2r": _planar_chain(2), "planar-3r": _planar_chain(3),
                      "urdf": _urdf_robot}


def build_robot(cfg: Config) -> sim.RobotModel:
    """The robot model of ``[robot]``, ``[joints]`` and ``[task]``, built by its entry of :data:`ROBOT_MODELS`."""
    rob, joints = cfg.section("robot"), cfg.section("joints")
    task_sec = cfg.section("task", required=False)
    task = task_sec.get("space", "joint")
    if "extra_joint" in task_sec and rob["model"] != "urdf":
        raise InputError("task.extra_joint", "only for a Cartesian task on a 7-joint URDF arm")
    with _fields("robot", **_ROBOT_FIELDS):
        n, names, build = ROBOT_MODELS[rob["model"]](cfg, task)
    K = vector(joints, "stiffness", "joints.stiffness", n, names=names)
    B = vector(joints, "motor_inertia", "joints.motor_inertia", n, names=names)
    with _fields("robot", **_ROBOT_FIELDS):
        built = build(K, B)
    if not isinstance(built, sim.RobotModel):     # a plugin's builder: what it returns is checked once, here
        raise InputError("robot.model", f"the model {rob['model']!r} built a {type(built).__name__}, expected a "
                                        f"flexcert.sim.RobotModel")
    return built


def has_gain_spec(cfg: Config) -> bool:
    """True if ``[impedance]`` or ``[torque]`` holds a (ω, ξ) spec instead of explicit gains."""
    return (impedance_mode(cfg.section("impedance")) == "spec" or torque_mode(cfg.section("torque")) == "spec")


def gain_spec(cfg: Config, robot: sim.RobotModel) -> dict:
    """The spec part of ``[impedance]`` and ``[torque]`` as keyword arguments of :func:`flexcert.tuning.tune`.

    Explicit gains of a loop are passed as ``impedance_gains=(K_d, D_d)`` or
    ``torque_gains=(K_s, K_t)``, so one loop can be tuned and the other given.
    """
    imp, tor = cfg.section("impedance"), cfg.section("torque")
    n, m = robot.n, robot.task_dim
    out: dict = {}
    if torque_mode(tor) == "spec":
        out.update(torque_bandwidth_hz=tor["bandwidth_hz"], torque_damping_ratio=tor["damping_ratio"],
                   rate_hz=tor.get("rate_hz"))
    else:
        out["torque_gains"] = (gain_matrix(tor, "Ks", "torque.Ks", n), gain_matrix(tor, "Kt", "torque.Kt", n))
    if impedance_mode(imp) == "spec":
        out["impedance_damping_ratio"] = imp["damping_ratio"]
        if "bandwidth_hz" in imp:
            out["impedance_bandwidth_hz"] = imp["bandwidth_hz"]
        else:
            out["impedance_stiffness"] = gain_matrix(imp, "stiffness", "impedance.stiffness", m)
        if "nominal_q" not in imp and n > 1:
            raise InputError("impedance.nominal_q", f"missing (expected {n} joint angles of the nominal pose)")
        out["configuration_dependent_damping"] = bool(imp.get("configuration_dependent_damping", False))
    else:
        out["impedance_gains"] = (gain_matrix(imp, "stiffness", "impedance.stiffness", m),
                                  gain_matrix(imp, "damping", "impedance.damping", m))
        if imp.get("configuration_dependent_damping", False):  # as `flexcert tune -o` writes it
            out.update(configuration_dependent_damping=True,
                       impedance_damping_ratio=vector(imp, "damping_ratio", "impedance.damping_ratio", m))
    if "nominal_q" in imp:
        out["nominal_q"] = vector(imp, "nominal_q", "impedance.nominal_q", n)
    return out


#: Python parameters of tune() -> TOML fields
_TUNE_FIELDS = {"torque_bandwidth_hz": "torque.bandwidth_hz", "torque_damping_ratio": "torque.damping_ratio",
                "rate_hz": "torque.rate_hz", "impedance_bandwidth_hz": "impedance.bandwidth_hz",
                "impedance_damping_ratio": "impedance.damping_ratio", "impedance_stiffness": "impedance.stiffness",
                "nominal_q": "impedance.nominal_q", "Kd": "impedance.stiffness", "Dd": "impedance.damping",
                "Ks": "torque.Ks", "Kt": "torque.Kt"}


def bandwidth_family(robot: sim.RobotModel, spec: dict):
    """``(make, fastest)``: ``make(b, **torque)`` tunes the spec (:func:`gain_spec`) with its impedance bandwidths
    scaled together so the fastest is ``b`` Hz (their ratios kept), and the torque loop's ``torque_bandwidth_hz``
    / ``torque_damping_ratio`` replaced where given; ``fastest`` is the spec's own. Errors name the TOML fields."""
    from flexcert import tuning

    base = np.broadcast_to(np.asarray(spec["impedance_bandwidth_hz"], dtype=float), (robot.task_dim,))
    fastest = float(base.max())

    def make(b, **torque):
        if torque and "torque_gains" in spec:
            raise InputError("design." + next(iter(torque)),
                             "the torque loop is given as explicit gains (Ks, Kt): give [torque] bandwidth_hz and "
                             "damping_ratio to search it")
        with _fields("impedance", **_TUNE_FIELDS):
            return tuning.tune(robot, **dict(spec, impedance_bandwidth_hz=base * (b / fastest), **torque))

    return make, fastest


def build_gains(cfg: Config, robot: sim.RobotModel) -> sim.GainSet:
    """The gains of ``[impedance]`` and ``[torque]``: explicit, or tuned from a spec (per loop)."""
    from flexcert import tuning

    with _fields("impedance", **_TUNE_FIELDS):
        gains = tuning.tune(robot, **gain_spec(cfg, robot))
        gains.check_dimensions(robot.n, robot.task_dim)
    return gains


def _trajectory(simsec: dict, m: int):
    traj = simsec.get("trajectory")
    if traj is None:
        return sim.ConstantTarget(vector(simsec, "target", "simulation.target", m))
    f = "simulation.trajectory"
    with _fields(f):
        if traj["type"] == "rest-to-rest":
            return sim.RestToRest(vector(traj, "start", f + ".start", m), vector(traj, "goal", f + ".goal", m),
                                  float(traj["duration"]), float(traj.get("t0", 0.0)))
        return sim.Sinusoid(vector(traj, "center", f + ".center", m), vector(traj, "amplitude", f + ".amplitude", m),
                            vector(traj, "frequency_hz", f + ".frequency_hz", m),
                            vector(traj, "phase", f + ".phase", m) if "phase" in traj else 0.0)


def _force(simsec: dict, m: int):
    force = simsec.get("force")
    if force is None:
        return sim.NoForce()
    f = "simulation.force"
    with _fields(f):
        kind = force["type"]
        if kind == "constant":
            return sim.ConstantForce(vector(force, "value", f + ".value", m))
        if kind == "random":
            return sim.SmoothRandomForce(m, float(force["amplitude"]), float(force.get("max_frequency_hz", 2.0)),
                                         int(force.get("seed", 0)))
        if kind == "pulse":
            return sim.ForcePulse(vector(force, "value", f + ".value", m), float(force.get("start", 0.1)),
                                  float(force["duration"]), float(force.get("ramp", 0.02)))
        return sim.PassiveWall(vector(force, "normal", f + ".normal", m), float(force["offset"]),
                               float(force["stiffness"]), float(force.get("damping", 0.0)),
                               float(force.get("onset", 1e-4)))


def build_scenario(cfg: Config, robot: sim.RobotModel) -> sim.Scenario:
    """The scenario of ``[simulation]``."""
    simsec = cfg.section("simulation")
    n, m = robot.n, robot.task_dim
    q0 = vector(simsec, "q0", "simulation.q0", n, names=None if robot.joint_limits is None else
                robot.joint_limits.names)
    if robot.joint_limits is not None:
        outside = robot.joint_limits.box_violation(q0, q0)
        if outside is not None:
            raise InputError("simulation.q0", outside[0])
    with _fields("simulation"):
        return sim.Scenario(_trajectory(simsec, m), q0,
                            float(simsec["duration"]), _force(simsec, m),
                            vector(simsec, "v0", "simulation.v0", n, required=False),
                            samples=int(simsec.get("samples", 601)),
                            torque_offset=vector(simsec, "torque_offset", "simulation.torque_offset", n,
                                                 required=False))


def simulation_controllers(cfg: Config, override: str | None = None) -> list[str]:
    """Controllers to simulate: a registered law's name, or ``both`` (the paper's two, (11) and (10))."""
    choice = override or cfg.section("simulation").get("controller", "both")
    return list(sim.BUILT_IN_CONTROLLERS) if choice == "both" else [choice]


def build_region(cfg: Config, robot: sim.RobotModel):
    """The joint-space box of ``[region]`` (None when the table is absent)."""
    from flexcert import verify

    reg = cfg.section("region", required=False)
    if not reg:
        return None
    n = robot.n
    names = None if robot.joint_limits is None else robot.joint_limits.names
    q_min, q_max = vector(reg, "q_min", "region.q_min", n, names=names), vector(reg, "q_max", "region.q_max", n,
                                                                                names=names)
    if robot.joint_limits is not None:           # a box outside the robot's range certifies nothing it can reach
        outside = robot.joint_limits.box_violation(q_min, q_max)
        if outside is not None:
            raise InputError(f"region.{outside[1]}", outside[0])
    with _fields("region"):
        return verify.Box(q_min, q_max, samples=int(reg.get("samples", 2000)), seed=int(reg.get("seed", 0)))


def certify_config(cfg: Config, robot: sim.RobotModel, gains: sim.GainSet, progress=None, **where):
    """:func:`flexcert.verify.certify` on the config's region and options; an API error about an
    option is re-raised naming its TOML field (``verify.target_q``, ``region.max_cells``). ``where``: where the
    box coverage's cells run (``workers``, ``scheduler``, ``client``; not part of the config, nor of the
    certificate)."""
    from flexcert import verify

    region = build_region(cfg, robot)
    with _fields("verify", max_cells="region.max_cells", sigma_floor="region.sigma_floor", q_min="region.q_min",
                 q_max="region.q_max", region="region", rate_hz="controller.rate_hz",
                 delay_samples="controller.delay_samples", stiffness_scale="plant.stiffness_scale",
                 motor_inertia_scale="plant.motor_inertia_scale", link_mass_scale="plant.link_mass_scale",
                 payload_mass="plant.payload_mass", controller="verify.controller",
                 implemented_cells="verify.implemented_cells", parameter_scaling="verify.parameter_scaling",
                 workers="--workers", scheduler="--scheduler"):
        cert = verify.certify(robot, gains, region, input_sha256=cfg.sha256, progress=progress,
                              **certify_options(cfg), **where)
    return dataclasses.replace(cert, inputs=input_files(cfg))


def controller_timing(cfg: Config) -> sim.Timing:
    """``[controller]`` (or the spec's ``torque.rate_hz``) as a :class:`flexcert.sim.Timing`."""
    ctl = cfg.section("controller", required=False)
    rate = ctl.get("rate_hz", cfg.section("torque").get("rate_hz"))
    with _fields("controller"):
        return sim.Timing(rate, int(ctl.get("delay_samples", 0)))


def _scale(value):
    """A config ``scale`` value: a number, ``{ interval = [lo, hi] }`` or a list of them."""
    if isinstance(value, list):
        return [_scale(v) for v in value]
    if isinstance(value, dict):
        lo, hi = value["interval"]
        return sim.Interval(float(lo), float(hi))
    return float(value)


def plant_error(cfg: Config):
    """``[plant]`` as a :class:`flexcert.sim.PlantError` (intervals kept), or None when the table is absent."""
    sec = cfg.section("plant", required=False)
    if not sec:
        return None
    with _fields("plant"):
        return sim.PlantError(_scale(sec.get("stiffness_scale", 1.0)), _scale(sec.get("motor_inertia_scale", 1.0)),
                                 _scale(sec.get("link_mass_scale", 1.0)), _scale(sec.get("payload_mass", 0.0)))


def point_plant_error(cfg: Config, n: int):
    """The one true plant where one is needed (simulate, tune, campaign): ``[plant]`` with each interval replaced
    by its centre (None without the table)."""
    error = plant_error(cfg)
    if error is None or error.is_point:
        return error
    with _fields("plant"):
        return error.centre(n)


def true_plant(cfg: Config, robot: sim.RobotModel) -> sim.RobotModel:
    """The robot the simulation integrates: the model × ``[plant]`` (the model itself without the table)."""
    error = point_plant_error(cfg, robot.n)
    sec = cfg.section("plant", required=False)
    effort = robot.joint_limits.effort if robot.joint_limits is not None else None
    effort = effort.tolist() if effort is not None and np.any(np.isfinite(effort)) else None   # the URDF's (§16)
    if error is None:
        return robot if effort is None else sim.true_plant(robot, actuation=sim.MotorActuation(torque_limit=effort))
    keys = {"motor_torque_limit": "torque_limit", "motor_viscous_friction": "viscous_friction",
            "motor_coulomb_friction": "coulomb_friction"}
    with _fields("plant", **{v: f"plant.{k}" for k, v in keys.items()}):
        n = robot.n
        for key in keys:
            if key in sec and np.size(sec[key]) not in (1, n):
                raise InputError(f"plant.{key}", f"expected 1 or {n} numbers, got {np.size(sec[key])}")
        given = {v: sec[k] for k, v in keys.items() if k in sec}
        if "torque_limit" not in given and effort is not None:
            given["torque_limit"] = effort
        act = sim.MotorActuation(**given) if given else None
    sensing = {"torque_noise": "noise", "torque_rate_noise": "noise_rate", "torque_resolution": "resolution",
               "noise_seed": "seed"}
    with _fields("plant", **{v: f"plant.{k}" for k, v in sensing.items()}):
        sensor = sim.TorqueSensor(**{v: sec[k] for k, v in sensing.items() if k in sec}) \
            if any(k in sec for k in sensing if k != "noise_seed") else None
    with _fields("plant", **{v: f"plant.{k}" for k, v in keys.items()}):
        v = error.ranges(n)
        return sim.true_plant(robot, v["stiffness_scale"][0], v["motor_inertia_scale"][0],
                              float(v["link_mass_scale"][0][0]), act, sensor, float(v["payload_mass"][0][0]))


def certify_options(cfg: Config) -> dict:
    """Keyword options of :func:`flexcert.verify.certify` from ``[region]``, ``[verify]`` (and ``torque.rate_hz``)."""
    reg = cfg.section("region", required=False)
    ver = cfg.section("verify", required=False)
    opts = {key: reg[key] for key in ("max_cells", "sigma_floor") if key in reg}
    opts.update({key: ver[key] for key in ("margin", "region_backoff", "accept_samples", "gamma_slack", "controller",
                                           "implemented_cells", "parameter_scaling", "solver") if key in ver})
    timing, error = controller_timing(cfg), plant_error(cfg)
    if timing.rate_hz is not None:
        opts["rate_hz"], opts["delay_samples"] = timing.rate_hz, timing.delay_samples
    if error is not None:
        opts["plant"] = error
    if "target_q" in ver:
        opts["target_q"] = vector(ver, "target_q", "verify.target_q")
    return opts
