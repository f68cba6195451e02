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


def _certify_cli(tmp_path, plugin_text, name="cli_plugin.py"):
    (tmp_path / name).write_text(plugin_text)
    path = _config(tmp_path, [name], 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05\n#')
    return subprocess.run([sys.executable, "-m", "flexcert", "certify", str(path), "--json", str(tmp_path / "c.json"),
                           "--quiet"], capture_output=True, text=True, cwd=tmp_path)


@pytest.mark.parametrize("plugin, reason", [
    ("import sys\nsys.exit(0)\n", "cli_plugin.py: SystemExit: 0"),
    ('raise ValueError("first\\nsecond")\n', "cli_plugin.py: ValueError: first"),
    ("from flexcert import sim\nsim.CONTROLLERS['decoupling'] = sim.SingularPerturbation\n",
     "cli_plugin.py: redefines the law 'decoupling', which is already registered"),
    ("import numpy as np\nfrom flexcert import sim\n"
     "class Hot(sim.Decoupling):\n    name = 'decoupling'\n"
     "    def __init__(self, model, gains, timing=None):\n"
     "        super().__init__(model, sim.GainSet(10 * np.diag(gains.Kd), np.diag(gains.Dd), np.diag(gains.Ks),"
     " np.diag(gains.Kt)), timing)\n"
     "sim.CONTROLLERS['decoupling'] = Hot\n", "cli_plugin.py: redefines the law 'decoupling'"),
    ("from flexcert.reports import config\nconfig.ROBOT_MODELS['single-joint'] = config.ROBOT_MODELS['planar-2r']\n",
     "cli_plugin.py: redefines the robot model 'single-joint'"),
], ids=["exits-0", "two-lines", "law-rebound", "law-rebound-to-its-subclass", "model-rebound"])
def test_a_plugin_that_exits_or_redefines_a_name_is_one_line_and_exit_2(tmp_path, plugin, reason):
    proc = _certify_cli(tmp_path, plugin)
    assert proc.returncode == 2 and not (tmp_path / "c.json").exists(), (proc.returncode, proc.stdout)
    assert proc.stderr.startswith(f"flexcert: error: plugins.modules: {reason}"), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_refused_plugin_leaves_the_registries_as_they_were(tmp_path):
    (tmp_path / "rebinds.py").write_text(
        "from flexcert import sim\nclass Mine(sim.Decoupling):\n    name = 'mine-e'\n"
        "sim.CONTROLLERS['mine-e'] = Mine\nsim.CONTROLLERS['singular-perturbation'] = Mine\n")
    before = dict(sim.CONTROLLERS)
    path = _config(tmp_path, ["rebinds.py"], 'model = "single-joint"\nlink_inertia = 2.5\ngravity_moment = 49.05\n#')
    with pytest.raises(sim.InputError, match="redefines the law 'singular-perturbation'"):
        cfgmod.load_config(path)
    assert sim.CONTROLLERS == before


def test_a_subclass_that_changes_more_than_its_name_is_not_the_decoupling_controller():
    class Renamed(sim.Decoupling):
        name = "renamed"
        equation = "(11)"

    class Hot(sim.Decoupling):
        name = "hot"

        def __init__(self, model, gains, timing=None):
            super().__init__(model, gains, timing)

    assert sim.has_cascade_certificate(Renamed) and not sim.has_cascade_certificate(Hot)
    assert not sim.has_cascade_certificate(sim.SingularPerturbation) and not sim.has_cascade_certificate("nothing")


def test_the_input_hash_binds_each_plugins_content(tmp_path):
    plugin = tmp_path / "twin_h.py"
    plugin.write_text(TWIN_JOINT.replace("{tag}", "h"))
    path = _config(tmp_path, ["twin_h.py"], 'model = "twin-joint-h"\nparameters = { inertia = 2.5, moment = 49.05 }')
    first = cfgmod.input_files(cfgmod.load_config(path))
    cfgmod._PLUGINS.clear()                                          # as a new process would
    sim_models = dict(cfgmod.ROBOT_MODELS)
    cfgmod.ROBOT_MODELS.pop("twin-joint-h")
    plugin.write_text(plugin.read_text() + "\n# another version\n")
    second = cfgmod.input_files(cfgmod.load_config(path))
    assert first["config"] == second["config"] and first["sha256"] != second["sha256"]
    assert first["plugins"][0]["sha256"] != second["plugins"][0]["sha256"]
    assert set(sim_models) == set(cfgmod.ROBOT_MODELS)


def test_a_campaign_with_a_changed_plugin_is_another_campaign(tmp_path):
    from flexcert.reports import campaign

    plugin = tmp_path / "camp_law.py"
    plugin.write_text(QUIET_LAW.replace("{tag}", "camp"))
    text = (EXAMPLES / "single_joint_campaign.toml").read_text()
    path = tmp_path / "c.toml"
    path.write_text('[plugins]\nmodules = ["camp_law.py"]\n' + text)
    first = campaign._campaign_sha(cfgmod.load_config(path))
    assert first == campaign._campaign_sha(cfgmod.load_config(path))
    cfgmod._PLUGINS.clear()                                          # as a new process would import it
    sim.CONTROLLERS.pop("quiet-camp")
    plugin.write_text(plugin.read_text().replace('    name = "quiet-camp"', '    name = "quiet-camp"\n'
                                                 "    law = staticmethod(sim.SingularPerturbation.law)"))
    assert campaign._campaign_sha(cfgmod.load_config(path)) != first      # a resumed store is refused
