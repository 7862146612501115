"""The simulation loop: multi-rate controllers with zero-order hold, RK4, a record.

Each step: controllers that are due see an :class:`Observation` and return a
:class:`Command`, held until their next tick; the held commands are summed and the robot's
limits are applied once, here (joint efforts, thrust magnitude per thruster); then one RK4
step of the dynamics. A non-finite or runaway state, or a fall, ends the run early; the
record up to that point is kept and says why.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.controller import Command, Controller, JointTargets, Observation
from harpy_control.exceptions import ScenarioError
from harpy_control.record import SIGNAL_PREFIX, Record
from harpy_control.robot_model import HarpyModel
from sim.disturbances import Disturbance, Push, resolve_pushes
from sim.dynamics import Dynamics
from sim.faults import FaultedThrust, ThrusterFault
from sim.ground import GroundModel, GroundParams
from sim.noise import NoisySensors, SensorNoise
from sim.observer import StepObserver, StepSample
from sim.perception import TerrainPerception
from sim.stiff_step import bounded_step
from sim.terrain import Terrain

__all__ = ["SimulationLimits", "Simulator"]

log = logging.getLogger(__name__)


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
        for key, value in signals.items():
            rows, values = self.updates.setdefault(key, ([], []))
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
    c1, K, D = np.zeros_like(c0), np.zeros_like(c0), np.zeros_like(c0)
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
    norms = np.linalg.norm(thrust, axis=1)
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
        faults: Thruster faults (:mod:`sim.faults`), applied to the held thrust before the
            limits.
        noise: Sensor noise on what controllers observe (:mod:`sim.noise`), or ``None``.
        seed: The run's seed (the noise's draws).
        disturbances: Pushes on links (:mod:`sim.disturbances`), recorded as
            ``disturbance_force`` and ``disturbance_point`` (N x n_pushes x 3, world).
    """

    def __init__(
        self,
        robot: HarpyModel,
        controllers: Sequence[Controller],
        terrain: Terrain | None = None,
        ground: GroundParams | None = None,
        dt: float = 5e-4,
        limits: SimulationLimits | None = None,
        faults: Sequence[ThrusterFault] = (),
        noise: SensorNoise | None = None,
        seed: int = 0,
        disturbances: Sequence[Disturbance] = (),
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ScenarioError(f"dt = {dt!r} s must be a positive number")
        self.robot = robot
        self.controllers = list(controllers)
        self.terrain = terrain if terrain is not None else Terrain()
        self.dynamics = Dynamics(robot, self.terrain, GroundModel(ground))
        self.perception = TerrainPerception(self.terrain, self.dynamics.ground.params)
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
            if any(np.shape(a) != (self.n_joints,) for a in fields):
                raise ScenarioError(
                    f"controller '{controller.name}' returned joint_targets whose arrays are "
                    f"not all of shape ({self.n_joints},)"
                )
            arrays = np.array(fields, dtype=float)  # one copy: the controller may reuse them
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

        Args:
            observer: Gets a read-only :class:`~sim.observer.StepSample` of every
                ``observe_every``-th step (e.g. a live viewer); it changes neither the
                physics nor the record.
            observe_every: Steps between observations.
            should_stop: Polled every step; once it returns true the run ends there, with
                status ``"interrupted"`` (e.g. :meth:`harpy_control.interrupt.StopRequest.
                requested` inside :func:`~harpy_control.interrupt.stop_on_signals`).

        Returns:
            The record; ``status`` is ``"ok"``, ``"fell"``, ``"diverged"``, ``"error"`` (a
            controller raised, in ``reset`` or ``step``; ``message`` says which and why),
            ``"interrupted"`` (``should_stop``) or ``"commands_replaced"`` (the run went to
            its end, but some controller's non-finite commands were replaced by its previous
            ones; ``message`` counts them). It holds at least the initial state's row.
        """
        robot, dyn, dt = self.robot, self.dynamics, self.dt
        model = robot.model
        if observer is not None and not (isinstance(observe_every, int) and observe_every >= 1):
            raise ScenarioError(f"observe_every = {observe_every!r} must be a positive integer")
        n = max(1, int(round(duration / dt)))
        nf, nt, nj = dyn.n_feet, self.n_thrusters, self.n_joints
        rec = {
            "q": np.zeros((n, robot.nq)),
            "v": np.zeros((n, robot.nv)),
            "tau": np.zeros((n, nj)),  # before the limits while running: clipped at the end
            "grf": np.zeros((n, nf, 3)),
            "foot_pos": np.zeros((n, nf, 3)),
            "foot_surface": np.zeros((n, nf), dtype=np.int64),
            "bristle": np.zeros((n, nf, 2)),
        }
        pushes = self.pushes
        if pushes:
            rec["disturbance_force"] = np.zeros((n, len(pushes), 3))
            rec["disturbance_point"] = np.zeros((n, len(pushes), 3))
        pushing: list[Push] = []
        # what changes only at controller ticks is stored then and forward-filled
        held_rec = _Signals(n)
        signals = _Signals(n)
        effort = robot.params.effort_limits
        neg_effort = -effort
        thrust_max = robot.params.thrust_limits
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        z = np.zeros(2 * nf)  # bristle deflections, foot by foot
        held = [Command() for _ in self.controllers]
        held_t = [0.0] * len(self.controllers)
        mode_names: list[str] = []
        mode = 0
        status, message = "ok", ""
        thrust = np.zeros((nt, 3))
        dyn.hold(thrust)
        evaluate = dyn.evaluate
        faults = FaultedThrust(self.faults, robot, dt) if self.faults else None
        sensors = NoisySensors(self.noise, self.seed) if self.noise is not None else None

        tau_full = np.zeros(robot.nv)  # work buffer of Dynamics.evaluate; [6:] the torques
        servo_on = False  # the servo's affine law (_servo_terms) since the last tick
        c0 = c1 = gain_p = gain_d = np.zeros(nj)
        t_tick = 0.0

        def rhs(qs: np.ndarray, vs: np.ndarray, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return evaluate(qs, vs, zs, tau_full)

        _, zd0 = evaluate(q, v, z, tau_full)  # the feet, for the first observation
        cs0 = dyn.last_contacts(zd0)
        qo, vo = (q, v) if sensors is None else sensors.observe(q, v)  # sim/noise.py
        obs0 = Observation(
            0.0, qo, vo, cs0.position, cs0.velocity, cs0.force, cs0.surface >= 0, self.perception
        )
        for c in self.controllers:
            try:
                c.reset(robot, obs0)
            except ScenarioError:  # bad input (a jump no plan clears, say): refused, exit 2
                raise
            except Exception as exc:  # as a failing step: the run ends, the record is kept
                status, message = "error", f"controller '{c.name}' failed in reset: {exc}"
                break
        replaced: dict[str, list] = {}  # controller -> [count, first time, fields]
        wall0 = time.perf_counter()
        rows = 0
        surface = list(cs0.surface)
        limits = self.limits
        max_speed2 = limits.max_speed**2
        r_q, r_v, r_tau, r_grf, r_foot, r_surface = (
            rec["q"],
            rec["v"],
            rec["tau"],
            rec["grf"],
            rec["foot_pos"],
            rec["foot_surface"],
        )
        r_bristle = rec["bristle"].reshape(n, 2 * nf)
        raw = np.zeros(nj)  # the joint torques asked for, before the limits
        tau6 = tau_full[6:]  # the applied ones, clipped in place

        def servo(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            """The held torques and the servo's law (_servo_terms) on the state at a step's
            start, before the limits; the clipped ones go into the work buffer."""
            asked = c0 + (t - t_tick) * c1 - gain_p * q[7:] - gain_d * v[6:]
            np.minimum(np.maximum(asked, neg_effort, out=tau6), effort, out=tau6)
            return asked

        decimation = self.decimation
        next_due = 0  # the next step at which some controller ticks
        for i in range(n if status == "ok" else 0):
            t = i * dt
            due = i == next_due
            if pushes:  # the pushes acting over this step (held through its RK4 stages)
                now_pushing = [p for p in pushes if p.disturbance.active(t)]
                if now_pushing != pushing:
                    pushing = now_pushing
                    dyn.push(pushing)
            if servo_on and not due:  # the joint servo on the state at the step's start
                raw = servo(t, q, v)
            if faults is not None and not due and faults.changes(i):  # sim/faults.py
                thrust, thrust_sat = _limit_thrust(faults.deliver(i), thrust_max)
                dyn.hold(thrust)
                held_rec.update(i, {"thrust": thrust, "thrust_saturated": thrust_sat})
            a1, zd = evaluate(q, v, z, tau_full)
            now = dyn._surface
            if now != surface:
                moved = [k for k in range(nf) if now[k] >= 0 and now[k] != surface[k]]
                if moved:  # a new surface: its bristles start undeflected
                    z = z.copy()
                    for k in moved:
                        z[2 * k : 2 * k + 2] = 0.0
                    a1, zd = evaluate(q, v, z, tau_full)
                surface = list(dyn._surface)
            if due:
                cs = dyn.last_contacts(zd)
                qo, vo = (q, v) if sensors is None else sensors.observe(q, v)
                if sensors is not None:
                    signals.update(i, sensors.signals)
                obs = Observation(
                    t, qo, vo, cs.position, cs.velocity, cs.force, cs.surface >= 0, self.perception
                )
                for k, dec in enumerate(decimation):
                    if i % dec:
                        continue
                    ctrl = self.controllers[k]
                    try:
                        cmd = self._check_command(ctrl, ctrl.step(obs))
                    except Exception as exc:  # a failing plug-in ends the run, not the record
                        status = "error"
                        message = f"controller '{ctrl.name}' failed at t = {t:.4f} s: {exc}"
                        break
                    bad = [
                        name
                        for name, val in (
                            ("joint_torques", cmd.joint_torques),
                            ("thrust", cmd.thrust),
                        )
                        if val is not None and not np.all(np.isfinite(val))
                    ]
                    if bad:
                        count = replaced.setdefault(ctrl.name, [0, t, bad])
                        count[0] += 1
                        if count[0] == 1:  # once; the rest are counted, and the status says so
                            log.warning(
                                "t=%.4f s: controller '%s' returned non-finite %s; holding its "
                                "previous command (further ones are counted)",
                                t,
                                ctrl.name,
                                bad,
                            )
                        prev = held[k]
                        cmd = Command(
                            prev.joint_torques, prev.thrust, cmd.signals, cmd.mode,
                            prev.joint_targets,
                        )  # fmt: skip
                    held[k] = cmd
                    held_t[k] = t
                    signals.update(i, cmd.signals)
                    if cmd.mode is not None:
                        if cmd.mode not in mode_names:
                            mode_names.append(cmd.mode)
                        mode = mode_names.index(cmd.mode)
                if status != "ok":
                    break
                next_due = min(((i // dec + 1) * dec for dec in decimation), default=n)
                tau_cmd = np.zeros(nj)
                thrust = np.zeros((nt, 3))
                held_targets = []  # (targets, time of the tick that set them)
                for k, cmd in enumerate(held):
                    if cmd.joint_torques is not None:
                        tau_cmd = tau_cmd + cmd.joint_torques
                    if cmd.thrust is not None:
                        thrust = thrust + cmd.thrust
                    if cmd.joint_targets is not None:
                        held_targets.append((cmd.joint_targets, held_t[k]))
                if faults is not None:  # what the faulted thrusters deliver (sim/faults.py)
                    thrust = faults.deliver(i, thrust)
                thrust, thrust_sat = _limit_thrust(thrust, thrust_max)
                dyn.hold(thrust)
                t_tick, servo_on = t, bool(held_targets)
                c0, c1, gain_p, gain_d = _servo_terms(tau_cmd, held_targets, t)
                raw = servo(t, q, v)
                held_rec.update(i, {"thrust": thrust, "thrust_saturated": thrust_sat, "mode": mode})
                # the step's first stage with the new torques and thrust (the kinematics
                # and ground forces of the evaluation above are still in the dynamics)
                a1 = dyn.accelerate(q, v, tau_full)
            r_q[i] = q
            r_v[i] = v
            r_tau[i] = raw
            r_grf[i] = dyn._force
            r_foot[i] = dyn._pos
            r_surface[i] = surface
            r_bristle[i] = z
            if pushes:
                for k, p in enumerate(pushes):
                    rec["disturbance_point"][i, k] = p.world_point(dyn.data)
                    if p in pushing:
                        rec["disturbance_force"][i, k] = p.disturbance.force
            rows = i + 1
            if observer is not None and i % observe_every == 0:
                observer(StepSample.of(t, q, v, dyn._pos, dyn._force, thrust))
            q, v, z, _ = bounded_step(model, rhs, q, v, z, dt, (a1, zd))
            # |v| <= max_speed implies every rate within it, and finite (NaN fails both)
            if not (v.dot(v) <= max_speed2 and math.isfinite(z.dot(z))):
                speed = float(np.abs(v).max())  # NaN if any rate is: then q (from v) may be too
                if not (math.isfinite(speed) and np.isfinite(z).all()):
                    status, message = "diverged", f"state became non-finite at t = {t + dt:.4f} s"
                    break
                if speed > limits.max_speed:
                    status = "diverged"
                    message = (
                        f"velocity {speed:.3g} exceeds {limits.max_speed:g} at t = {t + dt:.4f} s"
                    )
                    break
            if q[2] < limits.fall_height or abs(q[3]) + abs(q[4]) > self._tilt_quick:
                fall = self._fall(q)
                if fall:
                    status, message = "fell", f"{fall} at t = {t + dt:.4f} s"
                    break
            if progress is not None and (i + 1) % 200 == 0:
                progress((i + 1) / n)
            if should_stop is not None and should_stop():
                status, message = "interrupted", f"stopped on request at t = {t + dt:.4f} s"
                break
        wall = time.perf_counter() - wall0
        if rows == 0:  # failed before its first step was stored: keep the initial state
            r_q[0], r_v[0], r_grf[0], r_foot[0] = q, v, cs0.force, cs0.position
            r_surface[0] = cs0.surface
            rows = 1
        if progress is not None:
            progress(1.0)
        if status != "ok":
            log.warning("run stopped: %s", message)
        if replaced and status == "ok":
            status = "commands_replaced"
            message = "; ".join(
                f"controller '{name}' returned non-finite {fields} at {count} ticks (first at "
                f"t = {first:.4f} s); its previous command was held"
                for name, (count, first, fields) in replaced.items()
            )
        arrays = {k: val[:rows] for k, val in rec.items()}
        # the limits as applied at each step: the same clip, on all rows at once
        asked = arrays["tau"]
        arrays["tau"] = np.minimum(np.maximum(asked, neg_effort), effort)
        arrays["tau_saturated"] = arrays["tau"] != asked
        arrays["t"] = np.arange(rows) * dt
        filled = held_rec.arrays(rows)
        arrays["thrust"] = filled.get("thrust", np.zeros((rows, nt, 3)))
        arrays["thrust_saturated"] = filled.get("thrust_saturated", np.zeros((rows, nt))) > 0.5
        arrays["mode"] = filled.get("mode", np.zeros(rows)).astype(np.int64)
        arrays.update({SIGNAL_PREFIX + k: val for k, val in signals.arrays(rows).items()})
        sim_time = rows * dt
        meta = {
            "dt": dt,
            "steps": rows,
            "requested_duration": float(duration),
            "wall_s": wall,
            "rtf": sim_time / wall if wall > 0 else float("inf"),
            "total_mass": robot.params.total_mass,
            "gravity": robot.params.gravity,
            "controllers": [
                {"name": c.name, "class": f"{type(c).__module__}:{type(c).__qualname__}"}
                for c in self.controllers
            ],
        }
        return Record(
            arrays=arrays,
            urdf=robot.urdf_text,
            scenario=scenario or {},
            mode_names=tuple(mode_names) or ("none",),
            status=status,
            message=message,
            meta=meta,
        )

    def _fall(self, q: np.ndarray) -> str:
        if q[2] < self.limits.fall_height:
            return f"torso height {q[2]:.3f} m below {self.limits.fall_height:g} m"
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        roll, pitch, _ = pin.rpy.matrixToRpy(rot)
        tilt = math.degrees(max(abs(roll), abs(pitch)))
        if tilt > self.limits.max_tilt_deg:
            return f"torso tilt {tilt:.1f} deg beyond {self.limits.max_tilt_deg:g} deg"
        return ""
