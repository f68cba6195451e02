"""Shared test data: the paper's Table I gains, the UR5 test pose, torque-loop gains."""

import math
import signal

import numpy as np

from flexcert import sim


def table1_gains(wq_hz=3.5, xi_q=0.7, wz_hz=18.0, xi_z=0.2, m=2.5, k=12000.0, b=0.5) -> sim.GainSet:
    """The paper's §VI formulas, written out independently of the tuning package."""
    wq, wz = 2 * math.pi * wq_hz, 2 * math.pi * wz_hz
    return sim.GainSet([m * wq ** 2], [2 * m * xi_q * wq], [2 * xi_z * wz], [wz ** 2 - k / b])


UR5_Q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])


def torque_gains(robot, wz_hz=20.0, xi_z=0.3) -> tuple[np.ndarray, np.ndarray]:
    wz = 2 * math.pi * wz_hz
    return np.full(robot.n, 2 * xi_z * wz), wz ** 2 - robot.K / robot.B


def joint_space_2r():
    """The planar 2R in joint space with coupled K_d, D_d and an 18 Hz torque loop: a global case."""
    robot = sim.planar_2r(task="joint")
    wz = 2 * math.pi * 18
    gains = sim.GainSet([[300.0, 20.0], [20.0, 200.0]], [[40.0, 5.0], [5.0, 25.0]], [2 * 0.2 * wz] * 2,
                        wz ** 2 - robot.K / robot.B)
    return robot, gains


def sympy_2r_states(f, count: int, seed: int = 2):
    """Random states ``(q, v, τ, τ̇)`` of the Cartesian 2R of the ``sympy_planar_2r_cartesian`` fixture with
    the reference ``(τ_d, τ̇_d, τ̈_d)`` of its symbolic law ``f`` at each."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform([-0.5, 0.5], [0.8, 2.0])
        v = rng.normal(scale=1.5, size=2)
        tau, tau_dot = rng.normal(scale=20, size=2), rng.normal(scale=500, size=2)
        ref = [np.asarray(a, dtype=float).reshape(-1) for a in f(*q, *v, *tau, *tau_dot)]
        yield q, v, tau, tau_dot, ref


#: the links of the two-link arms below (a 2 kg upper arm, a 1.2 kg forearm)
_TWO_LINKS = """  <link name="base"/>
  <link name="upper"><inertial><origin xyz="0 0 0.2"/><mass value="2.0"/>
    <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.004"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0 0 0.15"/><mass value="1.2"/>
    <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.002"/></inertial></link>
"""

#: a two-link arm with a gripper (a continuous shoulder, prismatic fingers, one a <mimic> of the other)
GRIPPER_ARM = """<?xml version="1.0"?>
<robot name="two_link_gripper">
""" + _TWO_LINKS + """  <link name="finger_a"><inertial><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <link name="finger_b"><inertial><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit effort="50" velocity="2"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="30" velocity="2"/></joint>
  <joint name="finger_joint_a" type="prismatic"><parent link="fore"/><child link="finger_a"/>
    <origin xyz="0.02 0 0.3"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="finger_joint_b" type="prismatic"><parent link="fore"/><child link="finger_b"/>
    <origin xyz="-0.02 0 0.3"/><axis xyz="-1 0 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint_a"/></joint>
</robot>
"""


_LIMITED_ARM = """<?xml version="1.0"?>
<robot name="limited_arm">
""" + _TWO_LINKS + """  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit effort="{effort}" velocity="{velocity}"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="{elbow_effort}"
    velocity="{elbow_velocity}"/></joint>
</robot>
"""


def limited_arm(effort: float, velocity: float = 50.0, elbow_effort: float = 200.0, elbow_velocity: float = 50.0) -> str:
    """A two-link arm whose shoulder has the given URDF effort (N m) and velocity (rad/s) limits."""
    return _LIMITED_ARM.format(effort=effort, velocity=velocity, elbow_effort=elbow_effort,
                               elbow_velocity=elbow_velocity)


#: a config for :func:`limited_arm` (``arm.urdf``): a 0.3 rad step of the shoulder, ``{samples}`` output samples
LIMITED_CONFIG = """
[robot]
model = "urdf"
urdf = "arm.urdf"
[joints]
stiffness = [8000.0, 5000.0]
motor_inertia = [0.2, 0.1]
[impedance]
bandwidth_hz = [2.0, 2.0]
damping_ratio = [0.7, 0.7]
nominal_q = [0.3, 0.5]
[torque]
bandwidth_hz = [30.0, 30.0]
damping_ratio = [0.7, 0.7]
[simulation]
controller = "decoupling"
duration = 0.4
samples = {samples}
q0 = [0.3, 0.5]
target = [0.6, 0.5]
"""


def design_family(b, torque_bandwidth_hz=18.0, torque_damping_ratio=0.2):
    """Table I's single joint tuned with its impedance at ``b`` Hz (ξ 0.7) and the torque loop given (default
    18 Hz, ξ_z 0.2): the family ``verify.design`` searches in the tests."""
    from flexcert import tuning

    return tuning.tune(sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), torque_bandwidth_hz=torque_bandwidth_hz,
                       torque_damping_ratio=torque_damping_ratio, impedance_bandwidth_hz=b,
                       impedance_damping_ratio=0.7, nominal_q=[0.0])


def decode_design_gains(gains):
    """``(b, (torque bandwidth, ξ_z))`` of a gain set of :func:`design_family` (b from K_d = M ω², M = 2.5)."""
    b = math.sqrt(gains.Kd[0, 0] / 2.5) / (2 * math.pi)
    t = gains.spec["torque"]
    return b, (round(float(np.ravel(t["bandwidth_hz"])[0]), 6), round(float(np.ravel(t["damping_ratio"])[0]), 6))


def default_sigint() -> None:
    """``preexec_fn`` of a child a test interrupts: SIGINT at its default disposition. A suite started in the
    background of a non-interactive shell (``cmd &``, as a load script or CI wrapper may) ignores SIGINT, and a child
    inherits that: it would never see the test's Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def set_flexcert(monkeypatch, **changes):
    """flexcert.sim's settings changed for one test (``jets``, ``compile``, ``cache``), restored after it."""
    import dataclasses

    from flexcert.sim import settings

    monkeypatch.setattr(settings, "_CURRENT", [dataclasses.replace(settings.current_settings(), **changes)])


def certify_config_file(path):
    """``(cfg, robot, gains, certificate)`` of a config file, as ``flexcert certify`` builds and certifies it."""
    from flexcert.reports import config as cfgmod

    cfg = cfgmod.load_config(path)
    robot = cfgmod.build_robot(cfg)
    gains = cfgmod.build_gains(cfg, robot)
    return cfg, robot, gains, cfgmod.certify_config(cfg, robot, gains)
