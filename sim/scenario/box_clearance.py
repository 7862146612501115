"""The least distance between the robot's links and the scenario's boxes, from a record.

Every row of the record counts. A shape's distance at a row is bounded below by the
distance from the root joint (and from the shape's foot, recorded) to the box minus the
shape's reach from there (:class:`LinkGeometry`, a bound over every configuration), so the
(row, shape, box) triples are taken nearest first and the exact (hpp-fcl) distance is
computed only until that bound exceeds the least distance found: the minimum is exact
without evaluating rows that cannot hold it.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin

from harpy_control.io.record import Record
from harpy_control.robot.link_geometry import LinkGeometry
from harpy_control.robot.model import RobotModel

__all__ = ["box_clearances", "min_box_clearance"]


@functools.lru_cache(maxsize=4)
def _geometry(urdf: str) -> LinkGeometry:
    """The links' shapes of a record's URDF (kept: records of one robot share them)."""
    return LinkGeometry(RobotModel.load(urdf))


def _box_bounds(record: Record) -> list[tuple[np.ndarray, np.ndarray]]:
    return [bounds for _, bounds in _named_boxes(record)]


def _named_boxes(record: Record) -> list[tuple[str, tuple[np.ndarray, np.ndarray]]]:
    boxes = record.scenario.get("terrain", {}).get("boxes", [])
    out = []
    for i, b in enumerate(boxes):
        c, s = np.asarray(b["center"], dtype=float), np.asarray(b["size"], dtype=float)
        out.append((str(b.get("name", f"box_{i}")), (c - 0.5 * s, c + 0.5 * s)))
    return out


def box_clearances(record: Record) -> dict[str, float]:
    """Each box's least distance from any link's shape over the whole run [m], by the
    box's name (0 where a link touched it)."""
    if len(record["t"]) == 0:
        return {}
    return {name: _least(record, [bounds]) for name, bounds in _named_boxes(record)}


def min_box_clearance(record: Record) -> float | None:
    """Least distance from any link's shape to any box over the whole run [m] (0 when a
    link touches a box); ``None`` without boxes."""
    boxes = _box_bounds(record)
    if not boxes or len(record["t"]) == 0:
        return None
    return _least(record, boxes)


def _least(record: Record, boxes: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Least distance from any link's shape to the ``boxes`` over the whole run [m]."""
    geometry = _geometry(record.urdf)
    q_all = record["q"]
    # rows whose root is within ``near`` plus the links' reach of a box first; when the
    # least distance among them is below ``near``, no other row can hold a smaller one
    root = q_all[:, :3]
    root_gap = np.full(len(q_all), math.inf)
    for lo, up in boxes:
        gap = np.maximum(np.maximum(lo - root, root - up), 0.0)
        root_gap = np.minimum(root_gap, np.linalg.norm(gap, axis=1) - geometry.reach)
    near = 0.5
    rows = np.flatnonzero(root_gap < near)
    best = _exact_min(geometry, q_all[rows], boxes) if rows.size else math.inf
    if best >= near:
        best = _exact_min(geometry, q_all, boxes)
    return best


def _exact_min(
    geometry: LinkGeometry, q: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray]]
) -> float:
    """The least shape-to-box distance over the configurations ``q`` [m]: the covering
    spheres' bounds nearest first, the exact distance until a bound exceeds the least."""
    model, data = geometry.model, geometry.data
    joints = np.unique(geometry.cover_joint)
    slot = {int(j): k for k, j in enumerate(joints)}
    placements = np.empty((len(q), len(joints), 4, 4))
    oMi = data.oMi
    order = joints.tolist()
    for i in range(len(q)):  # the joints' placements, row by row
        pin.forwardKinematics(model, data, q[i])
        placements[i] = [oMi[j].homogeneous for j in order]
    rot, pos = placements[:, :, :3, :3], placements[:, :, :3, 3]
    idx = np.array([slot[int(j)] for j in geometry.cover_joint])
    # the covering spheres' centres, every row: (rows, spheres, 3)
    centres = np.einsum("nsab,sb->nsa", rot[:, idx], geometry.cover_centre) + pos[:, idx]
    candidates = []  # (lower bound, row, shape, box)
    for b, (lo, up) in enumerate(boxes):
        gap = np.maximum(np.maximum(lo - centres, centres - up), 0.0)
        bound = np.linalg.norm(gap, axis=2) - geometry.cover_radius  # (rows, spheres)
        for shape in np.unique(geometry.cover_shape):
            per_shape = bound[:, geometry.cover_shape == shape].min(axis=1)
            candidates.append((per_shape, shape, b))
    best = math.inf
    flat = np.concatenate([c[0] for c in candidates])
    n = len(q)
    for f in np.argsort(flat, kind="stable"):
        if flat[f] >= best:
            break
        which, row = divmod(int(f), n)
        _, shape, b = candidates[which]
        best = min(best, geometry.shape_distance(q[row], int(shape), *boxes[b]))
    return best
