"""The simulator's terrain as controllers see it (``harpy_control.control.terrain_view``)."""

from __future__ import annotations

from harpy_control.control.terrain_view import Friction, Obstacle
from sim.physics.friction_patches import patch_at
from sim.physics.ground import GroundParams
from sim.physics.terrain import Terrain

__all__ = ["TerrainPerception"]


class TerrainPerception:
    """Read-only :class:`~harpy_control.control.terrain_view.TerrainView` of a terrain and its
    ground.

    Args:
        terrain: The scene's ground and boxes.
        ground: The ground model's parameters (its friction is the ground's friction).
    """

    def __init__(self, terrain: Terrain, ground: GroundParams) -> None:
        self._terrain = terrain
        self._friction = Friction(ground.mu_s, ground.mu_c)
        self._obstacles = tuple(
            Obstacle(b.name, tuple(map(float, b.lower)), tuple(map(float, b.upper)), b.walkable)
            for b in terrain.boxes
        )

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return self._obstacles

    def height_at(self, x: float, y: float) -> float:
        return self._terrain.height_at(x, y)

    def friction_at(self, x: float, y: float) -> Friction:
        """The friction under ``(x, y)``: a patch's on the floor, the ground's elsewhere
        (box tops included)."""
        if self._terrain.patches and self._terrain.height_at(x, y) <= 0.0:
            patch = patch_at(self._terrain.patches, x, y)
            if patch is not None:
                return Friction(patch.mu_s, patch.mu_c)
        return self._friction
