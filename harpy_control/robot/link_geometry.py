"""The links' shapes from the URDF: surface points for planning, exact distances to boxes.

The robot's ``<visual>`` shapes (boxes, cylinders, spheres, and meshes such as Bolt's STL
files, found in :func:`~harpy_control.robot.library.package_dirs`) are read once
through Pinocchio's geometry model. :meth:`LinkGeometry.points` gives world points on each
shape's outline (box corners, cylinder rims, sphere poles, mesh vertices), which the jump
planner uses for the robot's extent; :meth:`LinkGeometry.box_clearance` gives the exact
distance from every shape to an axis-aligned box (hpp-fcl's GJK/EPA), which the metrics use
to check the plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import hppfcl
import numpy as np
import pinocchio as pin

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.library import package_dirs
from harpy_control.robot.model import RobotModel

__all__ = ["LinkGeometry"]

_RIM = 8  # points on each rim of a cylinder (the outline is within r (1 - cos(pi/8)) of them)


def _outline(geometry: hppfcl.CollisionGeometry) -> np.ndarray:
    """Points on a primitive's outline in its own frame [m], (k, 3)."""
    if isinstance(geometry, hppfcl.Box):
        hx, hy, hz = (float(h) for h in geometry.halfSide)
        return np.array([(sx * hx, sy * hy, sz * hz) for sx in (-1, 1) for sy in (-1, 1)
                         for sz in (-1, 1)])  # fmt: skip
    if isinstance(geometry, hppfcl.Cylinder | hppfcl.Capsule):
        r, h = float(geometry.radius), float(geometry.halfLength)
        if isinstance(geometry, hppfcl.Capsule):
            h += r
        ang = np.arange(_RIM) * (2.0 * math.pi / _RIM)
        rim = np.column_stack((r * np.cos(ang), r * np.sin(ang), np.zeros(_RIM)))
        return np.vstack((rim + (0.0, 0.0, h), rim - (0.0, 0.0, h)))
    if isinstance(geometry, hppfcl.Sphere):
        r = float(geometry.radius)
        return np.vstack((np.eye(3) * r, -np.eye(3) * r))
    if isinstance(geometry, hppfcl.BVHModelBase):  # a mesh: its vertices (hull inside them)
        return np.array(geometry.vertices(), dtype=float)
    raise RobotDescriptionError(
        f"link geometry {type(geometry).__name__} is not a box, cylinder, capsule, sphere or mesh"
    )


def _covering_spheres(geometry: hppfcl.CollisionGeometry) -> list[tuple[np.ndarray, float]]:
    """Spheres whose union covers a primitive, in its own frame: ``(centre, radius)``; a
    long shape gets several along its length (a tight cover for lower bounds)."""
    offset = np.zeros(3)
    if isinstance(geometry, hppfcl.Sphere):
        return [(np.zeros(3), float(geometry.radius))]
    if isinstance(geometry, hppfcl.BVHModelBase):  # a mesh: the spheres of its bounding box
        vertices = np.array(geometry.vertices(), dtype=float)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        offset, half = 0.5 * (low + high), 0.5 * (high - low)
    elif isinstance(geometry, hppfcl.Box):
        half = np.array([float(h) for h in geometry.halfSide])
    else:  # cylinder or capsule about z
        r = float(geometry.radius)
        h = float(geometry.halfLength) + (r if isinstance(geometry, hppfcl.Capsule) else 0.0)
        half = np.array([r, r, h])
    axis = int(np.argmax(half))
    cross = float(np.linalg.norm(np.delete(half, axis)))
    k = max(1, int(math.ceil(half[axis] / max(cross, 1e-3))))
    step = half[axis] / k  # k slabs along the long axis, each covered by one sphere
    out = []
    for i in range(k):
        c = offset.copy()
        c[axis] += -half[axis] + (2 * i + 1) * step
        out.append((c, math.hypot(cross, step)))
    return out


class LinkGeometry:
    """The robot's visual shapes, placed at a configuration.

    Args:
        robot: The model (its URDF text is read for the ``<visual>`` elements).

    Raises:
        RobotDescriptionError: The URDF's visual geometry cannot be built, or a shape is
            not a primitive.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        try:
            self.geometry = pin.buildGeomFromUrdfString(
                robot.model, robot.urdf_text, pin.GeometryType.VISUAL,
                package_dirs=package_dirs(),
            )  # fmt: skip
        except (RuntimeError, ValueError) as exc:
            raise RobotDescriptionError(f"cannot build the links' visual geometry: {exc}") from exc
        self.objects = list(self.geometry.geometryObjects)
        self.names = tuple(o.name for o in self.objects)
        self._outlines = [_outline(o.geometry) for o in self.objects]
        # each shape's reach from the root joint and from each foot, bounded over every
        # configuration: the lengths of the joint chain between, the shape's own placement
        # and size
        extents = [
            float(np.linalg.norm(o.placement.translation))
            + float(np.linalg.norm(pts, axis=1).max())
            for o, pts in zip(self.objects, self._outlines, strict=True)
        ]
        self.root_reach = tuple(
            self._chain_length(o.parentJoint, 1) + e
            for o, e in zip(self.objects, extents, strict=True)
        )
        self.reach = max(self.root_reach)
        # spheres that cover each shape, in its joint's frame: (shape index, centre, radius)
        cover = []
        for i, o in enumerate(self.objects):
            for centre, radius in _covering_spheres(o.geometry):
                at = o.placement.rotation @ centre + o.placement.translation
                cover.append((i, o.parentJoint, at, radius))
        self.cover_shape = np.array([c[0] for c in cover], dtype=np.int64)
        self.cover_joint = np.array([c[1] for c in cover], dtype=np.int64)
        self.cover_centre = np.array([c[2] for c in cover])
        self.cover_radius = np.array([c[3] for c in cover])
        frames = robot.model.frames
        self.foot_reach: list[tuple[float, ...]] = []  # [foot][shape], inf: not on its leg
        for fid in robot.foot_ids:
            joint = frames[fid].parentJoint
            offset = float(np.linalg.norm(frames[fid].placement.translation))
            row = []
            foot_at = frames[fid].placement.translation
            for o, pts in zip(self.objects, self._outlines, strict=True):
                size = float(np.linalg.norm(pts, axis=1).max())
                if o.parentJoint == joint:  # on the foot's own link: a fixed distance
                    gap = float(np.linalg.norm(o.placement.translation - foot_at))
                    row.append(gap + size)
                    continue
                length = self._chain_length(joint, o.parentJoint)
                e = float(np.linalg.norm(o.placement.translation)) + size
                row.append(length + offset + e if math.isfinite(length) else math.inf)
            self.foot_reach.append(tuple(row))

    def _chain_length(self, joint: int, ancestor: int) -> float:
        """Summed joint offsets from ``ancestor``'s origin down to ``joint``'s [m]; ``inf``
        when ``ancestor`` is not on ``joint``'s chain to the root."""
        total = 0.0
        while joint != ancestor:
            if joint <= 1:
                return math.inf
            total += float(np.linalg.norm(self.model.jointPlacements[joint].translation))
            joint = self.model.parents[joint]
        return total

    def _placements(self, q: np.ndarray) -> list[pin.SE3]:
        pin.forwardKinematics(self.model, self.data, q)
        return [self.data.oMi[o.parentJoint] * o.placement for o in self.objects]

    def centres(self, q: np.ndarray) -> np.ndarray:
        """World centre of every shape at ``q`` [m], (n_shapes, 3); each shape lies within
        :attr:`radius` of its centre."""
        return np.array([M.translation for M in self._placements(q)])

    def points(self, q: np.ndarray) -> np.ndarray:
        """World points on every shape's outline at ``q`` [m], (k, 3)."""
        out = [
            pts @ M.rotation.T + M.translation
            for M, pts in zip(self._placements(q), self._outlines, strict=True)
        ]
        return np.vstack(out)

    def shape_distance(self, q: np.ndarray, shape: int, lower: Sequence[float],
                       upper: Sequence[float]) -> float:  # fmt: skip
        """Distance from shape ``shape`` at ``q`` to the box ``[lower, upper]`` [m] (0 when
        they touch or overlap)."""
        pin.forwardKinematics(self.model, self.data, q)
        obj = self.objects[shape]
        M = self.data.oMi[obj.parentJoint] * obj.placement
        return self._distance(obj.geometry, M, lower, upper)

    @staticmethod
    def _distance(geometry: hppfcl.CollisionGeometry, M: pin.SE3, lower: Sequence[float],
                  upper: Sequence[float]) -> float:  # fmt: skip
        lo, up = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        solid = hppfcl.Box(*(up - lo))
        at = hppfcl.Transform3f(np.eye(3), 0.5 * (lo + up))
        pose = hppfcl.Transform3f(M.rotation, M.translation)
        result = hppfcl.DistanceResult()
        d = hppfcl.distance(geometry, pose, solid, at, hppfcl.DistanceRequest(), result)
        return max(float(d), 0.0)

    def box_clearance(
        self, q: np.ndarray, boxes: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> np.ndarray:
        """Distance from each shape to each box at ``q`` [m], (n_shapes, n_boxes); a shape
        that touches or enters a box counts 0.

        Args:
            boxes: ``(lower, upper)`` corners of axis-aligned boxes, world frame [m].
        """
        out = np.empty((len(self.objects), len(boxes)))
        for i, (obj, M) in enumerate(zip(self.objects, self._placements(q), strict=True)):
            for j, (lo, up) in enumerate(boxes):
                out[i, j] = self._distance(obj.geometry, M, lo, up)
        return out
