"""A thruster-assisted jump: crouch, fly the MPC's reference, land, recover.

Phases (recorded as the mode):

* ``stand``: hold the standing posture (feet side by side) until ``start_time``;
* ``crouch`` (ground, ``t_crouch``): blend the joints into the flight posture (legs
  parallel, knees at ``knee``, hips at the angle that hangs the legs ``q_c`` forward when
  the torso is at its balanced pitch). With the feet planted and the thrust keeping the CoM
  over them, the torso pitches to the balanced flight attitude before leaving the ground:
  the MPC cannot swing it there in the air without losing the reference
  (``tests/flight/test_flight_mpc.py``);
* ``flight``: the :class:`~harpy_control.flight.stack.FlightStack` flies the
  :class:`~harpy_control.flight.jump_planner.FlightReference` (the paper's ``[a, b sin(2 pi t /
  T)]`` over the flight's ``T``, its forward speed eased in and out) until a foot touches
  down during the landing phase. Unless the schedule fixes ``a`` and ``b``, the
  :class:`~harpy_control.flight.jump_planner.JumpPlanner` chooses them at lift-off from the
  obstacles the controller sees (``Observation.terrain``) and the robot's extent in its
  flight posture (the links' shapes in the URDF);
* ``recover`` (ground, ``t_recover``): blend the joints back into the standing posture,
  with the thrust bringing the CoM over the feet and braking what speed is left;
* then ``stand`` again (:attr:`JumpController.done` is true).

On the ground the joint PD carries a static feed-forward (gravity, and the weight shared
by the feet's measured loads) and the thrust balances the CoM over the feet fore and aft,
as :class:`~harpy_control.control.standing.StandingController` does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.backend import check_backend
from harpy_control.control.contract import (
    Command,
    Controller,
    JointTargets,
    Observation,
    loaded_force,
)
from harpy_control.control.keywords import (
    BACKEND,
    keyword_signature,
    parameters_from_keywords,
)
from harpy_control.control.registry import register_controller
from harpy_control.control.standing import standing_posture
from harpy_control.control.terrain_view import Obstacle, TerrainView
from harpy_control.control.thrust_lead import ThrustShaper
from harpy_control.exceptions import JumpInfeasible, PlanRefused
from harpy_control.flight.jump_params import JumpParams
from harpy_control.flight.jump_planner import (
    FlightReference,
    JumpPlan,
    JumpPlanner,
    PlannerParams,
    RobotEnvelope,
)
from harpy_control.flight.stack import FlightStack
from harpy_control.numerics.profiles import smoothstep
from harpy_control.robot.energy import AIR_DENSITY
from harpy_control.robot.link_geometry import LinkGeometry
from harpy_control.robot.model import RobotModel
from harpy_control.walking.bezier_gait import leg_scale

__all__ = ["JumpController"]

_KINDS = ("hip_frontal", "hip_sagittal", "knee")


@dataclass(frozen=True)
class MomentumPower:
    """The thrusters' total power [W] for a net thrust [N] shared equally by ``n`` of them,
    by momentum theory: ``(T / n)^1.5`` times the sum of their ``1 / (FM sqrt(2 rho A))``
    (``total``). A value (it hashes), so planners of the same robot share their plans."""

    n: int
    total: float

    def __call__(self, thrust: np.ndarray) -> np.ndarray:
        return (np.asarray(thrust, dtype=float) / self.n) ** 1.5 * self.total


@register_controller
class JumpController(Controller):
    """One jump from standing (section III-C), and back to standing.

    Takes the fields of :class:`~harpy_control.flight.jump_params.JumpParams` as keywords
    (their meaning, units and defaults are documented there), checked and normalised into
    :attr:`params`; :meth:`parameters` reports them. In brief:

    * the reference: ``a``, ``b`` (fixed, or ``None``: planned at lift-off), ``over``,
      ``period``, ``t_takeoff``, ``t_landing``, ``sink``, ``margin``, ``planner``;
    * the postures: ``q_c_deg``, ``knee``, ``foot_y``, ``foot_height``,
      ``design_leg_length``;
    * the timing: ``start_time``, ``t_crouch``, ``t_recover``, ``rate_hz``;
    * the gains: ``kp``, ``kd``, ``balance_kp``, ``balance_kd`` (ground), ``mpc``,
      ``flight_kp``, ``flight_kd`` (flight), ``touchdown_force``.

    Args:
        backend: The flight MPC's tick: ``"compiled"``, ``"python"`` or ``"auto"``;
            ``None``: the environment's default (``$HARPY_MPC``,
            :class:`~harpy_control.flight.mpc.FlightMPC`). Not a tuning parameter: not in
            :attr:`params` nor in :meth:`parameters`.
        **params: The fields of :class:`~harpy_control.flight.jump_params.JumpParams`.

    Attributes:
        params: The jump's parameters, normalised.
        backend: As given.

    Raises:
        TypeError: A keyword that is not a parameter.
        ValueError: See :class:`~harpy_control.flight.jump_params.JumpParams`; or
            ``backend`` given both as the keyword and in ``mpc``.
    """

    name = "jump"

    # what the registry and the supervisor read: the fields of JumpParams, then backend
    __signature__ = keyword_signature(JumpParams, BACKEND)
    #: the dataclass of its parameters (their docs: harpy_control.control.parameter_docs)
    params_type = JumpParams

    def __init__(self, *, backend: str | None = None, **params: Any) -> None:
        self.params = parameters_from_keywords("JumpController", JumpParams, params)
        if backend is not None and "backend" in (self.params.mpc or {}):
            raise ValueError("give the MPC's backend once: as backend or as mpc.backend")
        self.backend = check_backend(backend)
        self.rate_hz = self.params.rate_hz

    @property
    def start_time(self) -> float:
        """When the crouch begins [s] (the supervisor moves it to each jump's turn)."""
        return self.params.start_time

    @start_time.setter
    def start_time(self, value: float) -> None:
        self.params = dataclasses.replace(self.params, start_time=value)

    @property
    def t_crouch(self) -> float:
        """Duration of the crouch [s]."""
        return self.params.t_crouch

    def parameters(self) -> dict[str, Any]:
        p = self.params
        return {
            "a": p.a,
            "b": p.b,
            "over": p.over,
            **p.reference_options,
            "margin": p.margin,
            "planner": p.planner,
            "q_c_deg": math.degrees(p.q_c),  # as ever: the lean's round trip through radians
            "knee": p.knee,
            "foot_y": p.foot_y,
            "foot_height": p.foot_height,
            "design_leg_length": p.design_leg_length,
            "start_time": p.start_time,
            "t_crouch": p.t_crouch,
            "t_recover": p.t_recover,
            "kp": dict(p.kp or {}),
            "kd": dict(p.kd or {}),
            "balance_kp": p.balance_kp,
            "balance_kd": p.balance_kd,
            "mpc": p.mpc,
            "cruise_mpc": p.cruise_mpc,
            "flight_kp": p.flight_kp,
            "flight_kd": p.flight_kd,
            "touchdown_force": p.touchdown_force,
            "rate_hz": p.rate_hz,
        }

    # ------------------------------------------------------------------ set-up
    def _standing(self, robot: RobotModel) -> np.ndarray:
        """The standing posture, its foot height and lateral positions scaled to the
        robot's legs."""
        p = self.params
        scale = leg_scale(robot, p.design_leg_length)
        foot_y = (scale * p.foot_y[0], scale * p.foot_y[1])
        return standing_posture(robot, scale * p.foot_height, foot_y=foot_y)

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        return self._standing(robot)

    def _scaled(self, scale: float) -> tuple[dict[str, float], PlannerParams]:
        """The fixed reference's durations and sink, and the planner's parameters, with
        their lengths (and the lift's least speed) times ``scale``, the robot's leg over
        the design leg (:func:`~harpy_control.walking.bezier_gait.leg_scale`)."""
        p = self.params.planner_params()
        planner = dataclasses.replace(
            p,
            margin=scale * p.margin,
            allowance=scale * p.allowance,
            fore_aft_allowance=scale * p.fore_aft_allowance,
            sink=scale * p.sink,
            min_height=scale * p.min_height,
            lift_off_reach=(scale * p.lift_off_reach[0], scale * p.lift_off_reach[1]),
            lift_off_step=scale * p.lift_off_step,
        )
        reference = self.params.reference_options
        return {**reference, "sink": scale * reference["sink"]}, planner

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        """A new jump from ``observation``. What derives from the robot and this
        controller's parameters alone (the flight stack and its MPC, the planner and its
        envelope, the postures and gains) is built at the first reset on ``robot`` and kept
        for the later ones (the supervisor resets this controller at every jump); the
        flight stack is reset to a new one's state."""
        if getattr(self, "robot", None) is not robot:
            self._build(robot)
        else:
            self.flight.reset()
        self.phase = "stand"
        self.t_phase = observation.t
        self.blend_from = np.array(observation.q[7:])
        self.blend_to = np.array(observation.q[7:])
        self.blend_time = 1e-9
        self.foot_ahead = math.nan  # at touchdown: rearmost foot ahead of the CoM [m]
        self.done = False
        self.terrain: TerrainView = observation.terrain
        self.plan: JumpPlan | None = None
        # the thrusters as built: every command led against the lag (its own share, from
        # zero at each jump), inside the cone (the flight MPC plans in it; the ground
        # phases' balance is cut to it: lifting it unloaded the landing's feet, paper on a
        # 30 deg cone then fell in the first walk after it, 6 cycles against 11)
        self.shaper = ThrustShaper(robot, 1.0 / self.rate_hz if self.rate_hz else 5e-4)

    def _build(self, robot: RobotModel) -> None:
        """Everything :meth:`reset` derives from ``robot`` and the parameters."""
        p = self.params
        self.robot = robot
        self.data = robot.model.createData()
        # the lengths on the robot's legs; times are kept: speeds scale as lengths
        self.speed_scale = leg_scale(robot, p.design_leg_length)
        self.fixed_reference, planner_params = self._scaled(self.speed_scale)
        self.stand_joints = self._standing(robot)
        left, right = (float(self.stand_joints[leg.v_index[0] - 6]) for leg in robot.params.legs)
        frontal = (left, right)
        self.flight = FlightStack(
            robot, p.knee, frontal, p.q_c, p.mpc, p.flight_kp, p.flight_kd, backend=self.backend,
            cruise_options=p.cruise_mpc,
        )  # fmt: skip
        self.flight_joints = self.flight.posture(self.flight.hover_hip())
        self.kp_vec, self.kd_vec = self._joint_gains(robot)
        self.n_thrusters = len(robot.thruster_ids)
        self.planner = JumpPlanner(
            self._envelope(),
            robot.params.total_mass,
            robot.params.gravity,
            float(np.sum(robot.params.thrust_limits)),
            (float(self.flight.mpc.u_max[0]), float(self.flight.mpc.u_max[1])),
            planner_params,
            hang_pitch=self.flight.mpc.theta_h,
            power=self._thrusters_power(robot),
        )

    @staticmethod
    def _thrusters_power(robot: RobotModel) -> Any:
        """The thrusters' total power [W] for a net thrust shared equally by them, by
        momentum theory on the robot's disk areas and figures of merit
        (:func:`~harpy_control.robot.energy.thruster_power`); ``None`` where the robot does
        not give them (the planner then ranks by ``|T|^1.5``)."""
        fans = [(t.disk_area, t.figure_of_merit) for t in robot.description.thrusters]
        if not fans or any(a is None or fm is None for a, fm in fans):
            return None
        constants = [1.0 / (fm * math.sqrt(2.0 * AIR_DENSITY * a)) for a, fm in fans]  # type: ignore[operator]
        return MomentumPower(len(fans), float(sum(constants)))

    def _joint_gains(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """The ground PD's stiffness [N m/rad] and damping [N m s/rad] per actuated joint
        (nv - 6,), from ``kp`` and ``kd`` by joint kind."""
        kp, kd = self.params.kp or {}, self.params.kd or {}
        n = robot.nv - 6
        kp_vec, kd_vec = np.zeros(n), np.zeros(n)
        for leg in robot.params.legs:
            for kind, vi in zip(_KINDS, leg.v_index, strict=True):
                kp_vec[vi - 6] = kp[kind]
                kd_vec[vi - 6] = kd[kind]
        return kp_vec, kd_vec

    # ------------------------------------------------------------------ planning
    def _envelope(self) -> RobotEnvelope:
        """The links' extent about the CoM in the flight posture, the torso pitched up to
        ``pitch_spread`` either side of its balanced attitude and the legs as much about
        their lean (the MPC's attitude targets lean with the reference's acceleration)."""
        robot, geometry = self.robot, LinkGeometry(self.robot)
        mpc = self.flight.mpc
        spread = math.radians(12.0)
        clouds = []
        for d_pitch in (-spread, 0.0, spread):
            for d_lean in (-spread, 0.0, spread):
                pitch = mpc.theta_h + d_pitch
                hip = -(mpc.psi0 + mpc.q_c + d_lean) - pitch
                q = robot.configuration((0.0, 0.0, 1.0), (0.0, pitch, 0.0),
                                        self.flight.posture(hip))  # fmt: skip
                clouds.append((geometry.points(q), robot.com(q)[0]))
        return RobotEnvelope.from_points(clouds)

    def target(self, terrain: TerrainView, x: float) -> Obstacle | None:
        """The obstacle this jump goes over: ``over`` by name, else the nearest whose far
        side is ahead of ``x`` [m]; ``None`` on free ground.

        Raises:
            JumpInfeasible: ``over`` names no obstacle of the terrain.
        """
        over = self.params.over
        if over is not None:
            for o in terrain.obstacles:
                if o.name == over:
                    return o
            names = sorted(o.name for o in terrain.obstacles)
            raise JumpInfeasible(f"jump over '{over}': no such obstacle; obstacles: {names}")
        ahead = [o for o in terrain.obstacles if o.upper[0] > x]
        return min(ahead, key=lambda o: o.lower[0]) if ahead else None

    def check(self, terrain: TerrainView, target: Obstacle | None) -> None:
        """Before the run: refuse an obstacle no lift-off in front of it clears.

        Raises:
            JumpInfeasible: Naming the obstacle and what it would need.
        """
        if target is None or self.params.fixed is not None:
            return
        height, _ = self.flight_posture_offsets()
        plan = self.planner.feasible_somewhere(
            target, height, self.params.period, terrain.obstacles
        )
        if not plan.found:
            raise self.planner.refuse(target, plan)

    def flight_posture_offsets(self) -> tuple[float, float]:
        """The CoM over the feet in the flight posture at the hanging pitch, feet on the
        ground: its height above them and how far ahead of their middle it is [m]."""
        pitch = self.flight.mpc.theta_h
        q = self.robot.configuration((0.0, 0.0, 0.0), (0.0, pitch, 0.0), self.flight_joints)
        feet = self.robot.frame_positions(q, self.robot.foot_ids)
        com = self.robot.com(q)[0]
        return float(com[2] - feet[:, 2].min()), float(com[0] - feet[:, 0].mean())

    def preferred_lift_off(
        self,
        terrain: TerrainView,
        target: Obstacle | None,
        within: tuple[float, float] | None = None,
        width: int | None = None,
        plateau: bool | None = None,
    ) -> float | None:
        """The CoM's x at lift-off [m] where this jump over ``target`` is cheapest
        (:meth:`JumpPlanner.preferred_lift_off`, its ``width`` and ``plateau``), within the
        CoM's x range
        ``within`` [m] (``None``: anywhere); ``None`` for a fixed ``a, b``, free ground, or
        an obstacle no lift-off there clears."""
        if target is None or self.params.fixed is not None:
            return None
        height, _ = self.flight_posture_offsets()
        best = self.planner.preferred_lift_off(
            target, height, self.params.period, terrain.obstacles, within=within, width=width,
            plateau=plateau,
        )  # fmt: skip
        return None if best is None else best[0]

    def _reference(self, obs: Observation) -> FlightReference:
        """The flight from here: the fixed ``a``, ``b``, or the plan over the terrain."""
        start = self.flight.lift_off_com(obs)
        fixed = self.params.fixed
        if fixed is not None:
            return FlightReference(start, *fixed, **self.fixed_reference)
        target = self.target(obs.terrain, start[0])
        obstacles = obs.terrain.obstacles
        if target is None:  # free ground: the least jump the planner allows
            plan = self.planner.plan(start, self.params.period, ())
        else:
            plan = self.planner.plan(start, self.params.period, obstacles, target=target)
        self.plan = plan
        if plan.reference is None or not plan.found:
            # no plan the robot can fly: it stops here, standing before the obstacle (it
            # never flies a plan it knows it cannot, nor falls back to fixed values)
            what = (
                str(self.planner.refuse(target, plan)) if target is not None
                else f"cannot jump: {plan.reason}"
            )  # fmt: skip
            raise PlanRefused(f"{what}; the robot stops at x = {start[0]:.2f} m")
        return plan.reference

    def start(self, observation: Observation) -> None:
        """Begin the jump now (the supervisor's entry; otherwise at ``start_time``)."""
        self._enter("crouch", observation, self.flight_joints, self.params.t_crouch)

    def _enter(self, phase: str, obs: Observation, target: np.ndarray, duration: float) -> None:
        self.phase = phase
        self.t_phase = obs.t
        self.blend_from = np.array(obs.q[7:])
        self.blend_to = np.array(target)
        self.blend_time = duration

    # ------------------------------------------------------------------ ground
    def _ground(self, obs: Observation, mode: str) -> Command:
        """Joint PD along the blend, static feed-forward, CoM-over-feet thrust balance."""
        q_ref, qd_ref = self._blend(obs.t)
        tau_ff = self._static_feed_forward(obs)
        targets = JointTargets(q_ref, qd_ref, self.kp_vec, self.kd_vec)  # the loop's servo
        thrust, offset = self._balance_thrust(obs)
        thrust = self.shaper.shape(thrust, obs.q)
        signals = {"com_offset_x": offset}
        if math.isfinite(self.foot_ahead):  # from the first touchdown on
            signals["landing_foot_ahead_m"] = self.foot_ahead
        return Command(
            joint_torques=tau_ff[6:], thrust=thrust, mode=mode, signals=signals,
            joint_targets=targets,
        )  # fmt: skip

    def _blend(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The joints' set-points [rad] and rates [rad/s] at time ``t`` [s] along the
        current phase's smoothstep blend."""
        s = (t - self.t_phase) / self.blend_time
        _, f, df, _ = smoothstep(s)
        q_ref = self.blend_from + f * (self.blend_to - self.blend_from)
        qd_ref = (df / self.blend_time) * (self.blend_to - self.blend_from)  # 0 once blended
        return q_ref, qd_ref

    def _static_feed_forward(self, obs: Observation) -> np.ndarray:
        """The generalised gravity (nv,) [N, N m], less the weight the feet carry, shared by
        their measured normal loads (once the feet are loaded)."""
        robot, q = self.robot, obs.q
        data = self.data
        tau_ff = pin.computeGeneralizedGravity(robot.model, data, q).copy()
        loads = np.maximum(obs.foot_force[:, 2], 0.0)
        if loads.sum() > loaded_force(robot):
            weight = robot.params.total_mass * robot.params.gravity
            for k, fid in enumerate(robot.foot_ids):
                jac = pin.computeFrameJacobian(
                    robot.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                )[:3]
                tau_ff -= (loads[k] / loads.sum()) * weight * jac[2]
        return tau_ff

    def _balance_thrust(self, obs: Observation) -> tuple[np.ndarray, float]:
        """The thrusters' forces (n, 3) [N], world frame, that bring the CoM over the
        touching feet fore and aft (over itself when none touches), and the CoM's offset
        ahead of them [m]."""
        robot, p = self.robot, self.params
        com, vcom = robot.com(obs.q, obs.v)
        touching = obs.foot_contact
        support = obs.foot_position[touching].mean(axis=0) if touching.any() else com
        offset = float(com[0] - support[0])
        u_x = -robot.params.total_mass * (p.balance_kp * offset + p.balance_kd * vcom[0])
        thrust = np.zeros((self.n_thrusters, 3))
        thrust[:, 0] = u_x / self.n_thrusters
        return thrust, offset

    # ------------------------------------------------------------------ tick
    def step(self, observation: Observation) -> Command:
        obs, t = observation, observation.t
        self._take_off(obs)
        if self.phase == "flight":
            cmd = self._fly(obs)
            if cmd is not None:
                return cmd
        if self.phase == "recover" and t - self.t_phase >= self.params.t_recover:
            self.phase = "stand"
            self.done = True
        return self._ground(obs, self.phase)

    def _take_off(self, obs: Observation) -> None:
        """Stage 1: the crouch at ``start_time``, and the flight (its reference chosen now)
        once the crouch has lasted ``t_crouch``."""
        t = obs.t
        if self.phase == "stand" and not self.done and t >= self.start_time:
            self.start(obs)
        if self.phase == "crouch" and t - self.t_phase >= self.params.t_crouch:
            self.phase = "flight"
            self.flight.start(obs, self._reference(obs))

    def _fly(self, obs: Observation) -> Command | None:
        """Stage 2, in flight: the flight stack's command; or, at touchdown (a foot loaded
        in the landing phase), the recovery entered and ``None`` (the ground's command)."""
        landing = self.flight.phase(obs.t) in ("landing", "done")
        loaded = obs.foot_force[:, 2].max() > self.params.touchdown_force
        if landing and loaded:
            com, _ = self.robot.com(obs.q)
            self.foot_ahead = float(obs.foot_position[:, 0].min() - com[0])
            self._enter("recover", obs, self.stand_joints, self.params.t_recover)
            return None
        cmd = self.flight.step(obs)
        cmd.mode = "flight"
        cmd.thrust = self.shaper.shape(cmd.thrust, obs.q)  # the MPC keeps it in the cone
        ref = self.flight.reference
        cmd.signals.update(
            jump_a=ref.a, jump_b=ref.b, jump_height=ref.apex(), jump_t_takeoff=ref.t_takeoff,
            jump_t_landing=ref.t_landing, jump_period=ref.period,
            jump_planned=float(self.plan.found) if self.plan is not None else math.nan,
        )  # fmt: skip
        if self.plan is not None and math.isfinite(self.plan.clearance):  # boxes in reach
            cmd.signals["jump_planned_clearance"] = self.plan.clearance
        return cmd
