"""The simulation loop: multi-rate controllers with zero-order hold, RK4, a record.

Each step: controllers that are due see an :class:`Observation` and return a
:class:`Command`, held until their next tick; the held commands are summed and the robot's
limits are applied once, here (joint efforts, thrust magnitude per thruster); then one RK4
step of the dynamics, taken by the step kernel (:mod:`sim.physics.step_kernel`) over each stretch
of held inputs. A non-finite or runaway state, or a fall, ends the run early; the record up
to that point is kept and says why.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Command, Controller, JointTargets, Observation
from harpy_control.exceptions import PlanRefused, ScenarioError
from harpy_control.io.record import SIGNAL_PREFIX, Record
from harpy_control.robot.model import RobotModel
from sim.loop.contact_truth import contact_truth
from sim.loop.failures import contract_breach, failure_message
from sim.loop.faults import FaultedThrust, ThrusterFault
from sim.loop.noise import NoisySensors, SensorNoise
from sim.loop.observer import StepObserver, StepSample
from sim.loop.perception import TerrainPerception
from sim.loop.thrusters import ThrusterDynamics
from sim.physics.disturbances import Disturbance, Push, resolve_pushes
from sim.physics.dynamics import ContactState
from sim.physics.ground import GroundModel, GroundParams
from sim.physics.kernels import kernel_class, make_kernel
from sim.physics.step_kernel import StepChecks, StepLog
from sim.physics.terrain import Terrain

__all__ = ["BEFORE_FIRST_STEP", "SimulationLimits", "Simulator"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimulationLimits:
    """When a run is stopped.

    Attributes:
        max_speed: Largest |v| entry before the state counts as diverged [m/s, rad/s].
        fall_height: The torso CoM below this height means a fall [m].
        max_tilt_deg: Roll or pitch beyond this means a fall [deg].
    """

    max_speed: float = 200.0
    fall_height: float = 0.25
    max_tilt_deg: float = 75.0


class _Signals:
    """Controller signals, stored when a controller ticks and held (forward-filled) over
    the steps in between when the record is built: NaN before a signal's first value."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.updates: dict[str, tuple[list[int], list[np.ndarray | float]]] = {}

    def update(self, row: int, signals: dict[str, Any]) -> None:
        updates = self.updates
        for key, value in signals.items():
            entry = updates.get(key)
            if entry is None:
                entry = updates[key] = ([], [])
            rows, values = entry
            # a copy (the controller may reuse its array); a float is kept as it is
            held = value if type(value) is float else np.array(value, dtype=float)
            if rows and rows[-1] == row:  # two controllers set it in one step: the last wins
                values[-1] = held
            else:
                rows.append(row)
                values.append(held)

    def arrays(self, n_rows: int) -> dict[str, np.ndarray]:
        out = {}
        for key, (rows, values) in self.updates.items():
            arr = np.full((n_rows, *np.shape(values[0])), np.nan)
            stacked = np.array(values, dtype=float)
            starts = np.asarray(rows)
            keep = starts < n_rows
            starts, stacked = starts[keep], stacked[keep]
            if starts.size:
                # the index of the latest update at or before each row
                idx = np.searchsorted(starts, np.arange(n_rows), side="right") - 1
                have = idx >= 0
                arr[have] = stacked[idx[have]]
            out[key] = arr
        return out


def _servo_terms(
    tau_cmd: np.ndarray, servo: list[tuple[JointTargets, float]], t_tick: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The held torques plus the joint servo's PD toward each held set-point (moved on by
    its rate since the tick that set it), as the affine law the loop evaluates every step:
    ``tau(t) = c0 + (t - t_tick) c1 - K q_j - D v_j`` with

        c0 = tau_cmd + sum_i kp_i (p_i + r_i (t_tick - t_i)) + kd_i r_i,
        c1 = sum_i kp_i r_i,   K = sum_i kp_i,   D = sum_i kd_i

    for set-points ``p_i``, rates ``r_i`` and gains held since ``t_i``: the sum of
    ``kp_i (p_i + r_i (t - t_i) - q_j) + kd_i (r_i - v_j)``, regrouped."""
    c0 = np.array(tau_cmd, dtype=float)
    c1, K, D = np.zeros((3, len(c0)))
    for targets, t_cmd in servo:
        c0 += targets.kp * (targets.position + targets.velocity * (t_tick - t_cmd))
        c0 += targets.kd * targets.velocity
        c1 += targets.kp * targets.velocity
        K += targets.kp
        D += targets.kd
    return c0, c1, K, D


def _limit_thrust(thrust: np.ndarray, thrust_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each thruster's force scaled back onto its magnitude limit [N] where it exceeds it;
    and where it did."""
    norms = np.sqrt((thrust * thrust).sum(axis=1))  # np.linalg.norm(thrust, axis=1)'s sums
    thrust_sat = norms > thrust_max
    if thrust_sat.any():
        scale = np.where(thrust_sat, thrust_max / np.maximum(norms, 1e-300), 1.0)
        thrust = thrust * scale[:, None]
    return thrust, thrust_sat


class Simulator:
    """Runs controllers against the dynamics of a robot on a terrain.

    Args:
        robot: The model (also handed to each controller's ``reset``).
        controllers: Controllers whose commands are summed.
        terrain: Ground plus obstacles; flat ground when ``None``.
        ground: Ground model parameters; the paper's when ``None``.
        dt: Integration step [s].
        limits: When to stop a run.
        faults: Thruster faults (:mod:`sim.loop.faults`), applied to the held thrust before the
            limits.
        noise: Sensor noise on what controllers observe (:mod:`sim.loop.noise`), or ``None``.
        seed: The run's seed (the noise's draws).
        disturbances: Pushes on links (:mod:`sim.physics.disturbances`), recorded as
            ``disturbance_force`` and ``disturbance_point`` (N x n_pushes x 3, world).
        backend: The step kernel: ``"compiled"``, ``"python"`` or ``"auto"``; ``None``:
            ``$HARPY_KERNEL``, else ``auto`` (:mod:`sim.physics.kernels`).

    Raises:
        ScenarioError: ``dt`` is not positive, a controller's rate does not divide the
            simulation's, a fault names no thruster, or ``backend`` is unknown or
            ``"compiled"`` where the kernel does not load.
    """

    def __init__(
        self,
        robot: RobotModel,
        controllers: Sequence[Controller],
        terrain: Terrain | None = None,
        ground: GroundParams | None = None,
        dt: float = 5e-4,
        limits: SimulationLimits | None = None,
        faults: Sequence[ThrusterFault] = (),
        noise: SensorNoise | None = None,
        seed: int = 0,
        disturbances: Sequence[Disturbance] = (),
        backend: str | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ScenarioError(f"dt = {dt!r} s must be a positive number")
        self.robot = robot
        self.controllers = list(controllers)
        self.terrain = terrain if terrain is not None else Terrain()
        self.ground = GroundModel(ground)
        self.perception = TerrainPerception(self.terrain, self.ground.params)
        self.dt = float(dt)
        self.limits = limits if limits is not None else SimulationLimits()
        self.decimation = [self._decimation(c) for c in self.controllers]
        # |q_x| + |q_y| of the base quaternion below this cannot be a fall: tilt is at most
        # 2 asin(sqrt(x^2 + y^2)) <= 2 asin(|x| + |y|); the full check runs only above it
        self._tilt_quick = math.sin(math.radians(self.limits.max_tilt_deg) / 2.0)
        self.n_joints = robot.nv - 6
        self.n_thrusters = len(robot.thruster_ids)
        self.faults, self.noise, self.seed = tuple(faults), noise, int(seed)
        FaultedThrust(self.faults, robot, self.dt)  # a fault naming no thruster fails here
        self.pushes = resolve_pushes(robot, disturbances)
        self._checks = StepChecks(self.limits.max_speed, self.limits.fall_height, self._tilt_quick)
        self._kernel_type = kernel_class(backend)  # the compiled twin, or Python

    @property
    def kernel_name(self) -> str:
        """The step kernel chosen: ``"compiled"`` or ``"python"`` (a run whose robot model
        the compiled kernel cannot stand for still takes the Python one, with a warning)."""
        return self._kernel_type.name

    def _decimation(self, controller: Controller) -> int:
        if controller.rate_hz is None:
            return 1
        rate = float(controller.rate_hz)
        steps = round(1.0 / (rate * self.dt)) if rate > 0.0 else 0
        if steps < 1 or abs(steps * rate * self.dt - 1.0) > 1e-6:
            raise ScenarioError(
                f"controller '{controller.name}': rate {rate:g} Hz is not an integer "
                f"divisor of the simulation rate {1.0 / self.dt:g} Hz"
            )
        return steps

    def _check_command(self, controller: Controller, cmd: Command) -> Command:
        tau, thrust = cmd.joint_torques, cmd.thrust
        if tau is not None:
            tau = np.asarray(tau, dtype=float)
            if tau.shape != (self.n_joints,):
                raise ScenarioError(
                    f"controller '{controller.name}' returned joint_torques of shape "
                    f"{tau.shape}, expected ({self.n_joints},)"
                )
        if thrust is not None:
            thrust = np.asarray(thrust, dtype=float)
            if thrust.shape != (self.n_thrusters, 3):
                raise ScenarioError(
                    f"controller '{controller.name}' returned thrust of shape {thrust.shape}, "
                    f"expected ({self.n_thrusters}, 3)"
                )
        targets = cmd.joint_targets
        if targets is not None:
            fields = (targets.position, targets.velocity, targets.kp, targets.kd)
            try:  # one copy: the controller may reuse them
                arrays = np.array(fields, dtype=float)
            except (TypeError, ValueError):  # not four arrays of one shape
                arrays = None
            if arrays is None or arrays.shape != (4, self.n_joints):
                raise ScenarioError(
                    f"controller '{controller.name}' returned joint_targets whose arrays are "
                    f"not all of shape ({self.n_joints},)"
                )
            if not np.isfinite(arrays).all() or (arrays[2:] < 0.0).any():
                raise ScenarioError(
                    f"controller '{controller.name}' returned joint_targets with non-finite "
                    "values or negative gains"
                )
            targets = JointTargets(*arrays)
        return Command(tau, thrust, cmd.signals, cmd.mode, targets)

    def run(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        duration: float,
        scenario: dict[str, Any] | None = None,
        progress: Callable[[float], None] | None = None,
        observer: StepObserver | None = None,
        observe_every: int = 1,
        should_stop: Callable[[], bool] | None = None,
    ) -> Record:
        """Simulate from ``(q0, v0)`` for ``duration`` seconds.

        The loop: at each step where a controller is due, :meth:`_tick` (the observation,
        the controllers, their summed command held with the thrusters' faults and limits
        and the joint servo's law); between ticks the step kernel
        (:mod:`sim.physics.step_kernel`) takes the steps of a stretch of held inputs, logging
        each; a step it hands back is judged by :meth:`_verdict`.

        Args:
            observer: Gets a read-only :class:`~sim.loop.observer.StepSample` of every
                ``observe_every``-th step (e.g. a live viewer); it changes neither the
                physics nor the record.
            observe_every: Steps between observations.
            should_stop: Polled before the first step and after each stretch of held
                inputs (at every controller tick, at least every :data:`STRETCH` steps);
                once it returns true the run ends there, with status ``"interrupted"``
                (before the first step: the message :data:`BEFORE_FIRST_STEP`, the record
                the initial state's row alone; e.g.
                :meth:`harpy_control.io.signals.StopRequest.requested` inside
                :func:`~harpy_control.io.signals.stop_on_signals`).

        Returns:
            The record; ``status`` is ``"ok"``, ``"fell"``, ``"diverged"``, ``"refused"`` (a
            controller refused a plan the robot cannot carry out, :class:`PlanRefused`: it
            stopped there), ``"error"`` (a
            controller raised, in ``reset`` or ``step``; ``message`` says which and why),
            ``"interrupted"`` (``should_stop``) or ``"commands_replaced"`` (the run went to
            its end, but some controller's non-finite commands were replaced by its previous
            ones; ``message`` counts them). It holds at least the initial state's row.
        """
        if observer is not None and not (isinstance(observe_every, int) and observe_every >= 1):
            raise ScenarioError(f"observe_every = {observe_every!r} must be a positive integer")
        dt = self.dt
        n = max(1, int(round(duration / dt)))
        run, cs0 = self._start_run(q0, v0, n)
        self._failure: BaseException | None = None  # what a failing controller raised
        status, message = self._reset_controllers(self._observation(run, 0.0, cs0))
        wall0 = time.perf_counter()
        status, message = self._loop(
            run, n, status, message, progress, observer, observe_every, should_stop
        )
        wall = time.perf_counter() - wall0
        status, message = self._close_run(run, q0, v0, cs0, progress, status, message)
        record = run.log.record(
            self, duration, wall, scenario or {}, run.commands.mode_names, status, message
        )
        record.error = self._failure
        return record

    def _start_run(self, q0: np.ndarray, v0: np.ndarray, n: int) -> tuple[_Run, ContactState]:
        """A run's moving parts, its kernel reset to ``(q0, v0)``, for ``n`` steps.

        Args:
            q0: The initial configuration, (nq,).
            v0: The initial velocity, (nv,).
            n: The number of steps the log holds.

        Returns:
            The run's parts and the feet's contact state at the initial state.
        """
        dt = self.dt
        kernel = make_kernel(
            self._kernel_type, self.robot, self.terrain, self.ground, dt,
            self.robot.params.effort_limits, self._checks, self.pushes,
        )  # fmt: skip
        kernel.reset(q0, v0)
        log = _RunLog(n, self.robot, len(self.pushes))
        run = _Run(
            kernel, log, _Commands(len(self.controllers)),
            FaultedThrust(self.faults, self.robot, dt) if self.faults else None,
            NoisySensors(self.noise, self.seed) if self.noise is not None else None,
        )  # fmt: skip
        model = self.robot.thruster_model
        if not model.is_ideal:  # sim/loop/thrusters.py
            run.thrusters = ThrusterDynamics(model, self.robot, dt)
        cs0 = kernel.observe()
        return run, cs0

    def _loop(
        self,
        run: _Run,
        n: int,
        status: str,
        message: str,
        progress: Callable[[float], None] | None,
        observer: StepObserver | None,
        observe_every: int,
        should_stop: Callable[[], bool] | None,
    ) -> tuple[str, str]:
        """The steps of a run, from step 0 while the status is ``"ok"``, up to ``n``.

        At each step where a controller is due, :meth:`_tick`; between ticks the kernel
        takes the steps of a stretch of held inputs; a step it hands back is judged by
        :meth:`_verdict`. The arguments after ``message`` are :meth:`run`'s.

        Args:
            run: The run's moving parts, from :meth:`_start_run`.
            n: The number of steps [-].
            status: The status before the first step (the controllers' reset's).
            message: Its message.
            progress: Told the fraction done every :data:`STRETCH` steps, or ``None``.
            observer: Gets a sample of every ``observe_every``-th step, or ``None``.
            observe_every: Steps between observations.
            should_stop: Polled before the first step and after each stretch, or
                ``None``.

        Returns:
            The status and message at the end of the loop.
        """
        dt, kernel, log = self.dt, run.kernel, run.log
        i, next_tick = 0, 0
        if status == "ok" and should_stop is not None and should_stop():
            return "interrupted", BEFORE_FIRST_STEP
        while status == "ok" and i < n:
            if self.pushes:
                self._update_pushes(run, i)
            if i == next_tick:
                status, message = self._tick(run, i)
                if status != "ok":
                    break
                next_tick = min(((i // d + 1) * d for d in self.decimation), default=n)
            else:
                self._between_ticks(run, i)
            start = i
            end = self._stretch_end(run, i, min(next_tick, n), observe_every if observer else 0)
            i, handed_back = kernel.advance(start, end, log.steps)
            log.rows = i
            if self.pushes:
                log.hold_push_forces(run.pushing, self.pushes, start, i)
            if observer is not None and start % observe_every == 0:
                observer(log.sample(start, dt, run.thrust))
            if handed_back:
                status, message = self._verdict(kernel.q, kernel.v, kernel.z, i * dt)
            if progress is not None and i % STRETCH == 0:
                progress(i / n)
            # a request heard after the last step stops nothing: the run is whole
            if status == "ok" and i < n and should_stop is not None and should_stop():
                status, message = "interrupted", f"stopped on request at t = {i * dt:.4f} s"
        return status, message

    def _close_run(
        self,
        run: _Run,
        q0: np.ndarray,
        v0: np.ndarray,
        cs0: ContactState,
        progress: Callable[[float], None] | None,
        status: str,
        message: str,
    ) -> tuple[str, str]:
        """Finish a run after its loop: the initial row if none was stored, the progress's
        end, the warning of an early stop, and the status of replaced commands.

        Args:
            run: The run's moving parts.
            q0: The initial configuration, (nq,).
            v0: The initial velocity, (nv,).
            cs0: The feet's contact state at the initial state.
            progress: Told 1.0 at the end, or ``None``.
            status: The status at the end of the loop.
            message: Its message.

        Returns:
            The run's status and message.
        """
        log = run.log
        if log.rows == 0:  # failed before its first step was stored: keep the initial state
            log.initial_row(np.asarray(q0, dtype=float), np.asarray(v0, dtype=float), cs0)
        if progress is not None:
            progress(1.0)
        if status == "refused":  # an outcome, not a failure: the command line says it
            logger.info("run stopped: %s", message)
        elif status != "ok":
            logger.warning("run stopped: %s", message)
        if run.commands.replaced and status == "ok":
            status, message = "commands_replaced", run.commands.replaced_message()
        return status, message

    # ------------------------------------------------------------------ the loop's parts
    def _reset_controllers(self, obs0: Observation) -> tuple[str, str]:
        for c in self.controllers:
            try:
                c.reset(self.robot, obs0)
            except ScenarioError:  # bad input (a jump no plan clears, say): refused, exit 2
                raise
            except Exception as exc:  # as a failing step: the run ends, the record is kept
                self._failure = exc
                return "error", failure_message(c.name, "in reset", exc)
        return "ok", ""

    def _observation(self, run: _Run, t: float, cs: ContactState) -> Observation:
        """What the controllers see: the state (through the sensors' noise, sim/loop/noise.py)
        and the feet."""
        q, v = run.kernel.q, run.kernel.v
        qo, vo = (q, v) if run.sensors is None else run.sensors.observe(q, v)
        return Observation(
            t, qo, vo, cs.position, cs.velocity, cs.force, cs.surface >= 0, self.perception
        )

    def _tick(self, run: _Run, i: int) -> tuple[str, str]:
        """The controllers due at step ``i`` see the observation; their commands, summed
        over every controller's held one, become the held thrust and servo law."""
        t = i * self.dt
        obs = self._observation(run, t, run.kernel.observe())
        if run.sensors is not None:
            run.log.signals.update(i, run.sensors.signals)
        for k, dec in enumerate(self.decimation):
            if i % dec:
                continue
            ctrl = self.controllers[k]
            try:
                out = ctrl.step(obs)
            except PlanRefused as exc:  # the robot stops here: a plan it cannot carry out
                return "refused", f"controller '{ctrl.name}' at t = {t:.4f} s: {exc}"
            except Exception as exc:  # a failing plug-in ends the run, not the record
                self._failure = exc
                return "error", failure_message(ctrl.name, f"at t = {t:.4f} s", exc)
            breach = contract_breach(ctrl, f"at t = {t:.4f} s", out)
            if breach is not None:
                return "error", breach
            try:
                cmd = self._check_command(ctrl, out)
            except ScenarioError as exc:  # arrays of the wrong shape, say
                return "error", f"controller '{ctrl.name}' failed at t = {t:.4f} s: {exc}"
            cmd = run.commands.take(k, ctrl.name, cmd, t)
            run.log.signals.update(i, cmd.signals)
        tau_cmd, thrust, targets = run.commands.summed(self.n_joints, self.n_thrusters)
        if run.thrusters is not None:  # what the controllers asked of the thrusters
            run.log.held.update(i, {"thrust_command": thrust})
        if run.faults is not None:  # what the faulted thrusters deliver (sim/loop/faults.py)
            thrust = run.faults.deliver(i, thrust)
        if run.thrusters is not None:  # and what they respond (sim/loop/thrusters.py)
            thrust = run.thrusters.deliver(run.kernel.q, thrust)
        self._hold_thrust(run, i, thrust)
        run.log.held.update(i, {"mode": run.commands.mode})
        run.kernel.servo(*_servo_terms(tau_cmd, targets, t), t)
        return "ok", ""

    def _hold_thrust(self, run: _Run, i: int, thrust: np.ndarray) -> None:
        """Hold the thrust, limited per thruster, from step ``i`` on."""
        thrust, saturated = _limit_thrust(thrust, self.robot.params.thrust_limits)
        run.kernel.hold(thrust)
        run.thrust = thrust
        run.log.held.update(i, {"thrust": thrust, "thrust_saturated": saturated})

    def _update_pushes(self, run: _Run, i: int) -> None:
        now = self._pushes_at(i)
        if now != run.pushing:
            run.pushing = now
            run.kernel.push(now)

    def _pushes_at(self, i: int) -> list[Push]:
        t = i * self.dt
        return [p for p in self.pushes if p.disturbance.active(t)]

    def _between_ticks(self, run: _Run, i: int) -> None:
        """At a step ``i`` without a tick: what a fault changes (:mod:`sim.loop.faults`) and
        what the thrusters' response delivers (:mod:`sim.loop.thrusters`), held."""
        command = None
        if run.faults is not None and run.faults.changes(i):
            command = run.faults.deliver(i)
        if run.thrusters is not None:
            self._hold_thrust(run, i, run.thrusters.deliver(run.kernel.q, command))
        elif command is not None:
            self._hold_thrust(run, i, command)

    def _stretch_end(self, run: _Run, i: int, end: int, observe_every: int) -> int:
        """The end of the stretch of held inputs that starts at step ``i`` (before ``end``,
        the next tick): a fault's change, a push's start or end, the next observed step,
        or :data:`STRETCH` steps; the next step while a thruster model responds."""
        if run.thrusters is not None:
            return min(end, i + 1)
        end = min(end, (i // STRETCH + 1) * STRETCH)
        if observe_every:
            end = min(end, (i // observe_every + 1) * observe_every)
        for j in range(i + 1, end):
            if (run.faults is not None and run.faults.changes(j)) or (
                self.pushes and self._pushes_at(j) != run.pushing
            ):
                return j
        return end

    def _verdict(self, q: np.ndarray, v: np.ndarray, z: np.ndarray, t: float) -> tuple[str, str]:
        """Whether the state the kernel handed back ends the run (at time ``t``)."""
        limits = self.limits
        # |v| <= max_speed implies every rate within it, and finite (NaN fails both)
        if not (v.dot(v) <= limits.max_speed**2 and math.isfinite(z.dot(z))):
            speed = float(np.abs(v).max())  # NaN if any rate is: then q (from v) may be too
            if not (math.isfinite(speed) and np.isfinite(z).all()):
                return "diverged", f"state became non-finite at t = {t:.4f} s"
            if speed > limits.max_speed:
                return "diverged", (
                    f"velocity {speed:.3g} exceeds {limits.max_speed:g} at t = {t:.4f} s"
                )
        if q[2] < limits.fall_height or abs(q[3]) + abs(q[4]) > self._tilt_quick:
            fall = self._fall(q)
            if fall:
                return "fell", f"{fall} at t = {t:.4f} s"
        return "ok", ""

    def _fall(self, q: np.ndarray) -> str:
        if q[2] < self.limits.fall_height:
            return f"torso height {q[2]:.3f} m below {self.limits.fall_height:g} m"
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        roll, pitch, _ = pin.rpy.matrixToRpy(rot)
        tilt = math.degrees(max(abs(roll), abs(pitch)))
        if tilt > self.limits.max_tilt_deg:
            return f"torso tilt {tilt:.1f} deg beyond {self.limits.max_tilt_deg:g} deg"
        return ""


BEFORE_FIRST_STEP = "stopped on request before the first step"
"""The message of a run whose ``should_stop`` was true before its first step (its record
holds the initial state's row alone)."""

STRETCH = 200
"""Most steps the kernel takes between two returns to the loop (0.1 s at 0.5 ms)."""


@dataclass
class _Run:
    """One run's moving parts: the kernel, the log, the held commands, faults and noise,
    and the held thrust and pushes."""

    kernel: Any
    log: _RunLog
    commands: _Commands
    faults: FaultedThrust | None
    sensors: NoisySensors | None
    thrust: np.ndarray | None = None
    pushing: list[Push] = field(default_factory=list)
    thrusters: ThrusterDynamics | None = None  # the robot's thruster model, unless ideal


class _Commands:
    """Each controller's held command (and the time it was given), the modes named so far,
    and the non-finite commands that were replaced by the previous ones."""

    def __init__(self, n: int) -> None:
        self.held = [Command() for _ in range(n)]
        self.held_t = [0.0] * n
        self.mode_names: list[str] = []
        self.mode = 0
        self.replaced: dict[str, list] = {}  # controller -> [count, first time, fields]

    def take(self, k: int, name: str, cmd: Command, t: float) -> Command:
        """Hold controller ``k``'s command from ``t`` on (its non-finite torques or thrust
        replaced by its previous command's, counted); the command as held."""
        bad = [
            field_name
            for field_name, val in (("joint_torques", cmd.joint_torques), ("thrust", cmd.thrust))
            if val is not None and not np.isfinite(val).all()
        ]
        if bad:
            count = self.replaced.setdefault(name, [0, t, bad])
            count[0] += 1
            if count[0] == 1:  # once; the rest are counted, and the status says so
                logger.warning(
                    "t=%.4f s: controller '%s' returned non-finite %s; holding its previous "
                    "command (further ones are counted)", t, name, bad,
                )  # fmt: skip
            prev = self.held[k]
            cmd = Command(
                prev.joint_torques, prev.thrust, cmd.signals, cmd.mode, prev.joint_targets
            )
        self.held[k], self.held_t[k] = cmd, t
        if cmd.mode is not None:
            if cmd.mode not in self.mode_names:
                self.mode_names.append(cmd.mode)
            self.mode = self.mode_names.index(cmd.mode)
        return cmd

    def summed(
        self, n_joints: int, n_thrusters: int
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[JointTargets, float]]]:
        """The held torques and thrust summed over the controllers, and every held joint
        set-point with the time of the tick that set it."""
        tau = np.zeros(n_joints)
        thrust = np.zeros((n_thrusters, 3))
        targets = []
        for cmd, t in zip(self.held, self.held_t, strict=True):
            if cmd.joint_torques is not None:
                tau = tau + cmd.joint_torques
            if cmd.thrust is not None:
                thrust = thrust + cmd.thrust
            if cmd.joint_targets is not None:
                targets.append((cmd.joint_targets, t))
        return tau, thrust, targets

    def replaced_message(self) -> str:
        return "; ".join(
            f"controller '{name}' returned non-finite {fields} at {count} ticks (first at "
            f"t = {first:.4f} s); its previous command was held"
            for name, (count, first, fields) in self.replaced.items()
        )


class _RunLog:
    """What a run records: the kernel's rows (:class:`~sim.physics.step_kernel.StepLog`), what
    changes only at ticks (held and forward-filled), the controllers' signals."""

    def __init__(self, n: int, robot: RobotModel, n_pushes: int) -> None:
        self.n_feet = len(robot.foot_ids)
        self.n_thrusters = len(robot.thruster_ids)
        self.steps = StepLog(n, robot.nq, robot.nv, self.n_feet, n_pushes)
        self.push_force = np.zeros((n, n_pushes, 3))
        self.held = _Signals(n)
        self.signals = _Signals(n)
        self.rows = 0

    def hold_push_forces(
        self, pushing: list[Push], pushes: Sequence[Push], i0: int, i1: int
    ) -> None:
        for k, p in enumerate(pushes):
            if p in pushing:
                self.push_force[i0:i1, k] = p.disturbance.force

    def sample(self, i: int, dt: float, thrust: np.ndarray | None) -> StepSample:
        s = self.steps
        held = np.zeros((self.n_thrusters, 3)) if thrust is None else thrust
        return StepSample.of(i * dt, s.q[i], s.v[i], s.foot_pos[i], s.grf[i], held)

    def initial_row(self, q: np.ndarray, v: np.ndarray, cs: ContactState) -> None:
        s = self.steps
        s.q[0], s.v[0], s.grf[0], s.foot_pos[0], s.foot_surface[0] = (
            q, v, cs.force, cs.position, cs.surface,
        )  # fmt: skip
        self.rows = 1

    def record(
        self,
        sim: Simulator,
        duration: float,
        wall: float,
        scenario: dict[str, Any],
        mode_names: list[str],
        status: str,
        message: str,
    ) -> Record:
        robot, dt, rows, s = sim.robot, sim.dt, self.rows, self.steps
        effort = robot.params.effort_limits
        arrays: dict[str, np.ndarray] = {
            "q": s.q[:rows],
            "v": s.v[:rows],
            "grf": s.grf[:rows],
            "foot_pos": s.foot_pos[:rows],
            "foot_surface": s.foot_surface[:rows],
            "bristle": s.bristle[:rows].reshape(rows, self.n_feet, 2),
            "substeps": s.substeps[:rows],
        }
        weight = robot.params.total_mass * robot.params.gravity
        arrays["grf_normal"], arrays["friction_use"], arrays["foot_mu_s"] = contact_truth(
            sim.terrain, sim.ground.params, arrays["grf"], arrays["foot_pos"],
            arrays["foot_surface"], weight,
        )  # fmt: skip
        if sim.pushes:
            arrays["disturbance_force"] = self.push_force[:rows]
            arrays["disturbance_point"] = s.push_point[:rows]
        # the limits as applied at each step: the same clip, on all rows at once
        asked = s.tau[:rows]
        arrays["tau"] = np.minimum(np.maximum(asked, -effort), effort)
        arrays["tau_saturated"] = arrays["tau"] != asked
        arrays["t"] = np.arange(rows) * dt
        filled = self.held.arrays(rows)
        nt = self.n_thrusters
        arrays["thrust"] = filled.get("thrust", np.zeros((rows, nt, 3)))
        arrays["thrust_saturated"] = filled.get("thrust_saturated", np.zeros((rows, nt))) > 0.5
        if "thrust_command" in filled:  # a thruster model responded: what was asked of it
            arrays["thrust_command"] = filled["thrust_command"]
        arrays["mode"] = filled.get("mode", np.zeros(rows)).astype(np.int64)
        arrays.update({SIGNAL_PREFIX + k: val for k, val in self.signals.arrays(rows).items()})
        meta = {
            "dt": dt,
            "steps": rows,
            "requested_duration": float(duration),
            "wall_s": wall,
            "rtf": rows * dt / wall if wall > 0 else float("inf"),
            "total_mass": robot.params.total_mass,
            "gravity": robot.params.gravity,
            "controllers": [
                {"name": c.name, "class": f"{type(c).__module__}:{type(c).__qualname__}"}
                for c in sim.controllers
            ],
        }
        return Record(
            arrays=arrays,
            urdf=robot.urdf_text,
            scenario=scenario,
            mode_names=tuple(mode_names) or ("none",),
            status=status,
            message=message,
            meta=meta,
        )
