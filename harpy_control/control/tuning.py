"""Per-robot controller parameters: the gains tuned for one robot, kept beside its roles.

A robot's TOML file (``harpy_control/robot/robots/NAME.toml`` for ``--robot NAME``; Harpy's,
``robots/harpy.toml``, when no robot is named, also for a ``--urdf`` without ``--roles``;
the ``--roles`` overlay for a URDF without ``<harpy>``) may hold one
``[params.<controller>]`` table per registered controller name::

    [params.walking]
    kp = { hip_frontal = 15.0, hip_sagittal = 15.0, knee = 15.0 }

    [params.frontal_stabilizer]
    kp_roll = 27.0

Precedence, from the bottom up (tables merged key by key at every layer, arrays replaced):

1. the controller's own defaults (its constructor's);
2. the robot's ``[params.<controller>]``: the robot's gains, the same in every scenario;
3. the scenario's ``[controllers.params]``: a scenario is the user's experiment, and what it
   sets explicitly holds on every robot it runs on. The built-in scenarios set no gain,
   force or length tuned for one robot, so that they run on any; what one of them needs
   is written so that it holds on any robot (``walk``'s yaw as a factor on the robot's yaw
   gains, ``yaw_gain_scale``; ``paper``'s least foot load as a fraction of the robot's
   weight, ``min_load_fraction``);
4. ``--param NAME.KEY=VALUE`` (:func:`sim.scenario.options.select_controllers`).

A robot's file has no table for one scenario: a scenario runs the same whatever its name
(a copy of ``paper.toml`` under another name runs as ``paper`` does), so a file with a
``[scenarios]`` table is refused (:func:`~harpy_control.robot.overlay.read_toml`).

The supervisor's walking and jump controllers (:data:`NESTED`) take the robot's
``[params.walking]`` and ``[params.jump]`` under its own ``walking`` and ``jump`` tables, and
``--param walking.KEY=...`` / ``jump.KEY=...`` reach them too. Applied by
:func:`sim.scenario.loader.load_scenario` (layers 2-3), so the record's scenario holds what ran.

A top-level ``[ground]`` table holds the contact of the robot's feet (any field of
``sim.physics.ground.GroundParams``), under the scenario's ``[ground]`` (layer 2 under 3): a light
foot needs less contact damping than Harpy's for the same step (see ``robots/bolt.toml``).
Lengths of the gait are not here: they follow the leg's length
(:func:`~harpy_control.walking.bezier_gait.leg_scale`); masses and thrust limits come from the
model.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harpy_control.control.registry import available_controllers
from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.library import DEFAULT_ROBOT, ROBOTS, available_robots
from harpy_control.robot.overlay import read_toml

__all__ = [
    "NESTED",
    "RobotTuning",
    "check_robot_params",
    "load_robot_params",
    "merged",
    "robot_params",
]

NESTED: Mapping[str, tuple[str, ...]] = {"supervisor": ("walking", "jump")}
"""Controllers that build others from sub-tables of their parameters, by those tables'
names (the sub-controllers' registered names)."""


def merged(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on ``base``: tables merged key by key, everything else (arrays included)
    replaced; neither is changed."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


@dataclass(frozen=True)
class RobotTuning:
    """What a robot's file tunes, the same for every scenario.

    Attributes:
        params: Per registered controller name, its parameters.
        ground: Ground-contact parameters of the robot's feet (``GroundParams`` fields).
        thrusters: How its thrusters respond (its ``[thruster_model]`` table, the keys of
            a scenario's ``[thrusters]``: :mod:`harpy_control.robot.thrusters`); empty: the
            paper's ideal thruster.
    """

    params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    ground: Mapping[str, Any] = field(default_factory=dict)
    thrusters: Mapping[str, Any] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.params or self.ground or self.thrusters)

    def controller_params(self, name: str, params: Mapping[str, Any]) -> dict[str, Any]:
        """A controller's parameters: ``params`` (the scenario's) over the robot's table
        for the registered ``name``; a supervisor's sub-tables over the robot's tables of
        the sub-controllers (:data:`NESTED`)."""
        below = dict(self.params.get(name, {}))
        for sub in NESTED.get(name, ()):
            if sub in self.params:
                below[sub] = merged(self.params[sub], below.get(sub, {}))
        return merged(below, params)


def check_robot_params(params: Any, origin: str) -> dict[str, dict[str, Any]]:
    """A ``[params]`` table, checked: one table per registered controller name.

    Raises:
        RobotDescriptionError: Not a table, a name that is no registered controller, or an
            entry that is not a table (one line, naming it and the valid names).
    """
    if not isinstance(params, dict):
        raise RobotDescriptionError(f"{origin}: [params] must be a table of controller tables")
    names = sorted(available_controllers())
    out: dict[str, dict[str, Any]] = {}
    for name, table in params.items():
        if name not in names:
            raise RobotDescriptionError(
                f"{origin}: [params.{name}] names no registered controller (available: {names})"
            )
        if not isinstance(table, dict):
            raise RobotDescriptionError(f"{origin}: [params.{name}] must be a table")
        out[name] = dict(table)
    return out


def _robot_file(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A robot file's tables, over those of the file its ``base`` names (a path beside it):
    a robot profile that differs from another in a few values (``robots/harpy_hw.toml``)."""
    data = read_toml(path, "robot file")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str) or not base:
        raise RobotDescriptionError(f"{path}: base = {base!r} must name a robot file beside it")
    under = (path.parent / base).resolve()
    if under in seen or under == path.resolve():
        raise RobotDescriptionError(f"{path}: base = {base!r} makes a cycle of robot files")
    return merged(_robot_file(under, (*seen, path.resolve())), data)


def load_robot_params(path: str | Path) -> RobotTuning:
    """The ``[params]``, ``[ground]`` and ``[thruster_model]`` of a robot's TOML file
    (empty when it has none), over those of its ``base`` file if it names one.

    Raises:
        RobotDescriptionError: The file cannot be read, is not TOML, has a ``[scenarios]``
            table (:func:`~harpy_control.robot.overlay.read_toml`), its ``[params]`` is
            wrong (:func:`check_robot_params`), its ``[ground]`` or ``[thruster_model]`` is
            not a table, or its ``base`` is not a robot file.
    """
    path = Path(path)
    data = _robot_file(path)
    ground = data.get("ground", {})
    if not isinstance(ground, dict):
        raise RobotDescriptionError(f"{path}: [ground] must be a table of GroundParams fields")
    # [thruster_model] (a roles overlay's [[thrusters]] are the thrusters' roles)
    thrusters = data.get("thruster_model", {})
    if not isinstance(thrusters, dict):
        raise RobotDescriptionError(f"{path}: [thruster_model] must be a table")
    params = check_robot_params(data.get("params", {}), str(path))
    return RobotTuning(params, dict(ground), dict(thrusters))


def robot_params(name: str | None = None, roles: str | Path | None = None) -> RobotTuning:
    """What is tuned for a robot (:mod:`harpy_control.control.tuning`): the ``[params]``
    and ``[ground]`` of the roles overlay ``roles``, or else of the named robot's file
    (:data:`DEFAULT_ROBOT`'s when ``name`` is ``None``); nothing for a robot without one.

    Raises:
        RobotDescriptionError: The name is unknown, or the file is wrong
            (:func:`load_robot_params`).
    """
    if roles is not None:
        return load_robot_params(roles)
    name = DEFAULT_ROBOT if name is None else name
    entry = ROBOTS.get(name)
    if entry is None:
        raise RobotDescriptionError(f"unknown robot '{name}' (available: {available_robots()})")
    path = entry.params_path
    return RobotTuning() if path is None else load_robot_params(path)
