"""Terrain: flat ground at z = 0 plus axis-aligned boxes (obstacles), and patches of the
ground with their own friction (:mod:`sim.friction_patches`).

A contact query finds, for a point, the solid it penetrates and the surface it is nearest
to exit through: the ground, or a box's top, side or bottom. Surface ids are ``0`` for the
ground and ``k + 1`` for box ``k``, so a foot that touches an obstacle is counted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from harpy_control.exceptions import ScenarioError

if TYPE_CHECKING:
    from sim.friction_patches import FrictionPatch

__all__ = ["Box", "Contact", "Terrain", "GROUND", "NO_CONTACT"]

GROUND = 0
NO_CONTACT = -1

# Tangent bases (t1, t2) per outward normal axis: for the ground and box tops the paper's
# friction axes x and y; for sides the two axes in the face.
_TANGENTS = {
    2: (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
    0: (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    1: (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}


@dataclass(frozen=True)
class Box:
    """An axis-aligned box obstacle.

    Attributes:
        center: Box centre, world frame [m].
        size: Full extents along x, y, z [m], all positive.
        name: Label used in messages and the viewer.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    name: str = "box"

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=float)
        s = np.asarray(self.size, dtype=float)
        if (
            c.shape != (3,)
            or s.shape != (3,)
            or not (np.all(np.isfinite(c)) and np.all(np.isfinite(s)))
        ):
            raise ScenarioError(f"box '{self.name}': center and size must be 3 finite numbers")
        if np.any(s <= 0.0):
            raise ScenarioError(f"box '{self.name}': size {s.tolist()} must be positive")

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float) - 0.5 * np.asarray(self.size, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float) + 0.5 * np.asarray(self.size, dtype=float)


@dataclass(frozen=True)
class Contact:
    """Result of a contact query for one point.

    Attributes:
        surface: ``GROUND``, ``k + 1`` for box ``k``, or ``NO_CONTACT``.
        depth: Penetration depth along the normal [m] (>= 0; 0 without contact).
        normal: Outward unit normal of the surface, world frame.
        tangents: Two unit tangents spanning the surface, world frame.
    """

    surface: int
    depth: float
    normal: np.ndarray
    tangents: tuple[np.ndarray, np.ndarray]


_UP = np.array([0.0, 0.0, 1.0])
_FREE = Contact(NO_CONTACT, 0.0, _UP, _TANGENTS[2])


class Terrain:
    """Flat ground at z = 0 plus boxes, and friction patches on the ground.

    Args:
        boxes: The obstacles.
        patches: Rectangles of the ground with their own friction (the last on top).
    """

    def __init__(self, boxes: Iterable[Box] = (), patches: Iterable[FrictionPatch] = ()) -> None:
        self.boxes: tuple[Box, ...] = tuple(boxes)
        self.patches: tuple[FrictionPatch, ...] = tuple(patches)
        self._lower = np.array([b.lower for b in self.boxes]).reshape(-1, 3)
        self._upper = np.array([b.upper for b in self.boxes]).reshape(-1, 3)

    def height_at(self, x: float, y: float) -> float:
        """Height of the highest surface under ``(x, y)`` [m]."""
        h = 0.0
        for lo, up in zip(self._lower, self._upper, strict=True):
            if lo[0] <= x <= up[0] and lo[1] <= y <= up[1]:
                h = max(h, float(up[2]))
        return h

    def contact(self, p: Sequence[float]) -> Contact:
        """The surface a point penetrates, with depth and normal (world frame).

        Boxes take precedence over the ground: a box that rests on (or sinks into) the ground
        is treated as reaching down into it, so a loaded foot at the foot of a step still
        feels the step's side, and is pushed back out of it, not down under it.
        """
        px, py, pz = float(p[0]), float(p[1]), float(p[2])
        best = _FREE
        for k in range(len(self.boxes)):
            lo, up = self._lower[k], self._upper[k]
            grounded = lo[2] <= 0.0
            if not (lo[0] < px < up[0] and lo[1] < py < up[1] and pz < up[2]):
                continue
            if not grounded and pz <= lo[2]:
                continue
            # depth to exit through each face: -x, +x, -y, +y, -z, +z
            bottom = math.inf if grounded else pz - lo[2]
            depths = (px - lo[0], up[0] - px, py - lo[1], up[1] - py, bottom, up[2] - pz)
            face = min(range(6), key=depths.__getitem__)
            depth = float(depths[face])
            if best.surface != NO_CONTACT and best.depth <= depth:
                continue
            axis, sign = divmod(face, 2)
            normal = np.zeros(3)
            normal[axis] = 1.0 if sign else -1.0
            best = Contact(k + 1, depth, normal, _TANGENTS[axis])
        if best.surface == NO_CONTACT and pz < 0.0:
            best = Contact(GROUND, -pz, _UP, _TANGENTS[2])
        return best
