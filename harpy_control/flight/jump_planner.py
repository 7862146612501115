"""Jumps planned from the terrain: the flight reference, chosen so every link clears.

The reference (:class:`FlightReference`) is the paper's family ``p_ref' = [a, b sin(2 pi t
/ T)]`` (section III-C) over the whole flight, lift-off to touchdown, ``T`` its duration
(the paper: two gait cycles, 1.5 s). Two changes make it flyable by a robot that starts
and ends at rest on its feet, each a smooth envelope on the paper's rate:

* the forward rate is ``a s(t)``: ``s`` rises 0 -> 1 over ``t_takeoff`` and falls back
  over ``t_landing`` (quintic smoothsteps): the paper's reference starts at full speed,
  and the hanging robot cannot take a step in velocity (its thrust acts above the CoM);
* the height sinks by ``sink`` over the landing phase, so the feet meet the ground
  before ``T`` is over (touchdown inside the two cycles).

The vertical part is the paper's exactly: the CoM rises ``b T / pi`` at ``T / 2`` and is
back at its lift-off height at ``T``.

:class:`JumpPlanner` chooses ``a``, ``b``, ``t_takeoff`` and ``t_landing`` for the
obstacles the controller sees (:class:`~harpy_control.control.terrain_view.TerrainView`) and the
robot's extent in its flight posture (:meth:`RobotEnvelope.from_points`, from the links'
shapes in the URDF): while any part of the robot is over a box (widened by the margin and
the tracking allowance), its lowest point stays above the box's top by as much, and at
touchdown the whole robot is past the target box, on free ground. Among the plans that do,
it takes the cheapest (:class:`PlannerParams`), within the thrust limits (URDF), the MPC's
bounds and a largest torso pitch. An obstacle no plan clears is refused with what it would need
(:class:`~harpy_control.exceptions.JumpInfeasible`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass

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
        b: Vertical rate amplitude [m/s].
        period: ``T``: the flight's duration and the sine's period [s].
        t_takeoff: Forward speed's ease-in [s].
        t_landing: Forward speed's ease-out, and the sink's duration [s].
        sink: How far below the lift-off height the CoM ends [m].
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5
    t_takeoff: float = 0.3
    t_landing: float = 0.4
    sink: float = 0.05

    def __post_init__(self) -> None:
        if not (self.period > 0.0 and self.t_takeoff > 0.0 and self.t_landing > 0.0):
            raise ValueError("FlightReference: period, t_takeoff, t_landing must be positive")
        if self.t_takeoff + self.t_landing > self.period + 1e-12:
            raise ValueError(
                f"FlightReference: t_takeoff + t_landing = {self.t_takeoff + self.t_landing:g} s "
                f"exceeds the period {self.period:g} s"
            )

    @property
    def duration(self) -> float:
        """Lift-off to the reference's end [s]."""
        return self.period

    def apex(self) -> float:
        """Height of the vertical sine's apex above the start [m]."""
        return self.b * self.period / math.pi

    def distance(self) -> float:
        """Forward travel of the CoM over the flight [m]."""
        return self.a * (self.period - 0.5 * (self.t_takeoff + self.t_landing))

    def phase(self, t: float) -> str:
        """``"takeoff"``, ``"ballistic"``, ``"landing"`` or ``"done"`` at flight time ``t``."""
        if t < self.t_takeoff:
            return "takeoff"
        if t < self.period - self.t_landing:
            return "ballistic"
        return "landing" if t < self.period else "done"

    def state_tuple(self, t: float) -> tuple[float, float, float, float, float, float]:
        """``(x, z, x', z', x'', z'')`` at flight time ``t`` [m, m/s, m/s^2] (held after
        the end)."""
        t = min(max(t, 0.0), self.period)
        a, T = self.a, self.period
        t1, t2 = self.t_takeoff, self.t_landing
        F1, f1, df1, _ = smoothstep(t / t1)
        u = (t - (T - t2)) / t2
        F2, f2, df2, ddf2 = smoothstep(u)
        u = min(max(u, 0.0), 1.0)
        # x = a (integral of s): the ease-in's integral, the cruise, the ease-out's
        x = a * (t1 * F1 + max(t - t1, 0.0) - t2 * F2)
        vx = a * (f1 - f2)
        ax = a * (df1 / t1 - df2 / t2)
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
        allowance: Added to the margin for the flight's tracking error [m]. The error of
            the 1.5 s flights is mostly a fore-aft lag (9-10 cm RMS, at most 18 cm, in
            ``paper``); the envelope's spread of attitudes adds to the margin below the
            robot, and the measured least clearance stays far above the margin
            (``min_box_clearance_m``).
        thrust_fraction: Share of the thrusters' summed limit a plan may use at its peak
            (the rest is the MPC's and the frontal stabiliser's authority).
        min_lift: Least vertical amplitude ``b`` [m/s], so the feet leave the ground.
        sink: The reference's sink at landing [m].
        edges: Candidate ease-in and ease-out durations, as fractions of the flight.
        speeds: Candidate forward speeds ``a`` [m/s] (a grid from 0.2 to 3 m/s).
        dt: Time step of the clearance check along the reference [s].
        min_thrust: Least vertical thrust a plan may ask for, per unit of weight (the thrust
            never pulls down, and the hanging robot's attitude needs some to act on).
        lift_off_reach: How far before an obstacle's near face the robot's front may be at
            lift-off, the least and the most [m] (where the walk before a jump may end).
        lift_off_step: Spacing of the lift-offs tried over that reach [m] (twice as wide in
            the check made before a run, :meth:`JumpPlanner.feasible_somewhere`).
        max_pitch_deg: Largest torso pitch a plan may ask for [deg]: the MPC's attitude
            leans with the thrust (:meth:`~harpy_control.flight.mpc.FlightMPC.tilt`), so the
            thrust's lean from vertical is kept within this less the hanging pitch
            (the simulator counts a fall at 75 deg).

    A plan's cost is its peak net thrust plus five times its peak fore-aft thrust [N]: the
    fore-aft part, acting above the CoM, also swings the hanging robot.

    The values are the robot's: :class:`~harpy_control.flight.jump.JumpController`
    gives ``margin``, ``allowance``, ``sink`` and ``min_lift`` for the paper's leg and scales
    them by the robot's leg (exactly 1 on Harpy). The fractions, the angle and the speed
    grid (a search range, wide enough for either robot) are the same on any robot.
    """

    margin: float = 0.05
    allowance: float = 0.04
    thrust_fraction: float = 0.9
    min_lift: float = 0.3
    sink: float = 0.05
    edges: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5)
    speeds: tuple[float, ...] = tuple(round(0.2 + 0.04 * i, 2) for i in range(71))
    dt: float = 0.01
    max_pitch_deg: float = 70.0
    min_thrust: float = 0.1
    lift_off_reach: tuple[float, float] = (0.1, 1.5)
    lift_off_step: float = 0.05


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
        cost: The plan's cost (:class:`PlannerParams`) [N].
    """

    found: bool
    reference: FlightReference | None
    peak_thrust: float
    clearance: float
    reason: str = ""
    cost: float = math.inf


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
    ) -> None:
        self.envelope = envelope
        self.hang_pitch = float(hang_pitch)
        self.mass, self.gravity = float(mass), float(gravity)
        self.thrust_limit = float(thrust_limit)
        self.mpc_bounds = (float(mpc_bounds[0]), float(mpc_bounds[1]))
        self.params = params if params is not None else PlannerParams()

    # ------------------------------------------------------------------ helpers
    def _relevant(self, obstacles: Sequence[Obstacle], y: float) -> list[Obstacle]:
        """Obstacles the robot's width overlaps sideways (widened by the margin)."""
        reach = self.envelope.half_width + self.params.margin + self.params.allowance
        return [o for o in obstacles if o.lower[1] < y + reach and o.upper[1] > y - reach]

    @staticmethod
    @functools.lru_cache(maxsize=64)
    def _bases(step: float, T: float, t1: float, t2: float) -> dict[str, np.ndarray]:
        """The reference's parts every ``step`` [s] over a flight of ``T``, per unit of
        ``a``, ``b`` and ``sink`` (the same law as :meth:`FlightReference.state_tuple`, on
        arrays; kept for the next plan of the same flight: the arrays are read-only)."""
        ts = np.arange(0.0, T + 1e-9, step)
        u1 = np.clip(ts / t1, 0.0, 1.0)
        u2 = np.clip((ts - (T - t2)) / t2, 0.0, 1.0)
        F1 = u1**4 * (2.5 - 3.0 * u1 + u1 * u1)
        F2 = u2**4 * (2.5 - 3.0 * u2 + u2 * u2)
        f2 = u2**3 * (10.0 - 15.0 * u2 + 6.0 * u2 * u2)
        df1 = 30.0 * u1 * u1 * (1.0 - u1) ** 2
        df2 = 30.0 * u2 * u2 * (1.0 - u2) ** 2
        ddf2 = 60.0 * u2 * (1.0 - u2) * (1.0 - 2.0 * u2)
        w = 2.0 * math.pi / T
        parts = {
            "x": t1 * F1 + np.maximum(ts - t1, 0.0) - t2 * F2,  # x - x0 per unit a
            "ax": df1 / t1 - df2 / t2,
            "z_b": (1.0 - np.cos(w * ts)) / w,  # z - z0 per unit b
            "az_b": w * np.cos(w * ts),
            "z_s": -f2,  # per unit sink
            "az_s": -ddf2 / t2**2,
        }
        for part in parts.values():
            part.flags.writeable = False
        return parts

    def _peaks(
        self, a: np.ndarray, b: np.ndarray, sink: float, base: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per candidate reference (the rows of ``a`` and ``b``): its peak net thrust [N],
        its cost (the peak plus five times the peak fore-aft thrust [N]) and whether every
        bound holds."""
        fx = (self.mass * a)[:, None] * base["ax"]
        fz = self.mass * (b[:, None] * base["az_b"] + sink * base["az_s"] + self.gravity)
        peak = np.hypot(fx, fz).max(axis=1)
        fx_peak = np.abs(fx).max(axis=1)
        cost = peak + 5.0 * fx_peak
        ux, uz = self.mpc_bounds
        lean = math.radians(self.params.max_pitch_deg) - abs(self.hang_pitch)
        ok = (
            (np.arctan2(np.abs(fx), np.maximum(fz, 1e-9)).max(axis=1) <= lean)
            & (peak <= self.params.thrust_fraction * self.thrust_limit)
            & (fx_peak <= ux)
            & (fz.max(axis=1) <= uz)
            & (fz.min(axis=1) >= self.params.min_thrust * self.mass * self.gravity)
        )
        return peak, cost, ok

    def _lifts(
        self,
        xs: np.ndarray,
        zs: np.ndarray,
        gain: np.ndarray,
        w: np.ndarray,
        boxes: Sequence[Obstacle],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per candidate path (the rows of ``xs``, each widened by its ``w`` [m]): the least
        vertical amplitude ``b`` [m/s] that takes the robot's extent over every box it
        passes, and whether one can (it must not be over a box at touchdown, nor over one
        where the amplitude cannot lift it)."""
        env, m = self.envelope, self.params.margin + self.params.allowance
        b = np.full(len(xs), self.params.min_lift)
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
            b = np.maximum(b, ratio.max(axis=1))
        return b, clear

    # ------------------------------------------------------------------ plan
    def plan(
        self,
        start: tuple[float, float],
        duration: float,
        obstacles: Sequence[Obstacle],
        y: float = 0.0,
        target: Obstacle | None = None,
    ) -> JumpPlan:
        """The cheapest flight of ``duration`` from the CoM at lift-off ``start``
        (world x, z) that clears every obstacle ahead and lands past them on free ground.

        Args:
            start: CoM at lift-off [m].
            duration: Lift-off to touchdown [s].
            obstacles: The boxes to clear (those beside the robot's path are ignored).
            y: The path's lateral position [m].
            target: The obstacle the robot must be past at touchdown (``None``: land
                anywhere free).
        """
        p, env = self.params, self.envelope
        x0, z0 = float(start[0]), float(start[1])
        boxes = [o for o in self._relevant(obstacles, y) if o.upper[0] > x0 - env.rear]
        m = p.margin + p.allowance
        best: JumpPlan | None = None
        best_cost = math.inf
        fallback: JumpPlan | None = None
        speeds = np.asarray(p.speeds, dtype=float)
        for e_in in p.edges:
            for e_out in p.edges:
                t1, t2 = e_in * duration, e_out * duration
                base = self._bases(p.dt, duration, t1, t2)
                zs = z0 + p.sink * base["z_s"]
                gain = base["z_b"]
                xs = x0 + speeds[:, None] * base["x"]
                # widened by one sample's travel, so that between two samples the robot is
                # over a box only where a sample next to it counts as over
                b, clear = self._lifts(xs, zs, gain, m + speeds * p.dt, boxes)
                if target is not None:  # short of the target
                    clear &= ~(xs[:, -1] - env.rear - m < target.upper[0])
                rows = np.flatnonzero(clear)
                peak, cost, ok = self._peaks(speeds[rows], b[rows], p.sink, base)
                for j, k in enumerate(map(int, rows)):
                    better = best is None or cost[j] < best_cost
                    lowest = fallback is None or peak[j] < fallback.peak_thrust
                    if not ((ok[j] and better) or lowest):
                        continue
                    a, lift = float(speeds[k]), float(b[k])
                    ref = FlightReference((x0, z0), a, lift, duration, t1, t2, p.sink)
                    gap = self._clearance(xs[k], zs + lift * gain, boxes)
                    plan = JumpPlan(bool(ok[j]), ref, float(peak[j]), gap, cost=float(cost[j]))
                    if ok[j] and better:
                        best, best_cost = plan, float(cost[j])
                    if lowest:
                        fallback = plan
        if best is not None:
            return best
        if fallback is not None:
            ref = fallback.reference
            assert ref is not None
            return JumpPlan(
                False, ref, fallback.peak_thrust, fallback.clearance,
                f"it needs {fallback.peak_thrust:.0f} N of thrust at the least "
                f"(a = {ref.a:.2f} m/s, b = {ref.b:.2f} m/s over {duration:g} s); a plan may "
                f"use {p.thrust_fraction * self.thrust_limit:.0f} N of the thrusters' "
                f"{self.thrust_limit:.0f} N, within the MPC's bounds "
                f"(u_x <= {self.mpc_bounds[0]:g} N, u_z <= {self.mpc_bounds[1]:g} N)",
            )  # fmt: skip
        return JumpPlan(
            False, None, math.inf, math.inf,
            f"no forward speed up to {max(p.speeds):g} m/s in {duration:g} s lands the robot "
            "past it on free ground",
        )  # fmt: skip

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
        face, every twice ``lift_off_step``), the other ``obstacles`` cleared too: the
        check made before a run, when where the walk ends is not known yet."""
        best: JumpPlan | None = None
        (near, far), step = self.params.lift_off_reach, 2.0 * self.params.lift_off_step
        gaps = np.arange(near, far + 1e-4 * step, step)
        for _, plan in self._lift_offs(obstacle, height, duration, obstacles, y, gaps):
            if plan.found:
                return plan
            if best is None or plan.peak_thrust < best.peak_thrust:
                best = plan
        assert best is not None
        return best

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
    ) -> tuple[float, JumpPlan] | None:
        """Where the walk before a jump over ``obstacle`` should end: the CoM's x at
        lift-off [m] in the middle of the widest run of lift-offs that clear (the robot's
        front :attr:`PlannerParams.lift_off_reach` before the near face, every
        ``lift_off_step``; the CoM at ``height``),
        with its plan; ``None`` when none clears. The middle, not the cheapest: a walk
        ends where it is told only to a few centimetres, and the plan made at the actual
        lift-off must still clear (the cheapest is often at the run's near end, where the
        flight is slowest)."""
        (near, far), step = self.params.lift_off_reach, self.params.lift_off_step
        gaps = np.arange(near, far + 1e-9, step)
        found = [
            (x0, plan) if plan.found else None
            for x0, plan in self._lift_offs(obstacle, height, duration, obstacles, y, gaps)
        ]
        best: list[tuple[float, JumpPlan]] = []
        run: list[tuple[float, JumpPlan]] = []
        for item in [*found, None]:
            if item is None:
                if len(run) > len(best):
                    best = run
                run = []
            else:
                run.append(item)
        return best[len(best) // 2] if best else None

    def refuse(self, obstacle: Obstacle, plan: JumpPlan) -> JumpInfeasible:
        """The error that names the obstacle and what clearing it would need."""
        return JumpInfeasible(
            f"cannot jump over obstacle '{obstacle.name}' ({obstacle.height:.2f} m tall, "
            f"{obstacle.upper[0] - obstacle.lower[0]:.2f} m long): {plan.reason}"
        )
