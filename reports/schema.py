"""The config file's one schema: every table and key with its type, shape, unit, default and doc.

The loader (:func:`validate`) checks a parsed TOML document against it before
anything is built, so a typo can never skip a check: an unknown table or key
is an :class:`~flexcert.sim.InputError` with a did-you-mean, and so are keys
that conflict (explicit gains and a spec for the same loop, a target and a
trajectory, two controller rates). Shapes that depend on the robot (``n``
joints, ``m`` task coordinates) are checked when the robot is built.

The same declarations generate the reference page ``docs/configuration.md``
(:func:`reference_markdown`; ``python -m flexcert.reports.schema`` prints it)
and the commented starter configs of ``flexcert init`` (:func:`starter_config`).
Later tables (``[controller]``, ``[plant]``, ``[campaign]``) are added here.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

from flexcert.sim import CONTROLLERS as _LAWS
from flexcert.sim.errors import InputError

__all__ = ["Key", "Table", "SCHEMA", "MODELS", "validate", "reference_markdown", "starter_config",
           "impedance_mode", "torque_mode", "toml_value", "toml_dumps", "DISTRIBUTIONS"]

MODELS = ("single-joint", "planar-2r", "planar-3r", "urdf")
#: the registered torque laws (flexcert.sim.CONTROLLERS, as imported), and "both" of the built-in two to simulate
LAWS = tuple(_LAWS)
CONTROLLERS = LAWS + ("both",)
#: the keys of flexcert.verify.sdp.SDP_SOLVERS (the schema is read before verify, and its cvxpy, is imported; a
#: test keeps the two equal)
SDP_SOLVER_NAMES = ("clarabel", "scs")


@dataclass(frozen=True)
class Key:
    """One config key.

    Parameters
    ----------
    kind : {"string", "number", "integer", "bool", "numbers", "gain", "distribution", "scale", "scales", "joint_values"}
        ``numbers`` is a number or a list of numbers; ``scale`` a number or an interval of possible true
        values ``{ interval = [lo, hi] }``; ``scales`` a ``scale`` or a list of them (one per joint);
        ``gain`` a list (a
        diagonal) or a list of lists (a matrix); ``distribution`` a number (fixed)
        or an inline table ``{ uniform = [low, high] }``, ``{ normal = [mean, sd] }`` or
        ``{ lognormal = [mu, sigma] }`` (of the logarithm), with ``per_joint = true`` for an
        independent draw per joint where the shape allows it.
    doc : str
        One line for the reference page and the starter configs.
    unit : str
    shape : str
        Length or shape in terms of ``n`` (joints) and ``m`` (task coordinates).
    default : object
        Value used when the key is absent (None: no default).
    required : bool
    choices : tuple of str
    minimum : float, optional
        Lower bound (inclusive unless ``exclusive``).
    maximum : float, optional
        Upper bound (inclusive): for a count, the largest that fits the memory or time of a run.
    models : tuple of str
        For ``[robot]`` keys: the models that use the key (empty: every model; ``("registered",)``: the models a
        plugin registers).
    registry : str
        The choices are the names of a registry, as the config reads it (``laws``: :data:`flexcert.sim.CONTROLLERS`;
        ``robot_models``: :data:`flexcert.reports.config.ROBOT_MODELS`), with a plugin's names; ``choices`` are the
        built-in ones, for the reference page.
    """

    kind: str
    doc: str
    unit: str = ""
    shape: str = ""
    default: object = None
    required: bool = False
    choices: tuple = ()
    minimum: float | None = None
    exclusive: bool = False
    models: tuple = ()
    maximum: float | None = None
    registry: str = ""


@dataclass(frozen=True)
class Table:
    """One config table; ``variants`` are extra keys selected by the value of its ``type`` key."""

    name: str
    doc: str
    keys: dict
    required: bool = False
    variants: dict = field(default_factory=dict)
    rules: tuple = ()


#: every number of a config that is not zero has a magnitude in this range (SI units): outside it a value is a typo
#: or a unit slip (1e-300 kg m², 1e300 N m s/rad), and the double-precision arithmetic of the checks loses its meaning
MAGNITUDE_RANGE = (1e-12, 1e12)

#: the largest Sobol sample count of [region] samples: the per-sample pass holds S for every sample (peak memory
#: measured 683 MB at 10⁶ samples for a 6-joint arm)
MAX_SAMPLES = 2_000_000

#: the largest cell budget of a branch and bound (each open cell is kept in memory)
MAX_CELLS = 10_000_000

_POS = dict(minimum=0.0, exclusive=True)
_NONNEG = dict(minimum=0.0)

_TRAJECTORY = Table(
    "simulation.trajectory", "A desired task trajectory x_d(t) (C⁴, as the decoupling controller needs).",
    {"type": Key("string", "kind of trajectory", choices=("rest-to-rest", "sinusoid"), required=True)},
    variants={
        "rest-to-rest": {
            "start": Key("numbers", "start pose x_d(t0)", "m or rad", "m", required=True),
            "goal": Key("numbers", "goal pose", "m or rad", "m", required=True),
            "duration": Key("number", "duration of the motion (degree-9 polynomial, C⁴ at both ends)", "s",
                            required=True, **_POS),
            "t0": Key("number", "start time of the motion", "s", default=0.0, **_NONNEG),
        },
        "sinusoid": {
            "center": Key("numbers", "centre of the oscillation", "m or rad", "m", required=True),
            "amplitude": Key("numbers", "amplitude per coordinate", "m or rad", "m", required=True),
            "frequency_hz": Key("numbers", "frequency per coordinate", "Hz", "m", required=True, **_NONNEG),
            "phase": Key("numbers", "phase per coordinate", "rad", "m", default=0.0),
        },
    })

_FORCE = Table(
    "simulation.force", "An external task-space force F_ext on the robot.",
    {"type": Key("string", "kind of force", choices=("constant", "random", "wall", "pulse"), required=True)},
    variants={
        "constant": {"value": Key("numbers", "the constant force", "N or N m", "m", required=True)},
        "random": {
            "amplitude": Key("number", "scale of each component (a smooth sum of sinusoids)", "N or N m",
                             required=True, **_POS),
            "max_frequency_hz": Key("number", "highest frequency of the sinusoids", "Hz", default=2.0, **_POS),
            "seed": Key("integer", "random seed", default=0),
        },
        "wall": {
            "normal": Key("numbers", "wall normal, pointing out of the wall", "", "m", required=True),
            "offset": Key("number", "wall position along the normal (n·x = offset)", "m", required=True),
            "stiffness": Key("number", "contact stiffness k (Hunt–Crossley)", "N/m", required=True, **_POS),
            "damping": Key("number", "Hunt–Crossley damping λ per unit penetration", "N s/m²", default=0.0,
                           **_NONNEG),
            "onset": Key("number", "penetration over which the force is blended in (C¹ onset; 0: C⁰)", "m",
                         default=1e-4, **_NONNEG),
        },
        "pulse": {
            "value": Key("numbers", "the force at the plateau", "N or N m", "m", required=True),
            "start": Key("number", "start of the pulse", "s", default=0.1, **_NONNEG),
            "duration": Key("number", "length of the pulse, ramps included", "s", required=True, **_POS),
            "ramp": Key("number", "rise and fall time (degree-9 polynomial, C⁴)", "s", default=0.02, **_POS),
        },
    })

_CAMPAIGN_PLANT = Table(
    "campaign.plant", "Distributions of the [plant] scales, one draw per run (they replace [plant]'s values).", {
        "stiffness_scale": Key("distribution", "true joint stiffness / model", "", "1 or n", **_POS),
        "motor_inertia_scale": Key("distribution", "true motor inertia / model", "", "1 or n", **_POS),
        "link_mass_scale": Key("distribution", "true link masses and inertias / model", "", "1", **_POS),
        "payload_mass": Key("distribution", "point mass at the task frame", "kg", "1", **_NONNEG),
    })

_CAMPAIGN_INITIAL = Table(
    "campaign.initial", "Distributions of the initial state, drawn per joint.", {
        "q0_offset": Key("distribution", "offset added to simulation.q0, per joint", "rad", "n"),
        "torque_offset": Key("distribution", "initial torque offset τ(0) − g(q0), per joint (at rest on a set-point "
                                             "target: the initial torque error z(0))", "N m", "n"),
    })

_CAMPAIGN_FORCE = Table(
    "campaign.force", "A random external force pulse per run: random direction, drawn magnitude and duration "
                      "(it replaces [simulation.force]).", {
        "magnitude": Key("distribution", "norm of the plateau force", "N or N m", "1", required=True, **_NONNEG),
        "duration": Key("distribution", "length of the pulse", "s", "1", required=True, **_POS),
        "start": Key("number", "start of the pulse", "s", default=0.1, **_NONNEG),
        "ramp": Key("number", "rise and fall time", "s", default=0.02, **_POS),
    })


def impedance_mode(sec: dict) -> str:
    """``explicit`` (stiffness and damping) or ``spec`` (damping_ratio with bandwidth_hz or stiffness)."""
    return "explicit" if "damping" in sec else "spec"


def torque_mode(sec: dict) -> str:
    """``explicit`` (Ks, Kt) or ``spec`` (bandwidth_hz, damping_ratio)."""
    return "spec" if ("bandwidth_hz" in sec or "damping_ratio" in sec) else "explicit"


def _conflict(table: str, a: str, b: str, why: str):
    raise InputError(f"{table}.{b}", f"conflicts with {table}.{a}: {why}")


def _impedance_rules(sec: dict) -> None:
    t = "impedance"
    cdd = sec.get("configuration_dependent_damping", False)
    if impedance_mode(sec) == "spec" and "bandwidth_hz" in sec and "stiffness" in sec:
        _conflict(t, "bandwidth_hz", "stiffness", "give the stiffness as a bandwidth or in physical units, not both")
    if impedance_mode(sec) == "explicit":
        if "bandwidth_hz" in sec:
            _conflict(t, "damping", "bandwidth_hz", "explicit gains and a spec for the same loop")
        if "damping_ratio" in sec and not cdd:
            _conflict(t, "damping", "damping_ratio", "both set the damping (damping_ratio with explicit gains is "
                                                     "only for configuration_dependent_damping = true)")
        if "stiffness" not in sec:
            raise InputError("impedance.stiffness", "missing (explicit gains need stiffness and damping)")
    else:
        if "bandwidth_hz" not in sec and "stiffness" not in sec:
            raise InputError("impedance.stiffness", "missing (expected stiffness and damping, or a spec: "
                                                    "bandwidth_hz or stiffness with damping_ratio)")
        if "damping_ratio" not in sec:
            raise InputError("impedance.damping", "missing (expected damping, or damping_ratio for a spec)")
    if cdd and "damping_ratio" not in sec:
        raise InputError("impedance.damping_ratio", "missing (configuration_dependent_damping needs the ratio)")


def _torque_rules(sec: dict) -> None:
    t = "torque"
    explicit = [k for k in ("Ks", "Kt") if k in sec]
    spec = [k for k in ("bandwidth_hz", "damping_ratio") if k in sec]
    if explicit and spec:
        _conflict(t, explicit[0], spec[0], "explicit gains and a spec for the same loop")
    if spec:
        for k in ("bandwidth_hz", "damping_ratio"):
            if k not in sec:
                raise InputError(f"torque.{k}", "missing (a spec needs bandwidth_hz and damping_ratio)")
    else:
        if "rate_hz" in sec:
            raise InputError("torque.rate_hz", "applies to a spec (bandwidth_hz, damping_ratio); with explicit "
                                               "Ks, Kt give the controller rate as controller.rate_hz")
        for k in ("Ks", "Kt"):
            if k not in sec:
                raise InputError(f"torque.{k}", "missing (expected Ks and Kt, or a spec: bandwidth_hz and "
                                                "damping_ratio)")


def _controller_rules(sec: dict) -> None:
    if sec.get("delay_samples", 0) > 1:
        raise InputError("controller.delay_samples", f"expected 0 or 1, got {sec['delay_samples']}")
    if sec.get("delay_samples", 0) and "rate_hz" not in sec:
        raise InputError("controller.delay_samples", "a delay needs a sampled controller (controller.rate_hz)")


def _simulation_rules(sec: dict) -> None:
    if "target" in sec and "trajectory" in sec:
        _conflict("simulation", "trajectory", "target", "a constant target and a trajectory both set x_d")
    if "target" not in sec and "trajectory" not in sec:
        raise InputError("simulation.target", "missing (expected a constant target or a [simulation.trajectory])")


SCHEMA: dict = {t.name: t for t in [
    Table("robot", "The rigid-body model of (1) and the task map.", {
        "model": Key("string", "robot model (or one a plugin registers)", choices=MODELS, required=True,
                     registry="robot_models"),
        "parameters": Key("parameters", "the parameters of a model a plugin registers: { name = number or list, ... }",
                          models=("registered",)),
        "link_inertia": Key("number", "link-side inertia m", "kg m²", required=True, models=("single-joint",),
                            **_POS),
        "gravity_moment": Key("number", "m g l; g(q) = mgl sin q (q = 0 hangs down)", "N m", required=True,
                              models=("single-joint",), **_NONNEG),
        "lengths": Key("numbers", "link lengths", "m", "n", required=True, models=("planar-2r", "planar-3r"), **_POS),
        "masses": Key("numbers", "point masses at the link ends", "kg", "n", required=True,
                      models=("planar-2r", "planar-3r"), **_POS),
        "gravity": Key("number", "gravitational acceleration (along −y)", "m/s²", default=9.81,
                       models=("planar-2r", "planar-3r"), **_NONNEG),
        "urdf": Key("string", "URDF file (relative to the config file), builtin:ur5 or builtin:panda", required=True,
                    models=("urdf",)),
        "tip": Key("string", "task frame of a Cartesian task", models=("urdf",)),
        "locked_joints": Key("joint_values", "joints held at a value, not part of the arm (a gripper's fingers; "
                                             "a mimic joint and the joint it follows are locked together): { joint_name = value, ... }",
                             "rad or m", models=("urdf",)),
    }, required=True),
    Table("plugins", "Python files that register a torque law or a robot model (docs/extending.md), imported "
                     "before the rest of the config is read: the config then names them like built-in ones.", {
        "modules": Key("strings", "the files, relative to the config file (each is part of the certificate's "
                                  "inputs, by its SHA-256)", required=True),
    }),
    Table("joints", "Joint elasticity (2)-(3): τ = K(θ − q), B θ̈ + τ = τ_m.", {
        "stiffness": Key("numbers", "joint stiffness K (diagonal)", "N m/rad", "n", required=True, **_POS),
        "motor_inertia": Key("numbers", "reflected motor inertia B (diagonal)", "kg m²", "n", required=True, **_POS),
    }, required=True),
    Table("task", "Task coordinates of the impedance law (21).", {
        "space": Key("string", "joint: x = q; cartesian: x = f(q) (position, + ZYX Euler angles for 6 joints, "
                               "+ the angle of task.extra_joint for 7 joints)",
                     default="joint", choices=("joint", "cartesian")),
        "extra_joint": Key("integer", "7-joint Cartesian task: the joint (1..7) whose angle is the seventh task "
                                      "coordinate, parametrizing the self-motion (docs/redundancy.md)", minimum=1),
    }),
    Table("impedance", "Impedance gains K_d, D_d of (21): explicit, or a spec tuned by double diagonalization.", {
        "stiffness": Key("gain", "K_d: explicit, or a spec's stiffness in physical units", "N/m, N m/rad",
                         "m or m×m"),
        "damping": Key("gain", "D_d (explicit gains)", "N s/m, N m s/rad", "m or m×m"),
        "bandwidth_hz": Key("numbers", "spec: impedance bandwidth ω_q/2π per mode", "Hz", "1 or m", **_POS),
        "damping_ratio": Key("numbers", "spec: damping ratio ξ per mode", "", "1 or m", **_POS),
        "nominal_q": Key("numbers", "pose of the tuning and of the linearizations (required for n > 1 with a spec)",
                         "rad", "n"),
        "configuration_dependent_damping": Key("bool", "D_d(q) by double diagonalization with Λ(q) at every q",
                                               default=False),
    }, required=True, rules=(_impedance_rules,)),
    Table("torque", "Torque-loop gains of (10)/(11): explicit, or a spec (K_s = 2ξω, K_t = ω² − k/b).", {
        "Ks": Key("gain", "K_s (explicit gains)", "1/s", "n or n×n"),
        "Kt": Key("gain", "K_t (explicit gains; may be negative)", "1/s²", "n or n×n"),
        "bandwidth_hz": Key("numbers", "spec: torque-loop bandwidth ω_z/2π per joint", "Hz", "1 or n", **_POS),
        "damping_ratio": Key("numbers", "spec: torque-loop damping ratio ξ_z per joint", "", "1 or n", **_POS),
        "rate_hz": Key("number", "spec: controller rate; the spec is refused if the sampled loop is unstable, and "
                                 "certify checks the sampled loop at this rate", "Hz", **_POS),
    }, required=True, rules=(_torque_rules,)),
    Table("region", "The joint-space box R of the certificate.", {
        "q_min": Key("numbers", "lower corner", "rad", "n", required=True),
        "q_max": Key("numbers", "upper corner (≥ q_min)", "rad", "n", required=True),
        "samples": Key("integer", "scrambled Sobol samples (plus the centre and the 2ⁿ corners)", default=2000,
                       minimum=1, maximum=MAX_SAMPLES),
        "seed": Key("integer", "seed of the Sobol sequence", default=0),
        "max_cells": Key("integer", "cell budget of the continuous-box check (and of the region of attraction)", default=50000, minimum=1,
                         maximum=MAX_CELLS),
        "sigma_floor": Key("number", "floor σ̲ of σ_min(J) (default 1e-3 × the median ‖J‖)", **_POS),
    }),
    Table("controller", "How the controller is implemented (DESIGN §7): its rate and delay.", {
        "rate_hz": Key("number", "control rate with a zero-order hold (omit: continuous time); certify adds the "
                                 "sampled torque loop and the implemented loop, linearized; simulate samples", "Hz",
                       **_POS),
        "delay_samples": Key("integer", "0, or 1: the command computed at t_k is applied on [t_k+1, t_k+2)",
                             default=0, minimum=0),
    }, rules=(_controller_rules,)),
    Table("plant", "How the true robot differs from the model the controller uses: true = model × scale.", {
        "stiffness_scale": Key("scales", "joint stiffness K; an interval { interval = [lo, hi] } is every value in it "
                                         "(for all joints: each joint independently), proven by certify; simulate, "
                                         "tune and campaign take its centre", "", "1 or n", **_POS),
        "motor_inertia_scale": Key("scales", "motor inertia B (numbers or intervals, as stiffness_scale)", "", "1 or n",
                                   **_POS),
        "link_mass_scale": Key("scale", "every link mass and inertia (M, C and g); a number or an interval", **_POS),
        "payload_mass": Key("scale", "a point mass at the task frame (planar and URDF models); a number or an interval",
                            "kg", **_NONNEG),
        "motor_torque_limit": Key("numbers", "|τ_m| ≤ limit, τ_m through the gear (simulation only; default: a "
                                                "URDF's effort limits)", "N m", "1 or n", **_POS),
        "motor_viscous_friction": Key("numbers", "motor-side viscous friction (simulation only)", "N m s/rad",
                                      "1 or n", **_NONNEG),
        "motor_coulomb_friction": Key("numbers", "motor-side Coulomb friction, smoothed by tanh(θ̇/1e-3) "
                                                 "(simulation only)", "N m", "1 or n", **_NONNEG),
        "torque_noise": Key("number", "torque-sensor noise, standard deviation (sampled simulation only)", "N m",
                            **_NONNEG),
        "torque_rate_noise": Key("number", "noise on the measured τ̇, standard deviation", "N m/s", **_NONNEG),
        "torque_resolution": Key("number", "torque-sensor quantization step (0: none)", "N m", **_NONNEG),
        "noise_seed": Key("integer", "seed of the sensor noise", default=0),
    }),
    Table("verify", "Options of the certificate.", {
        "margin": Key("number", "relative margin of the strict LMIs", default=1e-6, **_POS),
        "region_backoff": Key("number", "κ: 2JᵀD_dJ ⪰ (1 + κ)(Q⁻¹)_zz at the samples, carried to the box",
                              default=0.2, **_NONNEG),
        "accept_samples": Key("bool", "when the region is covered at the samples only, report the verdict "
                                      "samples-only (exit 3: evidence, not a proof) instead of not certified",
                              default=False),
        "gamma_slack": Key("number", "the certified P may have γ up to this much (relative) above the optimum; "
                                     "more slack tolerates larger parameter changes", default=0.01, **_POS),
        "target_q": Key("numbers", "set-point configuration q_d of the region of attraction (inside the box; "
                                   "default its centre)", "rad", "n"),
        "controller": Key("string", "the torque controller certified; singular-perturbation has no UGAS certificate, "
                                    "only the implemented loop's (local exponential stability at every set point)",
                          default="decoupling", choices=LAWS, registry="laws"),
        "implemented_cells": Key("integer", "cell budget of the implemented loop's proof over the box × [plant] set",
                                 default=5000, minimum=1, maximum=MAX_CELLS),
        "parameter_scaling": Key("bool", "after a proof over [plant] intervals, bisect for the largest factor by "
                                         "which they can be widened about the model and still be proven (costs "
                                         "several more proofs)", default=False),
        "solver": Key("string", "the SDP solver that proposes P and the implemented proof's Lyapunov matrices (its "
                                "answer is re-checked either way; an inaccurate end refuses)", default="clarabel",
                      choices=SDP_SOLVER_NAMES),
    }),
    Table("design", "The search of flexcert design: the fastest certified impedance bandwidth (DESIGN §14).", {
        "controller": Key("string", "the torque controller the gains are designed and certified for",
                          default="decoupling", choices=LAWS, registry="laws"),
        "impedance_bandwidth_hz": Key("numbers", "[lo, hi]: the range of the fastest impedance mode searched (the "
                                                 "spec's bandwidths keep their ratios)", "Hz", "2", required=True,
                                      **_POS),
        "torque_bandwidth_hz": Key("numbers", "[lo, hi]: the torque loop's bandwidth (every joint's) free in this "
                                              "range, on a geometric grid of torque_grid[0] points (default: the "
                                              "spec's [torque] bandwidth_hz)", "Hz", "2", **_POS),
        "torque_damping_ratio": Key("numbers", "[lo, hi]: the torque loop's damping ratio free in this range, on a "
                                               "uniform grid of torque_grid[1] points (default: the spec's)", "",
                                    "2", **_POS),
        "torque_grid": Key("numbers", "grid points of the free torque bandwidth and damping ratio", "", "2",
                           default=[4, 3], minimum=1),
        "width_factors": Key("numbers", "for the figure (and --html): the [plant] intervals scaled about the model "
                                        "by these factors (1 is the set designed for), the design repeated at each",
                             "", "k", default=[0.0, 0.5, 1.0, 1.5, 2.0], minimum=0.0),
    }),
    Table("simulation", "The scenario of flexcert simulate (and of the report's simulations).", {
        "controller": Key("string", "torque controller(s) to simulate", default="both", choices=CONTROLLERS, registry="laws_or_both"),
        "duration": Key("number", "simulated time", "s", required=True, **_POS),
        "q0": Key("numbers", "initial link position (at rest, torque at equilibrium)", "rad", "n", required=True),
        "v0": Key("numbers", "initial link velocity", "rad/s", "n"),
        "target": Key("numbers", "constant x_d: a step", "m or rad", "m"),
        "samples": Key("integer", "output samples (uniform in time)", default=601, minimum=2),
        "torque_offset": Key("numbers", "initial torque offset: τ(0) = g(q0) + torque_offset (at rest on a set-point "
                                        "target, the initial torque error z(0))", "N m", "n"),
    }, rules=(_simulation_rules,)),
    _TRAJECTORY,
    _FORCE,
    Table("campaign", "A Monte Carlo campaign (flexcert campaign): runs of the [simulation] scenario on plants, "
                      "initial states and forces drawn from [campaign.plant], [campaign.initial], [campaign.force].", {
        "runs": Key("integer", "number of runs", default=100, minimum=1),
        "seed": Key("integer", "seed; run i draws from (seed, i), whatever the workers and their order", default=0,
                    minimum=0),
        "controllers": Key("string", "torque controller(s) of each run (default: simulation.controller)",
                           choices=CONTROLLERS, registry="laws_or_both"),
        "settle_window": Key("number", "length W of the two windows at the end of each run whose peak joint speeds "
                                       "give the observed growth rate", "s", **_POS),
    }),
    _CAMPAIGN_PLANT,
    _CAMPAIGN_INITIAL,
    _CAMPAIGN_FORCE,
]}

#: sub-tables, by parent table and key
_SUBTABLES = {("simulation", "trajectory"): _TRAJECTORY, ("simulation", "force"): _FORCE,
              ("campaign", "plant"): _CAMPAIGN_PLANT, ("campaign", "initial"): _CAMPAIGN_INITIAL,
              ("campaign", "force"): _CAMPAIGN_FORCE}
_TOP = [name for name in SCHEMA if "." not in name]


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _describe(val) -> str:
    text = repr(val)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_magnitude(field_name: str, values, positive: bool = False) -> None:
    """Every magnitude at most the top of :data:`MAGNITUDE_RANGE`; a positive quantity (a key ``> 0``: a mass, an
    inertia, a stiffness) also at least its bottom. (Gains may hold rounding noise such as 1e-17 off the diagonal.)"""
    low, high = MAGNITUDE_RANGE
    bad = [v for v in values if abs(v) > high or (positive and abs(v) < low)]
    if bad:
        rng = f"{low:g} … {high:g}" if positive else f"at most {high:g}"
        raise InputError(field_name, f"{bad[0]:.6g} is outside the physical range of a config value "
                                     f"(magnitude {rng}): a typo or a unit slip?")


def _check_bound(field_name: str, key: Key, values) -> None:
    if key.minimum is not None:
        bad = [v for v in values if (v <= key.minimum if key.exclusive else v < key.minimum)]
        if bad:
            what = f"> {key.minimum:g}" if key.exclusive else f">= {key.minimum:g}"
            raise InputError(field_name, f"expected {'numbers' if len(values) > 1 else 'a number'} {what}, "
                                         f"got {_describe(bad[0])}")
    if key.maximum is not None:
        big = [v for v in values if v > key.maximum]
        if big:
            raise InputError(field_name, f"{_describe(big[0])} is above the largest supported {key.maximum:g}")
    if key.kind != "integer":
        _check_magnitude(field_name, values, positive=key.minimum == 0.0 and key.exclusive)


def _check_value(field_name: str, key: Key, val, context_choices: dict | None = None) -> None:
    """Type, finiteness, choices and bounds of one value (``context_choices``: the registries' names)."""
    context_choices = context_choices or {}
    kind = key.kind
    if kind == "string":
        if not isinstance(val, str):
            raise InputError(field_name, f"expected a string, got {_describe(val)}")
        choices = context_choices.get(key.registry, key.choices) if key.registry else key.choices
        if choices and val not in choices:
            raise InputError(field_name, f"expected one of {', '.join(choices)}, got {val!r}")
    elif kind == "strings":
        if not isinstance(val, list) or not all(isinstance(x, str) and x for x in val):
            raise InputError(field_name, f"expected a list of strings, got {_describe(val)}")
    elif kind == "parameters":
        if not isinstance(val, dict):
            raise InputError(field_name, f"expected an inline table {{ name = value, ... }}, got {_describe(val)}")
        for name, x in val.items():
            items = x if isinstance(x, list) else [x]
            if not items or not all(_is_number(v) and math.isfinite(v) for v in items):
                raise InputError(f"{field_name}.{name}", f"expected a finite number or a list of them, got "
                                                         f"{_describe(x)}")
    elif kind == "bool":
        if not isinstance(val, bool):
            raise InputError(field_name, f"expected true or false, got {_describe(val)}")
    elif kind == "integer":
        if not isinstance(val, int) or isinstance(val, bool):
            raise InputError(field_name, f"expected an integer, got {_describe(val)}")
        _check_bound(field_name, key, [val])
    elif kind == "number":
        if not _is_number(val) or not math.isfinite(val):
            raise InputError(field_name, f"expected a finite number, got {_describe(val)}")
        _check_bound(field_name, key, [val])
    elif kind == "numbers":
        vals = [val] if _is_number(val) else val
        if not isinstance(vals, list) or not vals or not all(_is_number(x) for x in vals):
            raise InputError(field_name, f"expected a number or a list of numbers, got {_describe(val)}")
        if not all(math.isfinite(x) for x in vals):
            raise InputError(field_name, "expected finite numbers")
        _check_bound(field_name, key, vals)
    elif kind == "gain":
        rows = val if isinstance(val, list) and val and all(isinstance(r, list) for r in val) else None
        flat = [x for r in rows for x in r] if rows is not None else ([val] if _is_number(val) else val)
        if not isinstance(flat, list) or not flat or not all(_is_number(x) for x in flat):
            raise InputError(field_name, f"expected a list of numbers (a diagonal) or a list of lists (a matrix), "
                                         f"got {_describe(val)}")
        if not all(math.isfinite(x) for x in flat):
            raise InputError(field_name, "expected finite numbers")
        _check_magnitude(field_name, flat)
    elif kind == "joint_values":
        if not isinstance(val, dict):
            raise InputError(field_name, f"expected an inline table {{ joint_name = value, ... }}, got {_describe(val)}")
        for name, x in val.items():
            if not _is_number(x) or not math.isfinite(x):
                raise InputError(f"{field_name}.{name}", f"expected a finite number, got {_describe(x)}")
    elif kind == "distribution":
        _check_distribution(field_name, key, val)
    elif kind in ("scale", "scales"):
        items = val if kind == "scales" and isinstance(val, list) else [val]
        if not items:
            raise InputError(field_name, "expected a number, an interval or a list of them, got []")
        for i, item in enumerate(items):
            _check_scale(f"{field_name}[{i}]" if kind == "scales" and isinstance(val, list) else field_name, key,
                         item, kind)
    else:  # pragma: no cover - a schema error, not an input error
        raise AssertionError(f"unknown kind {kind!r}")


def _check_scale(field_name: str, key: Key, val, kind: str) -> None:
    """A finite number inside the key's bounds, or ``{ interval = [lo, hi] }`` with lo ≤ hi inside them."""
    if _is_number(val):
        if not math.isfinite(val):
            raise InputError(field_name, "expected a finite number")
        _check_bound(field_name, key, [val])
        return
    expected = "a number or an inline table { interval = [lo, hi] }" + (" (or a list of them)" if kind == "scales" else "")
    if not isinstance(val, dict):
        raise InputError(field_name, f"expected {expected}, got {_describe(val)}")
    unknown = [k for k in val if k != "interval"]
    if unknown:
        raise InputError(f"{field_name}.{unknown[0]}", "unknown key" + _suggestion(unknown[0], ["interval"]))
    if "interval" not in val:
        raise InputError(field_name, f"expected {expected}, got an empty table")
    ab = val["interval"]
    fname = f"{field_name}.interval"
    if not (isinstance(ab, list) and len(ab) == 2 and all(_is_number(x) and math.isfinite(x) for x in ab)):
        raise InputError(fname, f"expected two finite numbers [lo, hi], got {_describe(ab)}")
    if not ab[0] <= ab[1]:
        raise InputError(fname, f"expected lo <= hi, got [{ab[0]:g}, {ab[1]:g}]")
    _check_bound(fname, key, ab)


#: the distributions of a ``distribution`` key and what their two parameters are
DISTRIBUTIONS = {"uniform": "[low, high]", "normal": "[mean, standard deviation]",
                 "lognormal": "[mu, sigma] of the logarithm"}


def _check_distribution(field_name: str, key: Key, val) -> None:
    """A fixed number, or ``{uniform|normal|lognormal = [a, b], per_joint = bool}`` inside the key's bounds."""
    if _is_number(val):
        if not math.isfinite(val):
            raise InputError(field_name, "expected a finite number")
        _check_bound(field_name, key, [val])
        return
    expected = "a number or an inline table { uniform = [low, high] }, { normal = [mean, sd] } or { lognormal = [mu, sigma] }"
    if not isinstance(val, dict):
        raise InputError(field_name, f"expected {expected}, got {_describe(val)}")
    kinds = [k for k in val if k != "per_joint"]
    unknown = [k for k in kinds if k not in DISTRIBUTIONS]
    if unknown:
        raise InputError(f"{field_name}.{unknown[0]}", "unknown distribution" + _suggestion(unknown[0], DISTRIBUTIONS))
    if len(kinds) != 1:
        raise InputError(field_name, f"expected exactly one of {', '.join(DISTRIBUTIONS)}, got {len(kinds)}")
    if "per_joint" in val:
        if not isinstance(val["per_joint"], bool):
            raise InputError(f"{field_name}.per_joint", f"expected true or false, got {_describe(val['per_joint'])}")
        if "n" not in key.shape:
            raise InputError(f"{field_name}.per_joint", "this quantity is one number per run (no per-joint draws)")
    kind = kinds[0]
    ab = val[kind]
    fname = f"{field_name}.{kind}"
    if not (isinstance(ab, list) and len(ab) == 2 and all(_is_number(x) and math.isfinite(x) for x in ab)):
        raise InputError(fname, f"expected two finite numbers {DISTRIBUTIONS[kind]}, got {_describe(ab)}")
    a, b = float(ab[0]), float(ab[1])
    if kind == "uniform" and not a <= b:
        raise InputError(fname, f"expected low <= high, got [{a:g}, {b:g}]")
    if kind != "uniform" and b < 0:
        raise InputError(fname, f"expected a spread >= 0, got {b:g}")
    if key.minimum is None or kind == "lognormal":
        return
    low = a if kind == "uniform" else a - 5.0 * b          # a normal draw may reach mean − 5 sd
    if low < key.minimum or (key.exclusive and low <= key.minimum):
        what = f"> {key.minimum:g}" if key.exclusive else f">= {key.minimum:g}"
        raise InputError(fname, f"the draws must be {what}: " + (f"low = {a:g}" if kind == "uniform" else
                                                               f"mean - 5 sd = {low:g}; use lognormal"))


def _suggestion(name: str, options, elsewhere: str | None = None) -> str:
    options = list(options)
    lower = {o.lower(): o for o in options}
    match = lower.get(name.lower())
    if match is None:
        close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
        match = close[0] if close else None
    if match is None:  # a known key with something appended or cut off (Ks_typo, damp)
        stems = [o for o in options if len(o) >= 2 and (name.lower().startswith(o.lower())
                                                         or o.lower().startswith(name.lower()))]
        match = max(stems, key=len) if stems else None
    if match is not None:
        return f" (did you mean {match}?)"
    if elsewhere is not None:
        return f" (did you mean {elsewhere}?)"
    return f" (expected one of {', '.join(options)})" if options else ""


def _home_of(key: str, exclude: str) -> str | None:
    """The tables that have ``key``, for a key put in the wrong table."""
    homes = [f"{tname}.{key}" for tname, table in SCHEMA.items()
             if tname != exclude and (key in table.keys or any(key in v for v in table.variants.values()))]
    return " or ".join(homes) if homes else None


def _validate_table(table: Table, sec, context: dict) -> None:
    name = table.name
    if not isinstance(sec, dict):
        raise InputError(name, f"expected a table [{name}], got {_describe(sec)}")
    keys = dict(table.keys)
    if table.variants:
        kind = sec.get("type")
        if kind is None:
            raise InputError(f"{name}.type", f"missing (expected one of {', '.join(table.variants)})")
        _check_value(f"{name}.type", table.keys["type"], kind, context.get("choices"))
        keys.update(table.variants[kind])
    subtables = {k: t for (parent, k), t in _SUBTABLES.items() if parent == name}
    model = context.get("model")
    for key, val in sec.items():
        fname = f"{name}.{key}"
        if key in subtables:
            _validate_table(subtables[key], val, context)
            continue
        if key not in keys:
            if table.variants:
                other = [t for t, v in table.variants.items() if key in v]
                if other:
                    raise InputError(fname, f"not a key of type {sec['type']!r} (it belongs to type {other[0]!r})")
            raise InputError(fname, "unknown key" + _suggestion(key, list(keys) + list(subtables),
                                                                _home_of(key, name)))
        spec = keys[key]
        if spec.models and model is not None and model not in spec.models:
            own = [k for k, s in keys.items() if k != "model" and (not s.models or model in s.models)]
            raise InputError(fname, f"not used by model {context['model_name']!r} (its keys: {', '.join(own)})")
        _check_value(fname, spec, val, context.get("choices"))
    for key, spec in keys.items():
        if spec.required and key not in sec and not (spec.models and model not in spec.models):
            raise InputError(f"{name}.{key}", "missing" + (f" ({spec.doc})" if spec.doc else ""))
    for rule in table.rules:
        rule(sec)


def plugin_modules(data: dict) -> list[str]:
    """The ``[plugins] modules`` of a parsed config, checked (they are imported before the rest is validated)."""
    if "plugins" not in data:
        return []
    _validate_table(SCHEMA["plugins"], data["plugins"], {"model": None, "model_name": None})
    return list(data["plugins"]["modules"])


def validate(data: dict, registries: dict | None = None) -> None:
    """Check a parsed config against :data:`SCHEMA`; raise :class:`InputError` on the first problem.

    Checked: unknown tables and keys (with a did-you-mean), types, finiteness,
    choices and bounds, required keys, keys of another robot model or
    trajectory/force type, and conflicting keys. Lengths that depend on the
    robot are checked when it is built. ``registries`` gives the names of each registry a key's choices come
    from (``laws``, ``robot_models``; default: the built-in ones and flexcert.sim.CONTROLLERS as it is now).
    """
    choices = {"laws": tuple(_LAWS), "robot_models": MODELS, **(registries or {})}
    choices["laws_or_both"] = choices["laws"] + ("both",)
    for name, sec in data.items():
        if name not in _TOP:
            kind = "table" if isinstance(sec, dict) else "key"
            raise InputError(name, f"unknown {kind}" + _suggestion(name, _TOP, _home_of(name, "")))
    for name in _TOP:
        if SCHEMA[name].required and name not in data:
            raise InputError(name, f"missing table [{name}]")
    robot_table = data.get("robot")
    model = robot_table.get("model") if isinstance(robot_table, dict) else None
    kind = model if model in MODELS else "registered" if model in choices["robot_models"] else None
    context = {"model": kind, "model_name": model, "choices": choices}
    for name in _TOP:
        if name in data:
            _validate_table(SCHEMA[name], data[name], context)
    tor, ctl = data.get("torque", {}), data.get("controller", {})
    if "rate_hz" in tor and "rate_hz" in ctl and tor["rate_hz"] != ctl["rate_hz"]:
        raise InputError("controller.rate_hz", f"conflicts with torque.rate_hz: two controller rates "
                                               f"({ctl['rate_hz']:g} and {tor['rate_hz']:g} Hz)")


# -- the reference page ---------------------------------------------------------------------------------------

def _default_text(key: Key) -> str:
    if key.required:
        return "required"
    if key.default is None:
        return "—"
    if isinstance(key.default, bool):
        return "true" if key.default else "false"
    return f"`{key.default!r}`" if not isinstance(key.default, str) else f'`"{key.default}"`'


def _type_text(key: Key) -> str:
    base = {"string": "string", "number": "number", "integer": "integer", "bool": "bool",
            "numbers": "number or list", "gain": "list or matrix",
            "distribution": "number or {uniform\\|normal\\|lognormal = [a, b]}",
            "scale": "number or {interval = [lo, hi]}", "scales": "number, {interval = [lo, hi]} or a list of them",
            "joint_values": "{name = number, ...}", "strings": "list of strings",
            "parameters": "{name = number or list, ...}"}[key.kind]
    if key.choices:
        base += ": " + " \\| ".join(f"`{c}`" for c in key.choices)
    if key.minimum is not None:
        base += f", {'>' if key.exclusive else '≥'} {key.minimum:g}"
    if key.maximum is not None:
        base += f", ≤ {key.maximum:g}"
    return base


def _key_rows(keys: dict) -> list[str]:
    rows = ["| key | type | shape | unit | default | description |", "|---|---|---|---|---|---|"]
    for name, key in keys.items():
        doc = key.doc + (f" (models: {', '.join(key.models)})" if key.models else "")
        rows.append(f"| `{name}` | {_type_text(key)} | {key.shape or '—'} | {key.unit or '—'} | "
                    f"{_default_text(key)} | {doc} |")
    return rows


_RULES_TEXT = {
    "impedance": "Explicit gains are `stiffness` and `damping`; a spec is `damping_ratio` with `bandwidth_hz` or with "
                 "`stiffness`. `bandwidth_hz` with `stiffness`, `bandwidth_hz` with `damping`, and `damping_ratio` with "
                 "`damping` (unless `configuration_dependent_damping = true`) are conflicts.",
    "torque": "Explicit gains are `Ks` and `Kt`; a spec is `bandwidth_hz` and `damping_ratio` (optionally `rate_hz`). "
              "Mixing them is a conflict; `rate_hz` with explicit gains is refused (use `controller.rate_hz`). "
              "`torque.rate_hz` and `controller.rate_hz` with different values are a conflict.",
    "simulation": "Exactly one of `target` and `[simulation.trajectory]`.",
    "campaign": "A distribution is a number (fixed) or an inline table with one of `uniform = [low, high]`, "
                "`normal = [mean, sd]`, `lognormal = [mu, sigma]` (of the logarithm), and `per_joint = true` for "
                "independent draws per joint (keys of shape `n`). For a positive quantity a normal distribution must "
                "keep mean − 5 sd above the bound (use lognormal otherwise). Every other table of the config is the "
                "base of each run. See docs/campaigns.md.",
}


def reference_markdown() -> str:
    """The reference page of every table and key (``docs/configuration.md``), generated from :data:`SCHEMA`."""
    out = ["# Configuration reference", "",
           "Generated from `reports/schema.py` (`python -m flexcert.reports.schema > docs/configuration.md`); a test "
           "checks that this page matches the schema.", "",
           "A config file is TOML in SI units and radians. Every table and key is listed here; an unknown table or "
           "key, a key of another robot model, or two keys that conflict is an input error (exit code 2) naming the "
           "field, so a typo can never skip a check. `n` is the number of joints, `m` the number of task "
           "coordinates; a gain given as a list is a diagonal, a list of lists is a matrix. "
           f"Every number has a magnitude of at most {MAGNITUDE_RANGE[1]:g}, and a quantity that must be positive "
           f"(type `> 0`: a mass, an inertia, a stiffness) at least {MAGNITUDE_RANGE[0]:g}; outside that range a "
           "value is refused as a typo or a unit slip. "
           "`flexcert init --model MODEL` writes a commented starter config.", ""]
    for name, table in SCHEMA.items():
        out += [f"## `[{name}]`" + (" (required)" if table.required else ""), "", table.doc, ""]
        out += _key_rows(table.keys)
        for variant, keys in table.variants.items():
            out += ["", f"With `type = \"{variant}\"`:", ""] + _key_rows(keys)
        if name in _RULES_TEXT:
            out += ["", _RULES_TEXT[name]]
        out.append("")
    return "\n".join(out)


# -- starter configs ------------------------------------------------------------------------------------------

#: (table, [(key, value)], [(key, value) shown commented out as an alternative])
_STARTERS = {
    "single-joint": [
        ("robot", [("model", "single-joint"), ("link_inertia", 2.5), ("gravity_moment", 49.05)], []),
        ("joints", [("stiffness", [12000.0]), ("motor_inertia", [0.5])], []),
        ("task", [("space", "joint")], []),
        ("impedance", [("bandwidth_hz", [3.5]), ("damping_ratio", [0.7]), ("nominal_q", [0.1745])],
         [("stiffness", [1209.0]), ("damping", [76.97])]),
        ("torque", [("bandwidth_hz", [18.0]), ("damping_ratio", [0.2])], [("Ks", [45.24]), ("Kt", [-11209.0])]),
        ("region", [("q_min", [-3.1416]), ("q_max", [3.1416]), ("samples", 1000)], []),
        ("simulation", [("controller", "both"), ("duration", 0.6), ("q0", [0.15708]), ("target", [0.17453])], []),
    ],
    "planar-2r": [
        ("robot", [("model", "planar-2r"), ("lengths", [0.5, 0.4]), ("masses", [3.0, 2.0])], [("gravity", 9.81)]),
        ("joints", [("stiffness", [8000.0, 5000.0]), ("motor_inertia", [0.4, 0.3])], []),
        ("task", [("space", "cartesian")], []),
        ("impedance", [("bandwidth_hz", [3.0, 3.0]), ("damping_ratio", [0.7, 0.7]), ("nominal_q", [0.2, 1.4])],
         [("stiffness", [900.0, 900.0]), ("damping", [60.0, 60.0])]),
        ("torque", [("bandwidth_hz", [18.0, 18.0]), ("damping_ratio", [0.2, 0.2])], []),
        ("region", [("q_min", [-0.6, 0.6]), ("q_max", [0.9, 2.2]), ("samples", 2000)], []),
        ("simulation", [("controller", "both"), ("duration", 1.0), ("q0", [0.2, 1.4]), ("target", [0.5, 0.45])], []),
    ],
    "urdf": [
        ("robot", [("model", "urdf"), ("urdf", "builtin:ur5"), ("tip", "tool0")], []),
        ("joints", [("stiffness", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0]),
                    ("motor_inertia", [0.6, 0.6, 0.4, 0.12, 0.12, 0.12])], []),
        ("task", [("space", "cartesian")], []),
        ("impedance", [("stiffness", [1000.0, 1000.0, 1000.0, 3.0, 3.0, 3.0]), ("damping_ratio", [0.7] * 6),
                       ("nominal_q", [0.0, -1.2, 1.4, -1.6, 1.5, -1.57])], []),
        ("torque", [("bandwidth_hz", [20.0] * 6), ("damping_ratio", [0.3] * 6)], []),
        ("region", [("q_min", [-0.1, -1.3, 1.3, -1.7, 1.4, -1.67]), ("q_max", [0.1, -1.1, 1.5, -1.5, 1.6, -1.47]),
                    ("samples", 2000)], []),
        ("verify", [("region_backoff", 3.0)], []),
        ("simulation", [("controller", "decoupling"), ("duration", 0.5), ("q0", [0.0, -1.2, 1.4, -1.6, 1.5, -1.57]),
                        ("target", [0.655659, 0.114972, 0.472160, 0.000806, 0.170853, -0.070659])], []),
    ],
}
STARTER_MODELS = tuple(_STARTERS)


def toml_value(val) -> str:
    """One TOML value on one line: numbers, strings, booleans and (nested) lists."""
    import json

    if isinstance(val, bool):
        return "true" if val else "false"
    if isinstance(val, (int, float)):
        return repr(val)
    if isinstance(val, str):
        return json.dumps(val, ensure_ascii=False)
    if isinstance(val, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in val) + "]"
    raise TypeError(f"not a TOML value: {type(val).__name__}")


def toml_dumps(data: dict, _prefix: str = "") -> str:
    """A config as compact TOML: one line per key, arrays inline, tables in order (sub-tables after their keys)."""
    lines, subs = [], []
    for key, val in data.items():
        if isinstance(val, dict):
            subs.append((key, val))
        else:
            lines.append(f"{key} = {toml_value(val)}")
    out = ("\n".join(lines) + "\n") if lines else ""
    for key, val in subs:
        name = f"{_prefix}{key}"
        body = toml_dumps(val, name + ".")
        out += f"\n[{name}]\n" + body if not body.startswith("\n[") else body
    return out


def _comment(key: Key) -> str:
    unit = f" [{key.unit}]" if key.unit else ""
    return f"# {key.doc}{unit}"


def starter_config(model: str = "single-joint") -> str:
    """A commented starter config for ``model`` (the comments come from :data:`SCHEMA`)."""
    if model not in _STARTERS:
        raise InputError("model", f"expected one of {', '.join(_STARTERS)}, got {model!r}")
    from flexcert import __version__

    lines = [f"# flexcert starter config ({model}), written by `flexcert init --model {model}` (flexcert {__version__}).",
             "# Every key is described in docs/configuration.md; an unknown or misspelt key is an error.",
             "#   flexcert certify THIS.toml --html report.html    # the certificate",
             "#   flexcert tune THIS.toml -o gains.toml             # the tuned gains, explicit",
             "#   flexcert simulate THIS.toml --plot sim.png        # both torque controllers"]
    for tname, items, alternatives in _STARTERS[model]:
        table = SCHEMA[tname]
        lines += ["", f"[{tname}]  # {table.doc}"]
        width = max(len(f"{k} = {toml_value(v)}") for k, v in items + alternatives)
        for key, val in items:
            text = f"{key} = {toml_value(val)}"
            lines.append(f"{text:<{width}}  {_comment(table.keys[key])}")
        if alternatives:
            lines.append("# or, instead of the spec above:")
            for key, val in alternatives:
                text = f"{key} = {toml_value(val)}"
                lines.append(f"# {text:<{width - 2}}  {_comment(table.keys[key])}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(reference_markdown(), end="")
