"""The config schema: unknown and conflicting keys are input errors, the reference page and the starters follow it."""

import re
import tomllib
from pathlib import Path

import pytest

from flexcert.reports import config as cfgmod
from flexcert.reports import schema
from flexcert.reports.cli import main
from flexcert.sim import InputError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
SINGLE = (EXAMPLES / "single_joint.toml").read_text()


def _with(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


def refused(text: str, match: str):
    with pytest.raises(InputError, match=match):
        cfgmod.parse_config(text)


# the 60 Hz sampled-data check that a typo used to skip (a CERTIFIED exit 0 instead of exit 1)
RATE_60 = SINGLE + "\n[controller]\nrate_hz = 60.0\n"


def test_the_sampled_data_check_refuses_60_hz(tmp_path, capsys):
    cfg = tmp_path / "rate.toml"
    cfg.write_text(RATE_60)
    assert main(["certify", str(cfg), "--quiet"]) == 1
    assert "sampled_torque_loop_schur (zero-order hold at 60 Hz: spectral radius" in capsys.readouterr().err


@pytest.mark.parametrize("old, new, message", [
    ("[controller]\nrate_hz", "[controler]\nrate_hz", r"^controler: unknown table \(did you mean controller\?\)$"),
    ("rate_hz = 60.0", "rate_Hz = 60.0", r"^controller.rate_Hz: unknown key \(did you mean rate_hz\?\)$"),
    ("rate_hz = 60.0", "rate = 60.0", r"^controller.rate: unknown key \(did you mean rate_hz\?\)$"),
])
def test_a_typo_in_the_rate_is_an_error_not_a_skipped_check(tmp_path, capsys, old, new, message):
    text = _with(RATE_60, old, new)
    refused(text, message)
    cfg = tmp_path / "typo.toml"
    cfg.write_text(text)
    assert main(["certify", str(cfg), "--json", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexcert: error: ") and "Traceback" not in err
    assert not (tmp_path / "c.json").exists()


UNKNOWN = [
    (_with(SINGLE, "samples = 10000", "sampels = 10000"), r"^region.sampels: unknown key \(did you mean samples\?\)"),
    (_with(SINGLE, "[region]\nq_min", "[region]\nrate_hz = 1000.0\nq_min"),
     r"^region.rate_hz: unknown key \(did you mean torque.rate_hz or controller.rate_hz\?\)"),
    ("extra = 1\n" + SINGLE, r"^extra: unknown key"),
    (SINGLE + "\nextra = 1\n", r"^simulation.extra: unknown key \(expected one of controller, duration"),
    (SINGLE + "\n[plotting]\ndpi = 1\n", r"^plotting: unknown table"),
    (_with(SINGLE, "link_inertia = 2.5", "link_inertia = 2.5\nlengths = [1.0]"),
     r"^robot.lengths: not used by model 'single-joint' \(its keys: link_inertia, gravity_moment\)"),
    (_with(SINGLE, "[torque]", "[torque]\nKs_typo = 1.0"), r"^torque.Ks_typo: unknown key \(did you mean Ks\?\)"),
    (SINGLE.replace('target = [0.17453]', '') + '[simulation.trajectory]\ntype = "sinusoid"\ncenter = [0.1]\n'
     'amplitude = [0.1]\nfrequency_hz = [1.0]\ngoal = [0.2]\n',
     r"^simulation.trajectory.goal: not a key of type 'sinusoid' \(it belongs to type 'rest-to-rest'\)"),
    (SINGLE + '[simulation.force]\ntype = "wall"\nnormal = [1.0]\noffset = 0.2\nstifness = 1e4\n',
     r"^simulation.force.stifness: unknown key \(did you mean stiffness\?\)"),
    (SINGLE + '[simulation.force]\ntype = "spring"\n', r"^simulation.force.type: expected one of constant, random, wall"),
]


CONFLICTS = [
    (_with(SINGLE, "damping = [76.97]", "damping = [76.97]\nbandwidth_hz = [3.5]"),
     r"^impedance.bandwidth_hz: conflicts with impedance.damping: explicit gains and a spec for the same loop"),
    (_with(SINGLE, "damping = [76.97]", "damping = [76.97]\ndamping_ratio = [0.7]"),
     r"^impedance.damping_ratio: conflicts with impedance.damping"),
    (_with(SINGLE, "stiffness = [1209.0]\ndamping = [76.97]", "stiffness = [1209.0]\nbandwidth_hz = [3.5]\n"
                                                               "damping_ratio = [0.7]"),
     r"^impedance.stiffness: conflicts with impedance.bandwidth_hz"),
    (_with(SINGLE, "Kt = [-11209.0]", "Kt = [-11209.0]\nbandwidth_hz = [18.0]"),
     r"^torque.bandwidth_hz: conflicts with torque.Ks: explicit gains and a spec for the same loop"),
    (_with(SINGLE, "Kt = [-11209.0]", "Kt = [-11209.0]\nrate_hz = 1000.0"),
     r"^torque.rate_hz: applies to a spec .* controller.rate_hz"),
    (_with(SINGLE, "target = [0.17453]", "target = [0.17453]\n[simulation.trajectory]\ntype = \"rest-to-rest\"\n"
                                         "start = [0.1]\ngoal = [0.2]\nduration = 0.5"),
     r"^simulation.target: conflicts with simulation.trajectory"),
    (_with((EXAMPLES / "single_joint_spec.toml").read_text(), "damping_ratio = [0.2]",
           "damping_ratio = [0.2]\nrate_hz = 1000.0") + "\n[controller]\nrate_hz = 2000.0\n",
     r"^controller.rate_hz: conflicts with torque.rate_hz: two controller rates \(2000 and 1000 Hz\)"),
]


MISSING_OR_WRONG = [
    (_with(SINGLE, "Kt = [-11209.0]", ""), r"^torque.Kt: missing"),
    (_with(SINGLE, "damping = [76.97]", ""), r"^impedance.damping: missing \(expected damping, or damping_ratio"),
    (_with(SINGLE, "gravity_moment = 49.05", ""), r"^robot.gravity_moment: missing"),
    (SINGLE.replace("[joints]\nstiffness = [12000.0]\nmotor_inertia = [0.5]", ""), r"^joints: missing table"),
    (_with(SINGLE, "samples = 10000", "samples = 10.5"), r"^region.samples: expected an integer, got 10.5"),
    (_with(SINGLE, "samples = 10000", "samples = 0"), r"^region.samples: expected a number >= 1, got 0"),
    (_with(SINGLE, 'controller = "both"', 'controller = "pid"'), r"^simulation.controller: expected one of"),
    (_with(SINGLE, "link_inertia = 2.5", "link_inertia = true"), r"^robot.link_inertia: expected a finite number"),
    (_with(SINGLE, "link_inertia = 2.5", "link_inertia = nan"), r"^robot.link_inertia: expected a finite number"),
    (_with(SINGLE, "stiffness = [1209.0]", 'stiffness = ["a"]'), r"^impedance.stiffness: expected a list of numbers"),
    ("task = 1\n" + _with(SINGLE, '[task]\nspace = "joint"', ""), r"^task: expected a table \[task\], got 1"),
    (_with(SINGLE, "[task]", "[tusk]"), r"^tusk: unknown table \(did you mean task\?\)"),
    (SINGLE + "\n[plant]\nstiffness_scale = { interval = [1.2, 0.8] }\n",
     r"^plant.stiffness_scale.interval: expected lo <= hi, got \[1.2, 0.8\]"),
    (SINGLE + "\n[plant]\nstiffness_scale = { intervall = [0.8, 1.2] }\n",
     r"^plant.stiffness_scale.intervall: unknown key \(did you mean interval\?\)"),
    (SINGLE + "\n[plant]\nstiffness_scale = [1.0, { interval = [0.0, 1.2] }]\n",
     r"^plant.stiffness_scale\[1\].interval: expected numbers > 0, got 0.0"),
    (SINGLE + "\n[plant]\nlink_mass_scale = { interval = [0.9] }\n",
     r"^plant.link_mass_scale.interval: expected two finite numbers \[lo, hi\]"),
    (SINGLE + "\n[plant]\npayload_mass = [{ interval = [0.0, 1.0] }]\n",
     r"^plant.payload_mass: expected a number or an inline table \{ interval = \[lo, hi\] \}, got"),
    (SINGLE + '\n[verify]\ncontroller = "pid"\n', r"^verify.controller: expected one of"),
    (SINGLE + "\n[verify]\nimplemented_cells = 0\n", r"^verify.implemented_cells: expected a number >= 1, got 0"),
    # resource-sized counts: refused before any work (was exit 70, out of memory), the limit named
    (_with(SINGLE, "samples = 10000", "samples = 100000000000"),
     r"^region.samples: 100000000000 is above the largest supported 2e\+06$"),
    (SINGLE + "\n[verify]\nimplemented_cells = 20000000\n", r"^verify.implemented_cells: 20000000 is above the largest"),
    # magnitudes outside the physical range (1e-300 kg m² and 1e300 N m s/rad were certified)
    (_with(SINGLE, "link_inertia = 2.5", "link_inertia = 1e-300"),
     r"^robot.link_inertia: 1e-300 is outside the physical range of a config value \(magnitude 1e-12 … 1e\+12\)"),
    (_with(SINGLE, "damping = [76.97]", "damping = [1e300]"),
     r"^impedance.damping: 1e\+300 is outside the physical range of a config value \(magnitude at most 1e\+12\)"),
    (_with(SINGLE, "gravity_moment = 49.05", "gravity_moment = 1e308"), r"^robot.gravity_moment: 1e\+308 is outside"),
    (_with(SINGLE, "stiffness = [12000.0]", "stiffness = [1.2e13]"), r"^joints.stiffness: 1.2e\+13 is outside"),
]


CASES = [("unknown", *c) for c in UNKNOWN] + [("conflict", *c) for c in CONFLICTS] + \
    [("missing-or-wrong", *c) for c in MISSING_OR_WRONG]


@pytest.mark.parametrize("kind, text, message", CASES, ids=[f"{k}-{m.split(':')[0].strip('^')}" for k, _, m in CASES])
def test_unknown_conflicting_missing_and_mistyped_keys_are_refused(kind, text, message):
    refused(text, message)


@pytest.mark.filterwarnings("ignore::flexcert.tuning.TuningWarning")
def test_every_example_and_starter_is_valid():
    for path in sorted(EXAMPLES.glob("*.toml")):
        cfgmod.load_config(path)
    for model in schema.STARTER_MODELS:
        cfg = cfgmod.parse_config(schema.starter_config(model))
        robot = cfgmod.build_robot(cfg)
        cfgmod.build_gains(cfg, robot)
        cfgmod.build_scenario(cfg, robot)
        cfgmod.build_region(cfg, robot)


def test_the_reference_page_is_generated_from_the_schema():
    page = (ROOT / "docs" / "configuration.md").read_text()
    assert page == schema.reference_markdown(), "regenerate: python -m flexcert.reports.schema > docs/configuration.md"
    for name, table in schema.SCHEMA.items():
        assert f"## `[{name}]`" in page
        for key in list(table.keys) + [k for v in table.variants.values() for k in v]:
            assert f"| `{key}` |" in page


def test_every_key_has_a_doc_and_a_known_kind():
    for table in schema.SCHEMA.values():
        assert table.doc
        for keys in [table.keys, *table.variants.values()]:
            for name, key in keys.items():
                assert key.doc and key.kind in ("string", "number", "integer", "bool", "numbers", "gain", "distribution",
                                                  "scale", "scales", "joint_values", "strings", "parameters"), name
                if key.default is not None:
                    schema._check_value(name, key, key.default)   # a default passes its own check


@pytest.mark.parametrize("model", ["single-joint", "planar-2r", "urdf"])
def test_init_writes_a_commented_starter_that_flexcert_accepts(tmp_path, capsys, model):
    out = tmp_path / "robot.toml"
    assert main(["init", "--model", model, str(out)]) == 0
    text = out.read_text()
    assert text.startswith(f"# flexcert starter config ({model})")
    data = tomllib.loads(text)
    assert data["robot"]["model"] == ("urdf" if model == "urdf" else model)
    doc = schema.SCHEMA["joints"].keys["stiffness"].doc
    assert f"# {doc} [N m/rad]" in text                         # the comments are the schema's docs
    assert main(["init", "--model", model, str(out)]) == 2      # no silent overwrite
    assert "exists (use --force" in capsys.readouterr().err
    assert main(["init", "--model", model, "--force", "-q", str(out)]) == 0
    if model != "urdf":
        assert main(["simulate", str(out), "--quiet"]) == 0


def test_init_to_stdout(capsys):
    assert main(["init", "-"]) == 0
    assert capsys.readouterr().out == schema.starter_config("single-joint")


def test_compact_toml_round_trips():
    data = {"a": {"x": [1.0, -2.5e-07, 3], "s": 'say "hi"', "b": True, "m": [[1.0, 2.0], [3.0, 4.0]],
                  "sub": {"t": "rest-to-rest", "v": [0.1]}}, "c": {"only": {"k": 1}}}
    text = schema.toml_dumps(data)
    assert tomllib.loads(text) == data
    assert "[\n" not in text and "[a.sub]" in text and "[c.only]" in text


def test_the_verify_rate_moved_to_the_controller_table(tmp_path, capsys):
    from flexcert.reports.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE + "\n[verify]\nrate_hz = 1000.0\n")
    assert main(["certify", str(cfg), "--quiet"]) == 2
    assert "verify.rate_hz: unknown key (did you mean" in capsys.readouterr().err
    cfg.write_text(SINGLE + "\n[controller]\ndelay_samples = 1\n")
    assert main(["certify", str(cfg), "--quiet"]) == 2
    assert "controller.delay_samples: a delay needs a sampled controller" in capsys.readouterr().err
    cfg.write_text(SINGLE + "\n[plant]\nstiffness_scale = [1.2, 1.0]\n")
    assert main(["certify", str(cfg), "--quiet"]) == 2
    assert "plant.stiffness_scale: expected 1 or 1 numbers or intervals, got 2" in capsys.readouterr().err


def test_controller_and_plant_tables_reach_certify_and_simulate(tmp_path, capsys):
    import json

    from flexcert.reports.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE + "\n[controller]\nrate_hz = 1000.0\ndelay_samples = 1\n\n[plant]\nstiffness_scale = 1.2\n")
    out = tmp_path / "c.json"
    assert main(["certify", str(cfg), "--quiet", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    imp = d["margins"]["implemented_loop"]
    assert imp["time"] == "1000 Hz, delay 1" and imp["parameters"]["stiffness_scale"] == 1.2
    assert "not UGAS" in d["scope"]["time"]
    sim_json = tmp_path / "s.json"
    assert main(["simulate", str(cfg), "--quiet", "--json", str(sim_json), "--controller", "decoupling"]) == 0
    res = json.loads(sim_json.read_text())["results"][0]
    assert res["cascade_expected_to_vanish"] is False and res["success"] is True


def test_plant_actuation_keys_reach_the_simulation(tmp_path):
    import json

    from flexcert.reports.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE + "\n[plant]\nmotor_torque_limit = 60.0\nmotor_viscous_friction = 0.2\n")
    out = tmp_path / "s.json"
    assert main(["simulate", str(cfg), "--quiet", "--json", str(out), "--controller", "decoupling"]) == 0
    res = json.loads(out.read_text())["results"][0]
    assert res["cascade_expected_to_vanish"] is False and res["cascade_residual"] > 1e-4   # (13) no longer exact
    cfg.write_text(SINGLE + "\n[plant]\nmotor_torque_limit = [60.0, 50.0]\n")
    assert main(["simulate", str(cfg), "--quiet"]) == 2          # one joint, two limits


def test_torque_sensor_keys_need_a_sampled_controller(tmp_path, capsys):
    from flexcert.reports.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(SINGLE + "\n[plant]\ntorque_noise = 0.2\n")
    assert main(["simulate", str(cfg), "--quiet", "--controller", "decoupling"]) == 2
    assert "plant.sensor: torque-sensor noise and quantization need a sampled controller" in capsys.readouterr().err
    cfg.write_text(SINGLE + "\n[controller]\nrate_hz = 1000.0\n\n[plant]\ntorque_noise = 0.2\ntorque_resolution = 0.05\n")
    assert main(["simulate", str(cfg), "--quiet", "--controller", "decoupling"]) == 0


@pytest.mark.parametrize("value, message", [
    ('"finger"', "robot.locked_joints: expected an inline table { joint_name = value, ... }, got 'finger'"),
    ("{ finger = nan }", "robot.locked_joints.finger: expected a finite number"),
    ('{ finger = "open" }', "robot.locked_joints.finger: expected a finite number"),
])
def test_locked_joints_are_names_with_finite_values(value, message):
    text = f'[robot]\nmodel = "urdf"\nurdf = "builtin:ur5"\nlocked_joints = {value}\n[joints]\nstiffness = [1.0]\n' \
           'motor_inertia = [1.0]\n[impedance]\nstiffness = [1.0]\ndamping = [1.0]\n[torque]\nKs = [1.0]\nKt = [1.0]\n'
    with pytest.raises(InputError, match=re.escape(message)):
        cfgmod.parse_config(text)


@pytest.mark.heavy
def test_the_urdf_starter_tunes_and_certifies_as_written(tmp_path, capsys):
    """`flexcert init --model urdf` + `tune` + `certify`, no edits (DESIGN §16): the nominal pose is not singular
    and lies, with the box, inside the URDF's limits; the box is certified."""
    import json

    import numpy as np

    from flexcert import sim

    out = tmp_path / "robot.toml"
    assert main(["init", "--model", "urdf", str(out)]) == 0
    cfg = cfgmod.load_config(out)
    robot = cfgmod.build_robot(cfg)
    q_nom = np.asarray(cfg.section("impedance")["nominal_q"], float)
    s = np.linalg.svd(robot.task_jacobian(q_nom), compute_uv=False)
    assert s[-1] > 0.05 * s[0]
    assert robot.joint_limits.box_violation(q_nom, q_nom) is None
    assert main(["tune", str(out), "-o", str(tmp_path / "gains.toml"), "--json", str(tmp_path / "t.json")]) == 0
    assert json.loads((tmp_path / "t.json").read_text())["sp_limit_hz"] > 0
    assert main(["certify", str(tmp_path / "gains.toml"), "--quiet"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("CERTIFIED (coverage: box")
    assert isinstance(robot, sim.UrdfRobot)


@pytest.mark.parametrize("old, at_bound, beyond, message", [
    ("samples = 10000", "samples = 2000000", "samples = 2000001", r"^region.samples: 2000001 is above the largest"),
    ("damping = [76.97]", "damping = [1e12]", "damping = [1.000001e12]", r"^impedance.damping: 1e\+12 is outside"),
    ("damping = [76.97]", "damping = [-1e12]", "damping = [-1.000001e12]", r"^impedance.damping: -1e\+12 is outside"),
    ("link_inertia = 2.5", "link_inertia = 1e-12", "link_inertia = 0.999999e-12",
     r"^robot.link_inertia: 9.99999e-13 is outside the physical range .*\(magnitude 1e-12 … 1e\+12\)"),
])
def test_the_limits_hold_at_their_bound_and_refuse_just_beyond(old, at_bound, beyond, message):
    """The documented limits are inclusive: the bound itself is accepted, the next value refused."""
    cfgmod.parse_config(_with(SINGLE, old, at_bound))
    refused(_with(SINGLE, old, beyond), message)


def test_the_controller_choices_are_the_registrys():
    """The schema's and the CLI's controller choices are the registered torque laws (the CLI's are written out so
    that `flexcert --help` imports nothing: this test keeps them equal)."""
    from flexcert import sim
    from flexcert.reports import cli

    assert schema.LAWS == tuple(sim.CONTROLLERS) and schema.CONTROLLERS == schema.LAWS + ("both",)
    sub = next(a for a in cli._parser()._actions if a.dest == "command").choices["simulate"]
    assert tuple(next(a for a in sub._actions if a.dest == "controller").choices) == schema.CONTROLLERS
