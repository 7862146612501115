"""The controller plug-in contract.

A controller has a ``rate_hz`` (``None``: called every simulation step), a
``reset(robot, observation)`` and a ``step(observation) -> Command``. The loop calls
``step`` at the controller's rate and holds its command in between (zero-order hold).
Commands of several controllers are summed. Limits (joint torques, thrust) are enforced
once, centrally, by the loop, never inside a controller.

A command may also carry :class:`JointTargets`: set-points for the joint servo that the loop
runs at every simulation step, as a motor driver runs its PD between a controller's
updates. That keeps a stiff joint PD on the robot's light links stable while the controller
itself runs at 100-200 Hz.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from harpy_control.control.terrain_view import FlatTerrainView, TerrainView
from harpy_control.robot.model import RobotModel

__all__ = [
    "Observation",
    "JointTargets",
    "Command",
    "Controller",
    "LOADED_FRACTION",
    "loaded_force",
]

LOADED_FRACTION = 0.025
"""Share of the robot's weight above which a foot's normal force counts as load (a floor
under the contact's small forces while a foot touches down or lifts off): 1.006 N on Harpy,
0.31 N on Bolt."""


def loaded_force(robot: RobotModel) -> float:
    """The normal force above which a foot counts as loaded [N] (:data:`LOADED_FRACTION`
    of the robot's weight, from the model)."""
    return LOADED_FRACTION * robot.params.total_mass * robot.params.gravity


@dataclass(frozen=True)
class Observation:
    """What a controller sees at one tick. Arrays are read-only.

    Attributes:
        t: Time [s].
        q: Configuration (Pinocchio layout, free-flyer root).
        v: Velocity (base linear and angular in the base frame, then joint rates).
        foot_position: World foot positions [m], (n_feet, 3).
        foot_velocity: World foot velocities [m/s], (n_feet, 3).
        foot_force: Ground force on each foot, world frame [N], (n_feet, 3).
        foot_contact: Whether each foot touches a surface, (n_feet,).
        terrain: Read-only view of the terrain (heights, obstacles, friction; see
            :mod:`harpy_control.control.terrain_view`): a stand-in for perception. Flat ground
            when the observation is built without one.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    foot_position: np.ndarray
    foot_velocity: np.ndarray
    foot_force: np.ndarray
    foot_contact: np.ndarray
    terrain: TerrainView = field(default_factory=FlatTerrainView, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("q", "v", "foot_position", "foot_velocity", "foot_force", "foot_contact"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True)
class JointTargets:
    """Set-points of the loop's joint servo, per actuated joint (shape (nv - 6,) each).

    Every simulation step the loop adds ``kp (position + velocity (t - t_cmd) - q) + kd
    (velocity - q')`` to the command's joint torques, ``t_cmd`` the time of the tick that
    issued it: the position set-point moves on with its rate between ticks (first-order
    hold). Joints with ``kp = kd = 0`` are left to the command's torques.

    Attributes:
        position: Joint set-points [rad].
        velocity: Joint rate set-points [rad/s].
        kp: Stiffness [N m/rad].
        kd: Damping [N m s/rad].
    """

    position: np.ndarray
    velocity: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


@dataclass
class Command:
    """One controller's output, held until its next tick.

    Attributes:
        joint_torques: Torque per actuated joint [N m], or ``None`` for none.
        thrust: World-frame force per thruster [N], (n_thrusters, 3), or ``None``.
        signals: Named values the recorder logs (scalars or small arrays).
        mode: Name of the behaviour this command belongs to (``"stand"``, ``"walk"``, ...),
            recorded per step; ``None`` leaves the recorded mode as it was.
        joint_targets: Set-points for the loop's joint servo, or ``None``.
    """

    joint_torques: np.ndarray | None = None
    thrust: np.ndarray | None = None
    signals: dict[str, Any] = field(default_factory=dict)
    mode: str | None = None
    joint_targets: JointTargets | None = None


class Controller(ABC):
    """Base of every controller.

    Subclasses set ``name`` (the registry name), may set ``rate_hz``, and implement
    :meth:`reset` and :meth:`step`. Parameters are keyword arguments of ``__init__``.
    """

    name: ClassVar[str] = ""
    rate_hz: float | None = None

    @abstractmethod
    def reset(self, robot: RobotModel, observation: Observation) -> None:
        """Prepare for a run on ``robot`` starting from ``observation``."""

    @abstractmethod
    def step(self, observation: Observation) -> Command:
        """Compute the command for this tick."""

    def initial_posture(self, robot: RobotModel) -> np.ndarray | None:
        """Joint angles [rad] this controller wants the run to start in, or ``None``."""
        return None

    def parameters(self) -> Mapping[str, Any]:
        """Named parameters, for the record. Override to list tuned gains."""
        return {"rate_hz": self.rate_hz}
