"""Review of the URDF-as-shipped behaviour (DESIGN §16, README "URDFs as shipped"): locked joints, mimic joints,
URDF <limit>s, the order of q, the task frame and the effort limit in the simulation.

Tests whose docstrings say "found in review" were defects (fixed since); they assert the behaviour the README promises (every bad input is an InputError, exit 2;
a loadable URDF can be loaded; a run whose command reaches the effort limit is reported); the others pin
attacks the code survives.
"""

import importlib.metadata
import json
import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import InputError
from helpers import GRIPPER_ARM as _GRIPPER_ARM
from helpers import LIMITED_CONFIG, limited_arm

_INERTIAL = '<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>'

# three links; joints inserted in any order (the XML order need not be the chain's)
_ARM = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="2.0"/>
    <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.004"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.15"/><mass value="1.2"/>
    <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.002"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0 0.1"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  JOINTS
</robot>
"""
_J1 = ('<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>'
       '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>')
_J2 = ('<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/>'
       '<axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>')
_J3 = ('<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.3"/>'
       '<axis xyz="0 1 0"/><limit lower="-0.3" upper="0.3" effort="3" velocity="0.3"/></joint>')

_FINGERS = {"finger_joint_a": 0.01, "finger_joint_b": 0.01}


def _write(tmp_path, text, name="arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _arm(tmp_path, *joints, name="arm.urdf") -> Path:
    return _write(tmp_path, _ARM.replace("JOINTS", "\n  ".join(joints)), name)


def _sub(text, old, new):
    assert old in text, old
    return text.replace(old, new)


# ---------------------------------------------------------------------------------------------------------------
# defects: a bad or unusual URDF/lock must be an InputError (exit 2), never an internal error (exit 70)
# ---------------------------------------------------------------------------------------------------------------

def test_a_malformed_mimic_multiplier_is_an_input_error(tmp_path):
    """Found in review: _check_mimic_locked calls float() on the <mimic> attributes unguarded, so multiplier="abc" is a
    ValueError (the CLI prints "internal error (a bug, not your input)", exit 70) instead of exit 2 naming the URDF."""
    text = _sub(_GRIPPER_ARM, '<mimic joint="finger_joint_a"/>', '<mimic joint="finger_joint_a" multiplier="abc"/>')
    with pytest.raises(InputError, match="arm.urdf") as info:
        sim.load_urdf(_write(tmp_path, text), _FINGERS)
    assert info.value.field == "urdf"


def test_a_limit_attribute_holding_two_numbers_is_an_input_error(tmp_path):
    """Found in review: _validate_urdf accepts lower="-2.5 0" (it splits on spaces: two finite numbers), then _joint_limits
    calls float("-2.5 0"): ValueError, exit 70, where the URDF parser itself refuses the file."""
    text = _sub(_GRIPPER_ARM, 'lower="-2.5" upper="2.5"', 'lower="-2.5 0" upper="2.5"')
    with pytest.raises(InputError, match="arm.urdf") as info:
        sim.load_urdf(_write(tmp_path, text), _FINGERS)
    assert info.value.field == "urdf"


@pytest.mark.parametrize("value", ["abc", [0.01], None])
def test_a_locked_mimic_value_of_the_wrong_type_is_an_input_error(tmp_path, value):
    """Found in review (Python API; the TOML schema catches it first): the mimic relation is checked with float() before the
    values' type, so load_urdf(..., {finger_joint_a: "abc", ...}) raises ValueError/TypeError, not the documented
    InputError naming locked_joints.<joint>."""
    with pytest.raises(InputError, match="expected a finite number") as info:
        sim.load_urdf(_write(tmp_path, _GRIPPER_ARM), {"finger_joint_a": value, "finger_joint_b": value})
    assert info.value.field.startswith("locked_joints.finger_joint_")


def test_a_fixed_joint_carrying_a_mimic_does_not_make_the_urdf_unloadable(tmp_path):
    """Found in review: a <mimic> on a *fixed* joint (TALOS' gripper has six) is demanded locked ("lock both"), but a fixed
    joint cannot be locked ("no movable joint"): no config loads the file, which Pinocchio loads. A fixed joint
    follows nothing; its mimic must be ignored (or the lock accepted)."""
    text = _sub(_GRIPPER_ARM, '<joint name="finger_joint_b" type="prismatic">', '<joint name="finger_joint_b" type="fixed">')
    path = _write(tmp_path, text)
    arm = sim.load_urdf(path, {"finger_joint_a": 0.0})
    assert arm.joint_names == ["shoulder", "elbow"], "the fixed joint's <mimic> blocks loading the URDF"


def _erd_file(relative: str) -> Path:
    try:
        root = Path(importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"))
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    path = root / relative
    if not path.is_file():
        pytest.skip(f"{relative} is not in this example-robot-data")
    return path


def test_the_talos_left_arm_as_shipped_loads_with_its_gripper_locked():
    """Found in review, on a file as shipped (example-robot-data): talos_left_arm.urdf has fixed joints with <mimic
    joint="gripper_left_joint">; locking gripper_left_joint alone is refused ("lock both"), locking the fixed
    joints too is refused ("no movable joint"). Expected: the six arm joints."""
    path = _erd_file("talos_data/robots/talos_left_arm.urdf")
    arm = sim.load_urdf(path, {"gripper_left_joint": 0.0})
    assert arm.joint_names == [f"arm_left_{k}_joint" for k in range(2, 8)]


def test_a_mimic_of_a_joint_that_does_not_exist_gives_advice_that_can_be_followed(tmp_path):
    """Found in review: <mimic joint="nope"/> (Pinocchio loads the file) gives "lock both (... nope = 0.0 ...)", and following
    the advice gives "no movable joint 'nope'": a dead end. Either load it (the leader does not exist) or say
    the URDF names no joint 'nope' — not advise locking it."""
    text = _sub(_GRIPPER_ARM, '<mimic joint="finger_joint_a"/>', '<mimic joint="nope"/>')
    path = _write(tmp_path, text)
    try:
        arm = sim.load_urdf(path, _FINGERS)
    except InputError as exc:
        assert "nope" in str(exc) and "lock both" not in str(exc), f"advice that cannot be followed: {exc}"
    else:
        assert arm.joint_names == ["shoulder", "elbow"]


def test_locking_a_joint_that_shares_its_name_with_a_link(tmp_path):
    """Found in review: pinocchio.buildReducedModel raises ValueError "Several frames match the filter" when a locked joint
    has a link's name (joint and link names are separate namespaces in URDF; _task_frame already handles the
    case for the tip). load_urdf must lock it (or refuse with an InputError), not crash (exit 70)."""
    path = _arm(tmp_path, _J1, _J2.replace('name="j2"', 'name="l2"'), _J3)
    assert sim.load_urdf(path).joint_names == ["j1", "l2", "j3"]          # unlocked: fine
    arm = sim.load_urdf(path, {"l2": 0.5})
    assert arm.joint_names == ["j1", "j3"]


def test_locking_a_joint_named_universe(tmp_path):
    """Found in review (exotic): a URDF joint named "universe" (Pinocchio's root joint name): getJointId("universe") is 0,
    so q_ref[-1] (j3's coordinate!) is set and buildReducedModel crashes with ValueError. Lock that joint, or
    refuse with an InputError."""
    path = _arm(tmp_path, _J1, _J2.replace('name="j2"', 'name="universe"'), _J3)
    try:
        arm = sim.load_urdf(path, {"universe": 1.0})
    except InputError:
        return
    assert arm.joint_names == ["j1", "j3"]


def test_an_out_of_range_message_shows_the_value_that_is_out_of_range(tmp_path):
    """Found in review (message): the range errors print with :g / :.6g, so 2.5000001 against [-2.5, 2.5] reads
    "2.5 is outside the joint's URDF range [-2.5, 2.5]" and "2.5 is above its URDF upper limit 2.5"."""
    path = _write(tmp_path, _GRIPPER_ARM)
    with pytest.raises(InputError) as info:
        sim.load_urdf(path, dict(_FINGERS, elbow=2.5000001))
    assert "2.5000001" in str(info.value), f"self-contradictory message: {info.value}"
    limits = sim.load_urdf(path, _FINGERS).limits
    text, corner = limits.box_violation(np.array([0.0, 0.0]), np.array([0.0, 2.5000001]))
    assert corner == "q_max" and "2.5000001" in text, f"self-contradictory message: {text}"


# ---------------------------------------------------------------------------------------------------------------
# defect: the effort limit reached between output samples is not reported
# ---------------------------------------------------------------------------------------------------------------

def _simulate_limited(tmp_path, effort, samples):
    from flexcert.reports.cli import main

    (tmp_path / "arm.urdf").write_text(limited_arm(effort, elbow_effort=0.0, elbow_velocity=0.0))
    (tmp_path / "arm.toml").write_text(LIMITED_CONFIG.format(samples=samples))
    out = tmp_path / f"sim{samples}.json"
    main(["simulate", str(tmp_path / "arm.toml"), "--json", str(out), "--quiet"])
    return json.loads(out.read_text())["results"][0]


def test_an_effort_limit_reached_between_output_samples_is_reported(tmp_path, monkeypatch):
    """Found in review: torque_limit_hits looks at the commanded τ_m at the output samples only. The shoulder's command
    peaks at ~20.7 N m near t = 0.02 s (unsaturated; 15.8 N m at t = 0, less at every multiple of 0.04 s), so with
    effort 18 N m the actuator saturates; with samples = 11 the run says torque_limit_hit = [] and
    cascade_expected_to_vanish = true, though its own cascade residual is ~1e-2 (with 81 samples: hit, residual
    ~0.1). The README: "a run whose command reaches it is reported and not held to the exact cascade"."""
    monkeypatch.setenv("FLEXCERT_COMPILE", "0")
    fine = _simulate_limited(tmp_path, 18.0, 81)
    assert fine["torque_limit_hit"] == ["shoulder"] and not fine["cascade_expected_to_vanish"]   # it does saturate
    coarse = _simulate_limited(tmp_path, 18.0, 11)
    assert coarse["torque_limit_hit"] == ["shoulder"], (
        f"saturation between samples not reported (cascade_expected_to_vanish = "
        f"{coarse['cascade_expected_to_vanish']}, cascade residual {coarse['cascade_residual']:.3g})")
    assert not coarse["cascade_expected_to_vanish"]


# ---------------------------------------------------------------------------------------------------------------
# survived: pinned
# ---------------------------------------------------------------------------------------------------------------

_ORDER_CONFIG = """
[robot]
model = "urdf"
urdf = "arm.urdf"
[joints]
stiffness = [8000.0, 5000.0, 3000.0]
motor_inertia = [0.2, 0.1, 0.1]
[impedance]
stiffness = [100.0, 100.0, 100.0]
damping = [20.0, 20.0, 20.0]
[torque]
bandwidth_hz = [30.0, 30.0, 30.0]
damping_ratio = [0.7, 0.7, 0.7]
[region]
q_min = {q_min}
q_max = {q_max}
[simulation]
duration = 0.1
q0 = {q0}
target = [0.0, 0.0, 0.0]
"""


def _order_config(tmp_path, q_min, q_max, q0="[0.0, 0.0, 0.0]"):
    from flexcert.reports import config as cfgmod

    _arm(tmp_path, _J3, _J2, _J1)                       # XML order reversed against the chain
    (tmp_path / "arm.toml").write_text(_ORDER_CONFIG.format(q_min=q_min, q_max=q_max, q0=q0))
    cfg = cfgmod.load_config(tmp_path / "arm.toml")
    return cfgmod, cfg, cfgmod.build_robot(cfg)


def test_limits_follow_q_when_the_xml_lists_the_joints_in_another_order(tmp_path):
    import pinocchio as pin

    path = _arm(tmp_path, _J3, _J2, _J1)
    arm = sim.load_urdf(path)
    assert arm.limits.names == list(arm.model.names)[1:] == ["j1", "j2", "j3"]
    full = pin.buildModelFromUrdf(str(path))
    assert arm.limits.lower.tolist() == full.lowerPositionLimit.tolist() == [-1.0, -2.0, -0.3]
    assert arm.limits.effort.tolist() == full.effortLimit.tolist() == [10.0, 20.0, 3.0]
    assert arm.limits.velocity.tolist() == full.velocityLimit.tolist() == [1.0, 2.0, 0.3]


def test_box_and_q0_checks_name_the_right_joint_and_accept_corners_on_the_limits(tmp_path):
    cfgmod, cfg, robot = _order_config(tmp_path, "[-1, -2, -0.3]", "[1, 2, 0.3]", "[1.0, -2.0, 0.3]")
    region = cfgmod.build_region(cfg, robot)                      # every corner exactly on a limit: inside
    assert region.q_min.tolist() == [-1.0, -2.0, -0.3]
    cfgmod.build_scenario(cfg, robot)
    cfgmod, cfg, robot = _order_config(tmp_path, "[-1.0, -2.0, -0.3]", "[1.0, 2.0, 0.31]")
    with pytest.raises(InputError, match=re.escape("joint 'j3' (q3): 0.31 is above its URDF upper limit 0.3")) as info:
        cfgmod.build_region(cfg, robot)
    assert info.value.field == "region.q_max"
    cfgmod, cfg, robot = _order_config(tmp_path, "[0.0, 0.0, 0.0]", "[0.0, 0.0, 0.0]", "[-1.5, 0.0, 0.0]")
    with pytest.raises(InputError, match=re.escape("joint 'j1' (q1): -1.5 is below its URDF lower limit -1")) as info:
        cfgmod.build_scenario(cfg, robot)
    assert info.value.field == "simulation.q0"
    cfgmod, cfg, robot = _order_config(tmp_path, "[0.5, 0.0, 0.0]", "[-0.5, 0.0, 0.0]")
    with pytest.raises(InputError, match="q_max >= q_min"):     # q_min > q_max inside the limits: still refused
        cfgmod.build_region(cfg, robot)


def test_a_branch_of_the_tree_keeps_q_order_and_limits_together(tmp_path):
    """Pinocchio orders a tree depth-first (not in XML order): the limits go by name, so they stay with q."""
    finger = ('<link name="a_finger"><inertial><mass value="0.05"/>' + _INERTIAL.format(i="1e-5") + '</inertial></link>'
              '<joint name="zz_finger" type="prismatic"><parent link="l1"/><child link="a_finger"/><origin xyz="0 0 0.3"/>'
              '<axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="5" velocity="0.1"/></joint>')
    arm = sim.load_urdf(_arm(tmp_path, _J3, finger, _J2, _J1))
    names = list(arm.model.names)[1:]
    assert arm.limits.names == names
    assert [arm.model.joints[i].idx_q for i in range(1, arm.model.njoints)] == list(range(len(names)))
    by_name = dict(zip(arm.limits.names, arm.limits.upper))
    assert by_name == {"j1": 1.0, "j2": 2.0, "j3": 0.3, "zz_finger": 0.04}


def test_a_joint_locked_in_the_middle_of_the_chain_keeps_the_dynamics(tmp_path):
    import pinocchio as pin

    path = _arm(tmp_path, _J1, _J2, _J3)
    arm = sim.load_urdf(path, {"j2": 1.5})
    assert arm.limits.names == ["j1", "j3"] and arm.limits.upper.tolist() == [1.0, 0.3]
    full = pin.buildModelFromUrdf(str(path))
    df, dr = full.createData(), arm.model.createData()
    q = np.array([0.3, 1.5, -0.2])
    Mf, Mr = pin.crba(full, df, q), pin.crba(arm.model, dr, q[[0, 2]])
    assert np.allclose(np.triu(Mr), np.triu(Mf)[np.ix_([0, 2], [0, 2])], rtol=1e-12, atol=1e-14)
    assert np.allclose(pin.computeGeneralizedGravity(arm.model, dr, q[[0, 2]]),
                       pin.computeGeneralizedGravity(full, df, q)[[0, 2]], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("angle", [7.0, -1e5])
def test_a_locked_continuous_joint_may_take_any_angle(tmp_path, angle):
    """No range: 7 rad (and beyond the ±1e4 stand-in range) is held, not clamped."""
    import pinocchio as pin

    arm = sim.load_urdf(_write(tmp_path, _GRIPPER_ARM), dict(_FINGERS, shoulder=angle))
    assert arm.joint_names == ["elbow"]
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, np.array([0.0]))
    R = data.oMf[arm.model.getFrameId("fore", pin.FrameType.BODY)].rotation
    assert np.allclose(R, pin.exp3(np.array([0.0, angle, 0.0])), atol=1e-9)


def test_mimic_with_a_negative_multiplier_and_a_mimic_of_a_mimic(tmp_path):
    text = _sub(_GRIPPER_ARM, '<mimic joint="finger_joint_a"/>',
                '<mimic joint="finger_joint_a" multiplier="-1" offset="0.04"/>')
    assert sim.load_urdf(_write(tmp_path, text), {"finger_joint_a": 0.01, "finger_joint_b": 0.03}).n == 2
    with pytest.raises(InputError, match=re.escape("0.01, but it mimics finger_joint_a: -1·0.01 + 0.04 = 0.03")):
        sim.load_urdf(_write(tmp_path, text), _FINGERS)
    third = ('<link name="finger_c"><inertial><mass value="0.05"/>' + _INERTIAL.format(i="1e-5") + '</inertial></link>'
             '<joint name="finger_joint_c" type="prismatic"><parent link="fore"/><child link="finger_c"/>'
             '<origin xyz="0 0.02 0.3"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
             '<mimic joint="finger_joint_b" multiplier="2"/></joint>\n</robot>')
    chained = _write(tmp_path, _GRIPPER_ARM.replace("</robot>", third), "chain.urdf")
    assert sim.load_urdf(chained, dict(_FINGERS, finger_joint_c=0.02)).n == 2
    with pytest.raises(InputError, match="finger_joint_c mimics finger_joint_b; lock both"):
        sim.load_urdf(chained, _FINGERS)
    with pytest.raises(InputError, match=re.escape("0.01, but it mimics finger_joint_b: 2·0.01 + 0 = 0.02")):
        sim.load_urdf(chained, dict(_FINGERS, finger_joint_c=0.01))


@pytest.mark.parametrize("attribute, message", [('lower="-inf"', "lower='-inf' is not finite"),
                                                ('lower="-1e400"', "lower='-1e400' is not finite"),
                                                ('lower="nan"', "lower='nan' is not finite"),
                                                ('effort="inf"', "effort='inf' is not finite")])
def test_a_non_finite_limit_is_refused(tmp_path, attribute, message):
    key = attribute.split("=")[0]
    joint = re.sub(rf'{key}="[^"]*"', attribute, _J1)
    with pytest.raises(InputError, match=re.escape(message)) as info:
        sim.load_urdf(_arm(tmp_path, joint, _J2, _J3))
    assert info.value.field == "urdf"


def test_the_link_wins_when_the_tip_names_a_joint_and_a_link(tmp_path):
    import pinocchio as pin

    tool = ('<link name="flange"/><link name="tool"><inertial><mass value="0.1"/>' + _INERTIAL.format(i="1e-4")
            + '</inertial></link><joint name="tool" type="fixed"><parent link="l3"/><child link="flange"/>'
            '<origin xyz="0 0 0.1"/></joint><joint name="mount" type="fixed"><parent link="l3"/><child link="tool"/>'
            '<origin xyz="0 0 0.2"/></joint>')
    robot = sim.UrdfRobot(_arm(tmp_path, _J1, _J2, _J3, tool), [1e4] * 3, [0.1] * 3, task="cartesian", tip="tool")
    q = np.array([0.3, 0.4, -0.2])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    link = data.oMf[robot.model.getFrameId("tool", pin.FrameType.BODY)].translation
    joint = data.oMf[robot.model.getFrameId("tool", pin.FrameType.FIXED_JOINT)].translation
    assert not np.allclose(link, joint)
    assert np.allclose(robot.task_position(q), link, atol=1e-12)


def test_an_unaligned_prismatic_joint_is_refused_for_the_cartesian_task(tmp_path):
    slider = ('<link name="s"><inertial><mass value="0.1"/>' + _INERTIAL.format(i="1e-4") + '</inertial></link>'
              '<joint name="sl" type="prismatic"><parent link="l2"/><child link="s"/><axis xyz="0.6 0.8 0"/>'
              '<limit lower="-0.1" upper="0.1" effort="1" velocity="1"/></joint>')
    path = _arm(tmp_path, _J1, _J2, slider, _J3.replace('<parent link="l2"/>', '<parent link="s"/>'))
    with pytest.raises(InputError, match=re.escape("sl is prismatic: lock it")):
        sim.UrdfRobot(path, [1e4] * 4, [0.1] * 4, task="cartesian", tip="l3")
    assert sim.UrdfRobot(sim.load_urdf(path, {"sl": 0.1}), [1e4] * 3, [0.1] * 3, task="cartesian", tip="l3").n == 3


def test_odd_joint_names_are_named_back_verbatim(tmp_path):
    odd = "j 1/\"q'ü"
    path = _arm(tmp_path, _J1.replace('name="j1"', "name=" + quoteattr(odd)), _J2, _J3)
    text, _ = sim.load_urdf(path).limits.box_violation(np.array([-2.0, 0.0, 0.0]), np.zeros(3))
    assert text.startswith(f"joint {odd!r} (q1): -2 is below")
    assert sim.load_urdf(path, {odd: 0.5}).joint_names == ["j2", "j3"]


@pytest.mark.parametrize("value, ok", [("true", False), ('"0.01"', False), ("0", True), ("nan", False)])
def test_toml_locked_values_must_be_numbers_not_booleans(tmp_path, value, ok):
    from flexcert.reports import config as cfgmod

    _write(tmp_path, _GRIPPER_ARM)
    (tmp_path / "arm.toml").write_text(
        f'[robot]\nmodel = "urdf"\nurdf = "arm.urdf"\nlocked_joints = {{ finger_joint_a = {value}, '
        f'finger_joint_b = {value} }}\n[joints]\nstiffness = [1e4, 1e4]\nmotor_inertia = [0.5, 0.5]\n'
        '[impedance]\nstiffness = [10.0, 10.0]\ndamping = [1.0, 1.0]\n[torque]\nKs = [75.0, 75.0]\nKt = [10.0, 10.0]\n')
    if ok:
        assert cfgmod.build_robot(cfgmod.load_config(tmp_path / "arm.toml")).n == 2
    else:
        with pytest.raises(InputError, match="expected a finite number") as info:
            cfgmod.build_robot(cfgmod.load_config(tmp_path / "arm.toml"))
        assert info.value.field == "robot.locked_joints.finger_joint_a"


def test_a_mixed_effort_vector_acts_alike_in_every_backend(tmp_path, monkeypatch):
    """Shoulder effort 6 N m, elbow none (inf): the compiled CasADi loop, CasADi's evaluator and the Python
    controllers integrate the same saturated run."""
    from flexcert.reports import config as cfgmod

    (tmp_path / "arm.urdf").write_text(limited_arm(6.0, elbow_effort=0.0, elbow_velocity=0.0))
    (tmp_path / "arm.toml").write_text(LIMITED_CONFIG.format(samples=41).replace("duration = 0.4", "duration = 0.15"))
    cfg = cfgmod.load_config(tmp_path / "arm.toml")
    robot = cfgmod.build_robot(cfg)
    assert robot.joint_limits.effort.tolist() == [6.0, np.inf]
    gains, scenario = cfgmod.build_gains(cfg, robot), cfgmod.build_scenario(cfg, robot)
    plant = cfgmod.true_plant(cfg, robot)
    assert plant.actuation.torque_limit == [6.0, np.inf]
    runs = {}
    for label, settings in (("compiled", {}), ("casadi", {"compile": False}), ("python", {"jets": "differences"})):
        with sim.configured(**settings):
            controller = sim.make_controller("decoupling", robot, gains, None)
            runs[label] = sim.simulate(plant, controller, scenario)
    assert runs["python"].rhs.startswith("python")
    for label in ("compiled", "casadi"):
        assert np.all(np.isfinite(runs[label].q))
        assert np.allclose(runs[label].q, runs["python"].q, atol=1e-6), label
