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
    region = verify.Box(lo, hi, samples=300)
    cert = verify.certify(robot, gains, region)
    assert cert.verdict == "certified" and cert.coverage == "box"
    att = cert.attraction.to_dict()
    ref = _boundary_min_by_grid(robot, gains, region.q_min, region.q_max, np.array(att["target_x"]))
    assert att["c_star"] <= ref <= att["c_upper"] + 1e-12
    assert att["c_star"] >= 0.5 * ref                      # branch and bound stops within a factor 2
    assert att["max_position_error"] == pytest.approx(np.sqrt(2 * att["c_star"] / 900.0), rel=1e-12)
    assert any(g.startswith("Region of attraction: for the set point") for g in (s.text for s in cert.guarantees))


@pytest.mark.parametrize("half", [0.003, 0.02, 0.1])
def test_directional_lower_bound_holds_on_ur5_cells(half):
    """The proof's own claim, ``yᵀK_d^½e(q) ≥ lower`` (y the direction of K_d^½e(c)), at every corner of
    each cell (where the first-order loss is attained, so a missing higher-order term shows) and at
    inner points; a cell at the target has nothing to claim; small cells lose little."""
    import itertools

    from flexcert.verify.attraction import _directional_lower, _errors

    robot = sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.5] * 6, "cartesian", "tool0")
    Kd = np.diag([1500.0] * 3 + [60.0] * 3)
    K_half = np.sqrt(Kd)
    qd = np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57])
    xd = robot.kinematics_batch(qd[None])[0][0]
    rng = np.random.default_rng(6)
    c = qd + rng.uniform(-0.3, 0.3, (12, 6)) * np.where(np.arange(12) < 6, 1.0, 0.01)[:, None]   # half near q_d
    h = np.full((12, 6), half) * np.where(np.arange(12) < 6, 1.0, 0.02)[:, None]
    norm, lower = _directional_lower(robot, c, h, xd, K_half)
    assert norm[6:].max() < 1.0 < norm[:6].min()           # ‖K^½e(c)‖ on both sides of 1
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))
    for b in range(12):
        y = (_errors(robot, c[b][None], xd) @ K_half.T)[0] / norm[b]
        d = h[b] * np.concatenate([corners, rng.uniform(-1.0, 1.0, (32, 6))])
        proj = (_errors(robot, c[b] + d, xd) @ K_half.T) @ y
        assert proj.min() >= lower[b]
    assert np.all(lower < norm)
    if half == 0.02:                                        # small cells lose little: the bound is not loose
        assert np.median(lower / norm) > 0.8
    near, _ = _directional_lower(robot, qd[None], np.full((1, 6), 0.05), xd, K_half)
    assert near[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.heavy
def test_a_start_inside_the_region_of_attraction_stays_in_the_box():
    robot = sim.planar_2r(task="cartesian")
    gains = _gains()
    region = verify.Box([-0.6, 0.6], [0.9, 2.2], samples=300)
    cert = verify.certify(robot, gains, region)
    att = cert.attraction.to_dict()
    # a start at rest on the target with 95 % of the admitted torque error: the simulated motion stays in R
    qd = np.array(att["target_q"])
    for direction in (np.array([0.6, -0.8]), np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        z0 = 0.95 * att["max_torque_error"] * direction
        scenario = sim.Scenario(sim.ConstantTarget(att["target_x"]), qd, 0.6, samples=300,
                                theta0=qd + (robot.gravity(qd) + z0) / robot.K)
        res = sim.simulate(robot, sim.Decoupling(robot, gains), scenario)
        np.testing.assert_allclose(res.tau[0] - robot.gravity(qd), z0, rtol=1e-9, atol=1e-9)
        assert np.all(res.q >= region.q_min) and np.all(res.q <= region.q_max)


def test_a_target_outside_the_box_is_an_input_error():
    robot = sim.planar_2r(task="cartesian")
    with pytest.raises(InputError, match="target_q"):
        verify.certify(robot, _gains(), verify.Box([-0.6, 0.6], [0.9, 2.2], samples=10), target_q=[2.0, 1.0])
    with pytest.raises(InputError, match="target_q: expected 2 numbers"):
        verify.certify(robot, _gains(), verify.Box([-0.6, 0.6], [0.9, 2.2], samples=10), target_q=[0.1])


def test_a_box_whose_wrapped_angle_error_can_jump_is_refused():
    # planar 3R pose task: the frame angle Σq ranges over more than 2π on this box, so its wrapped error jumps
    robot = sim.planar_3r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0, 40.0], [60.0, 60.0, 4.0], [45.24] * 3, [-7209.0, -3876.0, -4000.0])
    region = verify.Box([0.0, 0.4, -3.2], [0.3, 1.0, 3.2], samples=200)
    att = region_of_attraction(robot, gains, region, np.eye(6))
    assert att.c_star is None and att.error_continuous is False and "jumps by about 2π" in att.reason


def test_a_fixed_coordinate_has_no_region_of_attraction():
    robot = sim.planar_2r(task="cartesian")
    att = region_of_attraction(robot, _gains(), verify.Box([0.3, 0.6], [0.3, 2.2]), np.eye(4))
    assert att.c_star is None and "no interior" in att.reason


@pytest.mark.heavy
def test_certify_refuses_a_box_whose_wrapped_error_jumps():
    robot = sim.planar_3r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0, 40.0], [60.0, 60.0, 4.0], [45.24] * 3, [-7209.0, -3876.0, -4000.0])
    # κ = 1: the box coverage passes with a margin (2e-3; 3.5e-5 at the default κ = 0.2, where the solver's
    # last digits decide), so that the one failing condition is the continuity of the wrapped error
    cert = verify.certify(robot, gains, verify.Box([0.0, 0.4, -3.2], [0.3, 1.0, 3.2], samples=200),
                          region_backoff=1.0)
    assert cert.verdict == "not-certified" and [c.name for c in cert.failed] == ["task_error_continuous"]
    assert cert.failed[0].finding.startswith("the wrapped angle error jumps by about 2π inside R")
    assert "wrapped angle errors stay below π" in cert.failed[0].detail
    # the same robot on a box that stays on one side of the cut is certified with a region of attraction
    cert = verify.certify(robot, gains, verify.Box([0.0, 0.4, -1.0], [0.3, 1.0, 1.0], samples=200))
    assert cert.verdict == "certified" and cert.attraction.error_continuous is True
    assert cert.attraction.c_star > 0


def test_directional_lower_bound_is_the_documented_formula():
    """lower = ‖K^½e(c)‖ − [Σ_k h_k|yᵀK^½J_k| + ½Σ_ij h_ih_j|yᵀK^½∂_iJ_j| + ‖K^½‖(⅙Σ_ijk h_ih_jh_k‖∂_i∂_jJ_k‖ + ρ‖h‖)],
    recomputed with loops from the cell's Taylor model."""
    from flexcert.verify.attraction import _directional_lower, _errors

    robot = sim.planar_3r(task="cartesian")
    K_half = np.diag([30.0, 20.0, 4.0])
    rng = np.random.default_rng(2)
    c, h = rng.uniform(-1.0, 1.0, (3, 3)), rng.uniform(0.01, 0.2, (3, 3))
    xd = np.array([0.3, 0.2, 0.1])
    norm, lower = _directional_lower(robot, c, h, xd, K_half)
    cb = robot.jacobian_cell_bounds(c, h)
    for b in range(3):
        a = K_half @ _errors(robot, c[b][None], xd)[0]
        y = a / np.linalg.norm(a)
        first = sum(h[b, k] * abs(y @ K_half @ cb.J[b][:, k]) for k in range(3))
        second = 0.5 * sum(h[b, i] * h[b, j] * abs(y @ K_half @ cb.dJ[b, i][:, j]) for i in range(3) for j in range(3))
        third = sum(h[b, i] * h[b, j] * h[b, k] * np.linalg.norm(cb.d2J[b, i, j][:, k])
                    for i in range(3) for j in range(3) for k in range(3)) / 6.0
        rho = np.sqrt(sum(r[b] ** 2 for _, r in cb.blocks))
        loss = first + second + np.linalg.norm(K_half, 2) * (third + rho * np.linalg.norm(h[b]))
        assert norm[b] == pytest.approx(np.linalg.norm(a), rel=1e-14)
        assert lower[b] == pytest.approx(norm[b] - loss * (1 + 1e-9), rel=1e-12, abs=1e-14)
        assert third > 0 and rho > 0
