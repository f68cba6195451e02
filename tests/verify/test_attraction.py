"""The region of attraction: c* is a lower bound of the boundary minimum, and wrapped errors that can jump are refused."""

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.sim import InputError
from flexcert.verify.attraction import region_of_attraction

GAINS_2R = dict(Kd=[900.0, 900.0], Dd=[60.0, 60.0], Ks=[45.24, 45.24], Kt=[-7209.0, -3876.0])


def _gains():
    return sim.GainSet(GAINS_2R["Kd"], GAINS_2R["Dd"], GAINS_2R["Ks"], GAINS_2R["Kt"])


def _boundary_min_by_grid(robot, gains, lo, hi, xd, points=4001):
    best = np.inf
    n = lo.size
    for k in range(n):
        for side in (lo[k], hi[k]):
            grids = np.meshgrid(*[np.linspace(lo[j], hi[j], points if n == 2 else 61) if j != k else [side]
                                  for j in range(n)], indexing="ij")
            qs = np.stack([g.ravel() for g in grids], axis=1)
            x, _ = robot.kinematics_batch(qs)
            e = robot.task_error(x, np.broadcast_to(xd, x.shape))
            best = min(best, float((0.5 * np.einsum("ni,ij,nj->n", e, gains.Kd, e)).min()))
    return best


@pytest.mark.parametrize("task,lo,hi", [("cartesian", [-0.6, 0.6], [0.9, 2.2]), ("cartesian", [0.1, 0.3], [0.4, 1.0])])
def test_c_star_is_a_tight_lower_bound_of_the_boundary_minimum(task, lo, hi):
    robot = sim.planar_2r(task=task)
    gains = _gains()
    region = verify.Region(lo, hi, samples=300)
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "certified" and cert.coverage == "box"
    att = cert.attraction
    ref = _boundary_min_by_grid(robot, gains, region.q_min, region.q_max, np.array(att["target_x"]))
    assert att["c_star"] <= ref <= att["c_upper"] + 1e-12
    assert att["c_star"] >= 0.5 * ref                      # branch and bound stops within a factor 2
    assert att["max_position_error"] == pytest.approx(np.sqrt(2 * att["c_star"] / 900.0), rel=1e-12)
    assert any(g.startswith("Region of attraction: for the set point") for g in cert.guarantees)


@pytest.mark.parametrize("half", [0.02, 0.1])
def test_directional_lower_bound_holds_on_ur5_cells(half):
    """‖K_d^½e(q)‖ ≥ the cell's directional lower bound at corners and inner points of the cell; a cell
    near the target has a bound ≤ 0 (nothing is claimed there), one far from it a positive one."""
    from flexcert.verify.attraction import _directional_lower, _errors

    robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "cartesian", "tool0")
    Kd = np.diag([1500.0] * 3 + [60.0] * 3)
    K_half = np.sqrt(Kd)
    qd = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    xd = robot.kinematics_batch(qd[None])[0][0]
    rng = np.random.default_rng(6)
    c = qd + rng.uniform(-0.3, 0.3, (20, 6))
    h = np.full((20, 6), half)
    norm, lower = _directional_lower(robot, c, h, xd, K_half)
    for b in range(20):
        d = h[b] * rng.choice([-1.0, 1.0], (40, 6)) * np.where(rng.random((40, 1)) < 0.5, 1.0, rng.random((40, 6)))
        e = _errors(robot, c[b] + d, xd) @ K_half.T
        assert np.linalg.norm(e, axis=1).min() >= lower[b]
    assert np.all(lower < norm)
    if half == 0.02:                                        # small cells lose little: the bound is not loose
        assert np.median(lower / norm) > 0.8
    near, _ = _directional_lower(robot, qd[None], np.full((1, 6), 0.05), xd, K_half)
    assert near[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.heavy
def test_a_start_inside_the_region_of_attraction_stays_in_the_box():
    robot = sim.planar_2r(task="cartesian")
    gains = _gains()
    region = verify.Region([-0.6, 0.6], [0.9, 2.2], samples=300)
    cert = verify.certify(robot, gains, region)
    att = cert.attraction
    # a start at rest on the target with 95 % of the admitted torque error: the simulated motion stays in R
    qd = np.array(att["target_q"])
    for direction in (np.array([0.6, -0.8]), np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        z0 = 0.95 * att["max_torque_error"] * direction
        scenario = sim.Scenario(sim.ConstantTarget(att["target_x"]), qd, 0.6, samples=300,
                                theta0=qd + (robot.gravity(qd) + z0) / robot.K)
        res = sim.simulate(robot, gains, "decoupling", scenario)
        np.testing.assert_allclose(res.tau[0] - robot.gravity(qd), z0, rtol=1e-9, atol=1e-9)
        assert np.all(res.q >= region.q_min) and np.all(res.q <= region.q_max)


def test_a_target_outside_the_box_is_an_input_error():
    robot = sim.planar_2r(task="cartesian")
    with pytest.raises(InputError, match="target_q"):
        verify.certify(robot, _gains(), verify.Region([-0.6, 0.6], [0.9, 2.2], samples=10), target_q=[2.0, 1.0])
    with pytest.raises(InputError, match="target_q: expected 2 numbers"):
        verify.certify(robot, _gains(), verify.Region([-0.6, 0.6], [0.9, 2.2], samples=10), target_q=[0.1])


def test_a_box_whose_wrapped_angle_error_can_jump_is_refused():
    # planar 3R pose task: the frame angle Σq ranges over more than 2π on this box, so its wrapped error jumps
    robot = sim.planar_3r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0, 40.0], [60.0, 60.0, 4.0], [45.24] * 3, [-7209.0, -3876.0, -4000.0])
    region = verify.Region([0.0, 0.4, -3.2], [0.3, 1.0, 3.2], samples=200)
    att = region_of_attraction(robot, gains, region, np.eye(6))
    assert att.c_star is None and att.error_continuous is False and "jumps by about 2π" in att.reason


def test_a_fixed_coordinate_has_no_region_of_attraction():
    robot = sim.planar_2r(task="cartesian")
    att = region_of_attraction(robot, _gains(), verify.Region([0.3, 0.6], [0.3, 2.2]), np.eye(4))
    assert att.c_star is None and "no interior" in att.reason


@pytest.mark.heavy
def test_certify_refuses_a_box_whose_wrapped_error_jumps():
    robot = sim.planar_3r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0, 40.0], [60.0, 60.0, 4.0], [45.24] * 3, [-7209.0, -3876.0, -4000.0])
    # κ = 1: the box coverage passes with a margin (2e-3; 3.5e-5 at the default κ = 0.2, where the solver's
    # last digits decide), so that the one failing condition is the continuity of the wrapped error
    cert = verify.certify(robot, gains, verify.Region([0.0, 0.4, -3.2], [0.3, 1.0, 3.2], samples=200),
                          region_backoff=1.0)
    assert cert.verdict == "not-certified" and [c.name for c in cert.failed] == ["task_error_continuous"]
    assert cert.failed[0].finding.startswith("the wrapped angle error jumps by about 2π inside R")
    assert "wrapped angle errors stay below π" in cert.failed[0].detail
    # the same robot on a box that stays on one side of the cut is certified with a region of attraction
    cert = verify.certify(robot, gains, verify.Region([0.0, 0.4, -1.0], [0.3, 1.0, 1.0], samples=200))
    assert cert.verdict == "certified" and cert.attraction["error_continuous"] is True
    assert cert.attraction["c_star"] > 0
