"""The CoM references of a flight, on the flight's clock (section III-C, and the take-off and
landing phases this robot needs around the paper's ballistic one).

:class:`BallisticReference` is the paper's ``p_ref^{k+1} = p_ref^k + dt [a, b sin(2 pi t / T)]``;
:class:`JumpReference` wraps it in a take-off from rest and a landing that brakes. Both give
an MPC its horizon in one call (``horizon(t, dt, n)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harpy_control.numerics.profiles import smoothstep

__all__ = ["BallisticReference", "JumpReference"]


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


@dataclass(frozen=True)
class JumpReference:
    """The CoM reference of a whole jump: take-off, the paper's ballistic phase, landing.

    * take-off (``t_takeoff``): from rest at ``start``, the CoM rises by ``rise`` and
      accelerates smoothly to the forward speed ``a`` (the ballistic phase starts at speed;
      from rest, its step in velocity cannot be tracked in the air without the thrust,
      which acts above the CoM, spinning the robot);
    * ballistic (``period``): :class:`BallisticReference` from where take-off ended;
    * landing (``t_landing``): the forward speed brakes smoothly to zero while the CoM
      sinks by ``rise + sink``, ``sink`` below the take-off height, so the feet meet the
      ground while braking (which tilts the hanging robot legs-forward).

    Attributes:
        start: CoM at the start of take-off, world (x, z) [m].
        a, b, period: The ballistic phase's parameters (paper: 0.9, 0.8, 1.5).
        t_takeoff, rise, t_landing, sink: The added phases [s, m].
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5
    t_takeoff: float = 0.6
    rise: float = 0.05
    t_landing: float = 0.6
    sink: float = 0.05

    def __post_init__(self) -> None:
        for name in ("period", "t_takeoff", "t_landing"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"JumpReference.{name} must be positive")

    @property
    def ballistic(self) -> BallisticReference:
        x0 = self.start[0] + 0.5 * self.a * self.t_takeoff
        return BallisticReference((x0, self.start[1] + self.rise), self.a, self.b, self.period)

    @property
    def duration(self) -> float:
        return self.t_takeoff + self.period + self.t_landing

    def phase(self, t: float) -> str:
        """``"takeoff"``, ``"ballistic"``, ``"landing"`` or ``"done"`` at time ``t``."""
        if t < self.t_takeoff:
            return "takeoff"
        if t < self.t_takeoff + self.period:
            return "ballistic"
        return "landing" if t < self.duration else "done"

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position [m], velocity [m/s] and acceleration [m/s^2] at time ``t``."""
        x, z, vx, vz, ax, az = self.state_tuple(t)
        return np.array((x, z)), np.array((vx, vz)), np.array((ax, az))

    def horizon(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at ``t + k dt``, ``k = 1..n``: positions, velocities and
        accelerations, (n, 2) each (an MPC's horizon in one call)."""
        rows = np.array([self.state_tuple(t + k * dt) for k in range(1, n + 1)])
        return rows[:, 0:2], rows[:, 2:4], rows[:, 4:6]

    def state_tuple(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`state` as ``(x, z, x', z', x'', z'')`` scalars."""
        a, x0, z0 = self.a, self.start[0], self.start[1]
        if t < self.t_takeoff:
            T = self.t_takeoff
            F, f, df, ddf = smoothstep(max(t, 0.0) / T)
            rise = self.rise
            return (x0 + a * T * F, z0 + rise * f, a * f, rise * df / T, a * df / T,
                    rise * ddf / T**2)  # fmt: skip
        tb = t - self.t_takeoff
        xb, zb = x0 + 0.5 * a * self.t_takeoff, z0 + self.rise  # where the ballistic starts
        w = 2.0 * math.pi / self.period
        if tb < self.period:
            c, s = math.cos(w * tb), math.sin(w * tb)
            b = self.b
            return xb + a * tb, zb + b * (1.0 - c) / w, a, b * s, 0.0, b * w * c
        T = self.t_landing
        end_x = xb + a * self.period
        end_z = zb + self.b * (1.0 - math.cos(w * self.period)) / w
        drop = self.rise + self.sink
        u = min(max((tb - self.period) / T, 0.0), 1.0)
        F, f, df, ddf = smoothstep(u)
        return (end_x + a * T * (u - F), end_z - drop * f, a * (1.0 - f), -drop * df / T,
                -a * df / T, -drop * ddf / T**2)  # fmt: skip
