"""When a step ends: on the swing foot's touchdown, not on the clock.

The gait's phase ``s`` runs with time from the start of each step, ``s = (t - t_n) / T``
(``T`` the gait cycle). A step ends when its swing foot touches and carries load:

* **early** (``s < 1``): the support switches at once; the foot starts its stance;
* **on time**: the same, at ``s = 1``;
* **late** (the swing curve has ended, ``s`` held at 1, and the foot is still in the air):
  the step goes on, ``late`` counts the time past the curve's end, and the walking
  controller lowers the foot until it touches.

A touch before ``min_phase`` of the swing (a scuff as the foot lifts) does not end the step.
After ``steps`` steps the clock stands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harpy_control.exceptions import ScenarioError

__all__ = ["StepClock", "StepPhase"]


@dataclass(frozen=True)
class StepPhase:
    """Where the walk is at one tick.

    Attributes:
        mode: ``"stand"`` (before the first step or after the last) or ``"walk"``.
        cycle: Index of the step, from 0 (``steps`` once the walk is over).
        s: Phase within the step, in [0, 1] (held at 1 while the swing foot is late).
        stance: Index of the stance leg (0 left, 1 right).
        late: Time past the swing curve's end without a touchdown [s] (0 when not late).
        started: Whether this tick began the step (a touchdown, or the walk's start).
    """

    mode: str
    cycle: int
    s: float
    stance: int
    late: float
    started: bool

    @property
    def swing(self) -> int:
        return 1 - self.stance


class StepClock:
    """Touchdown-driven step timing.

    Args:
        period: Nominal duration of one step (one gait cycle) [s].
        steps: Steps to walk.
        start_time: When the first step starts [s] (standing before).
        first_stance: Stance leg of the first step.
        min_phase: Smallest phase at which a touchdown ends the step.
    """

    def __init__(
        self,
        period: float,
        steps: int,
        start_time: float,
        first_stance: int = 0,
        min_phase: float = 0.5,
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ScenarioError(f"step period {period!r} s must be positive")
        if not 0.0 < min_phase <= 1.0:
            raise ScenarioError(f"touchdown min_phase {min_phase!r} must be in (0, 1]")
        self.period = float(period)
        self.steps = int(steps)
        self.start_time = float(start_time)
        self.first_stance = int(first_stance)
        self.min_phase = float(min_phase)
        self.cycle = 0
        self.t_start = self.start_time
        self.walking = False

    def stance_of(self, cycle: int) -> int:
        """The stance leg of step ``cycle``."""
        return (self.first_stance + cycle) % 2

    @property
    def done(self) -> bool:
        """Whether every step has been walked."""
        return self.cycle >= self.steps

    def advance(self, t: float, swing_touched: bool) -> StepPhase:
        """The phase at time ``t`` [s], given whether the current swing foot touches now.

        A touch ends the current step (when past ``min_phase``) and starts the next one at
        ``t``.
        """
        if t < self.start_time or self.done:
            return StepPhase("stand", self.cycle, 0.0, self.stance_of(self.cycle), 0.0, False)
        started = False
        if not self.walking:  # the first step starts on the clock
            self.walking, started = True, True
            self.t_start = self.start_time
        elapsed = t - self.t_start
        if swing_touched and elapsed >= self.min_phase * self.period:
            self.cycle += 1
            self.t_start, elapsed, started = t, 0.0, True
            if self.done:
                return StepPhase("stand", self.cycle, 0.0, self.stance_of(self.cycle), 0.0, True)
        s = min(elapsed / self.period, 1.0)
        late = max(elapsed - self.period, 0.0)
        return StepPhase("walk", self.cycle, s, self.stance_of(self.cycle), late, started)
