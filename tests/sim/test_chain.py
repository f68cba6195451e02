"""The chain-geometry bounds behind box coverage: exact derivatives, valid remainders, the reach."""

import numpy as np
import pytest

from flexcert import sim

UR5_LO = np.array([-0.3, -1.5, 1.1, -1.9, 1.2, -1.87])
UR5_HI = np.array([0.3, -0.9, 1.7, -1.3, 1.8, -1.27])


def _ur5(task):
    return sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.1] * 6, task=task, tip="tool0")


ROBOTS = {
    "planar-2r position": lambda: sim.planar_2r(task="cartesian"),
    "planar-3r pose": lambda: sim.planar_3r(task="cartesian"),
    "ur5 zyx": lambda: _ur5("cartesian"),
}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_centre_derivatives_match_central_differences(name):
    robot = ROBOTS[name]()
    rng = np.random.default_rng(3)
    for _ in range(5):
        c = rng.uniform(-1.5, 1.5, robot.n) if "ur5" not in name else rng.uniform(UR5_LO, UR5_HI)
        cb = robot.jacobian_cell_bounds(c[None], np.full((1, robot.n), 0.01))
        np.testing.assert_allclose(cb.J[0], robot.task_jacobian(c), atol=1e-14)
        eps = 1e-5
        for i in range(robot.n):
            e = np.zeros(robot.n)
            e[i] = eps
            fd = (robot.task_jacobian(c + e) - robot.task_jacobian(c - e)) / (2 * eps)
            np.testing.assert_allclose(cb.dJ[0, i], fd, atol=2e-9)


def _remainder_ratio(robot, centres, h, rng, draws=30):
    """max over random q in the cells of ‖J(q) − J(c) − Σ δ_k ∂_kJ(c)‖ / (Σ_b ½ hᵀH_b h) per row block."""
    worst = 0.0
    cb = robot.jacobian_cell_bounds(centres, h)
    for b in range(centres.shape[0]):
        if cb.chart_lower[b] <= 0:
            continue
        for _ in range(draws):
            d = rng.choice([-1.0, 1.0], robot.n) * h[b] * rng.uniform(0.7, 1.0, robot.n)
            lin = cb.J[b] + np.einsum("i,imn->mn", d, cb.dJ[b])
            err = robot.task_jacobian(centres[b] + d) - lin
            for rows, H in cb.blocks:
                bound = 0.5 * h[b] @ H[min(b, H.shape[0] - 1)] @ h[b]
                if bound == 0.0:                      # a constant block (the planar angle row)
                    assert np.linalg.norm(err[rows]) < 1e-12
                    continue
                worst = max(worst, np.linalg.norm(err[rows], 2) / bound)
    return worst


@pytest.mark.parametrize("name,half", [("planar-2r position", 0.3), ("planar-3r pose", 0.2), ("ur5 zyx", 0.05),
                                       ("ur5 zyx", 0.02)])
def test_second_order_remainder_is_bounded(name, half):
    robot = ROBOTS[name]()
    rng = np.random.default_rng(7)
    lo, hi = (UR5_LO, UR5_HI) if "ur5" in name else (-np.pi, np.pi)
    centres = rng.uniform(lo, hi, (25, robot.n))
    ratio = _remainder_ratio(robot, centres, np.full((25, robot.n), half), rng)
    assert 0.0 < ratio <= 1.0


def test_planar_remainder_bound_is_tight():
    # the planar chain's bound is its exact second derivative, so random corners come close to it
    robot = sim.planar_2r(task="cartesian")
    rng = np.random.default_rng(11)
    ratio = _remainder_ratio(robot, rng.uniform(-np.pi, np.pi, (40, 2)), np.full((40, 2), 0.05), rng, 60)
    assert 0.9 < ratio <= 1.0


def test_ur5_reach_bounds_the_distance_from_each_axis_to_the_flange():
    robot = _ur5("cartesian")
    chain = robot.dynamics.serial_chain()
    model, data = robot.dynamics.model, robot.dynamics.data
    import pinocchio as pin

    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        p = data.oMf[robot.dynamics.frame].translation
        dist = [np.linalg.norm(p - data.oMi[j].translation) for j in range(1, 7)]
        assert np.all(np.array(dist) <= chain.reach)
    assert not chain.parallel_axes and chain.reach[0] == pytest.approx(1.2396, abs=1e-3)


def test_a_chain_the_bounds_do_not_cover_has_no_serial_chain():
    # a tip frame on an intermediate joint is not the chain's end: no bound is claimed
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(sim.builtin_urdf("ur5")))
    fid = model.getFrameId("forearm_link")
    assert sim.PinocchioDynamics(model, fid).serial_chain() is None
    assert sim.PinocchioDynamics(model, None).serial_chain() is None
