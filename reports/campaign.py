r"""Monte Carlo validation campaigns on Dask (DESIGN §9): ``flexcert campaign``.

A certificate is a claim about a model; a campaign tests the gain set against many plausible
robots. Run ``i`` of a campaign

1. draws its parameters from ``[campaign.plant]``, ``[campaign.initial]`` and ``[campaign.force]``
   with the random stream ``(seed, i, quantity)``, so they do not depend on the number of workers,
   the order the runs finish in, or the other distributions of the config;
2. writes them into the base config (every other table: robot, gains or spec, ``[controller]``,
   ``[plant]``, ``[simulation]``) — that per-run config is what ``flexcert simulate`` replays;
3. for each controller, predicts stability from the implemented loop linearized at the set-point
   pose (:func:`flexcert.tuning.loop_stability`, with that run's plant scales) and simulates the
   nonlinear, sampled-data loop on the run's true plant.

**Observed outcome.** ``diverged`` when the simulation leaves its bounds (the simulator's event);
otherwise the observed growth rate is ``ln(b/a)/W`` with ``a`` and ``b`` the peak joint speeds
over the two last windows of length W. Joint speeds vanish at every equilibrium (also at the
offset one of a mismatched gravity model), so ``b/a`` measures the decay or growth of the
motion itself. A run whose final-window speed is below :data:`SETTLED_SPEED` has settled. The run
is observed unstable if it diverged or grows (rate > 0 and not settled); the prediction
agrees when ``linear_stable`` equals observed-stable. A force pulse that reaches into the windows
is flagged (``force_in_window``): its runs measure the force, not the loop.

**Store.** A folder with ``campaign.json`` (what the campaign is: the config's hash without the run
count, the seed, the controllers) and ``runs.jsonl``: one JSON line per finished run, appended with
one ``write`` on an ``O_APPEND`` descriptor and flushed to disk by the one process that writes
(the client), so a killed campaign leaves whole lines (a torn last line is ignored on reading).
``resume`` computes only the runs missing from the store. A run holds an exclusive ``flock`` on the
store's ``.lock`` (released when it ends, however it ends): a second run on the same store is refused.

**Dask.** ``workers = 1`` runs in-process; otherwise a ``distributed.LocalCluster`` with that many
single-threaded worker processes, or an existing cluster by its scheduler address. A task is
retried once (``retries=1``; a worker that dies takes its task to another worker, and the local
cluster allows one such failure per task); a run that fails twice is stored as an error record,
never dropped.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexcert import sim
from flexcert.sim import InputError

from .config import input_files
from .report_data import commanded_motor_torques, torque_limit_hits
from .schema import toml_dumps

__all__ = ["CAMPAIGN_FORMAT", "STORE_FORMAT", "SETTLED_SPEED", "Distribution", "CampaignSpec", "RunOutcome",
           "CampaignResult", "campaign_spec", "run_parameters", "run_config", "campaign_run", "CampaignStore",
           "run_campaign", "summarize", "campaign_verdict", "growth_rate_observed"]

CAMPAIGN_FORMAT = "flexcert-campaign/1"
STORE_FORMAT = "flexcert-campaign-store/1"

#: peak joint speed (rad/s) in the last window below which a run has settled (its growth rate is noise)
SETTLED_SPEED = 1e-8

#: the quantities a run draws, each from its own stream (seed, index, position in this tuple)
_STREAMS = ("stiffness_scale", "motor_inertia_scale", "link_mass_scale", "payload_mass", "q0_offset",
            "torque_offset", "force_direction", "force_magnitude", "force_duration", "noise_seed")


@dataclass(frozen=True)
class Distribution:
    """A distribution of one campaign quantity (``[campaign.*]`` keys).

    Attributes
    ----------
    kind : {"fixed", "uniform", "normal", "lognormal"}
    a, b : float
        ``fixed``: the value (``b`` unused); ``uniform``: low and high; ``normal``: mean and
        standard deviation; ``lognormal``: mu and sigma of the logarithm.
    per_joint : bool
        Independent draws per joint (else one draw for every joint).
    """

    kind: str
    a: float
    b: float = 0.0
    per_joint: bool = False

    @classmethod
    def from_value(cls, val, per_joint_default: bool = False) -> "Distribution":
        """From a schema-checked config value: a number or ``{kind = [a, b], per_joint = ...}``."""
        if not isinstance(val, dict):
            return cls("fixed", float(val), 0.0, per_joint_default)
        kind = next(k for k in val if k != "per_joint")
        a, b = val[kind]
        return cls(kind, float(a), float(b), bool(val.get("per_joint", per_joint_default)))

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """``size`` values (one value repeated unless ``per_joint``)."""
        k = size if self.per_joint else 1
        if self.kind == "fixed":
            x = np.full(k, self.a)
        elif self.kind == "uniform":
            x = rng.uniform(self.a, self.b, k)
        elif self.kind == "normal":
            x = rng.normal(self.a, self.b, k)
        elif self.kind == "lognormal":
            x = rng.lognormal(self.a, self.b, k)
        else:
            raise InputError("distribution", f"unknown kind {self.kind!r}")
        return np.broadcast_to(x, (size,)).copy()

    def to_dict(self) -> dict:
        return {"kind": self.kind, "a": self.a, "b": self.b, "per_joint": self.per_joint}


@dataclass(frozen=True)
class CampaignSpec:
    """What ``[campaign]`` asks for (runs and seed possibly overridden on the command line)."""

    runs: int
    seed: int
    controllers: tuple
    plant: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    force: dict | None = None
    settle_window: float | None = None

    def to_dict(self) -> dict:
        return {"runs": self.runs, "seed": self.seed, "controllers": list(self.controllers),
                "plant": {k: d.to_dict() for k, d in self.plant.items()},
                "initial": {k: d.to_dict() for k, d in self.initial.items()},
                "force": None if self.force is None else
                {k: (v.to_dict() if isinstance(v, Distribution) else v) for k, v in self.force.items()},
                "settle_window": self.settle_window}


def campaign_spec(cfg, runs: int | None = None, seed: int | None = None) -> CampaignSpec:
    """The :class:`CampaignSpec` of a config's ``[campaign]`` tables."""
    from .config import simulation_controllers

    camp = cfg.section("campaign")
    for name, val in (("--runs", runs), ("--seed", seed)):
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val < (1 if name == "--runs" else 0)):
            raise InputError(name, f"expected an integer >= {1 if name == '--runs' else 0}, got {val!r}")
    controllers = tuple(simulation_controllers(cfg, camp.get("controllers")))
    plant = {k: Distribution.from_value(v) for k, v in camp.get("plant", {}).items()}
    initial = {k: Distribution.from_value(v, per_joint_default=True) for k, v in camp.get("initial", {}).items()}
    force = None
    if "force" in camp:
        f = camp["force"]
        force = {"magnitude": Distribution.from_value(f["magnitude"]),
                 "duration": Distribution.from_value(f["duration"]),
                 "start": float(f.get("start", 0.1)), "ramp": float(f.get("ramp", 0.02))}
    return CampaignSpec(int(camp.get("runs", 100) if runs is None else runs),
                        int(camp.get("seed", 0) if seed is None else seed), controllers, plant, initial, force,
                        camp.get("settle_window"))


def _stream(seed: int, index: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index), _STREAMS.index(name)]))


def run_parameters(spec: CampaignSpec, n: int, m: int, index: int) -> dict:
    """The parameters of run ``index``: a function of (seed, index) only.

    Returns plain lists: the ``[plant]`` scales drawn (per joint for the stiffness and motor
    inertia), ``q0_offset`` and ``torque_offset`` (n each, zeros when not drawn), the force pulse
    (``value`` in task coordinates, ``start``, ``duration``, ``ramp``) or None, and ``noise_seed``.
    """
    if index < 0:
        raise InputError("index", f"expected a run index >= 0, got {index}")
    out: dict = {"index": int(index)}
    for name in ("stiffness_scale", "motor_inertia_scale"):
        if name in spec.plant:
            out[name] = spec.plant[name].draw(_stream(spec.seed, index, name), n).tolist()
    for name in ("link_mass_scale", "payload_mass"):
        if name in spec.plant:
            out[name] = float(spec.plant[name].draw(_stream(spec.seed, index, name), 1)[0])
    for name in ("q0_offset", "torque_offset"):
        dist = spec.initial.get(name)
        out[name] = (dist.draw(_stream(spec.seed, index, name), n) if dist else np.zeros(n)).tolist()
    if spec.force is not None:
        direction = _stream(spec.seed, index, "force_direction").normal(size=m)
        direction /= max(np.linalg.norm(direction), 1e-300)
        magnitude = float(spec.force["magnitude"].draw(_stream(spec.seed, index, "force_magnitude"), 1)[0])
        duration = float(spec.force["duration"].draw(_stream(spec.seed, index, "force_duration"), 1)[0])
        out["force"] = {"value": (magnitude * direction).tolist(), "magnitude": magnitude,
                        "start": spec.force["start"], "duration": duration, "ramp": spec.force["ramp"]}
    else:
        out["force"] = None
    out["noise_seed"] = int(_stream(spec.seed, index, "noise_seed").integers(0, 2 ** 31 - 1))
    return out


def run_config(cfg, params: dict) -> dict:
    """The config of one run as TOML data (no ``[campaign]``): the base config with the drawn
    ``[plant]`` scales, ``simulation.q0`` + offset, ``simulation.torque_offset`` and the force pulse.
    ``flexcert simulate`` on it replays the run."""
    import copy

    data = copy.deepcopy(cfg.data)
    data.pop("campaign", None)
    plant = dict(data.get("plant", {}))
    for name in ("stiffness_scale", "motor_inertia_scale", "link_mass_scale", "payload_mass"):
        if name in params:
            plant[name] = params[name]
    if "torque_noise" in plant or "torque_rate_noise" in plant or "torque_resolution" in plant:
        plant["noise_seed"] = params["noise_seed"]
    if plant:
        data["plant"] = plant
    simsec = dict(data["simulation"])
    simsec["q0"] = (np.asarray(simsec["q0"], dtype=float) + np.asarray(params["q0_offset"])).tolist()
    if any(params["torque_offset"]):
        simsec["torque_offset"] = list(params["torque_offset"])
    if params.get("force") is not None:
        f = params["force"]
        simsec["force"] = {"type": "pulse", "value": f["value"], "start": f["start"], "duration": f["duration"],
                           "ramp": f["ramp"]}
    data["simulation"] = simsec
    return data


@functools.lru_cache(maxsize=8)
def _base(config_json: str, config_path: str, sha256: str):
    """Config, model and gains of a campaign config (its data as JSON), checked and built once per process."""
    from . import config as cfgmod

    cfg = cfgmod.config_from_data(json.loads(config_json), Path(config_path) if config_path else None, sha256)
    robot = cfgmod.build_robot(cfg)
    return cfg, robot, cfgmod.build_gains(cfg, robot)


def _equilibrium_pose(robot, gains, x_target: np.ndarray, q_start: np.ndarray) -> np.ndarray:
    """The configuration with ``f(q) = x_d`` nearest ``q_start`` (Newton on the task error; the
    target itself for a joint-space task)."""
    q = np.asarray(q_start, dtype=float).copy()
    for _ in range(50):
        x, J, _ = robot.kinematics(q)
        e = robot.task_error(x, x_target)
        if np.linalg.norm(e) < 1e-12:
            break
        q = q - np.linalg.lstsq(J, e, rcond=None)[0]
    return q


def growth_rate_observed(t: np.ndarray, q_dot: np.ndarray, window: float) -> tuple[float | None, float, bool]:
    """``(rate, last_peak, settled)``: ``ln(b/a)/W`` from the peak joint speeds ``a``, ``b`` over
    ``[T − 2W, T − W)`` and ``[T − W, T]``; ``settled`` when ``b < SETTLED_SPEED`` (rate None then,
    and when a window is empty)."""
    t = np.asarray(t, dtype=float)
    speed = np.max(np.abs(np.asarray(q_dot, dtype=float)), axis=1)
    T = t[-1]
    first = speed[(t >= T - 2 * window) & (t < T - window)]
    last = speed[t >= T - window]
    if first.size == 0 or last.size == 0:
        return None, float(last.max()) if last.size else math.nan, False
    a, b = float(first.max()), float(last.max())
    if b < SETTLED_SPEED:
        return None, b, True
    return (math.log(b / a) / window if a > 0 else math.inf), b, False


@dataclass
class RunOutcome:
    """One controller of one run: the linearized prediction beside the nonlinear outcome."""

    controller: str
    linear_stable: bool
    linear_margin: float
    growth_rate: float
    diverged: bool
    observed_growth_rate: float | None
    settled: bool
    observed_stable: bool
    agrees: bool
    final_error: float
    max_error: float
    max_torque_error: float
    max_joint_torque: float
    max_motor_torque: float
    torque_limit_hit: bool
    force_in_window: bool
    message: str

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def _predicted(robot, gains, name, q_eq, timing, error):
    from flexcert import tuning

    ls = tuning.loop_stability(robot, gains, name, q_eq, timing, error)
    if timing.continuous:
        rate = -ls.margin
    else:
        rho = 1.0 - ls.margin
        rate = math.log(rho) * timing.rate_hz if rho > 0 else -math.inf
    return ls, float(rate)


def _one_controller(name, robot, gains, run_cfg, window) -> RunOutcome:
    from . import config as cfgmod

    timing, error = cfgmod.controller_timing(run_cfg), cfgmod.point_plant_error(run_cfg, robot.n)
    plant = cfgmod.true_plant(run_cfg, robot)
    scenario = cfgmod.build_scenario(run_cfg, robot)
    x_final = scenario.trajectory.jet(scenario.duration)[0]
    q_eq = _equilibrium_pose(robot, gains, x_final, scenario.q0)
    ls, rate = _predicted(robot, gains, name, q_eq, timing, error)
    controller = sim.make_controller(name, robot, gains, timing)
    res = sim.simulate(plant, controller, scenario, ideal=False)
    W = window if window is not None else min(0.5, 0.25 * scenario.duration)
    obs_rate, _, settled = (None, math.nan, False) if res.diverged else growth_rate_observed(res.t, res.q_dot, W)
    observed_stable = (not res.diverged) and (settled or (obs_rate is not None and obs_rate <= 0))
    tau_m = commanded_motor_torques(controller, scenario, res)
    hit = bool(torque_limit_hits(robot, plant, controller, scenario, res, tau_m))
    force = scenario.force
    end = getattr(force, "start", None), getattr(force, "duration", None)       # a pulse's end, if the force has one
    in_window = bool(None not in end and end[0] + end[1] > scenario.duration - 2 * W)
    with np.errstate(all="ignore"):
        return RunOutcome(name, bool(ls.stable), float(ls.margin), rate, bool(res.diverged), obs_rate, bool(settled),
                          bool(observed_stable), bool(ls.stable) == bool(observed_stable), float(res.final_error),
                          float(res.max_error), float(res.max_torque_error), float(np.nanmax(np.abs(res.tau))),
                          float(np.nanmax(np.abs(tau_m))) if np.any(np.isfinite(tau_m)) else math.nan, hit,
                          in_window, res.message)


def campaign_run(config_json: str, config_path: str, sha256: str, index: int, runs: int | None = None,
                 seed: int | None = None) -> dict:
    """Run ``index`` of the campaign of a config (its data as JSON, its path for relative files, its hash;
    the Dask task; a module-level function so that
    workers import it). Returns the store record: ``index``, ``parameters``, ``results`` (one
    :class:`RunOutcome` dict per controller), ``wall_time`` and ``error`` (None, or the message
    of an exception raised by this run, which is then a recorded failure, not a lost run)."""
    start = time.perf_counter()
    record = {"index": int(index), "parameters": None, "results": [], "wall_time": None, "error": None}
    try:
        _campaign_run(record, config_json, config_path, sha256, index, runs, seed)
    except (sim.FlexcertError, ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
        record["error"] = f"{type(exc).__name__}: {exc}"
    record["wall_time"] = time.perf_counter() - start
    return sim.plain_data(record)


def _campaign_run(record: dict, config_json, config_path, sha256, index, runs, seed) -> None:
    """The body of :func:`campaign_run`: fills ``record``'s parameters and results (an error propagates)."""
    from . import config as cfgmod

    cfg, robot, gains = _base(config_json, config_path, sha256)
    spec = campaign_spec(cfg, runs, seed)
    params = run_parameters(spec, robot.n, robot.task_dim, index)
    record["parameters"] = params
    data = run_config(cfg, params)
    run_cfg = cfgmod.config_from_data(data, cfg.path, hashlib.sha256(toml_dumps(data).encode()).hexdigest())
    for name in spec.controllers:
        record["results"].append(_one_controller(name, robot, gains, run_cfg, spec.settle_window).to_dict())


# -- the store ------------------------------------------------------------------------------------------------

class CampaignStore:
    """A campaign's results on disk (module docstring): ``campaign.json`` and ``runs.jsonl``."""

    def __init__(self, path):
        self.path = Path(path)
        self.manifest_path = self.path / "campaign.json"
        self.runs_path = self.path / "runs.jsonl"
        self.lock_path = self.path / ".lock"
        self._lock_fd = None

    def _lock(self) -> None:
        """Hold an exclusive lock on the store for this run (``flock`` on ``.lock``; the kernel releases it when
        the process ends, however it ends): two campaigns on one store would compute the same runs twice."""
        import fcntl

        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise InputError("--store", f"{self.path} is in use by another campaign run (it holds "
                                        f"{self.lock_path}); wait for it or choose another folder") from None
        self._lock_fd = fd

    def close(self) -> None:
        """Release the store's lock (at the end of the run)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def open(self, manifest: dict, resume: bool) -> dict:
        """Lock the store, create it or check that it belongs to this campaign; the records already in it."""
        if self.path.exists() and not self.path.is_dir():
            raise InputError("--store", f"not a folder: {self.path}")
        if self.path.is_dir():
            self._lock()
        try:
            return self._open(manifest, resume)
        except BaseException:
            self.close()
            raise

    def _open(self, manifest: dict, resume: bool) -> dict:
        existing = self.records()
        if self.manifest_path.exists():
            try:
                old = json.loads(self.manifest_path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError("--store", f"{self.manifest_path} is not a campaign manifest ({exc})") from None
            same = {k: old.get(k) for k in ("format", "campaign_sha256", "seed", "controllers")} == \
                {k: manifest[k] for k in ("format", "campaign_sha256", "seed", "controllers")}
            if not resume:
                raise InputError("--store", f"{self.path} already holds a campaign ({len(existing)} runs): "
                                            "add --resume to continue it, or choose another folder")
            if not same:
                raise InputError("--resume", f"{self.path} holds another campaign (a different config, seed or "
                                             "controllers)")
        elif existing:
            raise InputError("--store", f"{self.runs_path} exists without a manifest")
        else:
            if not self.path.parent.is_dir():
                raise InputError("--store", f"folder does not exist: {self.path.parent}")
            self.path.mkdir(exist_ok=True)
            if self._lock_fd is None:
                self._lock()
            from .output import atomic_write

            atomic_write(self.manifest_path, json.dumps(manifest, indent=1) + "\n")
        return existing

    def records(self) -> dict:
        """``{index: record}`` of the whole lines of ``runs.jsonl`` (the first record of an index wins)."""
        out: dict = {}
        if not self.runs_path.exists():
            return out
        for line in self.runs_path.read_bytes().split(b"\n"):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue                     # a torn last line of a killed campaign
            if isinstance(rec, dict) and isinstance(rec.get("index"), int):
                out.setdefault(rec["index"], rec)
        return out

    def append(self, record: dict) -> None:
        """One record as one line, with one ``write`` on an ``O_APPEND`` descriptor, then fsync."""
        line = (json.dumps(sim.plain_data(record), allow_nan=False) + "\n").encode()
        fd = os.open(self.runs_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            if self.runs_path.stat().st_size and not _ends_with_newline(self.runs_path):
                line = b"\n" + line          # after a torn line, start a new one
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) == b"\n"


# -- the runner -----------------------------------------------------------------------------------------------

@dataclass
class CampaignResult:
    """All runs of a campaign and their summary (``to_dict()`` is the ``--json`` output)."""

    spec: CampaignSpec
    records: list
    summary: dict
    computed: int
    reused: int
    workers: str
    elapsed: float
    input_sha256: str

    @property
    def complete(self) -> bool:
        return len(self.records) == self.spec.runs

    def to_dict(self) -> dict:
        from .output import toolkit_version

        return {"format": CAMPAIGN_FORMAT, "toolkit_version": toolkit_version(), "input_sha256": self.input_sha256,
                "campaign": self.spec.to_dict(), "workers": self.workers, "elapsed": self.elapsed,
                "computed": self.computed, "reused": self.reused, "summary": self.summary, "runs": self.records}


def _campaign_sha(cfg) -> str:
    """The config's hash without the run count (a resumed campaign may ask for more runs)."""
    import copy

    data = copy.deepcopy(cfg.data)
    data.get("campaign", {}).pop("runs", None)
    files = input_files(cfg)                   # a changed URDF or plugin is a different campaign (DESIGN §15)
    if files.get("urdf"):
        data["urdf_sha256"] = files["urdf"]["sha256"]
    if files.get("plugins"):
        data["plugins_sha256"] = [p["sha256"] for p in files["plugins"]]
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _error_record(index: int, message: str) -> dict:
    return {"index": int(index), "parameters": None, "results": [], "wall_time": None, "error": message}


def run_campaign(cfg, *, runs: int | None = None, seed: int | None = None, workers: int = 1,
                 scheduler: str | None = None, client=None, store=None, resume: bool = False,
                 progress=None, task=None) -> CampaignResult:
    """Run (or resume) the campaign of a config.

    Parameters
    ----------
    cfg : Config
        With a ``[campaign]`` table.
    runs, seed : int, optional
        Override ``campaign.runs`` and ``campaign.seed``.
    workers : int
        1: in-process; more: a ``distributed.LocalCluster`` of that many worker processes.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); ``workers`` is then ignored.
    client : distributed.Client, optional
        An existing client (takes precedence over ``scheduler`` and ``workers``).
    store : path, optional
        Folder of the results (module docstring); without it results are kept in memory only.
    resume : bool
        Continue the campaign of ``store``: only the missing runs are computed.
    progress : callable, optional
        ``progress("campaign", done, total)`` after each finished run.
    task : callable, optional
        The function run per index, with :func:`campaign_run`'s signature (default: that function);
        a wrapper can add work to each run, or faults to test the runner.

    Returns
    -------
    CampaignResult

    Raises
    ------
    InputError
        Bad options, or a store of another campaign. A KeyboardInterrupt propagates after the
        cluster is closed; the runs finished so far are in the store.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("--workers", f"expected an integer >= 1, got {workers!r}")
    if resume and store is None:
        raise InputError("--resume", "needs --store (the folder of the campaign to resume)")
    spec = campaign_spec(cfg, runs, seed)
    task = campaign_run if task is None else task
    payload = _payload(cfg)
    _base(*payload)                        # input errors of the base config: here, once, not in every run
    manifest = {"format": STORE_FORMAT, "campaign_sha256": _campaign_sha(cfg), "seed": spec.seed,
                "controllers": list(spec.controllers), "input_sha256": cfg.sha256,
                "inputs": input_files(cfg)}
    st = CampaignStore(store) if store is not None else None
    done = st.open(manifest, resume) if st is not None else {}
    try:
        return _run_todo(spec, done, st, task, payload, progress, workers, scheduler, client, cfg)
    finally:
        if st is not None:
            st.close()


def _run_todo(spec, done, st, task, payload, progress, workers, scheduler, client, cfg) -> "CampaignResult":
    """The runs missing from ``done``, in-process or on a Dask cluster, recorded in the store as they finish."""
    done = {i: r for i, r in done.items() if i < spec.runs}
    todo = [i for i in range(spec.runs) if i not in done]
    records = dict(done)
    start = time.perf_counter()

    def finished(rec):
        records[rec["index"]] = rec
        if st is not None:
            st.append(rec)
        if progress:
            progress("campaign", len(records) - len(done), len(todo))

    if client is None and scheduler is None and workers == 1:
        how = "in-process"
        for i in todo:
            finished(task(*payload, i, spec.runs, spec.seed))
    else:
        how = _run_distributed(task, todo, payload, spec, workers, scheduler, client, finished)
    ordered = [records[i] for i in sorted(records)]
    return CampaignResult(spec, ordered, summarize(ordered, spec), len(todo), len(done), how,
                          time.perf_counter() - start, cfg.sha256)


def _payload(cfg) -> tuple:
    """What a task needs to rebuild the config: its data as JSON, its path, its hash."""
    return json.dumps(cfg.data), str(cfg.path) if cfg.path else "", cfg.sha256


def _configured_task(task, settings: dict, *args):
    """``task(*args)`` under the caller's simulator settings (:func:`flexcert.sim.configured`): a worker process
    starts with the defaults, and nothing below the command line reads the environment."""
    with sim.configured(**settings):
        return task(*args)


def _run_distributed(task, todo, payload, spec, workers, scheduler, client, finished) -> str:
    from distributed import as_completed

    from flexcert.verify.distributed import dask_client

    with dask_client(workers, scheduler, client) as (client, how):
        tag = hashlib.sha256(payload[0].encode()).hexdigest()[:12]
        settings = dataclasses.asdict(sim.current_settings())       # the caller's, for the worker processes
        futures = [client.submit(_configured_task, task, settings, *payload, i, spec.runs, spec.seed,
                                 key=f"flexcert-run-{tag}-{i}", retries=1, pure=False) for i in todo]
        index_of = {f.key: i for f, i in zip(futures, todo)}
        try:
            for fut in as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as exc:          # KilledWorker, a crash inside a task: failed twice
                    rec = _error_record(index_of[fut.key], f"{type(exc).__name__}: {exc}")
                finished(rec)
        except BaseException:
            client.cancel(futures)
            raise
    return how


# -- the summary ----------------------------------------------------------------------------------------------

def summarize(records: list, spec: CampaignSpec, worst: int = 5) -> dict:
    """Counts, the agreement of prediction and outcome per controller, the worst runs, the throughput."""
    out: dict = {"runs": len(records), "errors": sum(1 for r in records if r.get("error")), "controllers": {}}
    walls = [r["wall_time"] for r in records if r.get("wall_time") is not None]
    out["mean_run_time"] = float(np.mean(walls)) if walls else None
    for name in spec.controllers:
        rows = [(r, o) for r in records for o in r.get("results", []) if o["controller"] == name]
        n = len(rows)
        c = {"runs": n,
             "predicted_stable": sum(o["linear_stable"] for _, o in rows),
             "observed_stable": sum(o["observed_stable"] for _, o in rows),
             "diverged": sum(o["diverged"] for _, o in rows),
             "growing": sum((not o["diverged"]) and (not o["observed_stable"]) for _, o in rows),
             "agree": sum(o["agrees"] for _, o in rows),
             "torque_limit_hit": sum(o["torque_limit_hit"] for _, o in rows),
             "force_in_window": sum(o["force_in_window"] for _, o in rows),
             "false_stable": sum(o["linear_stable"] and not o["observed_stable"] for _, o in rows),
             "false_unstable": sum((not o["linear_stable"]) and o["observed_stable"] for _, o in rows)}
        c["agreement"] = c["agree"] / n if n else None

        def badness(item):
            o = item[1]
            err = o["max_error"]
            return (0 if o["observed_stable"] else 1, math.inf if err is None or not math.isfinite(err) else err)

        ranked = sorted(rows, key=badness, reverse=True)[:worst]
        c["worst"] = [{"index": r["index"], "observed_stable": o["observed_stable"], "diverged": o["diverged"],
                       "max_error": o["max_error"], "growth_rate": o["growth_rate"],
                       "observed_growth_rate": o["observed_growth_rate"], "settled": bool(o.get("settled"))}
                      for r, o in ranked]
        out["controllers"][name] = c
    return out


def campaign_verdict(summary: dict) -> dict:
    """The campaign's headline from its summary: ``unstable`` (a run of some controller was observed unstable, or
    a run failed with an error: the CLI's exit 1) and ``headline``, one sentence naming the counts.

    A campaign is evidence at sampled plants, never a proof; the headline says what was observed.
    """
    from flexcert.sim import counted

    bad, good = [], []
    for name, c in summary["controllers"].items():
        unstable = c["runs"] - c["observed_stable"]
        if unstable:
            missed = f"; {c['false_stable']} predicted stable" if c.get("false_stable") else ""
            bad.append(f"{name} {unstable} of {c['runs']} ({c['growing']} growing, {c['diverged']} diverged{missed})")
        else:
            good.append(f"{name} {c['observed_stable']}/{c['runs']}")
    errors = summary.get("errors") or 0
    failed = f"{counted(errors, 'run')} failed with an error" if errors else None
    if not bad and not failed:
        return {"unstable": False, "headline": "EVERY RUN OBSERVED STABLE: " + ", ".join(good)}
    parts = ["UNSTABLE RUNS: " + "; ".join(bad)] if bad else []
    parts += [("RUNS FAILED: " if not bad else "") + failed] if failed else []
    parts += [f"observed stable: {', '.join(good)}"] if good else []
    return {"unstable": True, "headline": "; ".join(parts)}
