"""Thruster faults: from a time on, a thruster delivers a scaled and, optionally, lagged
version of what the controllers command.

A scenario names them as an array of tables::

    [[faults]]
    thruster = "left"   # the thruster's side, its frame name, or its index (0, 1, ...)
    t = 2.0             # [s] onset
    scale = 0.0         # delivered / commanded, >= 0 (0: the thruster is dead)
    lag_s = 0.05        # [s] optional time constant of a first-order response (0: none)

The loop sums the controllers' thrust commands at each tick; the faulted thruster then
delivers ``y`` with ``tau_lag y' = scale u - y`` (``y = scale u`` without lag), and the
robot's thrust limits apply to ``y``, once, as to any thrust. The filter is advanced at
every simulation step with the exact discretisation for a held input over the step:
``y_{i+1} = u_i + (y_i - u_i) exp(-dt / tau_lag)``. Several faults on one thruster take
effect in time order; each replaces the previous one's ``scale`` and ``lag_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from harpy_control.exceptions import ScenarioError
from harpy_control.robot.model import RobotModel

__all__ = ["FaultedThrust", "ThrusterFault", "parse_faults"]

_KEYS = {"thruster", "t", "scale", "lag_s"}


@dataclass(frozen=True)
class ThrusterFault:
    """One thruster fault (see the module docstring).

    Attributes:
        thruster: The thruster's side (``"left"``), frame name or index.
        t: Onset [s].
        scale: Delivered over commanded thrust, >= 0 (0: dead).
        lag_s: Time constant of the first-order response after the onset [s] (0: none).
    """

    thruster: str | int
    t: float
    scale: float
    lag_s: float = 0.0


def _nonnegative(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where} = {value!r} must be a finite number")
    if value < 0:
        raise ScenarioError(f"{where} = {value!r} must be >= 0")
    return float(value)


def parse_faults(raw: Any) -> tuple[ThrusterFault, ...]:
    """Validate a scenario's ``[[faults]]`` array.

    Raises:
        ScenarioError: Not an array of tables, an unknown or missing key, or a bad value.
    """
    if not isinstance(raw, list):
        raise ScenarioError("faults must be an array of tables ([[faults]])")
    faults = []
    for i, entry in enumerate(raw):
        where = f"faults[{i}]"
        if not isinstance(entry, dict):
            raise ScenarioError(f"[{where}] must be a table")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise ScenarioError(f"[{where}]: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
        missing = sorted({"thruster", "t", "scale"} - set(entry))
        if missing:
            raise ScenarioError(f"[{where}]: missing {missing}")
        thruster = entry["thruster"]
        if isinstance(thruster, bool) or not isinstance(thruster, str | int):
            raise ScenarioError(
                f"{where}.thruster = {thruster!r} must be a side, a frame name or an index"
            )
        faults.append(
            ThrusterFault(
                thruster=thruster,
                t=_nonnegative(entry["t"], f"{where}.t"),
                scale=_nonnegative(entry["scale"], f"{where}.scale"),
                lag_s=_nonnegative(entry.get("lag_s", 0.0), f"{where}.lag_s"),
            )
        )
    return tuple(faults)


def thruster_index(robot: RobotModel, thruster: str | int) -> int:
    """The index of a thruster given by side, frame name or index.

    Raises:
        ScenarioError: No such thruster; the message lists the robot's.
    """
    roles = robot.description.thrusters
    if isinstance(thruster, int):
        if 0 <= thruster < len(roles):
            return thruster
    else:
        for k, role in enumerate(roles):
            if thruster in (role.side, role.frame):
                return k
    names = [f"{k}: {r.side} ({r.frame})" for k, r in enumerate(roles)]
    raise ScenarioError(f"fault names thruster {thruster!r}; the robot's thrusters are {names}")


class FaultedThrust:
    """What the thrusters deliver, step by step, under a set of faults.

    Args:
        faults: The faults.
        robot: Resolves the thrusters' names.
        dt: The simulation step [s].

    Raises:
        ScenarioError: A fault names a thruster the robot does not have.
    """

    def __init__(self, faults: Sequence[ThrusterFault], robot: RobotModel, dt: float) -> None:
        n = len(robot.description.thrusters)
        self.dt = float(dt)
        # per thruster, the faults in time order as (onset step, scale, lag decay per step)
        events: list[list[tuple[int, float, float]]] = [[] for _ in range(n)]
        for f in sorted(faults, key=lambda f: f.t):
            step = math.ceil(f.t / self.dt - 1e-9)  # the first step at or after the onset
            decay = math.exp(-self.dt / f.lag_s) if f.lag_s > 0.0 else 0.0
            events[thruster_index(robot, f.thruster)].append((step, f.scale, decay))
        self._events = events
        self._onsets = {e[0] for ev in events for e in ev}
        self._scale = np.ones(n)
        self._decay = np.zeros(n)
        self._next = [0] * n  # the next event of each thruster
        self._command = np.zeros((n, 3))
        self._held = np.zeros((n, 3))  # the scaled command held over the previous step
        self._y = np.zeros((n, 3))
        self._started = False

    def changes(self, step: int) -> bool:
        """Whether the delivered thrust can change at ``step`` without a new command: a
        fault's onset, or a lagged thruster still moving."""
        return step in self._onsets or bool(self._decay.any())

    def deliver(self, step: int, command: np.ndarray | None = None) -> np.ndarray:
        """The thrust delivered over ``step`` [N, world frame], (n_thrusters, 3).

        Args:
            step: The simulation step, in order (each step at most once).
            command: The summed command of a tick at this step; ``None`` keeps the last.
        """
        if command is not None:
            self._command = np.array(command, dtype=float)
        for k, ev in enumerate(self._events):
            while self._next[k] < len(ev) and ev[self._next[k]][0] <= step:
                _, self._scale[k], self._decay[k] = ev[self._next[k]]
                self._next[k] += 1
        target = self._command * self._scale[:, None]
        if self._started:
            # y_i = u_{i-1} + (y_{i-1} - u_{i-1}) a; a = 0 where there is no lag: y_i = u_i
            a = self._decay[:, None]
            lagged = self._held + (self._y - self._held) * a
            self._y = np.where(a > 0.0, lagged, target)
        else:
            self._y, self._started = target, True
        self._held = target
        return self._y.copy()
