"""A payload at the task frame: M gains m J_pᵀJ_p and g gains m g J_pᵀe_up, exactly."""

import numpy as np
import pytest

from flexcert import sim, tuning
from flexcert.sim import InputError, Timing


@pytest.mark.parametrize("make,q,up", [
    (lambda: sim.planar_2r(task="cartesian"), np.array([0.3, 1.0]), 1),
    (lambda: sim.UrdfRobot("builtin:ur5", [1e4] * 6, [0.1] * 6, "cartesian", "tool0"),
     np.array([0.0, -1.2, 1.4, -1.6, 1.5, -1.57]), 2),
])
def test_a_payload_adds_a_point_mass_at_the_task_frame(make, q, up):
    model = make()
    plant = sim.true_plant(model, payload_mass=1.5)
    frame = model.dynamics.terms(q[None], None, frozenset(("frame",)))[3]
    Jp = frame.jacobian[0][:frame.position.shape[1]]
    np.testing.assert_allclose(plant.mass_matrix(q) - model.mass_matrix(q), 1.5 * Jp.T @ Jp, atol=1e-12)
    g0 = 9.81
    np.testing.assert_allclose(plant.gravity(q) - model.gravity(q), 1.5 * g0 * Jp[up], rtol=1e-3, atol=1e-9)
    assert model.mass_matrix(q) is not plant.mass_matrix(q)


def test_a_payload_lowers_the_decoupling_limit_and_needs_a_task_frame():
    model = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24, 45.24], [-7209.0, -3876.0])
    q = np.array([0.2, 1.4])
    base = tuning.loop_stability(model, gains, "decoupling", q, Timing(1000.0, 1))
    heavy = tuning.loop_stability(model, gains, "decoupling", q, Timing(1000.0, 1), tuning.PlantError(payload_mass=3.0))
    assert base.stable and heavy.margin != pytest.approx(base.margin)
    with pytest.raises(InputError, match="payload_mass: .* has no task frame"):
        sim.true_plant(sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), payload_mass=1.0)
    with pytest.raises(InputError, match="payload_mass: expected a finite number > 0"):
        sim.true_plant(model, payload_mass=-1.0)
