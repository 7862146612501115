"""The paper's CoM reference of a flight, on the flight's clock (section III-C).

:class:`BallisticReference` is the paper's ``p_ref^{k+1} = p_ref^k + dt [a, b sin(2 pi t / T)]``;
it gives an MPC its horizon in one call (``horizon(t, dt, n)``). The reference a jump flies,
the paper's family with the take-off from rest and the landing this robot needs, is
:class:`~harpy_control.flight.jump_planner.FlightReference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BallisticReference"]


@dataclass(frozen=True)
class BallisticReference:
    """``p_ref^{k+1} = p_ref^k + dt [a, b sin(2 pi t / T)]`` from ``start`` at ``t = 0``.

    Attributes:
        start: CoM position at take-off, world (x, z) [m].
        a: Forward speed [m/s].
        b: Vertical speed amplitude [m/s].
        period: ``T`` [s] (the paper: 1.5 s, two gait cycles).
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5

    def position(self, t: float) -> np.ndarray:
        """The reference at flight time ``t`` (the integral of its rate) [m]."""
        w = 2.0 * math.pi / self.period
        return np.array(
            [self.start[0] + self.a * t, self.start[1] + self.b * (1.0 - math.cos(w * t)) / w]
        )

    def velocity(self, t: float) -> np.ndarray:
        """The reference's rate at flight time ``t`` [m/s]."""
        return np.array([self.a, self.b * math.sin(2.0 * math.pi * t / self.period)])

    def horizon(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Positions and rates at ``t + k dt``, ``k = 1..n``, (n, 2) each."""
        ts = t + dt * np.arange(1, n + 1)
        w = 2.0 * math.pi / self.period
        pos = np.column_stack(
            (self.start[0] + self.a * ts, self.start[1] + self.b * (1.0 - np.cos(w * ts)) / w)
        )
        vel = np.column_stack((np.full(n, self.a), self.b * np.sin(w * ts)))
        return pos, vel

    def apex(self) -> float:
        """Height of the apex above the start [m]."""
        return self.b * self.period / math.pi
