"""Where a replay's camera looks: following the robot, or the whole course.

The following camera orbits a target that moves with the robot: the centre of the robot's
visual bounds at each animation frame (every visual of the record's URDF, by its bounding
sphere), smoothed by a centred moving average so the swinging legs do not shake the view.
It looks from one side, a little ahead and above, from the distance at which the largest
extent of the robot over the run fills :attr:`CameraStyle.fill` of the view's height. The
course view orbits the middle of everything the run covers (the robot's path and the
obstacles) from far enough to see all of it.

meshcat's camera is ``/Cameras/default/rotated/<object>``: the node ``/Cameras/default``
sits at the orbit's target in the world frame, and the camera's own position is in the
y-up frame ``rotated`` below it, where ``(x, y, z)`` is ``(x, -z, y)`` in the world
(:func:`world_to_rotated`). The page's script moves ``/Cameras/default`` along
:attr:`CameraPlan.targets` as the animation plays, so a user's orbit and zoom (the camera's
position relative to the target) are kept.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.model import RobotModel
from viz.replay.visuals import visual_geometry_model

__all__ = [
    "MIN_EXTENT",
    "CameraPlan",
    "CameraStyle",
    "bounding_radius",
    "plan_camera",
    "visual_bounds",
    "world_to_rotated",
]


MIN_EXTENT = 0.1
"""The least robot extent the following camera frames [m] (visuals other than primitives
have no bounds here)."""


@dataclass(frozen=True)
class CameraStyle:
    """How the camera frames the robot.

    Attributes:
        fov_deg: Vertical field of view [deg].
        fill: Fraction of the view's height (and of its width, for a landscape view) that
            the robot's largest extent spans when followed.
        azimuth_deg: The camera looks from the robot's right side (-y), turned this far
            toward its front (+x) [deg].
        elevation_deg: And from this far above the horizontal [deg].
        course_elevation_deg: Elevation of the whole-course view [deg].
        course_fill: Fraction of a 16:10 view's width the course spans in the course view.
        smoothing_s: Width of the centred moving average of the following target [s].
    """

    fov_deg: float = 50.0
    fill: float = 0.45
    azimuth_deg: float = 20.0
    elevation_deg: float = 12.0
    course_elevation_deg: float = 25.0
    course_fill: float = 0.85
    smoothing_s: float = 0.4

    def __post_init__(self) -> None:
        checks = (
            ("fov_deg", 0.0 < self.fov_deg < 170.0),
            ("fill", 0.0 < self.fill <= 1.0),
            ("course_fill", 0.0 < self.course_fill <= 1.0),
            ("smoothing_s", self.smoothing_s >= 0.0),
            ("elevation_deg", -89.0 <= self.elevation_deg <= 89.0),
            ("course_elevation_deg", -89.0 <= self.course_elevation_deg <= 89.0),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"CameraStyle.{name} = {value!r} is out of range")


@dataclass(frozen=True)
class CameraPlan:
    """The camera of a replay.

    Attributes:
        times: Animation frame times [s], (K,).
        targets: The following camera's target at each frame, world frame [m], (K, 3).
        follow_offset: Camera position relative to the target when following, world [m].
        course_target: Target of the whole-course view, world [m].
        course_offset: Camera position relative to it, world [m].
        fov_deg: Vertical field of view [deg].
        robot_extent: The robot's largest extent over the run [m] (what ``fill`` frames).
    """

    times: np.ndarray
    targets: np.ndarray
    follow_offset: np.ndarray
    course_target: np.ndarray
    course_offset: np.ndarray
    fov_deg: float
    robot_extent: float

    def page_data(self, modes: Sequence[tuple[float, str]] = ()) -> dict[str, object]:
        """What the replay page's script reads (JSON-compatible; offsets in the camera's
        ``rotated`` frame), with the schedule's modes as ``(start time [s], name)``."""
        return {
            "times": [round(float(t), 4) for t in self.times],
            "targets": np.round(self.targets, 4).tolist(),
            "follow_offset": world_to_rotated(self.follow_offset).round(4).tolist(),
            "course_target": np.round(self.course_target, 4).tolist(),
            "course_offset": world_to_rotated(self.course_offset).round(4).tolist(),
            "modes": [[round(float(t), 4), str(name)] for t, name in modes],
        }


def world_to_rotated(p: np.ndarray) -> np.ndarray:
    """A world vector in meshcat's y-up camera frame: world ``(x, y, z)`` is ``(x, z, -y)``
    there."""
    p = np.asarray(p, dtype=float)
    return np.array([p[0], p[2], -p[1]])


def bounding_radius(geometry: object) -> float:
    """Radius of a sphere about the shape's origin that holds the shape [m] (primitives,
    and meshes by their local bounding box; 0 for other shapes)."""
    kind = type(geometry).__name__
    if kind.startswith("BVHModel"):
        geometry.computeLocalAABB()  # type: ignore[attr-defined]
        box = geometry.aabb_local  # type: ignore[attr-defined]
        corner = np.maximum(np.abs(np.asarray(box.min_)), np.abs(np.asarray(box.max_)))
        return float(np.linalg.norm(corner))
    if kind == "Box":
        return float(np.linalg.norm(np.asarray(geometry.halfSide)))  # type: ignore[attr-defined]
    if kind == "Cylinder":
        return math.hypot(float(geometry.halfLength), float(geometry.radius))  # type: ignore[attr-defined]
    if kind == "Capsule":
        return float(geometry.halfLength) + float(geometry.radius)  # type: ignore[attr-defined]
    if kind == "Sphere":
        return float(geometry.radius)  # type: ignore[attr-defined]
    if kind == "Ellipsoid":
        return float(np.max(np.asarray(geometry.radii)))  # type: ignore[attr-defined]
    return 0.0


def visual_bounds(robot: RobotModel, urdf: str, qs: np.ndarray) -> np.ndarray:
    """World-frame bounds of the robot's visuals at each configuration, (K, 2, 3): ``lo``
    and ``hi`` of the visuals' bounding spheres [m].

    Raises:
        RobotDescriptionError: The URDF's visual geometry cannot be built or is empty.
    """
    geom = visual_geometry_model(robot, urdf)
    objects = list(geom.geometryObjects)
    if not objects:
        raise RobotDescriptionError("the URDF has no visual geometry to frame")
    radii = np.array([bounding_radius(o.geometry) for o in objects])
    model, data = robot.model, robot.model.createData()
    gdata = pin.GeometryData(geom)
    out = np.zeros((len(qs), 2, 3))
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        centers = np.array([gdata.oMg[j].translation for j in range(len(objects))])
        out[k, 0] = (centers - radii[:, None]).min(axis=0)
        out[k, 1] = (centers + radii[:, None]).max(axis=0)
    return out


def _moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` samples along axis 0 (shorter at the ends)."""
    if width <= 1 or len(x) < 2:
        return x.copy()
    kernel = np.ones(width)
    counts = np.convolve(np.ones(len(x)), kernel, mode="same")
    return np.stack(
        [np.convolve(x[:, j], kernel, mode="same") / counts for j in range(x.shape[1])], axis=1
    )


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector from the target to the camera: from -y, turned toward +x, raised."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])


def plan_camera(
    bounds: np.ndarray,
    times: np.ndarray,
    obstacles: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    style: CameraStyle | None = None,
) -> CameraPlan:
    """The camera of a replay from the robot's bounds at each frame.

    Args:
        bounds: The robot's world bounds at each frame, (K, 2, 3) [m] (:func:`visual_bounds`).
        times: Frame times [s], (K,).
        obstacles: ``(center, size)`` of each obstacle box, world frame [m].
        style: Field of view, fill, viewing angles, smoothing.
    """
    style = style or CameraStyle()
    bounds = np.asarray(bounds, dtype=float)
    times = np.asarray(times, dtype=float)
    centers = 0.5 * (bounds[:, 0] + bounds[:, 1])
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    width = max(1, int(round(style.smoothing_s / max(step, 1e-9))))
    targets = _moving_average(centers, width)
    # a robot drawn without primitives has no extent here (MIN_EXTENT)
    extent = max(float(np.max(bounds[:, 1] - bounds[:, 0])), MIN_EXTENT)
    view = 2.0 * math.tan(math.radians(style.fov_deg) / 2.0)  # view height per metre away
    distance = extent / (style.fill * view)
    follow = distance * _direction(style.azimuth_deg, style.elevation_deg)

    lo, hi = bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)
    for center, size in obstacles:
        lo = np.minimum(lo, np.asarray(center) - 0.5 * np.asarray(size))
        hi = np.maximum(hi, np.asarray(center) + 0.5 * np.asarray(size))
    course_target = 0.5 * (lo + hi)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    course_distance = max(distance, span / (style.course_fill * view * 1.6))
    course = course_distance * _direction(style.azimuth_deg, style.course_elevation_deg)
    return CameraPlan(
        times=times,
        targets=targets,
        follow_offset=follow,
        course_target=course_target,
        course_offset=course,
        fov_deg=float(style.fov_deg),
        robot_extent=extent,
    )
