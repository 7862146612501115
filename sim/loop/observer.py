"""What the loop hands an observer while it runs (a live viewer, a logger).

An observer is any callable taking a :class:`StepSample`; :meth:`sim.Simulator.run` calls it
every ``observe_every`` steps with the state at the start of that step, after the step's
record row is stored. It gets copies, read-only: it cannot change the physics or the
record (a slow observer only slows the run's wall clock).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["StepObserver", "StepSample"]


def _frozen(values: Any) -> np.ndarray:
    out = np.array(values, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class StepSample:
    """The state of one step, as its record row holds it.

    Attributes:
        t: Time [s].
        q: Configuration (Pinocchio's: world position, base quaternion xyzw, joints).
        v: Velocity (base linear and angular in the base frame, joint rates).
        foot_pos: Foot positions, world frame [m], (n_feet, 3).
        grf: Ground reaction force on each foot, world frame [N], (n_feet, 3).
        thrust: Held thrust of each thruster after its limit, world frame [N],
            (n_thrusters, 3).
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    foot_pos: np.ndarray
    grf: np.ndarray
    thrust: np.ndarray

    @classmethod
    def of(cls, t: float, q: Any, v: Any, foot_pos: Any, grf: Any, thrust: Any) -> StepSample:
        """A sample holding read-only copies of the loop's arrays."""
        return cls(
            float(t), _frozen(q), _frozen(v), _frozen(foot_pos), _frozen(grf), _frozen(thrust)
        )


StepObserver = Callable[[StepSample], None]
"""Called with each observed step's :class:`StepSample`."""
