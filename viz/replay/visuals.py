"""The robot's visual geometry, read once the same way for the scene and the camera."""

from __future__ import annotations

import pinocchio as pin

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.library import package_dirs
from harpy_control.robot.model import RobotModel

__all__ = ["visual_geometry_model", "package_dirs"]  # package_dirs: robot_library's, one law


def visual_geometry_model(robot: RobotModel, urdf: str) -> pin.GeometryModel:
    """Pinocchio's VISUAL geometry of ``urdf`` on ``robot``'s model, meshes resolved.

    Raises:
        RobotDescriptionError: The geometry cannot be built (a mesh not found, say).
    """
    try:
        return pin.buildGeomFromUrdfString(
            robot.model, urdf, pin.GeometryType.VISUAL, package_dirs=package_dirs()
        )
    except (RuntimeError, ValueError) as exc:
        raise RobotDescriptionError(f"cannot build the URDF's visual geometry: {exc}") from exc
