"""The architecture's seams: a toy Dynamics and Task through simulate and certify, the controller registry,
a plant that differs from the controller's model, Timing and the one zero-order hold."""

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from flexcert import sim, tuning, verify
from helpers import table1_gains

ROOT = Path(__file__).resolve().parents[2]


class ToyDynamics:
    """Two decoupled masses on a horizontal rail with springs to ground: M = diag(m), C = 0, g(q) = G q."""

    name = "toy-rail"
    n = 2

    def __init__(self, masses=(2.0, 1.0), springs=(30.0, 10.0)):
        self.M, self.G = np.diag(masses), np.diag(springs)

    def mass_matrix(self, q):
        return self.M

    def coriolis_matrix(self, q, v):
        return np.zeros((2, 2))

    def gravity(self, q):
        return self.G @ q

    def terms(self, qs, vs, need):
        qs = np.atleast_2d(qs)
        N = qs.shape[0]
        return (np.broadcast_to(self.M, (N, 2, 2)) if "M" in need else None,
                np.zeros((N, 2, 2)) if "C" in need else None, qs @ self.G.T, None)

    def aba(self, q, v, tau):
        return np.linalg.solve(self.M, tau - self.G @ q)

    def aba_rate(self, q, v, tau, qddot, tau_rate):
        return np.linalg.solve(self.M, tau_rate - self.G @ v)

    def gravity_jacobian(self, q):
        return self.G

    def serial_chain(self):
        return None

    exact_jets = False

    def torque_jet(self, gains, trajectory, force, t, q, v, tau, tau_dot):
        """Exact for the toy with x = A q, a constant target and no force (when switched on)."""
        if not self.exact_jets:
            return None
        A, K, D = ToyTask.A, gains.Kd, gains.Dd
        qdd = self.aba(q, v, tau)
        qddd = self.aba_rate(q, v, tau, qdd, tau_dot)
        Hq, Hv = self.G - A.T @ K @ A, -A.T @ D @ A
        xd = trajectory.jet(t)[0]
        tau_d = self.G @ q - A.T @ (D @ (A @ v) + K @ (A @ q - xd))
        return sim.TorqueJet(tau_d, Hq @ v + Hv @ qdd, Hq @ qdd + Hv @ qddd, qdd, qddd, np.zeros(2), np.zeros(2), 0.0)

    def describe(self):
        return {"toy": True}


class ToyTask:
    """A skewed linear task x = A q: constant J = A, so its Lipschitz bound is zero."""

    space = "cartesian"
    m = 2
    angular = ()
    chart = None
    A = np.array([[1.0, 0.5], [-0.3, 2.0]])

    def map(self, qs, vs, frame, need_dot=False):
        qs = np.atleast_2d(qs)
        N = qs.shape[0]
        return qs @ self.A.T, np.broadcast_to(self.A, (N, 2, 2)).copy(), (np.zeros((N, 2, 2)) if need_dot else None)

    def task_error(self, x, xd):
        return np.asarray(x, float) - np.asarray(xd, float)

    def chart_margin(self, x):
        return np.ones(np.shape(x)[:-1])

    def jacobian_cell_bounds(self, qs, frame, chain, h):
        N = np.shape(qs)[0]
        return sim.chain.CellJacobian(np.broadcast_to(self.A, (N, 2, 2)).copy(), np.zeros((N, 2, 2, 2)),
                                      np.zeros((N, 2, 2, 2, 2)), (([0, 1], np.zeros(N)),), np.ones(N), np.ones(N))


@pytest.fixture
def toy():
    plant = sim.FlexiblePlant(ToyDynamics(), ToyTask(), [4000.0, 3000.0], [0.2, 0.1])
    gains = sim.GainSet(np.diag([400.0, 300.0]), np.diag([40.0, 30.0]), [60.0, 60.0], [-18000.0, -28000.0])
    return plant, gains


def test_toy_backends_satisfy_the_protocols(toy):
    plant, _ = toy
    assert isinstance(plant.dynamics, sim.Dynamics) and isinstance(plant.task_map, sim.Task)
    np.testing.assert_array_equal(plant.task_jacobian(np.array([0.3, -0.2])), ToyTask.A)
    lam = plant.task_inertia(np.zeros(2))
    np.testing.assert_allclose(lam, np.linalg.inv(ToyTask.A).T @ np.diag([2.0, 1.0]) @ np.linalg.inv(ToyTask.A),
                               rtol=1e-12)


def test_a_toy_plant_simulates_with_the_exact_cascade(toy):
    plant, gains = toy
    scenario = sim.Scenario(sim.ConstantTarget([0.05, 0.02]), [0.0, 0.0], 1.5, samples=151,
                            theta0=[0.01, -0.01])             # an initial torque error
    res = sim.simulate(plant, sim.Decoupling(plant, gains), scenario)
    assert res.success and np.max(np.linalg.norm(res.z, axis=1)) > 10.0
    assert sim.cascade_residual(res, plant, gains).residual < 1e-6
    assert np.linalg.norm(res.e[-1]) < 1e-2 * np.linalg.norm(res.e[0])


def test_a_toy_plant_certifies_on_a_box_and_matches_the_one_block_sdp(toy):
    plant, gains = toy
    cert = verify.certify(plant, gains, verify.Box([-1.0, -1.0], [1.0, 1.0], samples=50))
    assert cert.verdict == "certified" and cert.coverage == "box"
    S = 2 * ToyTask.A.T @ gains.Dd @ ToyTask.A          # J ≡ A everywhere: one LMI block
    ref = verify.solve_lmi(sim.torque_loop_matrix(plant, gains), S[None], gains.Kd)
    assert cert.lmi.gamma_samples_infimum == pytest.approx(ref.gamma_infimum, rel=1e-4)


def test_a_controller_registered_by_a_user_is_usable_by_name(single_joint, monkeypatch):
    class QuietDecoupling(sim.Decoupling):
        name = "quiet-decoupling"

    monkeypatch.setitem(sim.CONTROLLERS, QuietDecoupling.name, QuietDecoupling)
    gains = table1_gains()
    scenario = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.1, samples=21)
    mine = sim.simulate(single_joint, sim.make_controller("quiet-decoupling", single_joint, gains), scenario)
    ref = sim.simulate(single_joint, sim.Decoupling(single_joint, gains), scenario)
    assert mine.controller == "quiet-decoupling"
    # a registered subclass inherits the law, and with it the compiled closed loop: the same motion
    assert mine.rhs.startswith("casadi") and ref.rhs.startswith("casadi")
    np.testing.assert_allclose(mine.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(tuning.linearized_closed_loop(single_joint, gains, "quiet-decoupling", [0.1]),
                                  tuning.linearized_closed_loop(single_joint, gains, "decoupling", [0.1]))
    with pytest.raises(sim.InputError, match="^controller: expected one of decoupling, singular-perturbation, "
                                             "quiet-decoupling, got 'pid'"):
        sim.make_controller("pid", single_joint, gains)


def test_the_plant_follows_its_own_dynamics_when_it_differs_from_the_model(single_joint):
    gains = table1_gains()
    scenario = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.3, samples=61)
    controller = sim.Decoupling(single_joint, gains)
    same = sim.simulate(single_joint, controller, scenario)                # the paper's case
    stiffer = sim.SingleJoint(2.5, 49.05, 12000.0 * 1.2, 0.5)               # the true joint is 20 % stiffer
    other = sim.simulate(stiffer, controller, scenario)
    assert other.success
    assert sim.cascade_residual(same, single_joint, gains).residual < 1e-6
    assert sim.cascade_residual(other, single_joint, gains).residual > 1e-3   # (13) holds only for the model


def test_timing_is_validated(single_joint):
    assert sim.Timing().continuous and sim.Timing(1000.0).period == pytest.approx(1e-3)
    for kwargs, field in ((dict(rate_hz=0.0), "rate_hz"), (dict(rate_hz=float("nan")), "rate_hz"),
                          (dict(rate_hz=1e3, delay_samples=2), "delay_samples"), (dict(delay_samples=1), "delay_samples")):
        with pytest.raises(sim.InputError, match=f"^{field}: "):
            sim.Timing(**kwargs)
    controller = sim.Decoupling(single_joint, table1_gains(), sim.Timing(1000.0, 1))
    res = sim.simulate(single_joint, controller, sim.Scenario(sim.ConstantTarget([0.1]), [0.1], 0.01))
    assert res.success and res.t[-1] == pytest.approx(0.01)            # sampled data: tests/sim/test_sampled.py


@pytest.mark.parametrize("T", [0.013, 1e-3, 0.5])
def test_zero_order_hold_matches_python_control_and_the_integral(T):
    """Φ = e^{AT} and Γ = ∫₀ᵀ e^{As} ds B against python-control's c2d (zoh) and a quadrature of the integral."""
    import control
    from scipy.integrate import quad_vec

    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    Phi, Gamma = sim.zero_order_hold(A, B, T)
    ref = control.c2d(control.ss(A, B, np.eye(4), np.zeros((4, 2))), T, method="zoh")
    np.testing.assert_allclose(Phi, ref.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Gamma, ref.B, rtol=1e-12, atol=1e-14)
    integral = quad_vec(lambda s: scipy.linalg.expm(A * s) @ B, 0.0, T, epsabs=1e-14, epsrel=1e-12)[0]
    np.testing.assert_allclose(Gamma, integral, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(A * T), rtol=1e-12, atol=1e-14)


def test_plants_are_immutable(single_joint):
    with pytest.raises(AttributeError, match="immutable"):
        single_joint.K = np.array([1.0])


def test_the_library_asks_capabilities_and_never_inverts_a_jacobian():
    offenders = []
    for folder in ("sim", "tuning", "verify", "reports"):
        for path in (ROOT / folder).glob("*.py"):
            for k, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"hasattr\(robot\b|isinstance\(robot\b|np\.linalg\.inv\(J\b", line):
                    offenders.append(f"{path.name}:{k}: {line.strip()}")
    assert offenders == []


def test_no_module_switches_on_a_laws_name():
    """A law is asked what it is (``needs_jets``, :func:`flexcert.sim.has_cascade_certificate`), never compared with
    a built-in law's name outside sim/controllers.py (issue 26): a user's law then takes the same paths."""
    switch = re.compile(r"""(==|!=|\bis|\bin)\s*\(?\s*["'](decoupling|singular-perturbation)["']"""
                        r"""|["'](decoupling|singular-perturbation)["']\s*(==|!=)""")
    offenders = []
    for folder in ("sim", "tuning", "verify", "reports"):
        for path in (ROOT / folder).glob("*.py"):
            if (folder, path.name) == ("sim", "controllers.py"):
                continue
            for k, line in enumerate(path.read_text().splitlines(), 1):
                if switch.search(line.split("#")[0]):
                    offenders.append(f"{folder}/{path.name}:{k}: {line.strip()}")
    assert offenders == []
    assert switch.search('if controller.name == "decoupling" else {}') and switch.search("x in ('decoupling', 'a')")


#: the variants whose twins (symbolic, compiled) live with them, and the module each lives in
_VARIANTS = {"dynamics.py": ("SingleJointDynamics", "PlanarChainDynamics", "PinocchioDynamics", "ScaledDynamics"),
             "task.py": ("JointTask", "PositionTask", "PlanarPoseTask", "ZyxPoseTask", "ExtendedPoseTask"),
             "scenarios.py": ("NoForce", "ConstantForce", "SmoothRandomForce", "PassiveWall", "ForcePulse")}


def test_no_module_switches_on_a_backends_a_tasks_or_a_forces_type():
    """Each backend, task and force declares its symbolic twin (``expressions``, ``expression``,
    ``expression_kind``): outside its own module nothing asks which class it is (issue 26; the switches in
    autodiff, robots and the campaign are gone). A type test anywhere else fails here."""
    names = "|".join(n for group in _VARIANTS.values() for n in group)
    switch = re.compile(rf"(isinstance\([^)]*\b({names})\b|type\([^)]*\)\s*(is|in|==)[^#]*\b({names})\b)")
    offenders = []
    for folder in ("sim", "tuning", "verify", "reports"):
        for path in (ROOT / folder).glob("*.py"):
            own = _VARIANTS.get(path.name, ()) if folder == "sim" else ()
            for k, line in enumerate(path.read_text().splitlines(), 1):
                hit = switch.search(line)
                if hit and not any(name in own for name in hit.groups() if name):
                    offenders.append(f"{folder}/{path.name}:{k}: {line.strip()}")
    assert offenders == []
    assert switch.search("if isinstance(dyn, PinocchioDynamics):")          # the pattern itself catches a switch
    assert switch.search("if type(task) is ZyxPoseTask:")


def test_a_backend_with_exact_jets_is_used_and_agrees_with_the_differences(toy):
    plant, gains = toy
    traj, force = sim.ConstantTarget([0.05, 0.02]), sim.NoForce()
    rng = np.random.default_rng(2)
    q, v, tau, tau_dot = rng.normal(size=(4, 2))
    stencil = sim.desired_torque_jet(plant, gains, traj, force, 0.0, q, v, tau, tau_dot)
    plant.dynamics.exact_jets = True
    exact = sim.desired_torque_jet(plant, gains, traj, force, 0.0, q, v, tau, tau_dot)
    assert exact.step == 0.0 and stencil.step > 0.0
    np.testing.assert_allclose(stencil.tau_d, exact.tau_d, rtol=1e-12)
    np.testing.assert_allclose(stencil.tau_d_dot, exact.tau_d_dot, rtol=1e-8)
    np.testing.assert_allclose(stencil.tau_d_ddot, exact.tau_d_ddot, rtol=1e-7)


class ToyDynamicsWithTwin(ToyDynamics):
    """The toy rail with its symbolic twin: ID = M q̈ + G q from its energies (T = ½q̇ᵀMq̇, U = ½qᵀGq)."""

    def expressions(self, ca, q, v):
        from flexcert.sim.expressions import energy_inverse_dynamics, numbers_key

        T = 0.5 * ca.dot(v, ca.mtimes(ca.DM(self.M), v))
        U = 0.5 * ca.dot(q, ca.mtimes(ca.DM(self.G), q))
        return energy_inverse_dynamics(ca, T, U, q, v), None, "toy-rail:" + numbers_key(self.M, self.G)


class ToyTaskWithTwin(ToyTask):
    def expression(self, ca, q, frame):
        return ca.mtimes(ca.DM(self.A), q), "toy-linear"


@pytest.mark.skipif(sim.codegen.compiler() is None, reason="no C compiler")
def test_a_new_backend_and_task_with_their_twins_get_the_compiled_loop():
    """Two classes defined here, nothing registered: with ``expressions``/``expression`` the plant runs in the
    compiled closed loop (and the sampled plant in C), on the trajectory of the Python path without them."""
    gains = sim.GainSet(np.diag([400.0, 300.0]), np.diag([40.0, 30.0]), [60.0, 60.0], [-18000.0, -28000.0])
    scenario = sim.Scenario(sim.ConstantTarget([0.05, 0.02]), [0.0, 0.0], 0.5, samples=51, theta0=[0.01, -0.01])
    results = {}
    for twin in (True, False):
        dyn, task = (ToyDynamicsWithTwin(), ToyTaskWithTwin()) if twin else (ToyDynamics(), ToyTask())
        plant = sim.FlexiblePlant(dyn, task, [4000.0, 3000.0], [0.2, 0.1])
        for timing in (sim.Timing(), sim.Timing(1000.0, 1)):
            results[twin, timing.continuous] = sim.simulate(plant, sim.make_controller("decoupling", plant, gains,
                                                                                         timing), scenario)
    assert results[True, True].rhs.startswith("casadi-compiled")
    assert results[True, False].rhs.startswith("casadi-compiled: the plant between samples")
    assert results[False, True].rhs.startswith("python") and results[False, False].rhs.startswith("python")
    for continuous in (True, False):
        a, b = results[True, continuous], results[False, continuous]
        assert a.success and b.success
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-8 * np.abs(b.q).max())


class NoFeedforward(sim.Decoupling):
    """A law of its own: the decoupling controller (11) without the τ̈_d feedforward (written once, here)."""

    name = "no-feedforward"

    @staticmethod
    def law(tau_d, tau_d_dot, tau_d_ddot, tau, tau_dot, Ks, Kt, scale, mul):
        return tau_d + scale(-mul(Ks, tau_dot - tau_d_dot) - mul(Kt, tau - tau_d))


def test_a_new_law_written_once_gets_the_compiled_loop_and_the_linearizations(single_joint, monkeypatch):
    """One class with a ``law``, registered: the simulator compiles it (the same trajectory as its Python output),
    and its linearization, the controller's own and the implemented loop's (tuning.feedback_matrix), agree with
    a finite-difference Jacobian of the nonlinear loop, and differ from the decoupling law's."""
    from flexcert.sim import closed_loop

    monkeypatch.setitem(sim.CONTROLLERS, NoFeedforward.name, NoFeedforward)
    gains = table1_gains()
    scenario = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.2, samples=41, theta0=[0.1575])
    compiled = sim.simulate(single_joint, sim.make_controller("no-feedforward", single_joint, gains), scenario)
    with monkeypatch.context() as m:
        m.setattr(closed_loop, "closed_loop_function", lambda *a: None)
        python = sim.simulate(single_joint, sim.make_controller("no-feedforward", single_joint, gains), scenario)
    assert compiled.rhs.startswith("casadi") and python.rhs.startswith("python")
    np.testing.assert_allclose(compiled.q, python.q, rtol=0, atol=1e-9)
    q_eq = np.array([0.2])
    own = tuning.linearized_closed_loop(single_joint, gains, "no-feedforward", q_eq)
    implemented = tuning.implemented_loop(single_joint, gains, "no-feedforward", q_eq)
    # the nonlinear loop's Jacobian at its rest state, by central differences of the controller's output
    ctl = sim.make_controller("no-feedforward", single_joint, gains)
    rest = sim.Scenario(sim.ConstantTarget(single_joint.task_position(q_eq)), q_eq, 1.0)
    K, B = single_joint.K, single_joint.B

    def rate(x):
        q, v, tau, tau_dot = x[:1], x[1:2], x[2:3], x[3:4]
        tau_m = ctl.output(0.0, sim.Measurement(q, v, tau, tau_dot), rest).tau_m
        qdd = single_joint.forward_dynamics(q, v, tau)
        theta_dd = (tau_m - tau) / B
        return np.concatenate([v, qdd, tau_dot, K * (theta_dd - qdd)])

    x0 = np.concatenate([q_eq, [0.0], single_joint.gravity(q_eq), [0.0]])
    h = 1e-6 * np.maximum(1.0, np.abs(x0))
    numeric = np.column_stack([(rate(x0 + h[k] * e) - rate(x0 - h[k] * e)) / (2 * h[k]) for k, e in
                               enumerate(np.eye(4))])
    np.testing.assert_allclose(own, numeric, rtol=1e-5, atol=1e-5 * np.abs(numeric).max())
    np.testing.assert_allclose(implemented, own, rtol=1e-12, atol=1e-12 * np.abs(own).max())
    decoupling = tuning.linearized_closed_loop(single_joint, gains, "decoupling", q_eq)
    assert np.abs(own - decoupling).max() > 1e-3 * np.abs(decoupling).max()


def test_model_error_has_one_home():
    """PlantError and Interval live in sim (beside true_plant, which builds a point of them); tuning's names are the
    same classes, and the certificate accepts them from either."""
    assert tuning.PlantError is sim.PlantError and tuning.Interval is sim.Interval
    assert sim.PlantError.__module__ == "flexcert.sim.plant"
    error = sim.PlantError(stiffness_scale=0.9, link_mass_scale=1.2)
    model = sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)
    plant, ref = error.plant(model), sim.true_plant(model, 0.9, link_mass_scale=1.2)
    np.testing.assert_array_equal(plant.K, ref.K)
    np.testing.assert_array_equal(plant.mass_matrix([0.3]), ref.mass_matrix([0.3]))


def test_a_registered_subclass_with_its_own_output_is_simulated_by_that_output(single_joint, monkeypatch):
    """From review: the compiled loop is built from the class's law, so a subclass that changes ``output`` (here a
    saturation) and inherits the law was simulated with the parent's law. It now takes the Python path, which
    calls its output, and says why."""
    from flexcert.sim import closed_loop

    class Clipped(sim.Decoupling):
        name = "clipped"

        def output(self, t, m, scenario):
            out = super().output(t, m, scenario)
            return sim.ControlOutput(np.clip(out.tau_m, -9.0, 9.0), out.tau_ext, out.F_ext, out.qddot, out.tau_d)

    monkeypatch.setitem(sim.CONTROLLERS, Clipped.name, Clipped)
    assert not sim.output_is_law(Clipped) and sim.output_is_law(NoFeedforward) and sim.output_is_law(sim.Decoupling)
    scenario = sim.Scenario(sim.ConstantTarget([0.17453]), [0.15708], 0.2, samples=41)
    clipped = sim.simulate(single_joint, sim.make_controller("clipped", single_joint, table1_gains()), scenario)
    assert clipped.rhs == "python: the controller Clipped computes its output otherwise than by its law"
    free = sim.simulate(single_joint, sim.Decoupling(single_joint, table1_gains()), scenario)
    assert np.abs(clipped.q - free.q).max() > 1e-3                      # the clip binds: another motion
    with monkeypatch.context() as m:
        m.setattr(closed_loop, "closed_loop_function", lambda *a: None)
        again = sim.simulate(single_joint, sim.make_controller("clipped", single_joint, table1_gains()), scenario)
        np.testing.assert_array_equal(again.q, clipped.q)


@pytest.mark.parametrize("law", ["sp-clone", "no-feedforward"])
def test_only_the_decoupling_law_gets_the_continuous_certificate(single_joint, monkeypatch, law):
    """From review: any registered law but "singular-perturbation" went down the decoupling path (the LMI of (13),
    UGAS). A law other than (11) itself gets the implemented loop's certificate, as (10) does."""
    class SPClone(sim.SingularPerturbation):
        name = "sp-clone"

    cls = {"sp-clone": SPClone, "no-feedforward": NoFeedforward}[law]
    monkeypatch.setitem(sim.CONTROLLERS, cls.name, cls)
    assert not sim.has_cascade_certificate(cls) and sim.has_cascade_certificate(sim.Decoupling)
    region = verify.Box([-1.0], [1.0], samples=50)
    cert = verify.certify(single_joint, table1_gains(), region, controller=law, implemented_cells=200)
    sp = verify.certify(single_joint, table1_gains(), region, controller="singular-perturbation",
                        implemented_cells=200)
    assert cert.lmi.status == "not_run" and cert.P is None and cert.implemented is not None
    assert [g.split(":")[0] for g in (s.text for s in cert.guarantees)] == [g.split(":")[0] for g in (s.text for s in sp.guarantees)]
    assert all(g.startswith(("Implemented loop", "Evidence only")) for g in (s.text for s in cert.guarantees))
    assert f"the {law} " in cert.guarantees[0].text and "No UGAS, passivity or error bound is claimed" in cert.guarantees[0].text
