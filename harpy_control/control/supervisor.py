"""The mode supervisor: a schedule of walking, standing and jumping, by gait cycle.

A schedule is a list of segments, each a table with a ``mode``:

* ``{"mode": "walk", "steps": n}``: ``n`` steps of the walking stack
  (:class:`~harpy_control.walking.controller.WalkingController`: gait, IK, joint tracking,
  VLIP, and the ERG when ``walking = {erg = true}``), started from whatever posture the
  robot is in (each foot blends from where it is during its first swing);
* ``{"mode": "stand", "cycles": n}``: quiet standing for ``n`` gait cycles, in the posture
  the previous segment ended in;
* ``{"mode": "jump", "over": "box_1", "cycles": 2}``: one jump
  (:class:`~harpy_control.flight.jump.JumpController`: crouch, the flight MPC, landing,
  recovery) over the named obstacle (the next one ahead without ``over``), planned from the
  terrain at lift-off; ``a`` and ``b`` fix the paper's reference instead. The flight, lift-off
  to touchdown, takes at most its ``cycles`` gait cycles (the paper's two: 1.5 s); the jump
  lasts until the robot stands again. A jump right after a stand crouches during the stand's last
  ``t_crouch`` seconds, so it lifts off as the standing cycle ends.

Before the run (at :meth:`ModeSupervisor.reset`, with the terrain known), each planned jump
checks that some lift-off in front of its obstacle clears it within the thrust limits, and
refuses it otherwise (:class:`~harpy_control.exceptions.JumpInfeasible`, naming the obstacle
and what it would need).

Each segment's controller is reset at the segment's start with the robot's current state,
so the hand-over never jumps the references: a walk starts from the feet where they are,
a jump's crouch blends from the current joints, and a stand holds the previous segment's
last posture. The mode recorded each step is the active controller's (``walk``, ``stand``,
``crouch``, ``flight``, ``recover``); the signals add the segment index, the gait cycles
completed so far (a walk's steps as it was shaped, a stand's cycles, and the cycles a jump
lasted from lift-off to standing, to the nearest whole one) and whether the schedule is
done (``schedule_done``).

A walk followed by a planned jump (after stands only) is shaped when it starts
(``stride_range``, ``step_slack``): its step count and stride are chosen so that it ends
where the jump planner would lift off, among the lift-offs it can reach.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from harpy_control.backend import check_backend
from harpy_control.control.contract import Command, Controller, Observation
from harpy_control.control.registry import register_controller
from harpy_control.flight.jump import JumpController
from harpy_control.robot.model import RobotModel
from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH, PAPER_STANCE, PAPER_SWING, leg_scale
from harpy_control.walking.controller import WalkingController

__all__ = ["ModeSupervisor", "Segment"]

_MODES = ("walk", "stand", "jump")


@dataclasses.dataclass(frozen=True)
class Segment:
    """One entry of the schedule."""

    mode: str
    count: int  # steps (walk) or cycles (stand, jump)
    params: Mapping[str, Any]

    @classmethod
    def parse(cls, raw: Mapping[str, Any], index: int) -> Segment:
        if not isinstance(raw, Mapping) or raw.get("mode") not in _MODES:
            raise ValueError(
                f"schedule[{index}]: needs 'mode' = one of {', '.join(_MODES)}, got {raw!r}"
            )
        mode = raw["mode"]
        key = "steps" if mode == "walk" else "cycles"
        allowed = {"mode", key} | ({"a", "b", "over"} if mode == "jump" else set())
        unknown = set(raw) - allowed
        if unknown:
            raise ValueError(
                f"schedule[{index}] ({mode}): unknown keys {sorted(unknown)}; "
                f"allowed: {sorted(allowed)}"
            )
        count = raw.get(key, 2 if mode == "jump" else 1)
        if not isinstance(count, int) or isinstance(count, bool) or count < (mode != "stand"):
            raise ValueError(f"schedule[{index}] ({mode}): '{key}' must be a whole number >= 1")
        params: dict[str, Any] = {k: float(raw[k]) for k in ("a", "b") if k in raw}
        if ("a" in params) != ("b" in params):
            raise ValueError(f"schedule[{index}] (jump): give both 'a' and 'b', or neither")
        if "over" in raw:
            if not isinstance(raw["over"], str) or not raw["over"]:
                raise ValueError(f"schedule[{index}] (jump): 'over' must be an obstacle's name")
            params["over"] = raw["over"]
        return cls(mode, count, params)


@register_controller
class ModeSupervisor(Controller):
    """Run a schedule of modes, handing over between the walking and flight stacks.

    Args:
        schedule: The segments (see the module docstring).
        cycle_period: Gait cycle [s] (paper: 0.75).
        walking: Keyword arguments of every walking segment's controller.
        jump: Keyword arguments of every jump's controller (``a``, ``b`` per segment).
        stride_range: Bounds of the stride scale of a walk before a planned jump. The walk
            is shaped, when it starts, to end where the jump planner would lift off
            (:meth:`JumpController.preferred_lift_off`, among the lift-offs this walk can
            reach): its Bezier points' fore-aft coordinates are scaled (within these bounds
            of the gait's own) so that its travel, ``(steps - 1)`` strides past the first
            stance foot (each step lands the swing foot one stride past the last landing,
            the first past the first stance foot; the last lands beside), brings the feet
            under the crouch's CoM at that lift-off. Where no stride of the scheduled step
            count reaches a lift-off that clears, the nearest step count that does
            (``step_slack`` either side) is taken; where none does, the walk runs as
            scheduled (it stops short of a box in its way) and the jump refuses.
        step_slack: How many steps a walk before a planned jump may gain or lose.
        rate_hz: Rate of the supervisor and the controllers it runs [Hz].
        backend: The compiled twins' choice for the controllers it builds (each jump's
            flight MPC, :class:`~harpy_control.flight.jump.JumpController`; each walk,
            :class:`~harpy_control.walking.controller.WalkingController`): ``"compiled"``,
            ``"python"`` or ``"auto"``; ``None``: each twin's environment default. Not a
            tuning parameter (not in :meth:`parameters`); ``walking`` and ``jump`` may not
            set their own.
    """

    name = "supervisor"

    def __init__(
        self,
        schedule: Sequence[Mapping[str, Any]] = ({"mode": "stand", "cycles": 1},),
        cycle_period: float = 0.75,
        walking: Mapping[str, Any] | None = None,
        jump: Mapping[str, Any] | None = None,
        stride_range: Sequence[float] = (0.8, 1.2),
        step_slack: int = 3,
        rate_hz: float | None = 100.0,
        backend: str | None = None,
    ) -> None:
        if not schedule:
            raise ValueError("the schedule is empty")
        self.segments = [Segment.parse(raw, i) for i, raw in enumerate(schedule)]
        self.cycle_period = float(cycle_period)
        if not (math.isfinite(self.cycle_period) and self.cycle_period > 0.0):
            raise ValueError(f"cycle_period = {cycle_period!r} must be positive")
        self.walking_options = dict(walking or {})
        self.jump_options = dict(jump or {})
        for bad in ("steps", "stand_time", "period", "rate_hz"):
            if bad in self.walking_options:
                raise ValueError(f"walking.{bad} is set by the supervisor")
        for bad in ("a", "b", "over", "period", "start_time", "rate_hz"):
            if bad in self.jump_options:
                raise ValueError(f"jump.{bad} is set per segment by the supervisor")
        for sub, options in (("walking", self.walking_options), ("jump", self.jump_options)):
            if "backend" in options:
                raise ValueError(f"{sub}.backend is set by the supervisor (its backend)")
        for sub, cls, options in (
            ("walking", WalkingController, self.walking_options),
            ("jump", JumpController, self.jump_options),
        ):
            accepted = list(inspect.signature(cls).parameters)
            unknown = sorted(set(options) - set(accepted))
            if unknown:
                raise ValueError(f"{sub}: unknown parameter(s) {unknown}; accepted: {accepted}")
        lo, hi = (float(x) for x in stride_range)
        if not (0.0 < lo <= 1.0 <= hi):
            raise ValueError(f"stride_range = {list(stride_range)!r} must hold 1, within (0, inf)")
        self.stride_range = (lo, hi)
        if not isinstance(step_slack, int) or isinstance(step_slack, bool) or step_slack < 0:
            raise ValueError(f"step_slack = {step_slack!r} must be a whole number >= 0")
        self.step_slack = step_slack
        self.rate_hz = rate_hz
        self.backend = check_backend(backend)
        self._t_crouch = self._jump({}, math.inf).t_crouch
        # its walking parameters' values checked now, not at the first walk
        self.first_stance = self._walking(1).gait.first_stance

    def parameters(self) -> dict[str, Any]:
        return {
            "schedule": [
                {"mode": s.mode, ("steps" if s.mode == "walk" else "cycles"): s.count, **s.params}
                for s in self.segments
            ],
            "cycle_period": self.cycle_period,
            "walking": self.walking_options,
            "jump": self.jump_options,
            "stride_range": list(self.stride_range),
            "step_slack": self.step_slack,
            "rate_hz": self.rate_hz,
        }

    # ------------------------------------------------------------------ set-up
    def _walking(self, steps: int, stride_scale: float = 1.0) -> WalkingController:
        options = dict(self.walking_options)
        if stride_scale != 1.0:
            for key, default in (("swing", PAPER_SWING), ("stance", PAPER_STANCE)):
                points = options.get(key, default)
                options[key] = [(stride_scale * x, z) for x, z in points]
        return WalkingController(
            steps=steps,
            stand_time=0.0,
            period=self.cycle_period,
            rate_hz=self.rate_hz,
            backend=self.backend,
            **options,
        )

    def _stride(self) -> float:
        """The gait's stride on this robot: how far the stance foot sweeps back in one step
        [m] (the stance points are given for a leg of ``design_leg_length``)."""
        stance = self.walking_options.get("stance", PAPER_STANCE)
        design = self.walking_options.get("design_leg_length", PAPER_LEG_LENGTH)
        return float(stance[0][0] - stance[-1][0]) * leg_scale(self.robot, float(design))

    def _next_jump(self) -> int | None:
        """The planned jump segment that follows the current one after stands only."""
        for k in range(self.index + 1, len(self.segments)):
            if self.segments[k].mode == "jump":
                return k if k in self.targets else None
            if self.segments[k].mode != "stand":
                return None
        return None

    def _shape_walk(self, obs: Observation, steps: int) -> tuple[int, float]:
        """The step count and stride scale of the walk that starts now (see
        ``stride_range``): as scheduled, at the gait's stride, unless a planned jump
        follows it after stands only."""
        self.lift_off_goal = math.nan
        k = self._next_jump()
        if k is None:
            return steps, 1.0
        probe, target = self.prepared[k], self.targets[k]
        # each step lands the swing foot a stride past the last landing, the first past the
        # first stance foot, and the last beside: the feet end (steps - 1) strides past it
        feet_x = float(np.asarray(obs.foot_position)[self.first_stance, 0])
        offset = probe.flight_posture_offsets()[1]  # the CoM ahead of the feet, crouched
        stride, (lo, hi) = self._stride(), self.stride_range
        counts = sorted(
            range(max(1, steps - self.step_slack), steps + self.step_slack + 1),
            key=lambda n: (abs(n - steps), n),
        )
        # a lift-off a plateau clears from first, the most robust (its neighbours clear
        # too), then the nearest step count to the schedule's
        margins = range(probe.planner.params.lift_off_margin_steps, -1, -1)
        for plateau, width in ((p, w) for p in (True, False) for w in margins):
            for n in counts:
                travel = (n - 1) * stride
                if travel > 0.0:
                    reach = (feet_x + lo * travel + offset, feet_x + hi * travel + offset)
                else:  # one step: the swing foot comes beside the stance foot, where it is
                    half = 0.5 * probe.planner.params.lift_off_step
                    reach = (feet_x + offset - half, feet_x + offset + half)
                lift_off = probe.preferred_lift_off(
                    obs.terrain, target, within=reach, width=width, plateau=plateau
                )
                if lift_off is None:
                    continue
                self.lift_off_goal = lift_off
                if travel <= 0.0:
                    return n, 1.0
                scale = (lift_off - offset - feet_x) / travel
                return n, float(np.clip(scale, lo, hi))
        return steps, 1.0

    def _jump(self, params: Mapping[str, Any], start: float, cycles: int = 2) -> JumpController:
        return JumpController(
            start_time=start,
            period=cycles * self.cycle_period,
            rate_hz=self.rate_hz,
            backend=self.backend,
            **self.jump_options,
            **params,
        )

    def _take_jump(self, k: int, start: float) -> JumpController:
        """Jump segment ``k``'s controller, starting at ``start``: the one built before the
        run (:meth:`_check_jumps`; reset on the same robot, it keeps what it derived from
        it), else a new one."""
        jump = self.prepared.pop(k, None)
        if jump is None:
            seg = self.segments[k]
            return self._jump(seg.params, start, seg.count)
        jump.start_time = start
        return jump

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        first = self.segments[0]
        if first.mode == "walk":
            return self._walking(first.count).initial_posture(robot)
        return self._jump({}, math.inf).initial_posture(robot)

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.robot = robot
        self.index = -1
        self.active: Controller | None = None
        self.t0 = observation.t
        self.active_t0 = observation.t
        self.cycles_done = 0
        self.finished = False
        self.pending: JumpController | None = None  # a jump crouching during a stand
        self.stride_scale = 1.0  # of the current (or last) walk
        self.walk_steps = 0  # the steps of the current (or last) walk, as shaped
        self.lift_off_goal = math.nan  # the CoM's x at lift-off that walk aims at [m]
        self.prepared: dict[int, JumpController] = {}  # jump segment -> its controller
        self._check_jumps(observation)
        self._next(observation)

    def _check_jumps(self, obs: Observation) -> None:
        """Refuse, before the run, a jump whose obstacle no lift-off clears. A jump without
        ``over`` goes over the next obstacle ahead: the k-th such jump over the k-th
        obstacle ahead of the start not named by another jump.

        Each jump's controller is built here, before the run, and kept for its segment
        (:meth:`_take_jump`): what it derives from the robot (its flight MPC, planner and
        envelope; tens of milliseconds) is then not built inside a control tick."""
        named = {s.params["over"] for s in self.segments if "over" in s.params}
        x0 = float(self.robot.com(np.asarray(obs.q))[0][0])
        ahead = sorted(
            (o for o in obs.terrain.obstacles if o.upper[0] > x0 and o.name not in named),
            key=lambda o: o.lower[0],
        )
        unnamed = 0
        self.targets: dict[int, Any] = {}  # planned jump segment -> its obstacle
        for k, seg in enumerate(self.segments):
            if seg.mode != "jump":
                continue
            probe = self._jump(seg.params, math.inf, seg.count)
            probe.reset(self.robot, obs)
            self.prepared[k] = probe
            if "a" in seg.params:
                continue
            if "over" in seg.params:
                target = probe.target(obs.terrain, x0)
            else:
                target = ahead[unnamed] if unnamed < len(ahead) else None
                unnamed += 1
            probe.check(obs.terrain, target)
            if target is not None:
                self.targets[k] = target

    def _next(self, obs: Observation) -> None:
        """Close the current segment and start the next one at ``obs``."""
        if 0 <= self.index < len(self.segments):
            seg = self.segments[self.index]
            if seg.mode == "walk":  # its steps, as shaped
                self.cycles_done += self.walk_steps
            elif seg.mode == "jump":  # the gait cycles it lasted, lift-off to standing
                self.cycles_done += max(1, math.floor((obs.t - self.t0) / self.cycle_period + 0.5))
            else:
                self.cycles_done += seg.count
        self.index += 1
        self.t0 = obs.t
        if self.index >= len(self.segments):
            self.finished = True  # hold what the last segment ended in
            return
        seg = self.segments[self.index]
        if seg.mode == "walk":
            self.walk_steps, self.stride_scale = self._shape_walk(obs, seg.count)
            self.active = self._walking(self.walk_steps, self.stride_scale)
            self.active_t0 = obs.t
            self.active.reset(self.robot, self._local(obs))
        elif seg.mode == "jump":
            if self.pending is not None:  # already crouching since the stand before
                self.active, self.pending = self.pending, None
            else:
                self.active = self._take_jump(self.index, obs.t)
                self.active.reset(self.robot, obs)
        elif self.active is None:  # a stand at the start: hold the initial posture
            self.active = self._jump({}, math.inf)
            self.active.reset(self.robot, obs)
        # a stand after a walk or a jump keeps that controller: it stands when done

    def _local(self, obs: Observation) -> Observation:
        """``obs`` on the walking controller's clock (its schedule starts at zero)."""
        return dataclasses.replace(obs, t=obs.t - self.active_t0)

    def _segment_over(self, obs: Observation) -> bool:
        seg = self.segments[self.index]
        elapsed = obs.t - self.t0
        if seg.mode == "jump":
            assert isinstance(self.active, JumpController)
            return self.active.done
        count = self.walk_steps if seg.mode == "walk" else seg.count
        return elapsed >= count * self.cycle_period - 1e-9

    # ------------------------------------------------------------------ tick
    def _crouch_early(self, obs: Observation) -> None:
        """During a stand before a jump: start the jump's crouch ``t_crouch`` before the
        stand ends, so the jump lifts off when its cycles begin."""
        if self.finished or self.pending is not None:
            return
        seg = self.segments[self.index]
        following = self.segments[self.index + 1] if self.index + 1 < len(self.segments) else None
        if seg.mode != "stand" or following is None or following.mode != "jump":
            return
        end = self.t0 + seg.count * self.cycle_period
        if obs.t < end - self._t_crouch - 1e-9:
            return
        jump = self._take_jump(self.index + 1, math.inf)
        jump.reset(self.robot, obs)
        jump.start(obs)
        self.pending = self.active = jump

    def step(self, observation: Observation) -> Command:
        while not self.finished and self._segment_over(observation):
            self._next(observation)
        self._crouch_early(observation)
        cmd = self._step_active(observation)
        jumping = not self.finished and self.segments[self.index].mode == "jump"
        if jumping and self._segment_over(observation):
            # the jump stood up during this tick: hand over now, not a tick later
            self._next(observation)
            cmd = self._step_active(observation)
        seg = min(self.index, len(self.segments) - 1)
        cmd.signals["segment"] = float(seg)
        cmd.signals["stride_scale"] = self.stride_scale
        cmd.signals["cycles_completed"] = float(self.cycles_done)
        cmd.signals["schedule_done"] = float(self.finished)
        if math.isfinite(self.lift_off_goal):  # signals are finite: absent where none
            cmd.signals["lift_off_goal"] = self.lift_off_goal
        return cmd

    def _step_active(self, observation: Observation) -> Command:
        assert self.active is not None
        walking = isinstance(self.active, WalkingController)
        return self.active.step(self._local(observation) if walking else observation)
