"""The Bezier gait of section III-A.

Each foot's position relative to its pelvis point P (the hip frontal joint), in the body
frame's x-z plane, follows a 4th-order Bezier curve with ``P_0 = P_1`` and ``P_3 = P_4`` (zero
velocity at both ends). One gait cycle (0.75 s) is one step: one leg follows the stance
curve while the other follows the swing curve, then they swap. The paper's gait is planar;
the lateral foot position is a named parameter (``foot_y``), the same for the whole gait.

Any leg: the paper's points are drawn for Harpy's leg (:data:`PAPER_LEG_LENGTH`). A
controller scales every length of its gait by the robot's leg length over the one its
lengths are given for (:func:`leg_scale`; the leg length is derived from the model,
:func:`leg_length`), so the same gait fits a robot with shorter or longer legs (Bolt, a
scaled Harpy) with the same shape; times are not scaled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from harpy_control.exceptions import ScenarioError

if TYPE_CHECKING:
    from harpy_control.robot.model import RobotModel

__all__ = [
    "BezierCurve",
    "GaitPhase",
    "BezierGait",
    "PAPER_SWING",
    "PAPER_STANCE",
    "PAPER_LEG_LENGTH",
    "leg_length",
    "leg_scale",
]

PAPER_SWING = ((-0.21, -0.60), (-0.20, -0.50), (0.10, -0.60))
"""Swing foot ``P_0, P_2, P_4`` [m], relative to P, body x-z (section III-A)."""
PAPER_STANCE = ((0.10, -0.60), (0.01, -0.63), (-0.21, -0.60))
"""Stance foot ``P_0, P_2, P_4`` [m]."""
PAPER_LEG_LENGTH = math.hypot(0.1, 0.3) + 0.36
"""The leg the paper's gait is drawn for [m]: Harpy's thigh from the hip sagittal joint H
to the knee joint (``l_3 + l_4a`` = (-0.1, 0, -0.3), urdf/harpy.urdf's parameter table)
plus its shank (``l_4b``, 0.36), i.e. the largest reach from H (:func:`leg_length`)."""


def leg_length(robot: RobotModel) -> float:
    """The robot's leg length [m]: the shorter leg's largest reach from its hip sagittal
    joint to its foot (``LegGeometry.max_reach``, from the model)."""
    return min(float(leg.max_reach) for leg in robot.params.legs)


def leg_scale(robot: RobotModel, design_leg_length: float) -> float:
    """By how much lengths given for a leg of ``design_leg_length`` [m] are multiplied on
    ``robot``: its leg length over that one (exactly 1 on the leg they were drawn for).

    Raises:
        ScenarioError: ``design_leg_length`` is not a positive number.
    """
    if not (math.isfinite(design_leg_length) and design_leg_length > 0.0):
        raise ScenarioError(f"design_leg_length {design_leg_length!r} m must be positive")
    return leg_length(robot) / design_leg_length


@dataclass(frozen=True)
class BezierCurve:
    """A 4th-order Bezier curve ``B(s) = sum_i C(4,i) s^i (1-s)^(4-i) P_i``, ``s`` in [0, 1].

    Attributes:
        points: The five control points, shape (5, d).
    """

    points: np.ndarray
    _d1: np.ndarray = field(init=False, repr=False, compare=False)
    _d2: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the derivatives' control points, once (the gait evaluates the curves every tick)
        d1 = 4.0 * np.diff(self.points, axis=0)
        d2 = 12.0 * np.diff(self.points, n=2, axis=0)
        for name, arr in (("_d1", d1), ("_d2", d2)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def zero_end_velocity(cls, p0: Sequence[float], p2: Sequence[float], p4: Sequence[float]):
        """The paper's curve: ``P_0 = P_1``, ``P_3 = P_4``; ``P_0, P_2, P_4`` free."""
        p0a, p2a, p4a = (np.asarray(p, dtype=float) for p in (p0, p2, p4))
        pts = np.stack((p0a, p0a, p2a, p4a, p4a))
        pts.setflags(write=False)
        return cls(pts)

    def position(self, s: float) -> np.ndarray:
        """``B(s)``."""
        u = 1.0 - s
        uu, ss = u * u, s * s
        return np.dot(
            (uu * uu, 4.0 * s * uu * u, 6.0 * ss * uu, 4.0 * ss * s * u, ss * ss), self.points
        )

    def derivative(self, s: float) -> np.ndarray:
        """``dB/ds = 4 sum_i C(3,i) s^i (1-s)^(3-i) (P_{i+1} - P_i)``."""
        u = 1.0 - s
        return np.dot((u * u * u, 3.0 * s * u * u, 3.0 * s * s * u, s * s * s), self._d1)

    def second_derivative(self, s: float) -> np.ndarray:
        """``d^2B/ds^2 = 12 sum_i C(2,i) s^i (1-s)^(2-i) (P_{i+2} - 2 P_{i+1} + P_i)``."""
        u = 1.0 - s
        return np.dot((u * u, 2.0 * s * u, s * s), self._d2)


@dataclass(frozen=True)
class GaitPhase:
    """Where in the gait a time falls.

    Attributes:
        cycle: Index of the gait cycle (step), from 0.
        s: Phase within the cycle, in [0, 1).
        stance: Index of the stance leg (0 left, 1 right).
    """

    cycle: int
    s: float
    stance: int

    @property
    def swing(self) -> int:
        return 1 - self.stance


class BezierGait:
    """Foot targets of the Bezier gait, per leg, relative to each leg's pelvis point.

    Args:
        swing: Swing ``P_0, P_2, P_4`` (x, z) [m].
        stance: Stance ``P_0, P_2, P_4`` (x, z) [m].
        period: Duration of one gait cycle (one step) [s].
        foot_y: Lateral foot position per leg relative to the body centreline [m]
            (left positive).
        first_stance: Index of the stance leg in cycle 0.
    """

    def __init__(
        self,
        swing: Sequence[Sequence[float]] = PAPER_SWING,
        stance: Sequence[Sequence[float]] = PAPER_STANCE,
        period: float = 0.75,
        foot_y: Sequence[float] = (0.04, -0.04),
        first_stance: int = 0,
    ) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ScenarioError(f"gait period {period!r} s must be positive")
        if first_stance not in (0, 1):
            raise ScenarioError(f"first_stance {first_stance!r} must be 0 (left) or 1 (right)")
        try:
            self.swing = BezierCurve.zero_end_velocity(*swing)
            self.stance = BezierCurve.zero_end_velocity(*stance)
        except (TypeError, ValueError) as exc:
            raise ScenarioError(f"gait control points must be three (x, z) pairs: {exc}") from exc
        if self.swing.points.shape != (5, 2) or self.stance.points.shape != (5, 2):
            raise ScenarioError("gait control points must be three (x, z) pairs each")
        if not np.allclose(self.swing.points[0], self.stance.points[4]) or not np.allclose(
            self.swing.points[4], self.stance.points[0]
        ):
            raise ScenarioError(
                "swing must start where stance ends and end where stance starts, so the legs "
                "can swap roles at each step"
            )
        self.period = float(period)
        self.foot_y = tuple(float(y) for y in foot_y)
        self.first_stance = first_stance

    def scaled(self, factor: float) -> BezierGait:
        """The same gait for a leg ``factor`` times as long (:func:`leg_scale`): every
        control point and ``foot_y`` times ``factor``, the period kept."""

        def points(curve: BezierCurve) -> list[tuple[float, float]]:
            return [(factor * float(x), factor * float(z)) for x, z in curve.points[[0, 2, 4]]]

        return BezierGait(
            points(self.swing),
            points(self.stance),
            self.period,
            tuple(factor * y for y in self.foot_y),
            self.first_stance,
        )

    @property
    def step_length(self) -> float:
        """Forward travel of the body per step [m]."""
        return float(self.stance.points[0, 0] - self.stance.points[4, 0])

    @property
    def speed(self) -> float:
        """Nominal forward speed, step length over cycle time [m/s]."""
        return self.step_length / self.period

    def phase(self, t: float) -> GaitPhase:
        """The cycle, phase and stance leg at gait time ``t`` [s] (``t >= 0``)."""
        cycles = max(t, 0.0) / self.period
        cycle = int(math.floor(cycles + 1e-12))
        s = min(max(cycles - cycle, 0.0), 1.0)
        stance = (self.first_stance + cycle) % 2
        return GaitPhase(cycle, s, stance)

    def targets(self, t: float) -> tuple[np.ndarray, np.ndarray, GaitPhase]:
        """Foot targets per leg, body frame.

        Returns:
            ``(positions [m], velocities [m/s], phase)``, arrays of shape (2, 3): x and z
            relative to the leg's pelvis point P (the paper's ``p_F^B - p_P^B``), y the fixed
            lateral position ``foot_y`` relative to the body centreline.
        """
        ph = self.phase(t)
        pos = np.zeros((2, 3))
        vel = np.zeros((2, 3))
        for leg, curve in ((ph.stance, self.stance), (ph.swing, self.swing)):
            xz = curve.position(ph.s)
            dxz = curve.derivative(ph.s) / self.period
            pos[leg] = (xz[0], self.foot_y[leg], xz[1])
            vel[leg] = (dxz[0], 0.0, dxz[1])
        return pos, vel, ph

    def stance_curve(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stance foot (x, z) relative to P and its first two time derivatives."""
        return (
            self.stance.position(s),
            self.stance.derivative(s) / self.period,
            self.stance.second_derivative(s) / self.period**2,
        )
