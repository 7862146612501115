"""The parameters of a jump (:class:`~harpy_control.flight.jump.JumpController`), in one place.

:class:`JumpParams` holds what a scenario's ``jump`` table (or ``make_controller("jump",
{...})``, or the supervisor) gives the jump controller: its reference, postures, timing,
gains and the options of its planner and MPC. It checks and normalises them when built (the
numbers as floats, the gains' tables completed with their defaults), in the order the
controller always has, so a bad value is refused with the same error.

Lengths are given for a leg of ``design_leg_length`` and scaled by the robot's own at the
controller's first reset (:func:`~harpy_control.walking.bezier_gait.leg_scale`); times and
angles are not.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from harpy_control.flight.jump_planner import FlightReference, PlannerParams
from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH

__all__ = ["JumpParams", "DEFAULT_CRUISE_MPC", "DEFAULT_KP", "DEFAULT_KD"]

DEFAULT_KP = MappingProxyType({"hip_frontal": 80.0, "hip_sagittal": 80.0, "knee": 80.0})
"""Ground joint stiffness per joint kind [N m/rad] (``kp`` overrides some or all)."""
DEFAULT_KD = MappingProxyType({"hip_frontal": 2.0, "hip_sagittal": 2.0, "knee": 1.0})
"""Ground joint damping per joint kind [N m s/rad] (``kd`` overrides some or all)."""
DEFAULT_CRUISE_MPC = MappingProxyType({"w_e": [20.0, 0.2], "w_extra": [2.0, 1.0, 1.0, 0.01, 0.01]})
"""The flight MPC's weights from lift-off until the landing phase (``cruise_mpc``): the CoM
weighed four times the paper's 5 and the legs' lean, the torso's pitch and their rates a
hundredth to a tenth of the landing's (the paper's 20 on the lean). A heavy lean weight
holds the legs rigidly on the lean that follows the reference's acceleration, and the
thrust that turns them moves the CoM off its reference: on the nonlinear two-body model, a
1.5 s flight eased to 1.68 m/s is tracked to 7.3 cm RMS with the landing's weights and
3.8 cm with these (``tests/flight/test_flight_mpc.py``). The landing phase flies the
landing's weights, which bring the legs to their landing lean."""


@dataclass(frozen=True)
class JumpParams:
    """One jump's parameters: reference, postures, timing and gains (section III-C).

    The fields, in the jump controller's keyword order, are normalised when built: the
    numbers as floats, ``planner`` and ``mpc`` as dictionaries (empty for ``None``), ``kp``
    and ``kd`` as complete per-kind tables (:data:`DEFAULT_KP`, :data:`DEFAULT_KD` under the
    given entries); ``rate_hz`` is kept as given.

    Attributes:
        a: The paper's forward speed of a fixed reference [m/s] (paper: 0.9); ``None``
            (with ``b``): planned from the terrain at lift-off.
        b: The paper's vertical rate amplitude of a fixed reference [m/s] (paper: 0.8);
            ``None`` with ``a``.
        over: Name of the obstacle to jump over; ``None``: the next one ahead.
        period: ``T``, lift-off to touchdown [s] (paper: two gait cycles, 1.5 s).
        q_c_deg: Landing lean of the legs, forward of vertical [deg] (paper: 23).
        knee: Knee angle held in flight [rad] (nearly straight: the feet as far forward as
            the leg's geometry allows).
        foot_y: Lateral foot positions from the centreline when standing, left then right,
            torso frame [m] (for a leg of ``design_leg_length``).
        foot_height: Standing foot height below the hip frontal joint, torso frame [m]
            (for a leg of ``design_leg_length``).
        design_leg_length: The leg length the jump's lengths (``foot_y``, ``foot_height``,
            ``sink``, ``margin``, and the planner's ``allowance``, ``sink`` and
            ``min_height``) are given for [m]; on a robot they are scaled by its leg length
            over this one (times are not: the allowance per unit of speed, a time, is kept).
            Default: the paper's leg. Angles (``q_c_deg``, ``knee``) are the same on any leg
            of the same shape.
        start_time: When the crouch begins, on the controller's clock [s].
        t_crouch: Duration of the crouch's joint blend, on the ground [s] (positive).
        t_recover: Duration of the recovery's joint blend, on the ground [s] (positive).
        t_takeoff: The fixed reference's forward ease-in [s]
            (:class:`~harpy_control.flight.jump_planner.FlightReference`).
        t_landing: The fixed reference's forward ease-out and sink duration [s].
        sink: How far below its lift-off height the fixed reference's CoM ends [m].
        margin: Least distance of every link from every box [m].
        planner: Keyword arguments of :class:`~harpy_control.flight.jump_planner.PlannerParams`
            (all but ``margin``).
        kp: Ground joint stiffness per joint kind (``hip_frontal``, ``hip_sagittal``,
            ``knee``) [N m/rad].
        kd: Ground joint damping per joint kind [N m s/rad].
        balance_kp: Fore-aft CoM-over-feet thrust balance on the ground, per unit mass
            [N/(kg m) = 1/s^2].
        balance_kd: Its damping on the CoM's fore-aft speed, per unit mass [1/s].
        mpc: Keyword arguments of :class:`~harpy_control.flight.mpc.FlightMPC`.
        cruise_mpc: Keyword arguments that replace ``mpc``'s from lift-off until the
            landing phase (:class:`~harpy_control.flight.stack.FlightStack`); ``None``:
            :data:`DEFAULT_CRUISE_MPC`; ``{}``: one MPC the whole flight.
        flight_kp: Stiffness of the joints held in flight (hip frontal, knee) and of the
            legs' difference [N m/rad] (:class:`~harpy_control.flight.stack.FlightStack`).
        flight_kd: Their damping [N m s/rad].
        touchdown_force: Normal force on a foot that counts as touchdown [N].
        rate_hz: Controller rate [Hz]; ``None``: every simulation step. The MPC re-plans
            every 10 ms and the joint PD runs in the loop's servo at every simulation step.

    Raises:
        ValueError: Only one of ``a`` and ``b``; a reference duration that is not positive
            or whose eases exceed ``period``
            (:class:`~harpy_control.flight.jump_planner.FlightReference`'s check); a
            ``t_crouch`` or ``t_recover`` that is not positive; a number that is not one.
        TypeError: An unknown ``planner`` option, or a value of the wrong kind.
    """

    a: float | None = None
    b: float | None = None
    over: str | None = None
    period: float = 1.5
    q_c_deg: float = 23.0
    knee: float = 0.38
    foot_y: tuple[float, float] = (0.04, -0.04)
    foot_height: float = -0.60
    design_leg_length: float = PAPER_LEG_LENGTH
    start_time: float = 0.0
    t_crouch: float = 0.6
    t_recover: float = 0.6
    t_takeoff: float = 0.3
    t_landing: float = 0.4
    sink: float = 0.05
    margin: float = 0.05
    planner: dict[str, Any] | None = field(default=None, hash=False)
    kp: dict[str, float] | None = field(default=None, hash=False)
    kd: dict[str, float] | None = field(default=None, hash=False)
    balance_kp: float = 50.0
    balance_kd: float = 12.0
    mpc: dict[str, Any] | None = field(default=None, hash=False)
    cruise_mpc: dict[str, Any] | None = field(default=None, hash=False)
    flight_kp: float = 80.0
    flight_kd: float = 2.0
    touchdown_force: float = 5.0
    rate_hz: float | None = 100.0

    def __post_init__(self) -> None:
        """Check and normalise the fields, in the controller's historical order (so that of
        several bad values the same one is reported)."""
        if (self.a is None) != (self.b is None):
            raise ValueError("give both a and b (a fixed jump) or neither (a planned one)")
        put = object.__setattr__  # frozen: normalised once, here
        if self.a is not None and self.b is not None:
            put(self, "a", float(self.a))
            put(self, "b", float(self.b))
        put(self, "over", None if self.over is None else str(self.over))
        for name in ("period", "t_takeoff", "t_landing", "sink"):
            put(self, name, float(getattr(self, name)))
        FlightReference((0.0, 0.0), 0.0, 0.0, **self.reference_options)  # checks the durations
        put(self, "margin", float(self.margin))
        put(self, "planner", dict(self.planner or {}))
        self.planner_params()  # refuses an unknown planner option
        put(self, "q_c_deg", float(self.q_c_deg))
        put(self, "knee", float(self.knee))
        put(self, "foot_y", (float(self.foot_y[0]), float(self.foot_y[1])))
        for name in ("foot_height", "design_leg_length", "start_time", "t_crouch", "t_recover"):
            put(self, name, float(getattr(self, name)))
        put(self, "kp", {**DEFAULT_KP, **(self.kp or {})})
        put(self, "kd", {**DEFAULT_KD, **(self.kd or {})})
        put(self, "balance_kp", float(self.balance_kp))
        put(self, "balance_kd", float(self.balance_kd))
        put(self, "mpc", dict(self.mpc or {}))
        cruise = DEFAULT_CRUISE_MPC if self.cruise_mpc is None else self.cruise_mpc
        put(self, "cruise_mpc", copy.deepcopy(dict(cruise)))
        for name in ("flight_kp", "flight_kd", "touchdown_force"):
            put(self, name, float(getattr(self, name)))
        if min(self.t_crouch, self.t_recover) <= 0.0:
            raise ValueError("t_crouch and t_recover must be positive")

    @property
    def fixed(self) -> tuple[float, float] | None:
        """The fixed reference's ``(a, b)`` [m/s], or ``None`` for a planned jump."""
        return None if self.a is None or self.b is None else (self.a, self.b)

    @property
    def q_c(self) -> float:
        """Landing lean of the legs [rad]."""
        return math.radians(self.q_c_deg)

    @property
    def reference_options(self) -> dict[str, float]:
        """The fixed reference's keyword arguments but ``start``, ``a`` and ``b``: ``period``,
        ``t_takeoff``, ``t_landing`` [s] and ``sink`` [m], as given (for the design leg)."""
        return {
            "period": self.period,
            "t_takeoff": self.t_takeoff,
            "t_landing": self.t_landing,
            "sink": self.sink,
        }

    def planner_params(self) -> PlannerParams:
        """The planner's parameters as given (for the design leg): ``planner`` and the
        ``margin``."""
        return PlannerParams(margin=self.margin, **self.planner)
