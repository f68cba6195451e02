"""Exact jets by automatic differentiation (sim/autodiff.py): the model's expressions, the jets
against sympy and against the differences' error bound, forces, fallback and compiled code."""

import numpy as np
import pytest

from flexcert import sim
from flexcert.sim import autodiff
from flexcert.sim.autodiff import symbolic_model
from helpers import sympy_2r_states, torque_gains, set_flexcert

pytestmark = pytest.mark.skipif(not autodiff.casadi_available(), reason="CasADi is not installed")

UR5_Q = np.array([0.1, -1.1, 1.3, -1.5, 1.4, -1.5])


def _robots():
    ur5 = sim.UrdfRobot("builtin:ur5", [15000.0, 15000.0, 10000.0, 4000.0, 4000.0, 4000.0],
                        [0.6, 0.6, 0.4, 0.12, 0.12, 0.12], "cartesian", "tool0")
    return {"ur5": ur5, "ur5-joint": sim.UrdfRobot("builtin:ur5", [15000.0] * 6, [0.5] * 6, "joint"),
            "ur5+payload": sim.true_plant(ur5, payload_mass=2.5),
            "ur5-mass-scaled": sim.true_plant(ur5, link_mass_scale=1.3),
            "planar-3r": sim.planar_3r(task="cartesian"), "planar-2r": sim.planar_2r(task="cartesian"),
            "single-joint": sim.SingleJoint(2.5, 49.05, 12000.0, 0.5)}


@pytest.mark.parametrize("name", list(_robots()))
def test_expressions_equal_the_backend(name):
    """M, g, C(q, v)w (Christoffel), x and J of the expressions against Pinocchio / the analytic models."""
    robot = _robots()[name]
    sym = symbolic_model(robot)
    rng = np.random.default_rng(7)
    n = robot.n
    for _ in range(3):
        q = (UR5_Q if n == 6 else np.zeros(n) + 0.4) + rng.normal(scale=0.2, size=n)
        v, w = rng.normal(size=n), rng.normal(size=n)
        M = robot.mass_matrix(q)
        scale = max(1.0, np.abs(M).max())
        np.testing.assert_allclose(np.asarray(sym.mass(q)), M, atol=1e-12 * scale)
        np.testing.assert_allclose(np.asarray(sym.gravity(q)).ravel(), robot.gravity(q), atol=1e-11 * scale * 10)
        np.testing.assert_allclose(np.asarray(sym.coriolis_product(q, v, w)).ravel(), robot.coriolis_matrix(q, v) @ w,
                                   atol=1e-11 * scale)
        x, J, _ = robot.kinematics(q)
        np.testing.assert_allclose(np.asarray(sym.task_map(q)).ravel(), x, atol=1e-13)
        np.testing.assert_allclose(np.asarray(sym.task_jacobian(q)), J, atol=1e-12)


def test_jets_match_sympy_to_rounding(sympy_planar_2r_cartesian):
    """Exact to 1e-11 relative, where the differences are good to about 1e-8."""
    f, robot, gains, xd = sympy_planar_2r_cartesian
    for q, v, tau, tau_dot, ref in sympy_2r_states(f, 6):
        args = (robot, gains, sim.ConstantTarget(xd), sim.NoForce(), 0.0, q, v, tau, tau_dot)
        exact = sim.desired_torque_jet(*args, method="exact")
        diff = sim.desired_torque_jet(*args, method="differences")
        assert exact.backend.startswith("casadi") and exact.step == 0.0 and diff.backend == "differences"
        for k, name in enumerate(("tau_d", "tau_d_dot", "tau_d_ddot")):
            scale = np.abs(ref[k]).max()
            assert np.abs(getattr(exact, name) - ref[k]).max() <= 1e-11 * scale, name
        err_exact = np.abs(exact.tau_d_ddot - ref[2]).max()
        err_diff = np.abs(diff.tau_d_ddot - ref[2]).max()
        bound = sim.desired_torque_jet_error(*args)["tau_d_ddot"]
        assert err_diff <= max(bound, 1e-9 * np.abs(ref[2]).max())      # the old stencils' error bound holds
        assert err_exact < 1e-2 * max(err_diff, 1e-300) or err_exact < 1e-12 * np.abs(ref[2]).max()


@pytest.mark.parametrize("traj", ["set-point", "tracking"])
def test_ur5_jets_agree_with_the_differences_within_their_error(traj):
    robot = _robots()["ur5"]
    rng = np.random.default_rng(3)
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.0] * 6, [0.0] * 6)
    x0 = robot.task_position(UR5_Q)
    trajectory = sim.ConstantTarget(x0 + 0.02) if traj == "set-point" else sim.RestToRest(x0, x0 + 0.05, 0.5, 0.0)
    q, v = UR5_Q + rng.normal(scale=0.05, size=6), rng.normal(size=6)
    tau, tau_dot = robot.gravity(q) + rng.normal(scale=5, size=6), rng.normal(scale=200, size=6)
    args = (robot, gains, trajectory, sim.NoForce(), 0.21, q, v, tau, tau_dot)
    exact = sim.desired_torque_jet(*args, method="exact")
    diff = sim.desired_torque_jet(*args, method="differences")
    err = sim.desired_torque_jet_error(*args)
    np.testing.assert_allclose(exact.tau_d, sim.desired_torque(robot, gains, q, v, trajectory.jet(0.21)), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(exact.qddot, robot.forward_dynamics(q, v, tau), rtol=1e-12, atol=1e-12)
    assert np.abs(exact.tau_d_dot - diff.tau_d_dot).max() <= 3 * err["tau_d_dot"] + 1e-12
    assert np.abs(exact.tau_d_ddot - diff.tau_d_ddot).max() <= 3 * err["tau_d_ddot"] + 1e-10


@pytest.mark.parametrize("force", ["wall", "pulse", "random"])
def test_force_jets_agree_with_the_differences(force):
    robot = _robots()["planar-2r"]
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.0, 45.0], [-7000.0, -3000.0])
    q, v = np.array([0.2, 1.4]), np.array([0.3, -0.2])
    x = robot.task_position(q)
    forces = {"wall": sim.PassiveWall([-1.0, 0.0], offset=-(x[0] - 0.003), stiffness=5000.0, damping=200.0),
              "pulse": sim.ForcePulse([3.0, -2.0], 0.1, 0.3, 0.05), "random": sim.SmoothRandomForce(2, 4.0)}
    f = forces[force]
    if force == "wall":
        assert f.penetration(x) > f.onset                      # in contact, on the smooth branch
    tau, tau_dot = robot.gravity(q) + np.array([3.0, -1.0]), np.array([40.0, -25.0])
    args = (robot, gains, sim.ConstantTarget(x + 0.01), f, 0.12, q, v, tau, tau_dot)
    exact = sim.desired_torque_jet(*args, method="exact")
    diff = sim.desired_torque_jet(*args, method="differences")
    err = sim.desired_torque_jet_error(*args)
    np.testing.assert_allclose(exact.F_ext, diff.F_ext, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(exact.tau_ext, diff.tau_ext, rtol=1e-13, atol=1e-12)
    scale = np.abs(diff.qdddot).max()
    assert np.abs(exact.qdddot - diff.qdddot).max() <= 1e-6 * scale          # q⃛ of the differences: ~1e-9
    assert np.abs(exact.tau_d_ddot - diff.tau_d_ddot).max() <= 3 * err["tau_d_ddot"] + 1e-9 * np.abs(exact.tau_d_ddot).max()


def test_unsupported_cases_fall_back_to_differences_and_say_why():
    robot = _robots()["planar-2r"]
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.0, 45.0], [-7000.0, -3000.0],
                        damping_of_q=lambda q: np.diag([60.0, 60.0 + q[0] ** 2]))
    assert "configuration-dependent" in autodiff.jet_support(robot, gains, sim.NoForce())
    args = (robot, gains, sim.ConstantTarget([0.5, 0.45]), sim.NoForce(), 0.0, np.array([0.2, 1.4]), np.zeros(2),
            np.zeros(2), np.zeros(2))
    assert sim.desired_torque_jet(*args).backend == "differences"
    with pytest.raises(sim.InputError, match="jets: no exact jets here: a configuration-dependent D_d"):
        sim.desired_torque_jet(*args, method="exact")


def test_unknown_jet_method_is_an_input_error():
    """Configured by a parameter (``jets``) or, at the command line, by FLEXCERT_JETS: each refused by its name."""
    with pytest.raises(sim.InputError, match="^FLEXCERT_JETS: expected one of auto, exact, differences, got 'fast'"):
        sim.from_environment({"FLEXCERT_JETS": "fast"})
    with pytest.raises(sim.InputError, match="^jets: expected one of auto, exact, differences, got 'fast'"):
        sim.configure(jets="fast")
    assert sim.jet_method() == "auto"


@pytest.mark.skipif(autodiff.compiler() is None, reason="no C compiler")
def test_compiled_code_equals_the_evaluator_and_is_cached(monkeypatch, tmp_path):
    set_flexcert(monkeypatch, cache=str(tmp_path))
    robot = _robots()["planar-3r"]
    sym = symbolic_model(robot)
    compiled = autodiff.TorqueJetFunction(sym, "none", True)
    evaluator = autodiff.TorqueJetFunction(sym, "none", True, compile_code=False)
    assert compiled.backend == "casadi-compiled" and evaluator.backend == "casadi"
    libs = sorted((tmp_path / "casadi").glob("*.so"))
    assert libs
    stamps = [p.stat().st_mtime_ns for p in libs]
    rng = np.random.default_rng(0)
    q, v = rng.normal(size=3), rng.normal(size=3)
    X = rng.normal(size=(5, 3))
    args = (robot, q, v, rng.normal(size=3), rng.normal(size=3), X, np.zeros(3), np.zeros(3), np.zeros(7),
            np.diag([900.0, 900.0, 50.0]), np.diag([60.0, 60.0, 4.0]))
    for a, b in zip(compiled(*args), evaluator(*args)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))
    again = autodiff.TorqueJetFunction(sym, "none", True)          # from the cache: nothing recompiled
    assert again.backend == "casadi-compiled"
    assert [p.stat().st_mtime_ns for p in sorted((tmp_path / "casadi").glob("*.so"))] == stamps


def test_without_a_compiler_the_evaluator_runs(monkeypatch):
    set_flexcert(monkeypatch, compile=False)
    fn = autodiff.TorqueJetFunction(symbolic_model(_robots()["single-joint"]), "none", False)
    assert fn.backend == "casadi" and autodiff.compiler() is None


# -- the done-when figures of the exact/fast issue --------------------------------------------------------------

@pytest.mark.heavy
def test_ur5_step_with_a_real_torque_error_has_a_cascade_residual_below_1e_9(ur5_cartesian):
    robot = ur5_cartesian
    gains = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.4] * 6,
                        [-9208.8] * 3 + [-17542.1] * 3)
    q0 = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    target = robot.task_position(q0) + np.array([0.03, -0.02, 0.02, 0.05, -0.03, 0.04])
    sc = sim.Scenario(sim.ConstantTarget(target), q0, 0.4, torque_offset=[8.0, -6.0, 5.0, 2.0, -2.0, 1.5], samples=201)
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    assert res.success and res.jets["backend"].startswith("casadi")
    assert np.linalg.norm(res.z[0]) > 10.0
    assert sim.cascade_residual(res, robot, gains).residual < 1e-9


def test_2r_pushing_into_a_wall_has_a_cascade_residual_below_1e_7():
    robot = sim.planar_2r(task="cartesian")
    Ks, Kt = torque_gains(robot, 18.0, 0.2)
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], Ks, Kt)
    q0 = np.array([0.2, 1.4])
    x0 = robot.task_position(q0)
    wall = sim.PassiveWall([-1.0, 0.0], offset=-(x0[0] + 0.02), stiffness=5000.0, damping=200.0)
    sc = sim.Scenario(sim.ConstantTarget(x0 + [0.06, 0.0]), q0, 1.0, force=wall, samples=1001)
    res = sim.simulate(robot, sim.Decoupling(robot, gains), sc, ideal=False)
    assert max(wall.penetration(x) for x in res.x) > 1e-3 and res.jets["backend"].startswith("casadi")
    assert sim.cascade_residual(res, robot, gains).residual < 1e-7


@pytest.mark.parametrize("name, traj", [("ur5", "set-point"), ("ur5", "tracking"), ("planar-3r", "tracking")])
def test_compiled_desired_torque_equals_21(name, traj):
    """The divergence event's τ_d (compiled expressions) is (21) itself."""
    robot = _robots()[name]
    n, m = robot.n, robot.task_dim
    rng = np.random.default_rng(9)
    q = (UR5_Q if n == 6 else np.array([0.2, 1.2, -0.6])) + rng.normal(scale=0.05, size=n)
    v = rng.normal(size=n)
    gains = sim.GainSet(np.diag(rng.uniform(50, 1500, m)), np.diag(rng.uniform(2, 90, m)), [75.0] * n, [0.0] * n)
    x0 = robot.task_position(q)
    trajectory = sim.ConstantTarget(x0 + 0.02) if traj == "set-point" else sim.RestToRest(x0, x0 + 0.05, 0.5)
    tau_d = autodiff.exact_desired_torque(robot, gains, trajectory, sim.NoForce(), 0.2, q, v)
    np.testing.assert_allclose(tau_d, sim.desired_torque(robot, gains, q, v, trajectory.jet(0.2)), rtol=1e-12,
                               atol=1e-11)


def _rate_cases():
    ur5, planar = _robots()["ur5"], _robots()["planar-2r"]
    g6 = sim.GainSet(np.diag([1500.0] * 3 + [60.0] * 3), np.diag([90.0] * 3 + [3.0] * 3), [75.0] * 6, [0.0] * 6)
    g2 = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.0, 45.0], [-7000.0, -3000.0])
    x6, q2 = ur5.task_position(UR5_Q), np.array([0.2, 1.4])
    x2 = planar.task_position(q2)
    wall = sim.PassiveWall([-1.0, 0.0], offset=-(x2[0] - 0.003), stiffness=5000.0, damping=200.0)
    return {"ur5-tracking": (ur5, g6, sim.RestToRest(x6, x6 + 0.05, 0.5, 0.0), sim.NoForce(), UR5_Q),
            "ur5-set-point": (ur5, g6, sim.ConstantTarget(x6 + 0.02), sim.NoForce(), UR5_Q),
            "planar-wall-tracking": (planar, g2, sim.RestToRest(x2, x2 + 0.01, 0.4, 0.0), wall, q2),
            "planar-pulse": (planar, g2, sim.RestToRest(x2, x2 + 0.01, 0.4, 0.0),
                             sim.ForcePulse([3.0, -2.0], 0.1, 0.3, 0.05), q2),
            "single-joint": (_robots()["single-joint"], sim.GainSet([300.0], [20.0], [45.0], [-7000.0]),
                             sim.RestToRest([0.2], [0.3], 0.4, 0.0), sim.NoForce(), np.array([0.2]))}


@pytest.mark.parametrize("name", list(_rate_cases()))
def test_the_batch_torque_rates_equal_the_jets(name):
    """τ̇_d at many states in one batch (the simulator's post-processing) equals the per-state jet's τ̇_d, which uses
    the true q⃛ and ä: so τ̇_d does not depend on them, as the batch assumes (a wrong weight on either fails here)."""
    robot, gains, traj, force, q0 = _rate_cases()[name]
    rng = np.random.default_rng(11)
    n, P = robot.n, 7
    times = np.linspace(0.05, 0.35, P)
    qs = q0 + rng.normal(scale=0.03, size=(P, n))
    vs, tau_dots = rng.normal(size=(P, n)), rng.normal(scale=200, size=(P, n))
    taus = np.array([robot.gravity(q) for q in qs]) + rng.normal(scale=5, size=(P, n))
    Xs = np.array([traj.jet(t) for t in times])
    rates = autodiff.exact_torque_rates(robot, gains, traj, force, times, qs, vs, taus, Xs)
    for k in range(P):
        jet = sim.desired_torque_jet(robot, gains, traj, force, times[k], qs[k], vs[k], taus[k], tau_dots[k],
                                     method="exact")
        assert np.abs(jet.qdddot).max() > 1.0 and np.abs(jet.tau_d_dot).max() > 1e-3
        np.testing.assert_allclose(rates[k], jet.tau_d_dot, rtol=1e-12, atol=1e-12 * np.abs(jet.tau_d_dot).max())
