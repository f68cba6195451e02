"""API misuse named as an InputError on the argument (was an AttributeError or ValueError from deep inside)."""

import pytest

from flexcert import sim, verify
from flexcert.sim import InputError


@pytest.fixture(scope="module")
def joint():
    robot = sim.SingleJoint(link_inertia=2.5, gravity_moment=49.05, stiffness=[12000.0], motor_inertia=[0.5])
    gains = sim.GainSet(Kd=[[1209.0]], Dd=[[76.97]], Ks=[[20.0]], Kt=[[-11209.0]])
    return robot, gains


@pytest.mark.parametrize("args, argument, got", [
    ((None, None), "robot", "NoneType"),
    (("gains", "robot"), "robot", "str"),
])
def test_certify_names_a_wrong_robot(args, argument, got):
    with pytest.raises(InputError, match=f"^{argument}: expected a RobotModel, got {got}$"):
        verify.certify(*args)


def test_certify_with_robot_and_gains_swapped_names_the_robot(joint):
    robot, gains = joint
    with pytest.raises(InputError, match="^robot: expected a RobotModel, got GainSet$"):
        verify.certify(gains, robot)
    assert verify.certify(robot, gains).certified          # the same objects in the right order: a certificate
    with pytest.raises(InputError, match="^gains: expected a GainSet, got dict$"):
        verify.certify(robot, {"K_d": 1.0})
    with pytest.raises(InputError, match="^region: expected a Region, got tuple$"):
        verify.certify(robot, gains, ([-1.0], [1.0]))


def test_simulate_names_a_missing_scenario_and_a_wrong_plant(joint):
    robot, gains = joint
    with pytest.raises(InputError, match="^scenario: expected a Scenario, got NoneType$"):
        sim.simulate(robot, sim.Decoupling(robot, gains), None)
    with pytest.raises(InputError, match="^plant: expected a RobotModel, got str$"):
        sim.simulate("robot", sim.Decoupling(robot, gains), None)
    with pytest.raises(InputError, match="^plant: expected a RobotModel, got NoneType$"):
        sim.simulate(None, None, None)


@pytest.mark.parametrize("controller, got", [("decoupling", "str"), (None, "NoneType")])
def test_simulate_takes_one_form_and_names_a_controller_that_is_not_one(joint, controller, got):
    robot, gains = joint
    with pytest.raises(InputError, match=f"^controller: expected a Controller, such as Decoupling\\(model, gains\\) "
                                         f"or make_controller\\(name, model, gains\\), got {got}$"):
        sim.simulate(robot, controller, sim.Scenario(sim.ConstantTarget([0.1]), [0.0], 0.1))
    with pytest.raises(TypeError):                       # the earlier (robot, gains, name, scenario) form is gone
        sim.simulate(robot, gains, "decoupling", sim.Scenario(sim.ConstantTarget([0.1]), [0.0], 0.1))


def test_make_controller_names_a_law_that_is_not_a_name(joint):
    robot, gains = joint
    with pytest.raises(InputError, match="^controller: expected one of decoupling, singular-perturbation, got 3$"):
        sim.make_controller(3, robot, gains)


def test_design_names_a_wrong_robot_and_family(joint):
    robot, _ = joint
    with pytest.raises(InputError, match="^robot: expected a RobotModel, got NoneType$"):
        verify.design(None, lambda b: None, (1.0, 2.0))
    with pytest.raises(InputError, match="^make_gains: expected a function of the bandwidth"):
        verify.design(robot, 5.0, (1.0, 2.0))


@pytest.mark.parametrize("kwargs, message", [
    (dict(stiffness="a"), "^stiffness: expected a list of 1 number, got"),
    (dict(gravity_moment="x"), "^gravity_moment: expected a finite number >= 0, got 'x'"),
    (dict(link_inertia=[None]), "^link_inertia: expected a list of 1 number"),
])
def test_a_robot_built_from_bad_numbers_names_the_argument(kwargs, message):
    base = dict(link_inertia=2.5, gravity_moment=49.05, stiffness=[12000.0], motor_inertia=[0.5])
    with pytest.raises(InputError, match=message):
        sim.SingleJoint(**{**base, **kwargs})
