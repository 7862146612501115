"""Harpy's robot model and controllers. Knows nothing of the simulator or the viewer."""

from harpy_control.bezier_gait import BezierCurve, BezierGait
from harpy_control.controller import Command, Controller, Observation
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
from harpy_control.flight_mpc import BallisticReference, FlightMPC
from harpy_control.frontal_stabilizer import FrontalStabilizer
from harpy_control.grf_constraints import GRFConstraints
from harpy_control.inverse_kinematics import IKResult, LegIK
from harpy_control.record import Record
from harpy_control.reference_governor import ExplicitReferenceGovernor
from harpy_control.registry import available_controllers, make_controller, register_controller
from harpy_control.robot_description import LegJoints, RobotDescription, ThrusterRole
from harpy_control.robot_model import DEFAULT_URDF, HarpyModel, LegGeometry, RobotParameters
from harpy_control.standing_controller import StandingController
from harpy_control.terrain_view import Friction, Obstacle, TerrainView
from harpy_control.two_body_model import TwoBodyModel
from harpy_control.vlip import VLIP
from harpy_control.walking_controller import WalkingController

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
