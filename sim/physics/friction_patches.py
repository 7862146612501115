"""Patches of ground with their own friction (``[[terrain.patches]]`` in a scenario).

A patch is an axis-aligned rectangle of the ground (z = 0) with its own static and
Coulomb coefficients; inside it the ground model uses them in place of the scenario's
``[ground]`` ones (every other ground parameter is shared). Where patches overlap, the one
listed last is on top. Box tops keep the ground's friction: a patch is a property of the
floor, not of the obstacles on it::

    [[terrain.patches]]
    name = "ice"
    x = [2.0, 3.5]      # extent along x [m]
    y = [-1.0, 1.0]     # extent along y [m]
    mu_s = 0.3
    mu_c = 0.27
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from harpy_control.exceptions import ScenarioError
from sim.physics.ground import GroundParams

__all__ = ["FrictionPatch", "MU_MAX", "parse_patches", "patch_at"]

MU_MAX = 2.0
"""Largest friction coefficient a patch may have (coefficients lie in (0, MU_MAX])."""
_KEYS = {"name", "x", "y", "mu_s", "mu_c"}


@dataclass(frozen=True)
class FrictionPatch:
    """A rectangle of ground with its own friction.

    Attributes:
        name: Label for messages and the viewer.
        x: Extent along x, ``(low, high)`` [m].
        y: Extent along y, ``(low, high)`` [m].
        mu_s: Static friction coefficient, in (0, 2].
        mu_c: Coulomb friction coefficient, in (0, 2], at most ``mu_s``.
    """

    name: str
    x: tuple[float, float]
    y: tuple[float, float]
    mu_s: float
    mu_c: float

    def __post_init__(self) -> None:
        for axis in ("x", "y"):
            lo, hi = getattr(self, axis)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ScenarioError(
                    f"terrain patch '{self.name}': {axis} = {[lo, hi]} must be [low, high] "
                    "with low < high"
                )
        for key in ("mu_s", "mu_c"):
            value = getattr(self, key)
            if not (math.isfinite(value) and 0.0 < value <= MU_MAX):
                raise ScenarioError(
                    f"terrain patch '{self.name}': {key} = {value!r} must be in (0, {MU_MAX:g}]"
                )
        if self.mu_c > self.mu_s:
            raise ScenarioError(
                f"terrain patch '{self.name}': mu_c = {self.mu_c} exceeds mu_s = {self.mu_s}"
            )

    def contains(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies on the patch (edges included)."""
        return self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]

    def ground(self, base: GroundParams) -> GroundParams:
        """The ground parameters on the patch: ``base`` with the patch's friction."""
        return dataclasses.replace(base, mu_s=self.mu_s, mu_c=self.mu_c)


def _pair(value: Any, where: str) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2
    if ok:
        ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok:
        raise ScenarioError(f"{where} = {value!r} must be a list of 2 numbers [low, high]")
    return float(value[0]), float(value[1])


def _coefficient(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where} = {value!r} must be a number in (0, {MU_MAX:g}]")
    return float(value)


def parse_patches(raw: Any) -> tuple[FrictionPatch, ...]:
    """Validate the scenario's ``[[terrain.patches]]`` entries.

    Raises:
        ScenarioError: One line naming the entry and the key at fault (unknown key, missing
            key, wrong length, an empty extent, friction outside (0, 2] or ``mu_c > mu_s``).
    """
    if not isinstance(raw, list):
        raise ScenarioError("terrain.patches must be an array of tables ([[terrain.patches]])")
    patches = []
    for i, entry in enumerate(raw):
        where = f"terrain.patches[{i}]"
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where} must be a table")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
        missing = sorted({"x", "y", "mu_s", "mu_c"} - set(entry))
        if missing:
            raise ScenarioError(f"{where}: missing key(s) {missing}")
        name = entry.get("name", f"patch{i}")
        if not isinstance(name, str):
            raise ScenarioError(f"{where}.name = {name!r} must be a string")
        patches.append(
            FrictionPatch(
                name=name,
                x=_pair(entry["x"], f"{where}.x"),
                y=_pair(entry["y"], f"{where}.y"),
                mu_s=_coefficient(entry["mu_s"], f"{where}.mu_s"),
                mu_c=_coefficient(entry["mu_c"], f"{where}.mu_c"),
            )
        )
    return tuple(patches)


def patch_at(patches: Sequence[FrictionPatch], x: float, y: float) -> FrictionPatch | None:
    """The patch on top at ``(x, y)`` (the last listed that contains it), or ``None``."""
    for patch in reversed(patches):
        if patch.contains(x, y):
            return patch
    return None
