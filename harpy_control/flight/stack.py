"""The flight stack: the two-body MPC (section III-C) on the full robot.

Each tick (100 Hz) the robot's state is reduced to the two-body pendulum's
``[p_Bx, p_Bz, q, theta]`` and rates (torso origin, mean hip sagittal angle, torso pitch),
the MPC plans ``u_dp = [u_x, u_z, u_h]``, and:

* ``u_x, u_z`` go to the thrusters, half each (eq:combined_thruster_force; the frontal
  stabiliser, running beside this controller, adds its differential part);
* ``u_h`` goes to the two hip sagittal joints, half each, with a PD on their difference
  that keeps the legs parallel;
* the hip frontal and knee joints are held at the flight posture by the loop's joint
  servo (:class:`~harpy_control.control.contract.JointTargets`, every simulation step: the
  shank is too light for a PD held over 10 ms).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.backend import check_backend
from harpy_control.control.contract import Command, JointTargets, Observation
from harpy_control.flight.mpc import FlightMPC
from harpy_control.flight.two_body_model import TwoBodyModel
from harpy_control.numerics.profiles import smoothstep
from harpy_control.robot.model import RobotModel

__all__ = ["FlightStack", "two_body_state"]


def two_body_state(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The two-body pendulum's ``[p_Bx, p_Bz, q, theta, rates]`` of a full state (8,)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (
        pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix().tolist()
    )
    qs, vs = q.tolist(), v.tolist()
    hips = [leg.v_index[1] for leg in robot.params.legs]
    hip_q = sum(qs[i + 1] for i in hips) / len(hips)  # q index = v index + 1 (quaternion)
    hip_v = sum(vs[i] for i in hips) / len(hips)
    vx, vy, vz, wx, wy, wz = vs[:6]
    return np.array(
        [
            qs[0],
            qs[2],
            hip_q,
            math.atan2(r02, r22),
            r00 * vx + r01 * vy + r02 * vz,  # world linear velocity, x and z
            r20 * vx + r21 * vy + r22 * vz,
            hip_v,
            r10 * wx + r11 * wy + r12 * wz,  # world angular velocity about y
        ]
    )


class FlightStack:
    """The MPC and joint holding of one flight (not a plug-in: the jump controller runs
    it).

    Args:
        robot: The model.
        knee: Knee angle held in flight [rad].
        hip_frontal: Hip frontal angles held in flight, left then right [rad].
        q_c: Landing lean of the legs [rad].
        mpc_options: Keyword arguments of :class:`FlightMPC` (e.g. ``solver``, the QP
            solver's ``qpsolvers`` name, ``"proxqp"`` by default).
        cruise_options: Keyword arguments that replace ``mpc_options``' for a second MPC
            that flies from lift-off until the reference's landing phase (its plan handed
            to the first, which flies the landing); ``None`` or empty: one MPC throughout.
        blend: How long the applied input takes to pass from the cruise MPC's to the
            landing one's [s] (both plan meanwhile).
        landing_window: How long before the reference's end the landing MPC takes over
            [s]: long enough to bring the legs to their landing lean, short enough that
            its tracking (the paper's weights, looser on the CoM) has little of the flight
            to lose.
        kp, kd: Gains of the held joints and of the legs' difference [N m/rad, N m s/rad].
        backend: The MPC's tick, :class:`FlightMPC`'s ``backend``: ``"compiled"``,
            ``"python"`` or ``"auto"``; ``None``: ``mpc_options``' own, else the
            environment's default (``$HARPY_MPC``).

    Raises:
        ValueError: ``backend`` given both here and in ``mpc_options``.
    """

    def __init__(
        self,
        robot: RobotModel,
        knee: float,
        hip_frontal: tuple[float, float],
        q_c: float,
        mpc_options: dict[str, Any] | None = None,
        kp: float = 80.0,
        kd: float = 2.0,
        backend: str | None = None,
        cruise_options: dict[str, Any] | None = None,
        blend: float = 0.15,
        landing_window: float = 0.35,
    ) -> None:
        self.robot = robot
        self.backend = check_backend(backend)
        self.model = TwoBodyModel.from_robot(robot, knee, hip_frontal)
        options = {**self._thrust_cone(robot), **dict(mpc_options or {})}
        if backend is not None:
            if "backend" in options:
                raise ValueError("give the MPC's backend once: as backend or in mpc_options")
            options["backend"] = backend
        self.mpc = FlightMPC(self.model, q_c=q_c, **options)
        if "thrust_cone" in options:  # a lean whose balanced posture the cone holds
            lean = self.cone_lean(self.mpc, q_c)
            if lean != q_c:
                q_c = lean
                self.mpc = FlightMPC(self.model, q_c=q_c, **options)
        self.cruise = (
            FlightMPC(self.model, q_c=q_c, **{**options, **cruise_options})
            if cruise_options
            else None
        )
        self.knee = float(knee)
        self.hip_frontal = tuple(float(a) for a in hip_frontal)
        self.kp, self.kd = float(kp), float(kd)
        if not (blend > 0.0 and landing_window > 0.0):
            raise ValueError(
                f"blend = {blend!r} and landing_window = {landing_window!r} must be positive"
            )
        self.landing_window = float(landing_window)
        self.blend = float(blend)
        self.t_landing = math.inf
        self.n_joints = robot.nv - 6
        self.reset()
        # the loop's servo holds the hip frontal and knee joints (the hips are the MPC's)
        held = self.posture(0.0)
        kp_vec, kd_vec = np.zeros(self.n_joints), np.zeros(self.n_joints)
        for leg in robot.params.legs:
            for i in (leg.v_index[0] - 6, leg.v_index[2] - 6):
                kp_vec[i], kd_vec[i] = self.kp, self.kd
        self._targets = JointTargets(held, np.zeros(self.n_joints), kp_vec, kd_vec)

    @staticmethod
    def cone_lean(mpc: FlightMPC, lean: float) -> float:
        """The legs' flight lean [rad] nearest ``lean`` (and between it and 0) at which the
        balanced flight posture (:meth:`FlightMPC.hover_pitch`: the CoM below the thrust
        point, so the hovering thrust is vertical) has the thrusters' axis within half the
        MPC's cone of vertical: the other half is the MPC's to turn the thrust with. The
        paper's 23 deg hangs Harpy's torso at 39 deg, its hovering thrust that far off the
        axis; a fixed thruster (a cone of 0) flies with the legs' CoM line vertical."""
        cone = mpc.thrust_cone
        assert cone is not None

        def off(q: float) -> float:
            return abs(mpc.hover_pitch(q) + mpc.thrust_axis_pitch)

        if off(lean) <= 0.5 * cone:
            return lean
        lo, hi = 0.0, lean  # off(lo) is the torso upright's; hi is too far
        if off(lo) > 0.5 * cone:
            return lo
        for _ in range(50):  # bisection: the hover pitch is monotonic in the lean
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if off(mid) <= 0.5 * cone else (lo, mid)
        return lo

    @staticmethod
    def _thrust_cone(robot: RobotModel) -> dict[str, float]:
        """The MPC's ``thrust_cone`` and ``thrust_axis_pitch`` from the robot's thruster
        model (aimed a little inside the cone,
        :attr:`~harpy_control.robot.thrusters.ThrusterModel.aimed_half_angle`; the axis of
        the first thruster, pitched in the torso's sagittal plane); none for thrusters that
        point anywhere, or within a cone of 90 deg or more (not a convex set: the QP's rows
        cannot hold it, and the simulator cuts what leaves it)."""
        model = getattr(robot, "thruster_model", None)
        if model is None or model.vectoring_deg >= 180.0 or not robot.thruster_ids:
            return {}
        if model.aimed_half_angle >= 0.5 * math.pi:  # not convex: the MPC plans without it
            return {}
        mount = np.array(robot.model.frames[robot.thruster_ids[0]].placement.rotation)
        axis = mount @ model.unit_axis
        return {
            "thrust_cone": model.aimed_half_angle,
            "thrust_axis_pitch": math.atan2(float(axis[0]), float(axis[2])),
        }

    def reset(self) -> None:
        """Forget the flights flown: no reference, no plan, the counters at zero (the
        state of a new stack; its models and MPC, derived from the robot, are kept)."""
        self.reference: Any = None
        self.t0 = 0.0
        self.u = np.zeros(3)
        self._next_mpc = -np.inf
        self._last: Any = None
        self.fallbacks = 0
        self.late_solves = 0  # solves over the MPC's deadline (applied all the same)
        self.landing = False  # the landing MPC has taken over from the cruise one
        self.mpc.reset()
        if self.cruise is not None:
            self.cruise.reset()

    def posture(self, hip_sagittal: float) -> np.ndarray:
        """Joint angles of the flight posture with both hips at ``hip_sagittal`` [rad]."""
        joints = np.zeros(self.n_joints)
        for k, leg in enumerate(self.robot.params.legs):
            f, s, kn = (i - 6 for i in leg.v_index)
            joints[f], joints[s], joints[kn] = self.hip_frontal[k], hip_sagittal, self.knee
        return joints

    def hover_hip(self) -> float:
        """Hip sagittal angle of the balanced flight posture [rad]."""
        return -(self.mpc.psi0 + self.mpc.q_c) - self.mpc.theta_h

    def lift_off_com(self, observation: Observation) -> tuple[float, float]:
        """The two-body model's CoM of the current state, world (x, z) [m]."""
        x = two_body_state(self.robot, observation.q, observation.v)
        com = self.model.com(x[:4])
        return float(com[0]), float(com[1])

    def start(self, observation: Observation, reference: Any) -> None:
        """Begin a flight along ``reference`` (anything with ``horizon``, ``state`` and
        ``phase`` on the flight's clock, e.g.
        :class:`~harpy_control.flight.jump_planner.FlightReference`)."""
        self.reference = reference
        self.t0 = observation.t
        self.mpc.reset()
        if self.cruise is not None:
            self.cruise.reset()
        self.landing = self.cruise is None
        self._next_mpc = -np.inf
        weight = self.model.gravity * (self.model.m1 + self.model.m2)
        self.u = np.array([0.0, weight, 0.0])

    def reference_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position, velocity and acceleration of the reference at time ``t``."""
        assert self.reference is not None
        return self.reference.state(t - self.t0)

    def phase(self, t: float) -> str:
        assert self.reference is not None
        return self.reference.phase(t - self.t0)

    def _plan(self, x: np.ndarray, horizon: Any, t: float) -> Any:
        """The MPC tick: the cruise MPC until ``landing_window`` before the reference's
        end, then the landing one (from the cruise one's last plan), the applied input
        blended from the first's to the second's over ``blend`` seconds (a quintic
        smoothstep: the landing's heavier lean weight would otherwise meet at once the lean
        the cruise let go)."""
        if self.cruise is None:
            return self.mpc.step(x, self.u, horizon)
        if not self.landing and t - self.t0 >= self.reference.period - self.landing_window:
            self.landing = True
            self.t_landing = t
            self.mpc.plan = self.cruise.plan
        if not self.landing:
            return self.cruise.step(x, self.u, horizon)
        share = smoothstep((t - self.t_landing) / self.blend)[1]
        landing = self.mpc.step(x, self.u, horizon)
        if share >= 1.0:
            return landing
        cruise = self.cruise.step(x, self.u, horizon)
        return dataclasses.replace(
            landing,
            u=(1.0 - share) * cruise.u + share * landing.u,
            solve_us=cruise.solve_us + landing.solve_us,
            tick_us=cruise.tick_us + landing.tick_us,
            late=cruise.late or landing.late,
            status=landing.status if cruise.status == "solved" else cruise.status,
        )

    def step(self, observation: Observation) -> Command:
        """The thrust and hip torques: the MPC's input, re-planned every ``mpc.dt``
        (zero-order hold in between), with the PD on the legs' difference; the held joints'
        set-points for the loop's servo."""
        robot = self.robot
        x = two_body_state(robot, observation.q, observation.v)
        dt = self.mpc.dt
        t = observation.t
        if t >= self._next_mpc - 1e-9:
            assert self.reference is not None
            horizon = self.reference.horizon(t - self.t0, dt, self.mpc.N)
            self._last = self._plan(x, horizon, t)
            self.u = self._last.u
            if self._last.status != "solved":
                self.fallbacks += 1
            self.late_solves += self._last.late
            self._next_mpc = t + dt
        res = self._last
        u_x, u_z, u_h = self.u
        n_thr = len(robot.thruster_ids)
        thrust = np.tile([u_x / n_thr, 0.0, u_z / n_thr], (n_thr, 1))
        tau = np.zeros(self.n_joints)
        q, v = observation.q[7:], observation.v[6:]
        legs = robot.params.legs
        hips = [leg.v_index[1] - 6 for leg in legs]
        spread = q[hips[0]] - q[hips[1]]
        spread_rate = v[hips[0]] - v[hips[1]]
        for k, leg in enumerate(legs):
            s = leg.v_index[1] - 6
            sign = 1.0 if k == 0 else -1.0
            tau[s] = 0.5 * u_h - sign * 0.5 * (self.kp * spread + self.kd * spread_rate)
        c_ref = self.reference_at(t)[0]
        com = self.model.com(x[:4])
        return Command(
            joint_torques=tau,
            thrust=thrust,
            joint_targets=self._targets,
            signals={
                "mpc_u": res.u,
                "mpc_solve_us": res.solve_us,
                "mpc_tick_us": res.tick_us,
                "mpc_ok": float(res.status == "solved"),
                "mpc_hot": float(res.hot),  # the hot start solved it: no solver call
                "mpc_fallbacks": float(self.fallbacks),
                "mpc_late": float(self.late_solves),
                "flight_com": com,
                "flight_com_ref": c_ref,
                "flight_com_error": float(np.linalg.norm(com - c_ref)),
                "pitch": x[3],
            },
        )
