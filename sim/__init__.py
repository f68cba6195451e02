"""flexcert.sim — the flexible-joint plant, the controllers of the paper and the reference simulator.

The claim checks (:mod:`.checks`, which load python-control: 0.8 s of the package's 1.3 s import) are imported on
first use of one of their names, and the simulator imports scipy.integrate when it first integrates, so a command
that refuses its config does so sooner.
"""

from .errors import FlexcertError, InputError, SolverError, WorkerError, counted, renamed_fields, require_type
from . import chain
from . import autodiff
from .chain import SerialChain, CellJacobian
from .dynamics import (Dynamics, FrameKinematics, SingleJointDynamics, PlanarChainDynamics, PinocchioDynamics,
                       ScaledDynamics)
from .task import (Task, JointTask, PositionTask, PlanarPoseTask, ZyxPoseTask, ExtendedPoseTask, solve_jacobian,
                   wrap_angle, wrapped_angles, task_difference, unwrap_angles)
from .plant import FlexiblePlant, RobotModel, DynamicsTerms, true_plant, MotorActuation, TorqueSensor, Interval, PlantError
from .robots import (SingleJoint, PlanarChain, UrdfRobot, planar_2r, planar_3r,
                     builtin_urdf, load_urdf, UrdfModel, euler_zyx_rate_matrix)
from .gains import GainSet, as_matrix
from .scenarios import (ConstantTarget, RestToRest, Sinusoid, NoForce, ConstantForce, SmoothRandomForce,
                        PassiveWall, ForcePulse, Scenario, own_twin)
from .torque_jet import TorqueJet
from .control import (desired_torque, desired_torque_batch, external_torque, compensation, torque_loop_matrix,
                      desired_torque_jet,
                      desired_torque_jet_error, JET_METHODS, jet_method)
from .timing import Timing, zero_order_hold
from .settings import Settings, current_settings, configure, configured, from_environment
from .controllers import (Measurement, ControlOutput, Controller, Decoupling, SingularPerturbation, CONTROLLERS,
                          BUILT_IN_CONTROLLERS,
                          output_is_law, has_cascade_certificate, singular_perturbation_torque_control,
                          decoupling_torque_control,
                          make_controller)
from .simulate import SimResult, SIGNAL_UNITS, simulate, simulate_ideal, initial_state, jet_report, torque_limit_excess
from . import closed_loop
from .integrator import GridSolution, grid_integration
from .serialization import plain_data

__all__ = [
    "chain", "autodiff", "closed_loop", "SerialChain", "CellJacobian",
    "FlexcertError", "InputError", "SolverError", "WorkerError", "renamed_fields", "counted", "require_type",
    "Dynamics", "FrameKinematics", "SingleJointDynamics", "PlanarChainDynamics", "PinocchioDynamics", "ScaledDynamics",
    "Task", "JointTask", "PositionTask", "PlanarPoseTask", "ZyxPoseTask", "ExtendedPoseTask", "solve_jacobian",
    "wrap_angle", "wrapped_angles", "task_difference", "unwrap_angles",
    "FlexiblePlant", "RobotModel", "DynamicsTerms", "true_plant", "Interval", "PlantError", "MotorActuation", "TorqueSensor", "SingleJoint", "PlanarChain", "UrdfRobot", "planar_2r", "planar_3r",
    "builtin_urdf", "load_urdf", "UrdfModel", "euler_zyx_rate_matrix",
    "GainSet", "as_matrix",
    "ConstantTarget", "RestToRest", "Sinusoid", "NoForce", "ConstantForce", "SmoothRandomForce", "PassiveWall",
    "ForcePulse", "Scenario", "own_twin",
    "desired_torque", "desired_torque_batch", "external_torque", "compensation", "singular_perturbation_torque_control",
    "decoupling_torque_control", "torque_loop_matrix", "TorqueJet", "desired_torque_jet", "desired_torque_jet_error",
    "JET_METHODS", "jet_method",
    "Timing", "zero_order_hold", "Settings", "current_settings", "configure", "configured", "from_environment",
    "Measurement", "ControlOutput", "Controller", "Decoupling", "SingularPerturbation", "CONTROLLERS", "BUILT_IN_CONTROLLERS", "output_is_law", "has_cascade_certificate", "make_controller",
    "SimResult", "torque_limit_excess", "SIGNAL_UNITS", "simulate", "simulate_ideal", "initial_state", "jet_report",
    "GridSolution", "grid_integration",
    "CascadeCheck", "LyapunovCheck", "PassivityCheck", "ConvergenceCheck", "predicted_torque_error",
    "cascade_residual", "lyapunov_matrix", "lyapunov_function", "lyapunov_decrease", "passivity_balance",
    "convergence", "plain_data",
]

#: public names imported on first use -> their module (python-control's import)
_LAZY = dict.fromkeys(("CascadeCheck", "LyapunovCheck", "PassivityCheck", "ConvergenceCheck", "predicted_torque_error",
                       "cascade_residual", "lyapunov_matrix", "lyapunov_function", "lyapunov_decrease",
                       "passivity_balance", "convergence"), "checks")


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
