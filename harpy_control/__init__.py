"""Harpy's robot model and controllers. Knows nothing of the simulator or the viewer.

The subpackages, from the bottom up: ``numerics`` and ``io`` (the record, files, signals),
``robot`` (the URDF, roles, the Pinocchio model, the legs' kinematics), ``control`` (the
plug-in contract, the registry, the robot's tuning, standing, frontal, the supervisor),
``erg``, ``walking`` and ``flight``; ``backend`` chooses between a compiled twin and its
Python. Importing the package registers every built-in controller; the modules' paths from
before the subpackages still import (:mod:`harpy_control.compat`).
"""

import harpy_control.compat  # noqa: F401  (the old module paths, as aliases)
from harpy_control.control.contract import Command, Controller, Observation
from harpy_control.control.frontal import FrontalStabilizer
from harpy_control.control.registry import (
    available_controllers,
    make_controller,
    register_controller,
)
from harpy_control.control.standing import StandingController
from harpy_control.control.supervisor import ModeSupervisor
from harpy_control.control.terrain_view import Friction, Obstacle, TerrainView
from harpy_control.erg.governor import ExplicitReferenceGovernor
from harpy_control.erg.grf_constraints import GRFConstraints
from harpy_control.exceptions import (
    ControllerNotFound,
    HarpyError,
    InertiaError,
    JointAxisError,
    MissingRoleError,
    RecordError,
    RobotDescriptionError,
    ScenarioError,
    SimulationDiverged,
    UnsafeXMLError,
    URDFParseError,
    ViewerError,
)
from harpy_control.flight.jump import JumpController
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.two_body_model import TwoBodyModel
from harpy_control.io.record import Record
from harpy_control.robot.description import LegJoints, RobotDescription, ThrusterRole
from harpy_control.robot.leg_ik import IKResult, LegIK
from harpy_control.robot.model import (
    DEFAULT_URDF,
    HarpyModel,
    LegGeometry,
    RobotModel,
    RobotParameters,
)
from harpy_control.walking.bezier_gait import BezierCurve, BezierGait
from harpy_control.walking.controller import WalkingController
from harpy_control.walking.vlip import VLIP

__all__ = [
    "Friction",
    "Obstacle",
    "TerrainView",
    "BallisticReference",
    "BezierCurve",
    "BezierGait",
    "Command",
    "Controller",
    "ControllerNotFound",
    "ExplicitReferenceGovernor",
    "FlightMPC",
    "FrontalStabilizer",
    "GRFConstraints",
    "IKResult",
    "LegIK",
    "Observation",
    "Record",
    "StandingController",
    "TwoBodyModel",
    "VLIP",
    "WalkingController",
    "available_controllers",
    "make_controller",
    "register_controller",
    "DEFAULT_URDF",
    "HarpyError",
    "HarpyModel",
    "JumpController",
    "ModeSupervisor",
    "RobotModel",
    "InertiaError",
    "JointAxisError",
    "LegGeometry",
    "LegJoints",
    "MissingRoleError",
    "RecordError",
    "RobotDescription",
    "RobotDescriptionError",
    "RobotParameters",
    "ScenarioError",
    "SimulationDiverged",
    "ThrusterRole",
    "URDFParseError",
    "UnsafeXMLError",
    "ViewerError",
]
