"""Harpy's robot model and controllers. Knows nothing of the simulator or the viewer."""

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
from harpy_control.robot_description import LegJoints, RobotDescription, ThrusterRole
from harpy_control.robot_model import DEFAULT_URDF, HarpyModel, LegGeometry, RobotParameters

__all__ = [
    "ControllerNotFound",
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
