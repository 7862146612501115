"""The static meshcat scene of a run: robot links, terrain, force arrows, trails.

Everything a replay shows is created here, up front, as meshcat commands; the animation
(:mod:`viz.replay.animation`) only moves, scales and shows or hides these objects, because a
meshcat animation cannot create objects mid-clip.

Scene tree (paths in the viewer)::

    /meshcat/robot/<link>                 one node per URDF link with visuals (animated)
    /meshcat/robot/<link>/<visual>        its boxes, cylinders, spheres (static in the link)
    /meshcat/terrain/ground               the ground plane (top face at z = 0)
    /meshcat/terrain/obstacles/<box>      every box of the record's scenario
    /meshcat/forces/thrust/<frame>        thruster force arrows (animated)
    /meshcat/forces/grf/<frame>           ground reaction force arrows (animated)
    /meshcat/com/marker                   whole-body CoM (animated)
    /meshcat/com/trail/<k>                CoM path, in segments shown as time passes
    /meshcat/reference/marker, /path      the body reference ``x_r``, when recorded

An arrow is a unit-length shaft and head along its node's local +z axis; the animation
places the node at the point of application, turns +z onto the force and scales z by
``|f| * metres_per_newton``.
"""

from __future__ import annotations

import logging
import math
import re
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

with warnings.catch_warnings():  # meshcat imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat.geometry as mg
    from meshcat.commands import SetObject, SetProperty, SetTransform
    from meshcat.path import Path

from harpy_control.exceptions import RecordError, RobotDescriptionError
from harpy_control.io.record import Record
from harpy_control.robot.model import RobotModel
from viz.replay.camera import CameraPlan, world_to_rotated
from viz.replay.visuals import visual_geometry_model

__all__ = [
    "ROOT",
    "ReplayScene",
    "SceneStyle",
    "TrailSegment",
    "build_scene",
    "node_path",
    "scenario_boxes",
    "scenario_patches",
    "shadow_positions",
    "surface_below",
]

log = logging.getLogger(__name__)

ROOT = ("meshcat",)
"""Root of every path, as in meshcat's own ``Visualizer``."""

_UUID_NAMESPACE = uuid.UUID("5d8f3a52-6c1e-4a57-9a3e-2a1f0c7b9e41")
_Y_TO_Z = np.array(  # three.js cylinders lie along y; URDF (coal) cylinders along z
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


@dataclass(frozen=True)
class SceneStyle:
    """How forces and trails are drawn.

    Attributes:
        metres_per_newton: Arrow length per newton of force [m/N].
        min_force: Arrows of smaller forces are hidden [N].
        arrow_radius: Radius of an arrow's shaft [m].
        trail_segment: The CoM trail appears in pieces of this duration [s].
        ground_margin: The ground extends this far beyond the run and the obstacles [m].
        float_precision: ``"single"`` packs floats as float32 (half the size of a replay;
            7 significant digits), ``"double"`` as float64.
    """

    metres_per_newton: float = 0.01
    min_force: float = 1e-3
    arrow_radius: float = 0.006
    trail_segment: float = 0.5
    ground_margin: float = 1.5
    float_precision: str = "single"
    colors: dict[str, int] = field(
        default_factory=lambda: {
            "thrust": 0xFF7F0E,
            "grf": 0x2CA02C,
            "com": 0xD62728,
            "reference": 0x9467BD,
            "ground": 0xD9D9D9,
            "obstacle": 0x8C564B,
            "patch": 0x9EDAE5,
            "push": 0x1F77B4,
        }
    )

    def __post_init__(self) -> None:
        for name in ("metres_per_newton", "arrow_radius", "trail_segment"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"SceneStyle.{name} = {value!r} must be positive")
        if self.float_precision not in ("single", "double"):
            raise ValueError(
                f"SceneStyle.float_precision = {self.float_precision!r}; "
                "expected 'single' or 'double'"
            )


@dataclass(frozen=True)
class TrailSegment:
    """A piece of a trail: its node path and the first animation frame it is shown at."""

    path: str
    first_frame: int


@dataclass
class ReplayScene:
    """The static scene and the handles the animation needs.

    Attributes:
        commands: meshcat commands (``SetObject``, ``SetTransform``, ``SetProperty``), in the
            order they are to be sent.
        links: Link name -> node path, for every link with visuals.
        link_frames: Link name -> Pinocchio frame id (its BODY frame).
        thrust_arrows: Arrow node paths, in the order of ``record["thrust"]``'s thrusters.
        grf_arrows: Arrow node paths, in the order of ``record["grf"]``'s feet.
        com_marker: Node path of the CoM marker.
        com_trail: The CoM trail's segments.
        reference_marker: Node path of the reference marker, or ``None`` without ``x_r``.
        obstacles: Obstacle name -> node path.
        patches: Friction patch name -> node path.
        push_arrows: Arrow node paths, one per push of the record (``disturbance_force``).
        com_shadow: Node path of the CoM's shadow, a dark disc on the surface under the
            CoM (the ground or a box's top: :func:`surface_below`), a cue to the body's
            height over what it is above.
    """

    commands: list[Any]
    links: dict[str, str]
    link_frames: dict[str, int]
    thrust_arrows: tuple[str, ...]
    grf_arrows: tuple[str, ...]
    com_marker: str
    com_trail: tuple[TrailSegment, ...]
    reference_marker: str | None
    obstacles: dict[str, str]
    patches: dict[str, str] = field(default_factory=dict)
    push_arrows: tuple[str, ...] = ()
    com_shadow: str | None = None


def node_path(*parts: str) -> str:
    """The viewer path of a node below :data:`ROOT`, e.g. ``/meshcat/robot/torso``."""
    return Path(ROOT + tuple(parts)).lower()


def _safe_name(name: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "unnamed"
    out, k = base, 1
    while out in taken:
        out, k = f"{base}_{k}", k + 1
    taken.add(out)
    return out


def _stable_ids(obj: Any, key: str) -> Any:
    """Give a meshcat object, its geometry and material uuids derived from ``key``.

    meshcat draws random (time-based) uuids; derived ones make a replay of the same record
    produce the same commands.
    """
    obj.uuid = str(uuid.uuid5(_UUID_NAMESPACE, key + "#object"))
    obj.geometry.uuid = str(uuid.uuid5(_UUID_NAMESPACE, key + "#geometry"))
    obj.material.uuid = str(uuid.uuid5(_UUID_NAMESPACE, key + "#material"))
    return obj


def _rgba_to_material(rgba: Sequence[float]) -> mg.MeshPhongMaterial:
    r, g, b = (int(round(255 * min(1.0, max(0.0, float(c))))) for c in rgba[:3])
    opacity = float(rgba[3]) if len(rgba) > 3 else 1.0
    return mg.MeshPhongMaterial(color=(r << 16) | (g << 8) | b, opacity=opacity)


def _se3_matrix(m: pin.SE3) -> np.ndarray:
    return np.array(m.homogeneous)


class _Builder:
    """Collects commands; every object gets stable uuids from its path."""

    def __init__(self) -> None:
        self.commands: list[Any] = []

    def add(self, path: str, obj: Any, transform: np.ndarray | None = None) -> None:
        p = Path(tuple(path.strip("/").split("/")))
        self.commands.append(SetObject(_stable_ids(obj, path), path=p))
        if transform is not None:
            self.commands.append(SetTransform(np.asarray(transform, dtype=float), p))

    def transform(self, path: str, transform: np.ndarray) -> None:
        p = Path(tuple(path.strip("/").split("/")))
        self.commands.append(SetTransform(np.asarray(transform, dtype=float), p))

    def hide(self, path: str) -> None:
        self.commands.append(SetProperty("visible", False, Path(tuple(path.strip("/").split("/")))))


def _visual_geometry(obj: Any) -> tuple[Any, np.ndarray] | None:
    """A meshcat geometry for a visual's shape, and its intrinsic transform (or None).

    Primitives become meshcat primitives; an STL, OBJ or DAE mesh file is inlined (its bytes
    go into the scene, so a static replay needs no file), scaled by the visual's scale.
    """
    geom, name = obj.geometry, obj.name
    kind = type(geom).__name__
    mesh_path = str(getattr(obj, "meshPath", "") or "")
    suffix = mesh_path.rsplit(".", 1)[-1].lower() if "." in mesh_path else ""
    if kind.startswith("BVHModel") and suffix in _MESH_FORMATS:
        geometry = _MESH_FORMATS[suffix](mesh_path)
        scale = np.eye(4)
        scale[:3, :3] = np.diag(np.asarray(obj.meshScale, dtype=float))
        return geometry, scale
    if kind == "Box":
        return mg.Box((2.0 * np.asarray(geom.halfSide)).tolist()), np.eye(4)
    if kind == "Cylinder":
        return mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius)), _Y_TO_Z
    if kind == "Sphere":
        return mg.Sphere(float(geom.radius)), np.eye(4)
    if kind == "Capsule":  # drawn as its cylinder; the caps are small for a robot's links
        return mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius)), _Y_TO_Z
    if kind == "Ellipsoid":
        return mg.Ellipsoid(np.asarray(geom.radii, dtype=float)), np.eye(4)
    log.warning("visual '%s': geometry type %s is not drawn (only primitives are)", name, kind)
    return None


_MESH_FORMATS = {
    "stl": mg.StlMeshGeometry.from_file,
    "obj": mg.ObjMeshGeometry.from_file,
    "dae": mg.DaeMeshGeometry.from_file,
}


def _robot_links(builder: _Builder, robot: RobotModel, urdf: str, q0: np.ndarray) -> tuple:
    geom_model = visual_geometry_model(robot, urdf)
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    links: dict[str, str] = {}
    frames: dict[str, int] = {}
    taken: dict[str, set[str]] = {}
    names: set[str] = set()
    for obj in geom_model.geometryObjects:
        frame = model.frames[obj.parentFrame]
        link = frame.name
        shape = _visual_geometry(obj)
        if shape is None:
            continue
        if link not in links:
            links[link] = node_path("robot", _safe_name(link, names))
            frames[link] = int(obj.parentFrame)
            taken[link] = set()
            builder.transform(links[link], _se3_matrix(data.oMf[obj.parentFrame]))
        # the visual in its link's frame: (joint -> link)^-1 (joint -> visual) (intrinsic)
        in_link = _se3_matrix(frame.placement.inverse() * obj.placement)
        geometry, intrinsic = shape
        path = f"{links[link]}/{_safe_name(obj.name, taken[link])}"
        builder.add(path, mg.Mesh(geometry, _rgba_to_material(obj.meshColor)), in_link @ intrinsic)
    return links, frames


def _arrow(builder: _Builder, path: str, color: int, radius: float) -> None:
    """A unit arrow along +z from the node's origin: shaft 0.8 m, head 0.2 m."""
    material = mg.MeshPhongMaterial(color=color)
    shaft = np.eye(4)
    shaft[2, 3] = 0.4
    head = np.eye(4)
    head[2, 3] = 0.9
    builder.add(f"{path}/shaft", mg.Mesh(mg.Cylinder(0.8, radius), material), shaft @ _Y_TO_Z)
    cone = mg.Cylinder(0.2, radiusTop=0.0, radiusBottom=2.5 * radius)
    builder.add(f"{path}/head", mg.Mesh(cone, mg.MeshPhongMaterial(color=color)), head @ _Y_TO_Z)
    builder.hide(path)


def _line(points: np.ndarray, color: int) -> Any:
    geometry = mg.PointsGeometry(np.asarray(points, dtype=np.float32).T)
    return mg.Line(geometry, mg.LineBasicMaterial(color=color, linewidth=2))


def scenario_boxes(record: Record) -> list[dict[str, Any]]:
    """The obstacle boxes of the record's scenario, each with ``name``, ``center``, ``size``.

    Raises:
        RecordError: A box lacks a 3-vector centre or a positive 3-vector size.
    """
    terrain = record.scenario.get("terrain") or {}
    boxes = (terrain.get("boxes") or []) if isinstance(terrain, dict) else []
    out = []
    for i, box in enumerate(boxes):
        name = str(box.get("name", f"box{i}")) if isinstance(box, dict) else f"box{i}"
        try:
            center = np.asarray(box["center"], dtype=float).reshape(3)
            size = np.asarray(box["size"], dtype=float).reshape(3)
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordError(
                f"scenario terrain.boxes[{i}] ('{name}') needs center and size as 3 numbers"
            ) from exc
        if not (np.all(np.isfinite(center)) and np.all(np.isfinite(size)) and np.all(size > 0)):
            raise RecordError(f"scenario terrain.boxes[{i}] ('{name}'): bad center or size")
        out.append({"name": name, "center": center, "size": size})
    return out


def scenario_patches(record: Record) -> list[dict[str, Any]]:
    """The friction patches of the record's scenario, each with ``name``, ``lower``,
    ``upper`` (x, y corners) and ``mu_s``.

    Raises:
        RecordError: A patch lacks its x and y extents as [low, high] pairs.
    """
    terrain = record.scenario.get("terrain") or {}
    patches = (terrain.get("patches") or []) if isinstance(terrain, dict) else []
    out = []
    for i, patch in enumerate(patches):
        name = str(patch.get("name", f"patch{i}")) if isinstance(patch, dict) else f"patch{i}"
        try:
            x = np.asarray(patch["x"], dtype=float).reshape(2)
            y = np.asarray(patch["y"], dtype=float).reshape(2)
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordError(
                f"scenario terrain.patches[{i}] ('{name}') needs x and y as [low, high]"
            ) from exc
        if not (np.all(np.isfinite([x, y])) and x[0] < x[1] and y[0] < y[1]):
            raise RecordError(f"scenario terrain.patches[{i}] ('{name}'): bad x or y extent")
        out.append({"name": name, "lower": np.array([x[0], y[0]]), "upper": np.array([x[1], y[1]])})
    return out


def build_scene(
    record: Record,
    robot: RobotModel,
    com_points: np.ndarray,
    reference_points: np.ndarray | None,
    frame_times: np.ndarray,
    style: SceneStyle | None = None,
    camera: CameraPlan | None = None,
) -> ReplayScene:
    """Create every object of a replay, at its pose of the first frame.

    Args:
        record: The run.
        robot: The model built from ``record.urdf``.
        com_points: Whole-body CoM at each animation frame, world frame [m], (K, 3).
        reference_points: Body reference ``x_r`` at each frame [m], (K, 3) (NaN where not
            yet set), or ``None``.
        frame_times: Time of each animation frame [s], (K,).
        style: Arrow scale, colours, trail segments.
        camera: Where the camera starts (on the robot, :mod:`viz.replay.camera`); without one,
            it orbits the middle of the run from far enough to see all of it.

    Raises:
        RobotDescriptionError: The record's URDF has no usable visual geometry.
        RecordError: The scenario's obstacle boxes are malformed.
    """
    style = style or SceneStyle()
    b = _Builder()
    q = record["q"]
    links, link_frames = _robot_links(b, robot, record.urdf, q[0])
    if not links:
        raise RobotDescriptionError("the record's URDF has no visual geometry to draw")

    boxes = scenario_boxes(record)
    _ground(b, q, boxes, style)
    obstacles = _obstacles(b, boxes, style.colors)
    patches = _patches(b, record, style.colors)
    thrust_arrows, grf_arrows, push_arrows = _force_arrows(b, record, robot, style)
    com_marker, segments = _com_marker_and_trail(b, com_points, frame_times, style)
    com_shadow = _shadow(b, com_points[0], boxes)
    reference_marker = _reference(b, reference_points, style.colors)

    if camera is not None:  # on the robot (viz.replay.camera)
        _camera_commands(b, camera)
    else:  # orbiting the middle of the run, far enough to see all of it
        _course_camera(b, q)

    return ReplayScene(
        commands=b.commands,
        links=links,
        link_frames=link_frames,
        thrust_arrows=thrust_arrows,
        grf_arrows=grf_arrows,
        com_marker=com_marker,
        com_trail=tuple(segments),
        reference_marker=reference_marker,
        obstacles=obstacles,
        patches=patches,
        push_arrows=push_arrows,
        com_shadow=com_shadow,
    )


def surface_below(points: np.ndarray, boxes: list[dict[str, Any]]) -> np.ndarray:
    """The height [m] of the surface under each point's x, y: the top of the highest box
    whose footprint holds it, else the ground's 0.

    Args:
        points: World points [m], (K, 3) (or (K, 2)).
        boxes: The scenario's obstacle boxes, from :func:`scenario_boxes`.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, points.shape[-1])
    top = np.zeros(len(pts))
    for box in boxes:
        lo = box["center"][:2] - 0.5 * box["size"][:2]
        hi = box["center"][:2] + 0.5 * box["size"][:2]
        inside = np.all((pts[:, :2] >= lo) & (pts[:, :2] <= hi), axis=1)
        top = np.where(inside, np.maximum(top, box["center"][2] + 0.5 * box["size"][2]), top)
    return top


def shadow_positions(points: np.ndarray, boxes: list[dict[str, Any]]) -> np.ndarray:
    """Where the CoM's shadow sits for each CoM point [m], (K, 3): under it, just above
    the surface below it (:func:`surface_below`)."""
    pts = np.asarray(points, dtype=float)
    out = pts.copy()
    out[:, 2] = surface_below(pts, boxes) + _SHADOW_LIFT
    return out


_SHADOW_LIFT = 0.003  # above the surface, so that it is not hidden in it [m]


def _shadow(b: _Builder, com0: np.ndarray, boxes: list[dict[str, Any]]) -> str:
    """Add the CoM's shadow (a flat dark disc, see :class:`ReplayScene`) at its first
    frame's place."""
    path = node_path("com", "shadow")
    flat = np.eye(4)  # meshcat's cylinder stands along y: laid flat, its axis along z
    flat[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    flat[:3, 3] = shadow_positions(com0.reshape(1, 3), boxes)[0]
    material = mg.MeshBasicMaterial(color=0x000000, opacity=0.35, transparent=True)
    b.add(path, mg.Mesh(mg.Cylinder(0.002, 0.09), material), flat)
    return path


def _ground(b: _Builder, q: np.ndarray, boxes: list[dict[str, Any]], style: SceneStyle) -> None:
    """Add the ground, its top face at z = 0, spanning the run and the obstacles.

    Args:
        b: The scene being built.
        q: The record's configurations, (N, nq); the base's x, y [m] are its first two.
        boxes: The scenario's obstacle boxes, from :func:`scenario_boxes`.
        style: The ground's margin [m] and colour.
    """
    # terrain: the ground's top face at z = 0, spanning the run and the obstacles
    xy = [q[:, :2].min(axis=0), q[:, :2].max(axis=0)]
    for box in boxes:
        xy.append(box["center"][:2] - 0.5 * box["size"][:2])
        xy.append(box["center"][:2] + 0.5 * box["size"][:2])
    lo = np.min(xy, axis=0) - style.ground_margin
    hi = np.max(xy, axis=0) + style.ground_margin
    thickness = 0.02
    ground = np.eye(4)
    ground[:3, 3] = [*(0.5 * (lo + hi)), -0.5 * thickness - 1e-3]  # just below the grid
    size = [*(hi - lo), thickness]
    colors = style.colors
    b.add(
        node_path("terrain", "ground"),
        mg.Mesh(mg.Box(size), mg.MeshPhongMaterial(color=colors["ground"])),
        ground,
    )


def _obstacles(b: _Builder, boxes: list[dict[str, Any]], colors: dict[str, int]) -> dict[str, str]:
    """Add every obstacle box of the scenario.

    Args:
        b: The scene being built.
        boxes: The scenario's obstacle boxes, from :func:`scenario_boxes`.
        colors: The style's colours.

    Returns:
        Obstacle name -> node path.
    """
    obstacles: dict[str, str] = {}
    taken: set[str] = set()
    for box in boxes:
        path = node_path("terrain", "obstacles", _safe_name(box["name"], taken))
        pose = np.eye(4)
        pose[:3, 3] = box["center"]
        material = mg.MeshPhongMaterial(color=colors["obstacle"])
        b.add(path, mg.Mesh(mg.Box(box["size"].tolist()), material), pose)
        obstacles[box["name"]] = path
    return obstacles


def _patches(b: _Builder, record: Record, colors: dict[str, int]) -> dict[str, str]:
    """Add every friction patch of the scenario, a thin slab on the ground's top face.

    Args:
        b: The scene being built.
        record: The run.
        colors: The style's colours.

    Returns:
        Friction patch name -> node path.

    Raises:
        RecordError: The scenario's friction patches are malformed.
    """
    # friction patches: a thin slab on the ground's top face
    patches: dict[str, str] = {}
    taken: set[str] = set()
    for patch in scenario_patches(record):
        path = node_path("terrain", "patches", _safe_name(patch["name"], taken))
        pose = np.eye(4)
        pose[:3, 3] = [*(0.5 * (patch["lower"] + patch["upper"])), 0.0]  # on the top face
        slab = mg.Box([*(patch["upper"] - patch["lower"]).tolist(), 2e-3])
        b.add(path, mg.Mesh(slab, mg.MeshPhongMaterial(color=colors["patch"])), pose)
        patches[patch["name"]] = path
    return patches


def _force_arrows(
    b: _Builder, record: Record, robot: RobotModel, style: SceneStyle
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """Add the force arrows (thrust, ground reaction, pushes), hidden until shown.

    Args:
        b: The scene being built.
        record: The run; a push arrow per column of its ``disturbance_force``, if any.
        robot: The model; an arrow per thruster frame and per foot.
        style: The arrows' radius [m] and colours.

    Returns:
        The node paths of the thrust, ground reaction and push arrows.
    """
    colors = style.colors
    # force arrows, hidden until the animation shows them
    taken: set[str] = set()
    thrusters = robot.description.thruster_frames
    thrust_arrows = tuple(node_path("forces", "thrust", _safe_name(n, taken)) for n in thrusters)
    taken = set()
    feet = robot.description.feet
    grf_arrows = tuple(node_path("forces", "grf", _safe_name(n, taken)) for n in feet)
    for path in thrust_arrows:
        _arrow(b, path, colors["thrust"], style.arrow_radius)
    for path in grf_arrows:
        _arrow(b, path, colors["grf"], style.arrow_radius)
    pushes = record.arrays.get("disturbance_force")
    push_arrows = tuple(
        node_path("forces", "push", f"{k:02d}")
        for k in range(0 if pushes is None else pushes.shape[1])
    )
    for path in push_arrows:
        _arrow(b, path, colors["push"], 1.5 * style.arrow_radius)
    return thrust_arrows, grf_arrows, push_arrows


def _com_marker_and_trail(
    b: _Builder, com_points: np.ndarray, frame_times: np.ndarray, style: SceneStyle
) -> tuple[str, list[TrailSegment]]:
    """Add the CoM marker and its trail, in segments each shown from its first frame on.

    Args:
        b: The scene being built.
        com_points: Whole-body CoM at each animation frame, world frame [m], (K, 3).
        frame_times: Time of each animation frame [s], (K,).
        style: The trail's segment duration [s] and the colours.

    Returns:
        The marker's node path and the trail's segments.
    """
    colors = style.colors
    # CoM: a marker and a trail in segments, each shown from its first frame on
    com_marker = node_path("com", "marker")
    first = np.eye(4)
    first[:3, 3] = com_points[0]
    b.add(com_marker, mg.Mesh(mg.Sphere(0.02), mg.MeshPhongMaterial(color=colors["com"])), first)
    per = max(1, int(round(style.trail_segment / max(_frame_step(frame_times), 1e-9))))
    segments = []
    for k, start in enumerate(range(0, max(1, len(com_points) - 1), per)):
        pts = com_points[start : start + per + 1]
        if len(pts) < 2:
            break
        path = node_path("com", "trail", f"{k:03d}")
        b.add(path, _line(pts, colors["com"]))
        if start > 0:
            b.hide(path)
        segments.append(TrailSegment(path, start))
    return com_marker, segments


def _reference(
    b: _Builder, reference_points: np.ndarray | None, colors: dict[str, int]
) -> str | None:
    """Add the body reference, where the record has one: its whole path, and a marker.

    Args:
        b: The scene being built.
        reference_points: Body reference ``x_r`` at each frame [m], (K, 3) (NaN where not
            yet set), or ``None``.
        colors: The style's colours.

    Returns:
        The marker's node path, or ``None`` without a reference.
    """
    # the body reference, where the record has one: its whole path, and a marker
    reference_marker = None
    if reference_points is not None:
        finite = np.all(np.isfinite(reference_points), axis=1)
        if finite.sum() >= 2:
            b.add(
                node_path("reference", "path"), _line(reference_points[finite], colors["reference"])
            )
        reference_marker = node_path("reference", "marker")
        material = mg.MeshPhongMaterial(color=colors["reference"], opacity=0.7)
        b.add(reference_marker, mg.Mesh(mg.Sphere(0.015), material))
        b.hide(reference_marker)
    return reference_marker


def _camera_commands(b: _Builder, camera: CameraPlan) -> None:
    """The camera at the following distance from its first target, with its field of view.

    ``/Cameras/default`` stays at the origin: meshcat's orbit controls look at a point of
    the camera's own frame (``rotated``, three.js's world), which the page's script moves.
    """
    lens = Path(("Cameras", "default", "rotated", "<object>"))
    where = world_to_rotated(camera.targets[0] + camera.follow_offset).tolist()
    b.commands.append(SetProperty("position", where, lens))
    b.commands.append(SetProperty("fov", camera.fov_deg, lens))


def _course_camera(b: _Builder, q: np.ndarray) -> None:
    """The camera orbiting the middle of the run, far enough to see all of it. meshcat's
    camera sits in a y-up frame ("rotated") below /Cameras/default: (x, y, z) there is
    (x, -z, y) in the world."""
    target = np.eye(4)
    target[:3, 3] = [*(0.5 * (q[:, :2].min(axis=0) + q[:, :2].max(axis=0))), 0.4]
    reach = max(1.0, 0.6 * float(np.ptp(q[:, 0])))
    b.commands.append(SetTransform(target, Path(("Cameras", "default"))))
    b.commands.append(
        SetProperty(
            "position",
            [0.6 * reach, 0.5 * reach, 1.6 * reach],  # world: ahead, to the right, above
            Path(("Cameras", "default", "rotated", "<object>")),
        )
    )


def _frame_step(frame_times: np.ndarray) -> float:
    return float(frame_times[1] - frame_times[0]) if len(frame_times) > 1 else 1.0
