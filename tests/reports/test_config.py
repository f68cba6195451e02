"""The config layer builds through the public API and maps its parameter names to TOML fields."""

from pathlib import Path

import numpy as np
import pytest

from flexcert import sim, tuning, verify
from flexcert.reports import config as cfgmod

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SINGLE = (EXAMPLES / "single_joint.toml").read_text()
SPEC = (EXAMPLES / "single_joint_spec.toml").read_text()
PLANAR = (EXAMPLES / "planar_2r.toml").read_text()

pytestmark = pytest.mark.filterwarnings("ignore::flexcert.tuning.TuningWarning")


def build(text):
    cfg = cfgmod.parse_config(text)
    robot = cfgmod.build_robot(cfg)
    return cfg, robot, cfgmod.build_gains(cfg, robot)


@pytest.mark.parametrize("api_call, api_field", [
    (lambda: verify.Box([0.0, 1.0], [1.0, 0.5]), "q_max"),
    (lambda: sim.PlanarChain([0.5, 0.4], [1.0], [1e4, 1e4], [0.5, 0.5]), "masses"),
    (lambda: tuning.torque_loop_gains(sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), 18.0, 0.2, rate_hz=60.0),
     "bandwidth_hz"),
    (lambda: tuning.tune(sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), torque_bandwidth_hz=18.0, torque_damping_ratio=0.2,
                         impedance_bandwidth_hz=3.5, impedance_damping_ratio=0.7, rate_hz=60.0), "torque_bandwidth_hz"),
    (lambda: sim.PassiveWall([0.0], 0.1, 1e4), "normal"),
], ids=["region", "planar", "torque_loop_gains", "tune", "wall"])
def test_api_errors_name_the_python_parameter(api_call, api_field):
    with pytest.raises(sim.InputError) as info:
        api_call()
    assert info.value.field == api_field


@pytest.mark.parametrize("text, field", [
    (PLANAR.replace("q_max = [0.9, 2.2]", "q_max = [0.9, 0.5]"), "region.q_max"),
    (PLANAR.replace("masses = [3.0, 2.0]", "masses = [3.0]"), "robot.masses"),
    (SPEC.replace("damping_ratio = [0.2]", "damping_ratio = [0.2]\nrate_hz = 60.0"), "torque.bandwidth_hz"),
    (SINGLE + '[simulation.force]\ntype = "wall"\nnormal = [0.0]\noffset = 0.2\nstiffness = 1e4\n',
     "simulation.force.normal"),
    (PLANAR.replace("Ks = [45.24, 45.24]", "Ks = [[45.24, 0.0], [0.0]]"), "torque.Ks"),
], ids=["q_max", "masses", "rate", "wall-normal", "Ks-matrix"])
def test_the_config_layer_names_the_toml_field(text, field):
    with pytest.raises(sim.InputError) as info:
        cfg, robot, gains = build(text)
        cfgmod.build_region(cfg, robot)
        cfgmod.build_scenario(cfg, robot)
    assert info.value.field == field


def test_one_loop_tuned_and_the_other_explicit():
    text = SPEC.replace("bandwidth_hz = [18.0]\ndamping_ratio = [0.2]", "Ks = [45.24]\nKt = [-11209.0]")
    _, robot, gains = build(text)
    m, wq, xi = 2.5, 2 * np.pi * 3.5, 0.7
    np.testing.assert_allclose(gains.Kd, [[m * wq ** 2]], rtol=1e-12)        # §VI: k_d = m ω², d_d = 2 m ξ ω
    np.testing.assert_allclose(gains.Dd, [[2 * m * xi * wq]], rtol=1e-12)
    np.testing.assert_array_equal(gains.Ks, [[45.24]])
    assert "impedance" in gains.spec and "torque" not in gains.spec
    text = SPEC.replace("bandwidth_hz = [3.5]\ndamping_ratio = [0.7]", "stiffness = [1209.0]\ndamping = [76.97]")
    with pytest.warns(tuning.TuningWarning):
        _, _, gains = build(text)
    np.testing.assert_allclose(np.diag(gains.Kt), [(2 * np.pi * 18.0) ** 2 - 12000.0 / 0.5], rtol=1e-12)
    np.testing.assert_array_equal(gains.Dd, [[76.97]])


def test_the_spec_rate_is_checked_by_certify():
    text = SPEC.replace("damping_ratio = [0.2]", "damping_ratio = [0.2]\nrate_hz = 1000.0")
    cfg = cfgmod.parse_config(text)
    assert cfgmod.certify_options(cfg)["rate_hz"] == 1000.0


def test_configuration_dependent_damping_is_picklable():
    import pickle

    text = (EXAMPLES / "planar_2r_spec.toml").read_text().replace(
        "nominal_q = [0.2, 1.4]", "nominal_q = [0.2, 1.4]\nconfiguration_dependent_damping = true")
    with pytest.warns(tuning.TuningWarning):
        _, robot, gains = build(text)
    copy = pickle.loads(pickle.dumps(gains))
    q = np.array([0.4, 1.1])
    np.testing.assert_array_equal(copy.damping(q), gains.damping(q))
    assert not np.allclose(gains.damping(q), gains.Dd)
