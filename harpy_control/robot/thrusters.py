"""Thrusters as they are built: a response time, a thrust-rate limit, a thrust axis.

The paper takes its thrusters to be massless and "capable of providing forces in any
directions". A ducted fan takes tens of milliseconds to change its thrust, pushes one way
along its axis, and turns its axis only as far as a gimbal lets it. :class:`ThrusterModel`
describes that, the same for every thruster of a robot:

* ``axis``: the thrust axis in each thruster's frame (the URDF's thruster frames);
* ``max_force`` [N]: each thruster's own (the URDF's ``<harpy><thruster max_force>``);
* ``min_force`` [N]: the most it pulls back along the axis, as a negative number (``0``: a
  fan that only pushes; ``-max_force``: it reverses fully);
* ``vectoring_deg``: the half-angle of the cone about the axis (about minus the axis for a
  reversed thrust) the force may point in: ``0`` for a thruster fixed to the torso, ``180``
  for the paper's any direction;
* ``time_constant_s``: a first-order response of the thrust vector to its command;
* ``rate_limit_n_per_s``: the fastest the thrust vector changes [N/s] (``inf``: none).

The robot gives it (its robot file's ``[thruster_model]`` table,
:mod:`harpy_control.control.tuning`; ``--robot harpy_hw`` carries realistic values) and a
scenario's ``[thrusters]`` table (the same keys) overrides any of it. Harpy's default is
the paper's ideal thruster (:meth:`ThrusterModel.ideal`), under which nothing is simulated
and every record is what it was. The simulator applies the
model at every step (:mod:`sim.loop.thrusters`) and records what each thruster delivered
(``thrust``) beside what was commanded (``thrust_command``); the controllers read it from the
robot (:attr:`~harpy_control.robot.model.RobotModel.thruster_model`) and keep their commands
inside it (:meth:`ThrusterModel.feasible`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from harpy_control.exceptions import ScenarioError

__all__ = [
    "THRUSTER_KEYS",
    "ThrusterModel",
    "lift_into_cone",
    "parse_thruster_table",
    "project_to_cone",
]

THRUSTER_KEYS = ("axis", "min_force", "vectoring_deg", "time_constant_s", "rate_limit_n_per_s")
"""The keys of a ``[thrusters]`` table."""


def project_to_cone(f: np.ndarray, axis: np.ndarray, half_angle: float, most: float) -> np.ndarray:
    """The point nearest ``f`` (3,) in the cone of ``half_angle`` [rad] about the unit
    ``axis``, no longer than ``most`` [N] (the Euclidean projection onto the cone, then onto
    the ball: for a convex cone of the ball's centre the two commute)."""
    if most <= 0.0:
        return np.zeros(3)
    size = float(np.linalg.norm(f))
    if size == 0.0:
        return np.zeros(3)
    if half_angle < math.pi:
        along = float(f @ axis)
        angle = math.acos(max(-1.0, min(1.0, along / size)))
        if angle > half_angle:
            if angle >= half_angle + 0.5 * math.pi:
                return np.zeros(3)
            if half_angle == 0.0:
                f = along * axis
            else:  # onto the cone's surface, in the plane of f and the axis
                side = f - along * axis
                side /= float(np.linalg.norm(side))
                ray = math.cos(half_angle) * axis + math.sin(half_angle) * side
                f = size * math.cos(angle - half_angle) * ray
            size = float(np.linalg.norm(f))
    if size > most:
        f = f * (most / size)
    return np.asarray(f, dtype=float)


def lift_into_cone(
    f: np.ndarray, direction: np.ndarray, axis: np.ndarray, half_angle: float
) -> float:
    """The least ``beta >= 0`` that brings ``f + beta * direction`` (3,) into the cone of
    ``half_angle`` [rad] about the unit ``axis`` (``w . axis >= |w| cos(half_angle)``).

    A controller that asks its thrusters for a force they cannot point (the walking thrust
    is mostly fore-aft, the cone about the torso's axis) adds to it a share along a
    direction its own model lets it move freely (for the VLIP, the leg's: the leg then
    carries that much less, and the ground force keeps its direction). ``h(beta) = w . axis
    - |w| cos(half_angle)`` increases in ``beta`` where ``direction`` points inside the cone
    (it is concave, with the positive slope ``direction . axis - cos(half_angle)`` at
    infinity), so the root is the larger one of the quadratic ``(w . axis)^2 = cos^2 |w|^2``.

    Raises:
        ValueError: ``direction`` (a unit vector) not strictly inside the cone: no share
            along it brings every force in.
    """
    c = math.cos(half_angle)
    fa, da = float(f @ axis), float(direction @ axis)
    if half_angle >= math.pi or fa >= c * float(np.linalg.norm(f)):
        return 0.0
    if da <= c:
        raise ValueError(
            f"the direction is {math.degrees(math.acos(max(-1.0, min(1.0, da)))):.1f} deg off "
            f"the axis, outside the {math.degrees(half_angle):.1f} deg cone"
        )
    a2 = da * da - c * c
    b = fa * da - c * c * float(f @ direction)
    c0 = fa * fa - c * c * float(f @ f)
    return max(0.0, (-b + math.sqrt(max(b * b - a2 * c0, 0.0))) / a2)


@dataclass(frozen=True)
class ThrusterModel:
    """One robot's thrusters (see the module docstring).

    Attributes:
        max_force: Each thruster's largest thrust [N] (n,).
        axis: The thrust axis in the thrusters' frames (unit, (3,)).
        min_force: The most a thruster pulls back along its axis, ``<= 0`` [N] (``None``:
            ``-max_force``, it reverses fully).
        vectoring_deg: The cone's half-angle about the axis [deg], in [0, 180].
        time_constant_s: The first-order response's time constant [s] (``0``: none).
        rate_limit_n_per_s: The largest rate of change of the thrust vector [N/s].
    """

    max_force: tuple[float, ...]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    min_force: float | None = None
    vectoring_deg: float = 180.0
    time_constant_s: float = 0.0
    rate_limit_n_per_s: float = math.inf

    @classmethod
    def ideal(cls, max_force: tuple[float, ...]) -> ThrusterModel:
        """The paper's thruster: any direction, at once, up to its limit."""
        return cls(tuple(float(f) for f in max_force))

    @property
    def is_ideal(self) -> bool:
        """Whether it is the paper's thruster (nothing to simulate)."""
        reverses = self.min_force is None or all(self.min_force <= -f for f in self.max_force)
        return (
            self.vectoring_deg >= 180.0
            and reverses
            and self.time_constant_s == 0.0
            and math.isinf(self.rate_limit_n_per_s)
        )

    @property
    def unit_axis(self) -> np.ndarray:
        a = np.asarray(self.axis, dtype=float)
        return a / float(np.linalg.norm(a))

    @property
    def aimed_half_angle(self) -> float:
        """The cone's half-angle [rad] a controller aims its commands inside: a tenth
        inside the cone (a degree at least, half of it at most), so that
        the torso's turn over a held command and the lag do not take the thrust out of it."""
        half = math.radians(self.vectoring_deg)
        if half >= math.pi:
            return half
        return half - min(max(0.1 * half, math.radians(1.0)), 0.5 * half)

    def reverse_limit(self, k: int) -> float:
        """How hard thruster ``k`` pulls back along its axis at most [N] (``>= 0``)."""
        if self.min_force is None:
            return self.max_force[k]
        return min(-self.min_force, self.max_force[k])

    def feasible(self, k: int, force: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """The thrust nearest ``force`` (3,) [N, world frame] that thruster ``k`` can give
        with its frame at ``rotation`` (3, 3, frame to world): inside its cone about the
        axis and its limit, or inside the cone about minus the axis and the reverse limit,
        whichever is nearer."""
        if self.vectoring_deg >= 180.0:
            return project_to_cone(force, self.unit_axis, math.pi, self.max_force[k])
        axis = rotation @ self.unit_axis
        half = math.radians(self.vectoring_deg)
        ahead = project_to_cone(force, axis, half, self.max_force[k])
        back = self.reverse_limit(k)
        if back <= 0.0:
            return ahead
        behind = project_to_cone(force, -axis, half, back)
        f = np.asarray(force, dtype=float)
        return ahead if np.sum((ahead - f) ** 2) <= np.sum((behind - f) ** 2) else behind

    def with_table(self, table: Mapping[str, Any], where: str = "thrusters") -> ThrusterModel:
        """This model with a ``[thrusters]`` table's values over it (checked)."""
        return parse_thruster_table(table, self.max_force, where, base=self)


def _positive_or_zero(value: Any, where: str, upper: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
        raise ScenarioError(f"{where} = {value!r} must be a number")
    if not 0.0 <= float(value) <= upper:
        bound = f"in [0, {upper:g}]" if math.isfinite(upper) else ">= 0"
        raise ScenarioError(f"{where} = {value!r} must be {bound}")
    return float(value)


def parse_thruster_table(
    table: Any,
    max_force: tuple[float, ...],
    where: str = "thrusters",
    base: ThrusterModel | None = None,
) -> ThrusterModel:
    """A ``[thrusters]`` table (see the module docstring) over ``base`` (the ideal
    thruster when ``None``), for thrusters of ``max_force`` [N].

    Raises:
        ScenarioError: Not a table, an unknown key, or a value out of its range; one line
            naming it.
    """
    model = base if base is not None else ThrusterModel.ideal(max_force)
    if not isinstance(table, Mapping):
        raise ScenarioError(f"[{where}] must be a table")
    unknown = sorted(set(table) - set(THRUSTER_KEYS))
    if unknown:
        raise ScenarioError(f"[{where}]: unknown key(s) {unknown}; allowed: {list(THRUSTER_KEYS)}")
    values: dict[str, Any] = {}
    if "axis" in table:
        axis = table["axis"]
        ok = isinstance(axis, list | tuple) and len(axis) == 3
        ok = ok and all(not isinstance(x, bool) and isinstance(x, int | float) for x in axis)
        if not ok or not all(math.isfinite(x) for x in axis) or math.hypot(*axis) == 0.0:
            raise ScenarioError(f"{where}.axis = {axis!r} must be 3 finite numbers, not all 0")
        values["axis"] = tuple(float(x) for x in axis)
    if "min_force" in table:
        v = table["min_force"]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"{where}.min_force = {v!r} must be a finite number")
        if v > 0.0:
            raise ScenarioError(
                f"{where}.min_force = {v!r} must be <= 0 (0: the thruster only pushes; "
                "-max_force: it reverses fully)"
            )
        values["min_force"] = float(v)
    if "vectoring_deg" in table:
        values["vectoring_deg"] = _positive_or_zero(
            table["vectoring_deg"], f"{where}.vectoring_deg", 180.0
        )
    if "time_constant_s" in table:
        tau = _positive_or_zero(table["time_constant_s"], f"{where}.time_constant_s")
        if math.isinf(tau):
            raise ScenarioError(f"{where}.time_constant_s = {tau!r} must be finite")
        values["time_constant_s"] = tau
    if "rate_limit_n_per_s" in table:
        rate = _positive_or_zero(table["rate_limit_n_per_s"], f"{where}.rate_limit_n_per_s")
        if rate == 0.0:
            raise ScenarioError(
                f"{where}.rate_limit_n_per_s = 0 would hold the thrust forever; give a "
                "positive rate, or inf for none"
            )
        values["rate_limit_n_per_s"] = rate
    return dataclasses.replace(model, **values)
