"""The UR5 example's flexible-joint arm in MuJoCo, for benchmarks/sim_speed.py (mujoco is optional:
``pip install mujoco``).

The model is generated from the URDF flexcert ships (sim/data/ur5.urdf): MuJoCo reads the URDF, the MJCF it
writes back gets, per joint, a rotor (a body on its own hinge fixed in the world, its inertia the example's
motor inertia B as the joint's armature, its centre of mass on the axis) and a fixed tendon ``q_i − θ_i`` with the
example's joint stiffness K_i. That is the reduced flexible-joint model (1)-(3) flexcert integrates: the link sees
``τ = K(θ − q)``, the rotor ``B θ̈ = τ_m − τ``.

The control runs in MuJoCo's C loop (``mujoco.rollout``): a PD servo on each rotor towards
``θ_ref = q_d + (K⁻¹ + k_p⁻¹) g(q_d)`` (the spring's and the servo's deflection under gravity; MuJoCo
``general`` actuators, ``k_p = K``, ``k_v = 1.4 √(K B)``), ``q_d`` the same
degree-9 rest-to-rest polynomial in joint space from the example's q0 to where flexcert's Cartesian motion ends,
``g(q_d)`` by Pinocchio at 1 kHz and held (its cost is counted). This controller is far cheaper than flexcert's
decoupling law with its exact jets: the comparison favours MuJoCo.
"""

from __future__ import annotations

import os
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

S_COEF = np.array([126.0, -420.0, 540.0, -315.0, 70.0])          # the degree-9 rest-to-rest polynomial of sim


def _rest_to_rest(t, start, goal, duration):
    tau = np.clip(t / duration, 0.0, 1.0)[:, None]
    s = sum(c * tau ** p for c, p in zip(S_COEF, range(5, 10)))
    return start + s * (goal - start)


def flexible_mjcf(urdf: str, K, B) -> str:
    """The MJCF of the URDF's arm with a rotor and a joint spring per joint (module docstring)."""
    import mujoco

    rigid = mujoco.MjModel.from_xml_string(urdf)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "rigid.xml")
        mujoco.mj_saveLastXML(path, rigid)
        root = ET.parse(path).getroot()
    joints = [j.get("name") for j in root.iter("joint")]
    world = root.find("worldbody")
    tendon, actuator = ET.SubElement(root, "tendon"), ET.SubElement(root, "actuator")
    for i, (name, k, b) in enumerate(zip(joints, K, B)):
        rotor = ET.SubElement(world, "body", name=f"rotor_{i}", pos=f"{i} 0 -2")
        ET.SubElement(rotor, "inertial", pos="0 0 0", mass="1e-6", diaginertia="1e-12 1e-12 1e-12")
        ET.SubElement(rotor, "joint", name=f"rotor_{i}", type="hinge", axis="0 0 1", armature=repr(float(b)),
                      limited="false")
        spring = ET.SubElement(tendon, "fixed", name=f"spring_{i}", stiffness=repr(float(k)), springlength="0")
        ET.SubElement(spring, "joint", joint=name, coef="1")
        ET.SubElement(spring, "joint", joint=f"rotor_{i}", coef="-1")
        kv = float(1.4 * np.sqrt(k * b))
        ET.SubElement(actuator, "general", name=f"servo_{i}", joint=f"rotor_{i}", gainprm=repr(float(k)),
                      biastype="affine", biasprm=f"0 {-float(k)!r} {-kv!r}")
    for joint in root.iter("joint"):
        joint.attrib.pop("actuatorfrcrange", None)
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(0, option)
    option.set("integrator", "RK4")
    return ET.tostring(root, encoding="unicode")


class MujocoArm:
    """The flexible UR5 in MuJoCo and its rest-to-rest run (module docstring)."""

    def __init__(self, urdf: str, pin_model, K, B, q0, q_goal, motion: float):
        import mujoco

        self.mujoco = mujoco
        self.xml = flexible_mjcf(urdf, K, B)
        self.K, self.q0, self.q_goal, self.motion = np.asarray(K, float), np.asarray(q0, float), \
            np.asarray(q_goal, float), float(motion)
        self.pin_model = pin_model
        self.n = len(self.q0)

    def _gravity(self, qs):
        import pinocchio as pin

        data = self.pin_model.createData()
        return np.array([pin.computeGeneralizedGravity(self.pin_model, data, q) for q in qs])

    def run(self, dt: float, duration: float):
        """(CPU seconds, link angles at every millisecond (N, n)) of ``duration`` s at the step ``dt``."""
        import mujoco
        from mujoco import rollout

        model = mujoco.MjModel.from_xml_string(self.xml)
        model.opt.timestep = dt
        data = mujoco.MjData(model)
        n = self.n
        start = time.process_time()
        per_ms = int(round(1e-3 / dt))
        steps = int(round(duration / dt))
        t_ms = np.arange(int(round(duration * 1e3)) + 1) * 1e-3
        qd = _rest_to_rest(t_ms, self.q0, self.q_goal, self.motion)
        theta_ref = qd + 2.0 * self._gravity(qd) / self.K                 # k_p = K
        control = np.repeat(theta_ref[:-1], per_ms, axis=0)[:steps][None]
        data.qpos[:n] = self.q0
        data.qpos[n:] = self.q0 + self._gravity([self.q0])[0] / self.K
        mujoco.mj_forward(model, data)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state0 = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state0, spec)
        states, _ = rollout.rollout(model, data, state0[None], control)
        cpu = time.process_time() - start
        qpos = states[0, :, 1:1 + n]                                   # FULLPHYSICS: time, qpos, qvel, ...
        samples = np.vstack([self.q0, qpos[per_ms - 1::per_ms]])
        return cpu, samples

    def run_law(self, dt: float, duration: float, law):
        """(CPU seconds, link angles at every millisecond (N, n)) of ``duration`` s at the step ``dt`` with
        flexcert's law ``law(t, q, q̇, τ, τ̇) ↦ τ_m`` (:func:`flexcert.sim.closed_loop.compiled_law`, the generated C of
        the decoupling controller) as MuJoCo's control callback, at every evaluation of the dynamics (each RK4
        stage): the closed loop flexcert integrates, MuJoCo's integrator. The rotors' servos are replaced by
        motors (``ctrl = τ_m``)."""
        import mujoco

        root = ET.fromstring(self.xml)
        for act in root.find("actuator"):
            act.set("biastype", "none")
            act.set("gainprm", "1")
            act.attrib.pop("biasprm", None)
        model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
        model.opt.timestep = dt
        data = mujoco.MjData(model)
        n, K = self.n, self.K

        def control(m, d):
            q, v, th, thd = d.qpos[:n], d.qvel[:n], d.qpos[n:], d.qvel[n:]
            d.ctrl[:] = law(d.time, q, v, K * (th - q), K * (thd - v))

        per_ms = int(round(1e-3 / dt))
        out = np.empty((int(round(duration * 1e3)) + 1, n))
        start = time.process_time()
        data.qpos[:n] = self.q0
        data.qpos[n:] = self.q0 + self._gravity([self.q0])[0] / K
        mujoco.set_mjcb_control(control)
        try:
            out[0] = self.q0
            for k in range(1, out.shape[0]):
                mujoco.mj_step(model, data, nstep=per_ms)
                out[k] = data.qpos[:n]
        finally:
            mujoco.set_mjcb_control(None)
        return time.process_time() - start, out
