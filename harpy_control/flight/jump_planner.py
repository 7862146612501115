"""Jumps planned from the terrain: the flight reference, chosen so every link clears.

A flight's reference (:class:`FlightReference`) runs from lift-off to touchdown over its
duration ``T``. Its forward rate is ``a s(t)``: ``s`` rises 0 -> 1 over ``t_takeoff`` and
falls back over ``t_landing`` (quintic smoothsteps): the hanging robot cannot take a step
in velocity (its thrust acts above the CoM). Its height has one of two shapes:

* ``"sine"``, the paper's family (section III-C): ``z' = b sin(2 pi t / T)``, the CoM
  ``b T / pi`` up at ``T / 2`` and back at its lift-off height at ``T``, less a ``sink`` over
  the landing phase so that the feet meet the ground before ``T`` is over. Fixed ``a, b``
  (the paper's 0.9, 0.8) fly this shape;
* ``"plateau"``, the planner's: the CoM rises by ``height`` over ``t_takeoff``, holds it,
  and comes down to ``sink`` below its lift-off height over ``t_landing`` (quintic
  smoothsteps, the same edges as the forward rate's). A box is crossed at the height it
  needs, not under a sine's apex that must be higher the longer the robot is over it.

:class:`JumpPlanner` chooses the plateau's ``a``, ``height``, edges and duration (at most
the two gait cycles) for the obstacles the controller sees
(:class:`~harpy_control.control.terrain_view.TerrainView`) and the robot's extent in its
flight posture (:meth:`RobotEnvelope.from_points`, from the links' shapes in the URDF):
while any part of the robot is over a box (widened by the margin and the tracking
allowance), its lowest point stays above the box's top by as much, and at touchdown the
whole robot is past the target box, on free ground. Among the plans that do, within the
thrust limits (URDF), the MPC's bounds and a largest torso pitch, it takes the one that
costs the least thrust energy (momentum theory, the thrusters' disk areas and figures of
merit from the robot: :func:`~harpy_control.robot.energy.thruster_power`). The tracking
allowance is the flight's measured CoM error, which grows with the forward speed
(:class:`PlannerParams`). An obstacle no plan clears is refused with what it would need
(:class:`~harpy_control.exceptions.JumpInfeasible`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from harpy_control.control.terrain_view import Obstacle
from harpy_control.exceptions import JumpInfeasible
from harpy_control.numerics.profiles import smoothstep

__all__ = ["FlightReference", "JumpPlan", "JumpPlanner", "PlannerParams", "RobotEnvelope"]


@dataclass(frozen=True)
class FlightReference:
    """The CoM reference of one flight, lift-off to touchdown (world x, z).

    Attributes:
        start: CoM at lift-off, world (x, z) [m].
        a: Forward speed of the ballistic part [m/s].
        b: Vertical rate amplitude [m/s] (shape ``"sine"``; 0 for a plateau).
        period: ``T``: the flight's duration and the sine's period [s].
        t_takeoff: Forward speed's ease-in (and a plateau's rise) [s].
        t_landing: Forward speed's ease-out, and the sink's duration (a plateau's
            descent) [s].
        sink: How far below the lift-off height the CoM ends [m].
        shape: ``"sine"`` (the paper's) or ``"plateau"`` (see the module docstring).
        height: A plateau's height above the lift-off height [m] (``"plateau"`` only).
        t_rise: A plateau's rise [s] (``None``: ``t_takeoff``).
        t_fall: A plateau's descent [s] (``None``: ``t_landing``).
        descent_rate: After ``T`` the CoM reference goes on down at this rate [m/s] (x
            held), so that a flight whose feet have not met the ground by then comes down
            rather than hovering.
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5
    t_takeoff: float = 0.3
    t_landing: float = 0.4
    sink: float = 0.05
    shape: str = "sine"
    height: float = 0.0
    t_rise: float | None = None
    t_fall: float | None = None
    descent_rate: float = 0.2

    def __post_init__(self) -> None:
        if not (self.period > 0.0 and self.t_takeoff > 0.0 and self.t_landing > 0.0):
            raise ValueError("FlightReference: period, t_takeoff, t_landing must be positive")
        if self.shape not in ("sine", "plateau"):
            raise ValueError(f"FlightReference: shape {self.shape!r} is not 'sine' or 'plateau'")
        rise, fall = self.rise_fall
        if not (rise > 0.0 and fall > 0.0 and rise + fall <= self.period + 1e-12):
            raise ValueError(
                f"FlightReference: the plateau's rise {rise:g} s and descent {fall:g} s must be "
                f"positive and fit in the period {self.period:g} s"
            )
        if self.t_takeoff + self.t_landing > self.period + 1e-12:
            raise ValueError(
                f"FlightReference: t_takeoff + t_landing = {self.t_takeoff + self.t_landing:g} s "
                f"exceeds the period {self.period:g} s"
            )

    @property
    def rise_fall(self) -> tuple[float, float]:
        """A plateau's rise and descent durations [s]."""
        rise = self.t_takeoff if self.t_rise is None else self.t_rise
        fall = self.t_landing if self.t_fall is None else self.t_fall
        return float(rise), float(fall)

    @property
    def duration(self) -> float:
        """Lift-off to the reference's end [s]."""
        return self.period

    def apex(self) -> float:
        """Height of the vertical sine's apex, or of the plateau, above the start [m]."""
        if self.shape == "plateau":
            return self.height
        return self.b * self.period / math.pi

    def distance(self) -> float:
        """Forward travel of the CoM over the flight [m]."""
        return self.a * (self.period - 0.5 * (self.t_takeoff + self.t_landing))

    def phase(self, t: float) -> str:
        """``"takeoff"``, ``"ballistic"``, ``"landing"`` or ``"done"`` at flight time ``t``."""
        if t < self.t_takeoff:
            return "takeoff"
        landing = self.t_landing
        if self.shape == "plateau":  # the landing's MPC takes over as the descent starts
            landing = max(landing, self.rise_fall[1])
        if t < self.period - landing:
            return "ballistic"
        return "landing" if t < self.period else "done"

    def state_tuple(self, t: float) -> tuple[float, float, float, float, float, float]:
        """``(x, z, x', z', x'', z'')`` at flight time ``t`` [m, m/s, m/s^2] (after the
        end: x held, z going down at ``descent_rate``)."""
        if t > self.period:
            x, z, _, _, _, _ = self.state_tuple(self.period)
            return x, z - self.descent_rate * (t - self.period), 0.0, -self.descent_rate, 0.0, 0.0
        t = max(t, 0.0)
        a, T = self.a, self.period
        t1, t2 = self.t_takeoff, self.t_landing
        F1, f1, df1, ddf1 = smoothstep(t / t1)
        u = (t - (T - t2)) / t2
        F2, f2, df2, ddf2 = smoothstep(u)
        # x = a (integral of s): the ease-in's integral, the cruise, the ease-out's
        x = a * (t1 * F1 + max(t - t1, 0.0) - t2 * F2)
        vx = a * (f1 - f2)
        ax = a * (df1 / t1 - df2 / t2)
        if self.shape == "plateau":  # up by height over the rise, down to -sink over the fall
            r, d = self.rise_fall
            _, g1, dg1, ddg1 = smoothstep(t / r)
            _, g2, dg2, ddg2 = smoothstep((t - (T - d)) / d)
            h, fall = self.height, self.height + self.sink
            z = h * g1 - fall * g2
            vz = h * dg1 / r - fall * dg2 / d
            az = h * ddg1 / r**2 - fall * ddg2 / d**2
        else:
            w = 2.0 * math.pi / T
            c, s = math.cos(w * t), math.sin(w * t)
            z = self.b * (1.0 - c) / w - self.sink * f2
            vz = self.b * s - self.sink * df2 / t2
            az = self.b * w * c - self.sink * ddf2 / t2**2
        x0, z0 = self.start
        return x0 + x, z0 + z, vx, vz, ax, az

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position [m], velocity [m/s] and acceleration [m/s^2] at flight time ``t``."""
        x, z, vx, vz, ax, az = self.state_tuple(t)
        return np.array((x, z)), np.array((vx, vz)), np.array((ax, az))

    def horizon(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at ``t + k dt``, ``k = 1..n``, (n, 2) each."""
        rows = np.array([self.state_tuple(t + k * dt) for k in range(1, n + 1)])
        return rows[:, 0:2], rows[:, 2:4], rows[:, 4:6]

    def parameters(self) -> dict[str, float]:
        """The reference's keyword arguments but ``start``."""
        out = asdict(self)
        out.pop("start")
        return out


@dataclass(frozen=True)
class RobotEnvelope:
    """The robot's extent about its CoM in the flight posture, over the attitudes it flies.

    Attributes:
        below: Lowest point of any link below the CoM [m].
        front: Farthest point ahead of the CoM [m].
        rear: Farthest point behind the CoM [m].
        half_width: Farthest point sideways from the CoM [m].
    """

    below: float
    front: float
    rear: float
    half_width: float

    @classmethod
    def from_points(cls, clouds: Sequence[tuple[np.ndarray, np.ndarray]]) -> RobotEnvelope:
        """The envelope of several ``(link points (k, 3), CoM (3,))`` pairs, world frame."""
        below = front = rear = half = -math.inf
        for pts, com in clouds:
            rel = np.asarray(pts) - np.asarray(com)
            below = max(below, float(-rel[:, 2].min()))
            front = max(front, float(rel[:, 0].max()))
            rear = max(rear, float(-rel[:, 0].min()))
            half = max(half, float(np.abs(rel[:, 1]).max()))
        return cls(below, front, rear, half)


@dataclass(frozen=True)
class PlannerParams:
    """What the planner asks of a jump.

    Attributes:
        margin: Clearance of every link from every box [m] (the issue's 5 cm).
        allowance: Added to the margin below the robot for the flight's vertical tracking
            error [m].
        fore_aft_allowance: Added to the margin ahead of and behind the robot for the
            flight's fore-aft tracking error at no forward speed [m].
        fore_aft_allowance_per_speed: And per unit of the forward speed ``a`` [m per m/s]:
            the fore-aft error grows with the speed the flight must reach and lose (the
            attitude leans with the acceleration, and the thrust that turns it moves the
            CoM). The three are the flight's largest CoM errors measured over plateau
            flights on free ground (``python -m bench.bench_flight_tracking`` flies them and
            prints the bounds and every flight's error against them).
        thrust_fraction: Share of the thrusters' summed limit a plan may use at its peak
            (the rest is the MPC's and the frontal stabiliser's authority).
        min_height: Least plateau height [m], so the feet leave the ground.
        sink: The reference's sink at landing [m].
        edges: Candidate ease-in and ease-out durations of the forward rate, as fractions
            of the flight.
        rises: Candidate rise and descent durations of the height, as fractions of the
            flight.
        durations: Candidate flight durations, as fractions of the jump's ``period`` (the
            two gait cycles it may take at most).
        speeds: Candidate forward speeds ``a`` [m/s] (a grid from 0.2 to 3 m/s).
        dt: Time step of the clearance check along the reference [s].
        min_thrust: Least vertical thrust a plan may ask for, per unit of weight (the thrust
            never pulls down, and the hanging robot's attitude needs some to act on).
        lift_off_reach: How far before an obstacle's near face the robot's front may be at
            lift-off, the least and the most [m] (where the walk before a jump may end).
        lift_off_step: Spacing of the lift-offs tried over that reach [m].
        lift_off_margin_steps: How many of those steps either side of the preferred
            lift-off must clear too (:meth:`JumpPlanner.preferred_lift_off`; fewer where
            none has as many): a walk ends where it is told only to a few centimetres
            (its steps land a little short of the swing curve's end).
        max_pitch_deg: Largest torso pitch a plan may ask for [deg]: the MPC's attitude
            leans with the thrust (:meth:`~harpy_control.flight.mpc.FlightMPC.tilt`), so the
            thrust's lean from vertical is kept within this less the hanging pitch
            (the simulator counts a fall at 75 deg).

        energy_tolerance: Plans whose energy is within this share of the least are ranked
            by their planned clearance, the lowest first.

    A plan's cost is the thrust energy it asks for [J]: the reference's net thrust
    ``m (c'' - g)``, shared equally by the thrusters, through each one's power by momentum
    theory, over the flight (:meth:`JumpPlanner.energy`). Holding the weight up is most of
    it (a few kilojoules a flight on Harpy), climbing 10 cm higher some tens of joules: of
    the plans within ``energy_tolerance`` of the least energy the planner takes the one that
    passes lowest over the boxes.

    The values are the robot's: :class:`~harpy_control.flight.jump.JumpController`
    gives ``margin``, ``allowance``, ``fore_aft_allowance``, ``sink`` and ``min_height``
    for the paper's leg and scales them by the robot's leg (exactly 1 on Harpy). The
    fractions, the angle and the speed grid (a search range, wide enough for either robot)
    are the same on any robot.
    """

    margin: float = 0.05
    allowance: float = 0.025
    fore_aft_allowance: float = 0.02
    fore_aft_allowance_per_speed: float = 0.025
    thrust_fraction: float = 0.9
    min_height: float = 0.1
    sink: float = 0.04
    edges: tuple[float, ...] = (0.3, 0.5)
    rises: tuple[float, ...] = (0.3, 0.35, 0.4, 0.5)
    durations: tuple[float, ...] = (1.0, 0.85, 0.7)
    speeds: tuple[float, ...] = tuple(round(0.2 + 0.04 * i, 2) for i in range(71))
    dt: float = 0.01
    max_pitch_deg: float = 60.0
    energy_tolerance: float = 0.03
    min_thrust: float = 0.25
    lift_off_reach: tuple[float, float] = (0.1, 1.5)
    lift_off_step: float = 0.05
    lift_off_margin_steps: int = 2


@dataclass(frozen=True)
class JumpPlan:
    """A planned flight.

    Attributes:
        found: Whether every requirement holds.
        reference: The flight's reference (the best found even when ``found`` is false).
        peak_thrust: Largest net thrust the reference asks for [N].
        clearance: Least planned gap between the robot's extent and a box [m]
            (``inf`` without boxes in reach).
        reason: Why not, when ``found`` is false.
        cost: The plan's cost, its thrust energy (:meth:`JumpPlanner.energy`) [J].
    """

    found: bool
    reference: FlightReference | None
    peak_thrust: float
    clearance: float
    reason: str = ""
    cost: float = math.inf


_SHARED_PLANS: dict[Any, list[tuple[float, JumpPlan]]] = {}
"""The lift-offs' plans of the process's planners, by planner identity and question
(:meth:`JumpPlanner._identity`): a run of the same robot and scenario plans once per
process (the plans are the same, bit for bit: the same inputs, the same arithmetic)."""
_SHARED_PLANS_KEPT = 64


def _unit_power(thrust: np.ndarray) -> np.ndarray:
    """``|T|^(3/2)``: momentum theory's power up to the thrusters' constant (a robot that
    gives no disk area), the same ranking of plans."""
    return np.asarray(thrust, dtype=float) ** 1.5


class JumpPlanner:
    """Chooses a flight over the obstacles ahead (see the module docstring).

    Args:
        envelope: The robot's extent about its CoM in flight.
        mass: Total mass [kg] (URDF).
        gravity: [m/s^2].
        thrust_limit: Sum of the thrusters' force limits [N] (URDF).
        mpc_bounds: The MPC's input bounds ``(u_x, u_z)`` [N].
        params: :class:`PlannerParams`.
        hang_pitch: Torso pitch of the balanced flight posture [rad].
        power: The thrusters' total power [W] for net thrust magnitudes [N] (an array in,
            an array out): momentum theory on the robot's thrusters; ``None``: ``|T|^1.5``,
            in arbitrary units.
    """

    def __init__(
        self,
        envelope: RobotEnvelope,
        mass: float,
        gravity: float,
        thrust_limit: float,
        mpc_bounds: tuple[float, float],
        params: PlannerParams | None = None,
        hang_pitch: float = 0.0,
        power: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.envelope = envelope
        self.hang_pitch = float(hang_pitch)
        self.mass, self.gravity = float(mass), float(gravity)
        self.thrust_limit = float(thrust_limit)
        self.mpc_bounds = (float(mpc_bounds[0]), float(mpc_bounds[1]))
        self.params = params if params is not None else PlannerParams()
        self.power = power if power is not None else _unit_power
        self._tried: dict[Any, list[tuple[float, JumpPlan]]] = {}  # preferred_lift_off's

    # ------------------------------------------------------------------ helpers
    def fore_aft_allowance(self, a: np.ndarray | float) -> np.ndarray:
        """The fore-aft tracking allowance [m] of a flight at forward speed ``a`` [m/s]."""
        p = self.params
        return p.fore_aft_allowance + p.fore_aft_allowance_per_speed * np.asarray(a, dtype=float)

    def _relevant(self, obstacles: Sequence[Obstacle], y: float) -> list[Obstacle]:
        """Obstacles the robot's width overlaps sideways (widened by the margin and the
        allowance)."""
        p = self.params
        reach = self.envelope.half_width + p.margin + p.allowance
        return [o for o in obstacles if o.lower[1] < y + reach and o.upper[1] > y - reach]

    @staticmethod
    @functools.lru_cache(maxsize=256)
    def _bases(
        step: float, T: float, t1: float, t2: float, rise: float, fall: float
    ) -> dict[str, np.ndarray]:
        """The reference's parts every ``step`` [s] over a flight of ``T``, per unit of
        ``a``, of the height's parameter and of ``sink`` (:meth:`FlightReference.state_tuple`'s
        law on arrays: the forward rate eased over ``t1`` and ``t2``; a plateau's height
        over ``rise`` and ``fall``, or, with ``rise`` 0, the paper's sine per unit ``b``;
        kept for the next plan of the same flight: the arrays are read-only)."""
        ts = np.arange(0.0, T + 1e-9, step)

        def ease(u: np.ndarray) -> tuple[np.ndarray, ...]:
            u = np.clip(u, 0.0, 1.0)
            F = u**4 * (2.5 - 3.0 * u + u * u)
            f = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
            df = 30.0 * u * u * (1.0 - u) ** 2
            ddf = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
            return F, f, df, ddf

        F1, _, df1, _ = ease(ts / t1)
        F2, f2, df2, ddf2 = ease((ts - (T - t2)) / t2)
        parts = {
            "x": t1 * F1 + np.maximum(ts - t1, 0.0) - t2 * F2,  # x - x0 per unit a
            "ax": df1 / t1 - df2 / t2,
        }
        if rise > 0.0:  # a plateau: per unit height, the sink over its descent
            _, g1, _, ddg1 = ease(ts / rise)
            _, g2, _, ddg2 = ease((ts - (T - fall)) / fall)
            parts.update(
                z_h=g1 - g2, az_h=ddg1 / rise**2 - ddg2 / fall**2, z_s=-g2, az_s=-ddg2 / fall**2
            )
        else:  # the paper's sine: per unit b, the sink over the forward ease-out
            w = 2.0 * math.pi / T
            parts.update(
                z_h=(1.0 - np.cos(w * ts)) / w, az_h=w * np.cos(w * ts), z_s=-f2,
                az_s=-ddf2 / t2**2,
            )  # fmt: skip
        for part in parts.values():
            part.flags.writeable = False
        return parts

    def _peaks(
        self, a: np.ndarray, h: np.ndarray, sink: float, base: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per candidate reference (the rows of ``a`` and ``h``): its peak net thrust [N],
        its thrust energy [J] and whether every bound holds."""
        fx = (self.mass * a)[:, None] * base["ax"]
        fz = self.mass * (h[:, None] * base["az_h"] + sink * base["az_s"] + self.gravity)
        size = np.hypot(fx, fz)
        peak = size.max(axis=1)
        energy = self.power(size).sum(axis=1) * self.params.dt
        ux, uz = self.mpc_bounds
        lean = math.radians(self.params.max_pitch_deg) - abs(self.hang_pitch)
        ok = (
            (np.arctan2(np.abs(fx), np.maximum(fz, 1e-9)).max(axis=1) <= lean)
            & (peak <= self.params.thrust_fraction * self.thrust_limit)
            & (np.abs(fx).max(axis=1) <= ux)
            & (fz.max(axis=1) <= uz)
            & (fz.min(axis=1) >= self.params.min_thrust * self.mass * self.gravity)
        )
        return peak, energy, ok

    def energy(self, reference: FlightReference) -> float:
        """The thrust energy [J] a reference asks for: its net thrust ``m (c'' - g)``
        through the thrusters' power, over the flight (the rule the planner ranks by)."""
        dt = self.params.dt
        ts = np.arange(0.0, reference.period + 1e-9, dt)
        acc = np.array([reference.state_tuple(t)[4:] for t in ts])
        size = self.mass * np.hypot(acc[:, 0], acc[:, 1] + self.gravity)
        return float(self.power(size).sum() * dt)

    def _lifts(
        self,
        xs: np.ndarray,
        zs: np.ndarray,
        gain: np.ndarray,
        m: float,
        w: np.ndarray,
        boxes: Sequence[Obstacle],
        least: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per candidate path (the rows of ``xs``, each widened fore and aft by its ``w``
        [m]): the least height that takes the robot's extent ``m`` [m] over every box it
        passes (at least ``least``), and whether one can (it must not be over a box at
        touchdown, nor over one where the profile cannot lift it)."""
        env = self.envelope
        h = np.full(len(xs), least)
        clear = np.ones(len(xs), dtype=bool)
        safe_gain = np.maximum(gain, 1e-6)
        front, rear = xs + env.front + w[:, None], xs - env.rear - w[:, None]
        for o in boxes:
            over = (front > o.lower[0]) & (rear < o.upper[0])
            clear &= ~over[:, -1]  # over it at touchdown, or lands on it
            need = o.upper[2] + m + env.below - zs
            lifting = over & (need > 0.0)
            clear &= ~(lifting & (gain < 1e-6)).any(axis=1)
            ratio = np.where(lifting, need / safe_gain, 0.0)
            h = np.maximum(h, ratio.max(axis=1))
        return h, clear

    # ------------------------------------------------------------------ plan
    def plan(
        self,
        start: tuple[float, float],
        duration: float,
        obstacles: Sequence[Obstacle],
        y: float = 0.0,
        target: Obstacle | None = None,
    ) -> JumpPlan:
        """The flight of at most ``duration`` from the CoM at lift-off ``start`` (world x,
        z) that costs least thrust energy and clears every obstacle ahead, landing past
        them on free ground.

        Args:
            start: CoM at lift-off [m].
            duration: The longest flight, lift-off to touchdown [s] (the candidates are
                :attr:`PlannerParams.durations` of it).
            obstacles: The boxes to clear (those beside the robot's path are ignored).
            y: The path's lateral position [m].
            target: The obstacle the robot must be past at touchdown (``None``: land
                anywhere free).
        """
        p, env = self.params, self.envelope
        x0, z0 = float(start[0]), float(start[1])
        boxes = [o for o in self._relevant(obstacles, y) if o.upper[0] > x0 - env.rear]
        # plateaus (rise and descent fractions) first; the paper's sine (0, 0) only where
        # no plateau holds: where both were searched together, the plans the energy chose
        # for paper's first box were sines, which passed higher and were tracked worse
        heights = [(r, f) for r in p.rises for f in p.rises if r + f <= 1.0 + 1e-9]
        fallback: JumpPlan | None = None
        for family in (heights, [(0.0, 0.0)]):
            shapes = [
                (share * duration, e_in, e_out, r, f)
                for share in p.durations
                for e_in in p.edges
                for e_out in p.edges
                for r, f in family
                if e_in + e_out <= 1.0 + 1e-9
            ]
            candidates, store, lowest = self._search(shapes, x0, z0, boxes, target)
            if lowest is not None and (
                fallback is None or lowest.peak_thrust < fallback.peak_thrust
            ):
                fallback = lowest
            if candidates:
                break
        if candidates:
            # the least energy, and among the plans within the tolerance of it the lowest
            least = min(c[0] for c in candidates)
            near = [c for c in candidates if c[0] <= least * (1.0 + p.energy_tolerance)]
            energy_k, _, row, timing, peak_k = min(near, key=lambda c: (c[1], c[0]))
            xs, zs, h, base = store[timing]
            return self._make(True, row, x0, z0, timing, xs, zs, h, base, boxes, peak_k, energy_k)
        if fallback is not None:
            ref = fallback.reference
            assert ref is not None
            return dataclasses.replace(
                fallback,
                reason=(
                    f"it needs {fallback.peak_thrust:.0f} N of thrust at the least "
                    f"(a = {ref.a:.2f} m/s, {ref.apex():.2f} m up, over {ref.period:g} s); a "
                    f"plan may use {p.thrust_fraction * self.thrust_limit:.0f} N of the "
                    f"thrusters' {self.thrust_limit:.0f} N, within the MPC's bounds "
                    f"(u_x <= {self.mpc_bounds[0]:g} N, u_z <= {self.mpc_bounds[1]:g} N), "
                    f"at least {p.min_thrust * self.mass * self.gravity:.0f} N up and within "
                    f"{p.max_pitch_deg - math.degrees(abs(self.hang_pitch)):.0f} deg of "
                    "vertical"
                ),
            )
        return JumpPlan(
            False, None, math.inf, math.inf,
            f"no forward speed up to {max(p.speeds):g} m/s in {duration:g} s lands the robot "
            "past it on free ground",
        )  # fmt: skip

    def _search(
        self,
        shapes: Sequence[tuple[float, float, float, float, float]],
        x0: float,
        z0: float,
        boxes: Sequence[Obstacle],
        target: Obstacle | None,
    ) -> tuple[
        list[tuple[Any, ...]], dict[tuple[float, ...], tuple[np.ndarray, ...]], JumpPlan | None
    ]:
        """The plans of one family of flight shapes ``(T, ease-in, ease-out, rise, fall)``
        (fractions but ``T``) from the CoM at ``(x0, z0)``: every plan that holds as
        ``(energy, planned clearance, row, timing, peak)``, the grid arrays of each timing
        that has one, and the plan of least peak thrust among those that clear (held or
        not: what a refusal names)."""
        p, env = self.params, self.envelope
        speeds = np.asarray(p.speeds, dtype=float)
        m_z = p.margin + p.allowance
        m_x = p.margin + self.fore_aft_allowance(speeds)
        candidates: list[tuple[Any, ...]] = []
        store: dict[tuple[float, ...], tuple[np.ndarray, ...]] = {}
        fallback: JumpPlan | None = None
        for T, e_in, e_out, r, f in shapes:
            t1, t2, rise, fall = e_in * T, e_out * T, r * T, f * T
            base = self._bases(p.dt, T, t1, t2, rise, fall)
            zs = z0 + p.sink * base["z_s"]
            xs = x0 + speeds[:, None] * base["x"]
            # widened by one sample's travel, so that between two samples the robot
            # is over a box only where a sample next to it counts as over
            # a sine's least b: its apex, b T / pi, at the least height
            least = p.min_height if r > 0.0 else p.min_height * math.pi / T
            widen = m_x + speeds * p.dt
            h, clear = self._lifts(xs, zs, base["z_h"], m_z, widen, boxes, least)
            if target is not None:  # short of the target
                clear &= ~(xs[:, -1] - env.rear - m_x < target.upper[0])
            rows = np.flatnonzero(clear)
            if not rows.size:
                continue
            peak, energy, ok = self._peaks(speeds[rows], h[rows], p.sink, base)
            good = np.flatnonzero(ok)
            if good.size:
                k = rows[good]
                gaps = self._gaps(xs[k], zs + h[k, None] * base["z_h"], boxes)
                timing = (T, t1, t2, rise, fall)
                candidates += [
                    (float(energy[g]), float(gap), int(row), timing, float(peak[g]))
                    for g, gap, row in zip(good, gaps, k, strict=True)
                ]
                store[timing] = (xs, zs, h, base)
            j = int(np.argmin(peak))
            if fallback is None or peak[j] < fallback.peak_thrust:
                fallback = self._make(
                    False, rows[j], x0, z0, (T, t1, t2, rise, fall), xs, zs, h, base,
                    boxes,
                    float(peak[j]), float(energy[j]),
                )  # fmt: skip
        return candidates, store, fallback

    def _make(
        self,
        found: bool,
        k: int,
        x0: float,
        z0: float,
        timing: tuple[float, float, float, float, float],
        xs: np.ndarray,
        zs: np.ndarray,
        h: np.ndarray,
        base: dict[str, np.ndarray],
        boxes: Sequence[Obstacle],
        peak: float,
        energy: float,
    ) -> JumpPlan:
        """The plan of candidate row ``k`` of one flight's grid."""
        a, height = float(self.params.speeds[k]), float(h[k])
        T, t1, t2, rise, fall = timing
        if rise > 0.0:
            ref = FlightReference(
                (x0, z0), a, 0.0, T, t1, t2, self.params.sink, shape="plateau", height=height,
                t_rise=rise, t_fall=fall,
            )  # fmt: skip
        else:
            ref = FlightReference((x0, z0), a, height, T, t1, t2, self.params.sink)
        gap = self._clearance(xs[k], zs + height * base["z_h"], boxes)
        return JumpPlan(found, ref, peak, gap, cost=energy)

    def _gaps(self, xs: np.ndarray, zs: np.ndarray, boxes: Sequence[Obstacle]) -> np.ndarray:
        """:meth:`_clearance` of each row of ``xs`` and ``zs`` (paths, one per row)."""
        gap = np.full(len(xs), math.inf)
        env = self.envelope
        for o in boxes:
            over = (xs + env.front > o.lower[0]) & (xs - env.rear < o.upper[0])
            lowest = np.where(over, zs - env.below - o.upper[2], math.inf).min(axis=1)
            gap = np.minimum(gap, lowest)
        return gap

    def _clearance(self, xs: np.ndarray, zs: np.ndarray, boxes: Sequence[Obstacle]) -> float:
        """Least planned vertical gap of the robot's extent over the boxes [m]."""
        gap = math.inf
        env = self.envelope
        for o in boxes:
            over = (xs + env.front > o.lower[0]) & (xs - env.rear < o.upper[0])
            if over.any():
                gap = min(gap, float((zs[over] - env.below - o.upper[2]).min()))
        return gap

    def feasible_somewhere(
        self,
        obstacle: Obstacle,
        height: float,
        duration: float,
        obstacles: Sequence[Obstacle] = (),
        y: float = 0.0,
    ) -> JumpPlan:
        """The best plan over ``obstacle`` from any lift-off in front of it (the CoM at
        ``height``, its front over :attr:`PlannerParams.lift_off_reach` before the near
        face, every ``lift_off_step``), the other ``obstacles`` cleared too: the check
        made before a run, when where the walk ends is not known yet. The first that
        clears, else the one of least peak thrust (what a refusal names); the lift-offs'
        plans are kept for :meth:`preferred_lift_off`."""
        best: JumpPlan | None = None
        for _, plan in self._tried_lift_offs(obstacle, height, duration, obstacles, y):
            if plan.found:
                return plan
            if best is None or plan.peak_thrust < best.peak_thrust:
                best = plan
        assert best is not None
        return best

    def _tried_lift_offs(
        self,
        obstacle: Obstacle,
        height: float,
        duration: float,
        obstacles: Sequence[Obstacle],
        y: float,
    ) -> list[tuple[float, JumpPlan]]:
        """``(x0, plan)`` from every lift-off of the reach (:meth:`_lift_offs`), kept for
        the same planner identity (:meth:`_identity`), obstacle, height, duration, terrain
        and path: by the process (the last 64 asked), or, where the identity does not hash,
        by this planner (the last eight)."""
        key = (obstacle, float(height), float(duration), tuple(obstacles), float(y))
        identity = self._identity()
        # the process's store where the planner's identity hashes, else this planner's own
        store, kept = (
            (_SHARED_PLANS, _SHARED_PLANS_KEPT) if identity is not None else (self._tried, 8)
        )
        tried = store.get((identity, key))
        if tried is None:
            (near, far), step = self.params.lift_off_reach, self.params.lift_off_step
            gaps = np.arange(near, far + 1e-9, step)
            tried = list(self._lift_offs(obstacle, height, duration, obstacles, y, gaps))
            if len(store) >= kept:
                store.pop(next(iter(store)))
            store[(identity, key)] = tried
        return tried

    def _identity(self) -> Any:
        """Everything a plan depends on besides the obstacle and the flight asked for (the
        robot's envelope, mass, limits, the MPC's bounds, the parameters, the power model),
        hashed: two planners of the same identity make the same plans, so the process keeps
        them for the next run (``None`` where a part does not hash: a user's power
        function that is not a value)."""
        identity = (self.envelope, self.mass, self.gravity, self.thrust_limit, self.mpc_bounds,
                    self.params, self.hang_pitch, self.power)  # fmt: skip
        try:
            hash(identity)
        except TypeError:
            return None
        return identity

    def _lift_offs(
        self,
        obstacle: Obstacle,
        height: float,
        duration: float,
        obstacles: Sequence[Obstacle],
        y: float,
        gaps: Sequence[float],
    ) -> Iterator[tuple[float, JumpPlan]]:
        """``(x0, plan)`` from each lift-off with the robot's front ``gaps`` [m] before the
        obstacle's near face (the CoM at ``x0``, ``height``), the other obstacles cleared too."""
        others = [o for o in obstacles if o.name != obstacle.name]
        for gap in gaps:
            x0 = obstacle.lower[0] - self.envelope.front - float(gap)
            yield x0, self.plan((x0, height), duration, [obstacle, *others], y, target=obstacle)

    def preferred_lift_off(
        self,
        obstacle: Obstacle,
        height: float,
        duration: float,
        obstacles: Sequence[Obstacle] = (),
        y: float = 0.0,
        within: tuple[float, float] | None = None,
        width: int | None = None,
        plateau: bool | None = None,
    ) -> tuple[float, JumpPlan] | None:
        """Where the walk before a jump over ``obstacle`` should end: the CoM's x at
        lift-off [m] whose plan costs least thrust energy among the lift-offs that clear
        (the robot's front :attr:`PlannerParams.lift_off_reach` before the near face, every
        ``lift_off_step``; the CoM at ``height``) and whose neighbours,
        ``lift_off_margin_steps`` either side, clear too (a walk ends where it is told only
        to a few centimetres, and the plan made at the actual lift-off must still clear);
        with its plan. ``within``: the
        CoM's x range the walk can reach [m] (``None``: any); ``width``: exactly this many
        neighbours either side (``None``: ``lift_off_margin_steps``, fewer where none has
        as many); ``plateau``: only lift-offs a plateau clears from (``True``), any
        (``False``), or those first (``None``). ``None`` when none clears."""
        # the lift-offs' plans do not depend on ``within``: kept
        tried = self._tried_lift_offs(obstacle, height, duration, obstacles, y)
        inside = [within is None or within[0] - 1e-9 <= x0 <= within[1] + 1e-9 for x0, _ in tried]
        widths = range(self.params.lift_off_margin_steps, -1, -1) if width is None else (width,)
        # lift-offs a plateau clears from first (a sine where none does), then the widest
        # margin of neighbours that clear too, then the least energy
        for only in (True, False) if plateau is None else (plateau,):
            found = [
                plan.found and (not only or plan.reference.shape == "plateau")  # type: ignore[union-attr]
                for _, plan in tried
            ]
            for w in widths:
                best: tuple[float, JumpPlan] | None = None
                for i, (x0, plan) in enumerate(tried):
                    if not (found[i] and inside[i]):
                        continue
                    around = range(max(0, i - w), min(len(tried), i + w + 1))
                    if not all(found[j] for j in around):
                        continue
                    if best is None or plan.cost < best[1].cost:
                        best = (x0, plan)
                if best is not None:
                    return best
        return None

    def refuse(self, obstacle: Obstacle, plan: JumpPlan) -> JumpInfeasible:
        """The error that names the obstacle and what clearing it would need."""
        return JumpInfeasible(
            f"cannot jump over obstacle '{obstacle.name}' ({obstacle.height:.2f} m tall, "
            f"{obstacle.upper[0] - obstacle.lower[0]:.2f} m long): {plan.reason}"
        )
