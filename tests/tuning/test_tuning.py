import math
import warnings

import numpy as np
import pytest

from flexcert import sim
from flexcert import tuning
from helpers import table1_gains

TABLE1 = dict(torque_bandwidth_hz=18.0, torque_damping_ratio=0.2, impedance_bandwidth_hz=3.5,
              impedance_damping_ratio=0.7, nominal_q=[0.1745])


def tune_quiet(robot, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tuning.TuningWarning)
        return tuning.tune(robot, **kw)


def test_table1_maps_to_the_paper_formulas(single_joint):
    with pytest.warns(tuning.TuningWarning, match="K_t < 0"):
        g = tuning.tune(single_joint, **TABLE1)
    wq, wz = 2 * math.pi * 3.5, 2 * math.pi * 18.0
    # by hand: k_d = m ω_q², d_d = 2 m ξ_q ω_q, K_s = 2 ξ_z ω_z, K_t = ω_z² − k/b
    assert g.Kd[0, 0] == pytest.approx(2.5 * wq ** 2, rel=1e-12) == pytest.approx(1209.0265, rel=1e-7)
    assert g.Dd[0, 0] == pytest.approx(2 * 2.5 * 0.7 * wq, rel=1e-12) == pytest.approx(76.9690, rel=1e-6)
    assert g.Ks[0, 0] == pytest.approx(2 * 0.2 * wz, rel=1e-12) == pytest.approx(45.2389, rel=1e-6)
    assert g.Kt[0, 0] == pytest.approx(wz ** 2 - 12000 / 0.5, rel=1e-12) == pytest.approx(-11208.99, rel=1e-6)


def test_decoupled_poles_are_exactly_the_spec(single_joint):
    g = tune_quiet(single_joint, **TABLE1)
    poles = np.sort_complex(np.linalg.eigvals(tuning.linearized_closed_loop(single_joint, g, "decoupling", [0.1745])))
    wq, wz = 2 * math.pi * 3.5, 2 * math.pi * 18.0
    expected = np.sort_complex(np.concatenate([np.roots([1, 2 * 0.7 * wq, wq ** 2]), np.roots([1, 2 * 0.2 * wz, wz ** 2])]))
    np.testing.assert_allclose(poles, expected, rtol=1e-9)


def test_linearization_matches_the_simulator(single_joint):
    """The analytic linearization agrees with a finite-difference Jacobian of the simulator's closed loop."""
    g = table1_gains(wq_hz=5.0)
    q_eq = np.array([0.3])
    for controller in ("singular-perturbation", "decoupling"):
        A = tuning.linearized_closed_loop(single_joint, g, controller, q_eq)
        # the simulator's right-hand side, in (q, q̇, τ, τ̇) coordinates, by central differences
        target = sim.ConstantTarget(q_eq)
        K, B = single_joint.K, single_joint.B

        def f(x):
            q, v, tau, taud = x[:1], x[1:2], x[2:3], x[3:4]
            qdd = single_joint.forward_dynamics(q, v, tau)
            if controller == "decoupling":
                j = sim.desired_torque_jet(single_joint, g, target, sim.NoForce(), 0.0, q, v, tau, taud)
                u = sim.decoupling_torque_control(single_joint, g, j.tau_d, j.tau_d_ddot, tau - j.tau_d, taud - j.tau_d_dot)
            else:
                td = sim.desired_torque(single_joint, g, q, v, target.jet(0.0), True)
                u = sim.singular_perturbation_torque_control(single_joint, g, td, taud, tau - td)
            tau_ddot = K / B * (u - tau)
            return np.concatenate([v, qdd, taud, tau_ddot])

        x0 = np.concatenate([q_eq, [0.0], single_joint.gravity(q_eq), [0.0]])
        h = np.array([1e-6, 1e-5, 1e-3, 1e-1])
        Jfd = np.column_stack([(f(x0 + hi * e) - f(x0 - hi * e)) / (2 * hi) for hi, e in zip(h, np.eye(4))])
        np.testing.assert_allclose(A, Jfd, rtol=1e-5, atol=1e-5 * np.abs(A).max())


@pytest.mark.heavy
def test_sp_limit_between_3_5_and_6_hz_and_agrees_with_simulation(single_joint):
    def make(bw):
        return tune_quiet(single_joint, **{**TABLE1, "impedance_bandwidth_hz": bw})

    lim = tuning.sp_stability_limit(single_joint, make, [3.5], [0.1745])
    f_lim = lim.limit_hz[0]
    assert 3.5 < f_lim < 6.0
    # the decoupling controller stays stable over the whole scan
    assert max(lim.decoupling_max_real) < 0
    step = sim.Scenario(sim.ConstantTarget([np.deg2rad(10)]), [np.deg2rad(9)], 4.0, samples=201)
    below = sim.simulate(single_joint, sim.make_controller("singular-perturbation", single_joint, make(0.9 * f_lim)),
                         step, ideal=False)
    above = sim.simulate(single_joint, sim.make_controller("singular-perturbation", single_joint, make(1.1 * f_lim)),
                         step, ideal=False)
    assert below.success and not below.diverged
    assert above.diverged


def planar_2r_cartesian():
    return sim.planar_2r(task="cartesian")


def achieved_task_damping(Kd, Dd, Lam):
    """ξ and ω of each mode of Λ ë + D ė + K e = 0 (state-space eigenvalues)."""
    m = Kd.shape[0]
    A = np.block([[np.zeros((m, m)), np.eye(m)], [-np.linalg.solve(Lam, Kd), -np.linalg.solve(Lam, Dd)]])
    ev = [p for p in np.linalg.eigvals(A) if p.imag > 1e-9]
    return sorted(-p.real / abs(p) for p in ev), sorted(abs(p) for p in ev)


def test_cartesian_double_diagonalization_hits_the_specified_ratio():
    robot = planar_2r_cartesian()
    q_nom = np.array([0.3, 0.8])
    Lam = robot.task_inertia(q_nom)
    assert abs(Lam[0, 1]) > 0.5 * abs(Lam[0, 0])                   # non-diagonal, non-unit inertia
    K = np.array([[900.0, 150.0], [150.0, 600.0]])
    D = tuning.damping_for_stiffness(K, Lam, [0.7, 0.7])
    xi, _ = achieved_task_damping(K, D, Lam)
    np.testing.assert_allclose(xi, [0.7, 0.7], rtol=1e-9)
    # the unit-mass recipe D = 2√K misses the spec
    w, V = np.linalg.eigh(K)
    D_naive = 2 * 0.7 * V @ np.diag(np.sqrt(w)) @ V.T
    xi_naive, _ = achieved_task_damping(K, D_naive, Lam)
    assert max(abs(x - 0.7) for x in xi_naive) > 0.05


def test_cartesian_bandwidth_spec_is_achieved_at_the_nominal_pose():
    robot = planar_2r_cartesian()
    q_nom = [0.2, 1.4]
    g = tune_quiet(robot, torque_bandwidth_hz=18.0, torque_damping_ratio=0.3, impedance_bandwidth_hz=[2.0, 4.0],
                   impedance_damping_ratio=[0.7, 0.9], nominal_q=q_nom)
    modes = tuning.achieved_modes(robot, g, q_nom)
    got = sorted((round(m["omega_hz"], 9), round(m["damping_ratio"], 9)) for m in modes)
    assert got[:2] == [(2.0, 0.7), (4.0, 0.9)]
    assert all(m["omega_hz"] == pytest.approx(18.0, rel=1e-9) for m in modes[2:])


def test_configuration_dependent_damping_follows_the_inertia():
    robot = planar_2r_cartesian()
    g = tune_quiet(robot, torque_bandwidth_hz=18.0, torque_damping_ratio=0.3, impedance_bandwidth_hz=3.0,
                   impedance_damping_ratio=0.7, nominal_q=[0.2, 1.4], configuration_dependent_damping=True)
    q = np.array([0.5, 0.9])
    xi, _ = achieved_task_damping(g.Kd, g.damping(q), robot.task_inertia(q))
    np.testing.assert_allclose(xi, [0.7, 0.7], rtol=1e-9)
    assert not np.allclose(g.damping(q), g.Dd)


def test_rate_limit_refuses_an_unrealisable_torque_bandwidth(single_joint):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tuning.TuningWarning)
        tuning.torque_loop_gains(single_joint, 18.0, 0.2, rate_hz=3000.0)
        with pytest.raises(sim.InputError, match="^bandwidth_hz: not realisable at the controller rate 60 Hz"):
            tuning.torque_loop_gains(single_joint, 18.0, 0.2, rate_hz=60.0)


@pytest.mark.parametrize("kwargs, field", [
    (dict(torque_bandwidth_hz=-1.0), "torque_bandwidth_hz"),
    (dict(torque_damping_ratio=0.0), "torque_damping_ratio"),
    (dict(impedance_bandwidth_hz=[3.5, 2.0]), "impedance_bandwidth_hz"),
    (dict(impedance_damping_ratio=-0.7), "impedance_damping_ratio"),
    (dict(nominal_q=[0.1, 0.2]), "nominal_q"),
])
def test_bad_specs_name_the_field(single_joint, kwargs, field):
    with pytest.raises(sim.InputError, match=f"^{field}: "):
        tune_quiet(single_joint, **{**TABLE1, **kwargs})


@pytest.mark.parametrize("q, singular", [([0.4, 0.0], True), ([0.4, 1e-9], True), ([0.4, 0.8], False)])
def test_a_singular_nominal_pose_is_refused_naming_it(q, singular):
    """The 2R's Jacobian is singular with the elbow straight (σ_min = l₁l₂|sin q₂| / σ_max, by hand)."""
    robot = sim.planar_2r(task="cartesian")
    J = robot.task_jacobian(np.array(q))
    assert abs(abs(np.linalg.det(J)) - 0.5 * 0.4 * abs(math.sin(q[1]))) < 1e-15
    kwargs = dict(impedance_bandwidth_hz=2.0, impedance_damping_ratio=0.7, torque_bandwidth_hz=20.0,
                  torque_damping_ratio=0.3, nominal_q=q)
    if singular:
        with pytest.raises(sim.InputError, match=r"nominal_q: the pose q = \[0\.4, .*\] is singular \(σ_min\(J\) = "):
            tuning.tune(robot, **kwargs)
    else:
        assert np.all(np.linalg.eigvalsh(tuning.tune(robot, **kwargs).Kd) > 0)
