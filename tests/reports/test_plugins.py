"""A config's ``[plugins]``: files that register a torque law or a robot model, which the config then names.

Each test writes its plugin under a name of its own (a plugin is imported once per process, by its path)."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcert import sim
from flexcert.reports import config as cfgmod

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SINGLE = (EXAMPLES / "single_joint.toml").read_text()

TWIN_JOINT = '''
from flexcert import sim
from flexcert.reports import config


def twin(cfg, task):
    p = cfg.section("robot")["parameters"]
    return 1, None, lambda K, B: sim.SingleJoint(p["inertia"], p["moment"], K, B, task)


config.ROBOT_MODELS["twin-joint-{tag}"] = twin
'''

QUIET_LAW = '''
from flexcert import sim


class Quiet(sim.Decoupling):
    name = "quiet-{tag}"


sim.CONTROLLERS[Quiet.name] = Quiet
'''


@pytest.fixture(autouse=True)
def registries():
    """What a plugin registers stays in its test: the registries and the imported plugins as they were."""
    laws, models, imported = dict(sim.CONTROLLERS), dict(cfgmod.ROBOT_MODELS), dict(cfgmod._PLUGINS)
    yield
    for registry, before in ((sim.CONTROLLERS, laws), (cfgmod.ROBOT_MODELS, models), (cfgmod._PLUGINS, imported)):
        registry.clear()
        registry.update(before)


def _config(tmp_path, plugins, robot):
    text = SINGLE.replace('model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05', robot)
    assert text != SINGLE
    path = tmp_path / "robot.toml"
    path.write_text(f"[plugins]\nmodules = {plugins!r}\n".replace("'", '"') + text)
    return path


def test_a_registered_model_and_law_are_named_by_the_config(tmp_path):
    (tmp_path / "twin.py").write_text(TWIN_JOINT.replace("{tag}", "a"))
    (tmp_path / "quiet.py").write_text(QUIET_LAW.replace("{tag}", "a"))
    path = _config(tmp_path, ["twin.py", "quiet.py"], 'model = "twin-joint-a"\n'
                                                      'parameters = { inertia = 2.5, moment = 49.05 }')
    path.write_text(path.read_text() + '\n[verify]\ncontroller = "quiet-a"\n')
    cfg = cfgmod.load_config(path)
    robot = cfgmod.build_robot(cfg)
    reference = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    np.testing.assert_array_equal(robot.mass_matrix([0.3]), reference.mass_matrix([0.3]))
    assert cfgmod.certify_options(cfg)["controller"] == "quiet-a"
    files = cfgmod.input_files(cfg)
    assert [p["path"] for p in files["plugins"]] == ["twin.py", "quiet.py"]
    assert cfg.plugins == {p["path"]: p["sha256"] for p in files["plugins"]}


def test_a_config_without_plugins_keeps_its_input_hash():
    cfg = cfgmod.load_config(EXAMPLES / "single_joint.toml")
    import hashlib

    assert cfgmod.input_files(cfg)["sha256"] == hashlib.sha256(cfg.sha256.encode()).hexdigest()
    assert "plugins" not in cfgmod.input_files(cfg)


@pytest.mark.parametrize("write, modules, reason", [
    (None, ["missing.py"], "missing.py: expected a Python file (.py) relative to the config, not found"),
    ("x = 1\n", ["plugin.txt"], "plugin.txt: expected a Python file (.py) relative to the config, got something"),
    ("raise RuntimeError('no robot here')\n", ["broken.py"], "broken.py: RuntimeError: no robot here"),
    ("import not_a_module_anywhere\n", ["missing_import.py"],
     "missing_import.py: ModuleNotFoundError: No module named 'not_a_module_anywhere'"),
], ids=["missing", "not-python", "raises", "bad-import"])
def test_a_plugin_that_cannot_be_imported_is_named(tmp_path, write, modules, reason):
    if write is not None:
        (tmp_path / modules[0]).write_text(write)
    path = _config(tmp_path, modules, 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05\n#')
    with pytest.raises(sim.InputError, match=f"^plugins.modules: {re.escape(reason)}"):
        cfgmod.load_config(path)


def test_the_command_names_a_broken_plugin_in_one_line(tmp_path):
    (tmp_path / "broken_cli.py").write_text("raise ValueError('bad plugin')\n")
    path = _config(tmp_path, ["broken_cli.py"], 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05\n#')
    proc = subprocess.run([sys.executable, "-m", "flexcert", "certify", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == ["flexcert: error: plugins.modules: broken_cli.py: ValueError: bad "
                                                "plugin"]


@pytest.mark.parametrize("robot, field, reason", [
    ('model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05\nparameters = { a = 1.0 }',
     "robot.parameters", "not used by model 'single-joint'"),
    ('model = "twin-joint-b"\nparameters = { inertia = 2.5, moment = 49.05 }\nlink_inertia = 2.5',
     "robot.link_inertia", "not used by model 'twin-joint-b'"),
    ('model = "twin-joint-b"\nparameters = { inertia = "heavy" }', "robot.parameters.inertia",
     "expected a finite number or a list of them"),
    ('model = "triple-joint"', "robot.model", "expected one of single-joint, planar-2r, planar-3r, urdf, "
                                              "twin-joint-"),
], ids=["parameters-of-a-built-in", "built-in-key-of-a-registered", "parameter-not-a-number", "unknown-model"])
def test_the_keys_of_a_registered_model_are_checked(tmp_path, robot, field, reason):
    (tmp_path / "twin_b.py").write_text(TWIN_JOINT.replace("{tag}", "b"))
    path = _config(tmp_path, ["twin_b.py"], robot)
    with pytest.raises(sim.InputError) as info:
        cfgmod.load_config(path)
    assert info.value.field == field and info.value.reason.startswith(reason), info.value


def test_a_model_that_builds_something_else_is_refused(tmp_path):
    (tmp_path / "wrong.py").write_text("from flexcert.reports import config\n"
                                       "config.ROBOT_MODELS['wrong-c'] = lambda cfg, task: (1, None, lambda K, B: 42)\n")
    path = _config(tmp_path, ["wrong.py"], 'model = "wrong-c"')
    cfg = cfgmod.load_config(path)
    with pytest.raises(sim.InputError, match="^robot.model: the model 'wrong-c' built a int, expected a "
                                             "flexcert.sim.RobotModel$"):
        cfgmod.build_robot(cfg)


def test_a_plugin_changed_within_a_process_is_refused(tmp_path):
    plugin = tmp_path / "twin_d.py"
    plugin.write_text(TWIN_JOINT.replace("{tag}", "d"))
    path = _config(tmp_path, ["twin_d.py"], 'model = "twin-joint-d"\nparameters = { inertia = 2.5, moment = 49.05 }')
    cfgmod.load_config(path)
    cfgmod.load_config(path)                                         # the same file again: imported once
    plugin.write_text(plugin.read_text() + "\n# edited\n")
    with pytest.raises(sim.InputError, match="^plugins.modules: twin_d.py: changed since it was imported"):
        cfgmod.load_config(path)
