"""Per-robot controller parameters: the gains tuned for one robot, kept beside its roles.

A robot's TOML file (``harpy_control/robots/NAME.toml`` for ``--robot NAME``, or the
``--roles`` overlay) may hold one ``[params.<controller>]`` table per registered controller
name::

    [params.walking]
    kp = { hip_frontal = 15.0, hip_sagittal = 15.0, knee = 15.0 }

    [params.frontal_stabilizer]
    kp_roll = 27.0

When a scenario runs on the robot, a controller's parameters are, from the bottom up: the
controller's own defaults, the scenario's ``[controllers.params]``, the robot's table for
it, then ``--param`` (``sim.scenario.Scenario.with_robot_params``): a scenario is written
for any robot (Harpy's gains in the built-in ones), and the robot's file holds what this
robot needs where they differ. The supervisor's walking and jump controllers take the
robot's ``[params.walking]`` and ``[params.jump]`` over its own ``walking`` and ``jump``
tables.

A top-level ``[ground]`` table holds the contact of the robot's feet (any field of
``sim.ground.GroundParams``, over the scenario's ``[ground]``): a light foot needs less
contact damping than Harpy's for the same step (see ``robots/bolt.toml``). Lengths of the
gait are not here: they follow the leg's length (:func:`~harpy_control.bezier_gait.leg_scale`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.roles_overlay import read_toml

__all__ = ["NESTED", "RobotTuning", "load_robot_params", "check_robot_params"]

NESTED: Mapping[str, tuple[str, ...]] = {"supervisor": ("walking", "jump")}
"""Controllers that build others from sub-tables of their parameters, by those tables'
names (the sub-controllers' registered names)."""


@dataclass(frozen=True)
class RobotTuning:
    """What a robot's file tunes.

    Attributes:
        params: Per registered controller name, its parameters.
        ground: Ground-contact parameters of the robot's feet (``GroundParams`` fields).
    """

    params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    ground: Mapping[str, Any] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.params or self.ground)


def check_robot_params(params: Any, origin: str) -> dict[str, dict[str, Any]]:
    """A ``[params]`` table, checked: one table per registered controller name.

    Raises:
        RobotDescriptionError: Not a table, a name that is no registered controller, or an
            entry that is not a table (one line, naming it and the valid names).
    """
    from harpy_control.registry import available_controllers  # the registry imports models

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


def load_robot_params(path: str | Path) -> RobotTuning:
    """The ``[params]`` and ``[ground]`` of a robot's TOML file (empty when it has none).

    Raises:
        RobotDescriptionError: The file cannot be read, is not TOML, its ``[params]`` is
            wrong (:func:`check_robot_params`) or its ``[ground]`` is not a table.
    """
    path = Path(path)
    data = read_toml(path, "robot file")
    ground = data.get("ground", {})
    if not isinstance(ground, dict):
        raise RobotDescriptionError(f"{path}: [ground] must be a table of GroundParams fields")
    return RobotTuning(check_robot_params(data.get("params", {}), str(path)), dict(ground))
