"""Pushes: world-frame forces on a link for a while (``[[disturbances]]`` in a scenario).

::

    [[disturbances]]
    t = 3.0                     # start [s]
    duration = 0.1              # [s]
    force = [0.0, 20.0, 0.0]    # world frame [N], at the link's centre of mass
    link = "torso"              # optional: the root link by default

A push acts at the link's centre of mass (its URDF ``<inertial>`` origin), from ``t`` to
``t + duration``, held constant over each simulation step that starts inside that window.
Its generalized force is ``J^T f`` with ``J`` the LOCAL_WORLD_ALIGNED point Jacobian of the
centre of mass: the loop hands it to the dynamics as a spatial force on the link's joint,
``(R^T f, c x R^T f)`` in the joint's frame (``c`` the point there), which is the same
(``tests/physics/test_disturbances.py`` checks it against ``J^T f``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import ScenarioError
from harpy_control.robot.model import RobotModel

__all__ = ["Disturbance", "Push", "parse_disturbances", "resolve_pushes"]

_KEYS = {"t", "duration", "force", "link"}
_EDGE = 1e-9  # [s] round-off allowed at a push's start and end


@dataclass(frozen=True)
class Disturbance:
    """One push, as the scenario gives it.

    Attributes:
        t: Start [s], >= 0.
        duration: How long it lasts [s], > 0.
        force: World-frame force [N].
        link: The link it acts on (its centre of mass), ``None`` for the root link.
    """

    t: float
    duration: float
    force: tuple[float, float, float]
    link: str | None = None

    def active(self, t: float) -> bool:
        """Whether the push acts at time ``t`` [s] (from ``t`` included to its end excluded,
        each to within 1 ns: a step time ``i dt`` that rounds past either edge belongs to
        the side it is meant to)."""
        return self.t - _EDGE <= t < self.t + self.duration - _EDGE

    @property
    def impulse(self) -> np.ndarray:
        """``force * duration`` [N s]."""
        return np.asarray(self.force) * self.duration


@dataclass(frozen=True)
class Push:
    """A disturbance bound to a robot: where it acts.

    Attributes:
        disturbance: The scenario's entry.
        link: The link's name.
        joint: The Pinocchio joint that carries the link.
        point: The link's centre of mass in that joint's frame [m].
    """

    disturbance: Disturbance
    link: str
    joint: int
    point: tuple[float, float, float]

    def world_point(self, data: pin.Data) -> np.ndarray:
        """The point of application, world frame [m] (reads ``data.oMi``, kept current by
        the caller)."""
        return data.oMi[self.joint].act(np.asarray(self.point))

    def wrench(self, data: pin.Data) -> np.ndarray:
        """The push as a spatial force on its joint, joint frame: ``(R^T f, c x R^T f)``."""
        local = data.oMi[self.joint].rotation.T @ np.asarray(self.disturbance.force)
        return np.concatenate((local, np.cross(self.point, local)))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where} = {value!r} must be a finite number")
    return float(value)


def parse_disturbances(raw: Any) -> tuple[Disturbance, ...]:
    """Validate the scenario's ``[[disturbances]]`` entries.

    Raises:
        ScenarioError: One line naming the entry and the key at fault (unknown or missing
            key, a force that is not 3 numbers, a negative start, a duration that is not
            positive).
    """
    if not isinstance(raw, list):
        raise ScenarioError("disturbances must be an array of tables ([[disturbances]])")
    out = []
    for i, entry in enumerate(raw):
        where = f"disturbances[{i}]"
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where} must be a table")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
        missing = sorted({"t", "duration", "force"} - set(entry))
        if missing:
            raise ScenarioError(f"{where}: missing key(s) {missing}")
        t = _number(entry["t"], f"{where}.t")
        if t < 0.0:
            raise ScenarioError(f"{where}.t = {t} must be >= 0")
        duration = _number(entry["duration"], f"{where}.duration")
        if duration <= 0.0:
            raise ScenarioError(f"{where}.duration = {duration} must be positive")
        force = entry["force"]
        if not isinstance(force, list) or len(force) != 3:
            raise ScenarioError(f"{where}.force = {force!r} must be a list of 3 numbers [N]")
        vec = tuple(_number(f, f"{where}.force[{j}]") for j, f in enumerate(force))
        link = entry.get("link")
        if link is not None and (not isinstance(link, str) or not link):
            raise ScenarioError(f"{where}.link = {link!r} must be a link name")
        out.append(Disturbance(t, duration, vec, link))  # type: ignore[arg-type]
    return tuple(out)


def _link_coms(urdf: str) -> dict[str, np.ndarray]:
    """Each link's centre of mass in its own frame, from the URDF's ``<inertial>``."""
    out = {}
    for link in ET.fromstring(urdf).iter("link"):
        origin = link.find("inertial/origin")
        xyz = origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
        out[link.get("name", "")] = np.array([float(v) for v in xyz.split()])
    return out


def resolve_pushes(robot: RobotModel, disturbances: Sequence[Disturbance]) -> tuple[Push, ...]:
    """Bind each disturbance to its link on ``robot`` (the root link when none is named).

    Raises:
        ScenarioError: A link the robot does not have (the message lists those it has).
    """
    model = robot.model
    bodies = {f.name: f for f in model.frames if f.type == pin.FrameType.BODY}
    root = next(f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == 1)
    coms = _link_coms(robot.urdf_text)
    out = []
    for i, d in enumerate(disturbances):
        name = root if d.link is None else d.link
        frame = bodies.get(name)
        if frame is None:
            raise ScenarioError(
                f"disturbances[{i}].link = {name!r} is not a link of the robot; "
                f"links: {sorted(bodies)}"
            )
        point = frame.placement.act(coms.get(name, np.zeros(3)))
        out.append(Push(d, name, int(frame.parentJoint), tuple(point.tolist())))  # type: ignore[arg-type]
    return tuple(out)
