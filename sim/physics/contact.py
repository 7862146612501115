"""A point's contact with the terrain: which surface, how deep, its normal and tangents.

The terrain finds contacts (:mod:`sim.physics.terrain`); the ground law turns one into a
force (:mod:`sim.physics.ground`). Surface ids are :data:`GROUND` (``0``) for the ground,
``k + 1`` for box ``k``, and :data:`NO_CONTACT` (``-1``) for a point in the air.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GROUND", "NO_CONTACT", "Contact"]

GROUND = 0
NO_CONTACT = -1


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
