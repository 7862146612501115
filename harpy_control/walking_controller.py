"""Thruster-assisted walking: Bezier gait, Pinocchio IK, joint tracking, VLIP thrust.

Each tick:

1. the gait gives both feet's targets relative to the pelvis (section III-A), and the body
   reference ``x_r`` that they imply relative to the stance foot;
2. with ``erg=True``, the Explicit Reference Governor (100 Hz, zero-order hold) turns
   ``x_r`` into the applied reference ``x_w`` that keeps the predicted ground force in the
   friction pyramid (eq:erg_constraints); otherwise ``x_w = x_r``. The support feet's
   targets move with ``x_w``;
3. the IK (:class:`LegIK`) turns the foot targets into joint angles, and their rates through
   the foot Jacobians;
4. joint tracking: PD with velocity feed-forward, run by the loop's joint servo at every
   simulation step (:class:`~harpy_control.controller.JointTargets`), and a static
   feed-forward (gravity, and the stance leg's share of the VLIP's predicted ground force,
   ``g(q) - J_st^T f``);
5. the VLIP (eq:model_vlip) gives the central thrust ``u_t,c`` that tracks ``x_w``, split
   over the two thrusters as in eq:thruster_walking; the frontal stabiliser adds the
   differential part when it runs beside this controller.

Schedule: ``stand_time`` seconds of quiet standing in the gait's double-support posture,
then ``steps`` gait cycles, then standing again. A walk that starts elsewhere (feet side by
side) blends each foot from where it is during its first swing; ``finish = "together"``
ends with a shorter step that brings the feet side by side.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.bezier_gait import PAPER_STANCE, PAPER_SWING, BezierGait, GaitPhase
from harpy_control.controller import Command, Controller, JointTargets, Observation
from harpy_control.grf_constraints import GRFConstraints, double_support_split_matrix
from harpy_control.inverse_kinematics import LegIK
from harpy_control.linalg3 import inv3, solve3
from harpy_control.profiles import smoothstep
from harpy_control.reference_governor import ExplicitReferenceGovernor
from harpy_control.registry import register_controller
from harpy_control.robot_model import HarpyModel
from harpy_control.standing_controller import standing_posture
from harpy_control.vlip import VLIP

__all__ = ["WalkingController", "gait_posture"]

_KINDS = ("hip_frontal", "hip_sagittal", "knee")
_H_ROWS = 10  # constraint rows recorded: friction pyramid and minimum load, per foot


def _foot_targets_torso(robot: HarpyModel, rel: np.ndarray) -> np.ndarray:
    """Gait targets (x, z relative to each pelvis point; y from the centreline) in the torso
    frame, relative to the torso origin [m]."""
    out = rel.copy()
    for k, leg in enumerate(robot.params.legs):
        out[k, 0] += leg.l1[0]
        out[k, 2] += leg.l1[2]
    return out


def gait_posture(
    robot: HarpyModel, gait: BezierGait, t: float = 0.0, centred: bool = False
) -> np.ndarray:
    """Joint angles of the gait's posture at gait time ``t`` (default: the double-support
    posture at a step boundary) [rad]; ``centred`` moves the body fore-aft until the
    whole-body CoM is over the middle of the feet."""
    ik = LegIK(robot)
    pos, _, _ = gait.targets(t)
    targets = _foot_targets_torso(robot, pos)
    joints = np.zeros(robot.nv - 6)
    guess = [np.array([0.0, -0.8, 1.2])] * 2
    for _ in range(20 if centred else 1):
        for k, leg in enumerate(robot.params.legs):
            i = leg.v_index[0] - 6
            res = ik.solve(k, targets[k], guess[k])
            guess[k] = res.joints
            joints[i : i + 3] = res.joints
        if not centred:
            break
        q = robot.configuration(joints=joints)
        com, _ = robot.com(q)
        offset = float(com[0] - robot.frame_positions(q, robot.foot_ids)[:, 0].mean())
        targets[:, 0] += offset
        if abs(offset) < 1e-10:
            break
    return joints


@register_controller
class WalkingController(Controller):
    """Walk with the Bezier gait, tracking joints and the VLIP body reference.

    Args:
        steps: Gait cycles to walk after standing.
        stand_time: Quiet standing before walking [s].
        period: Gait cycle [s].
        swing: Swing control points ``P_0, P_2, P_4`` [m].
        stance: Stance control points [m].
        foot_y: Lateral foot positions from the centreline, left then right [m].
        kp: Joint stiffness per joint kind [N m/rad].
        kd: Joint damping per joint kind [N m s/rad].
        vlip_kp: VLIP position gains (x, y, z) [1/s^2].
        vlip_kd: VLIP velocity gains [1/s].
        thrust: Use the VLIP's thrust (``False``: joints only).
        thrust_from: VLIP allocation, ``"demand"`` or ``"feedforward"`` (see :class:`VLIP`).
        thrust_budget: Cap on the VLIP's thrust [N]; the legs supply what exceeds it.
        erg: Filter the body reference through the ERG (section III-B).
        erg_alpha: ERG rate ``alpha`` [1/s] (paper: 5).
        erg_rate_hz: ERG rate [Hz] (paper: 100, zero-order hold in between).
        mu: Friction coefficient the ERG's constraints assume.
        min_normal_force: ``u_z,min`` per loaded foot [N].
        reference_steps: ``[t, dx, dz]`` rows: from time ``t`` [s] on, the body reference
            is offset by ``(dx, dz)`` [m] (a sharp reference change, for stress tests).
        stand_reference: Body reference while standing: ``"gait"`` (where the gait's
            double-support posture puts it) or ``"support"`` (over the middle of the feet).
        finish: How the last step ends: ``"gait"`` (the gait's double support, feet apart)
            or ``"together"`` (a shorter last step that brings the body to rest over the
            feet side by side, the standing posture a jump crouches from).
        rate_hz: Controller rate [Hz].
    """

    name = "walking"

    def __init__(
        self,
        steps: int = 13,
        stand_time: float = 0.75,
        period: float = 0.75,
        swing: Sequence[Sequence[float]] = PAPER_SWING,
        stance: Sequence[Sequence[float]] = PAPER_STANCE,
        foot_y: Sequence[float] = (0.04, -0.04),
        kp: dict[str, float] | None = None,
        kd: dict[str, float] | None = None,
        vlip_kp: Sequence[float] = (60.0, 0.0, 60.0),
        vlip_kd: Sequence[float] = (15.0, 0.0, 15.0),
        thrust: bool = True,
        thrust_from: str = "demand",
        thrust_budget: float = float("inf"),
        erg: bool = False,
        erg_alpha: float = 5.0,
        erg_rate_hz: float = 100.0,
        mu: float = 0.6,
        min_normal_force: float = 5.0,
        reference_steps: Sequence[Sequence[float]] = (),
        stand_reference: str = "gait",
        finish: str = "gait",
        rate_hz: float | None = 1000.0,
    ) -> None:
        self.steps = int(steps)
        self.stand_time = float(stand_time)
        self.gait = BezierGait(swing, stance, period, foot_y)
        self.kp = {"hip_frontal": 80.0, "hip_sagittal": 80.0, "knee": 80.0, **(kp or {})}
        self.kd = {"hip_frontal": 2.0, "hip_sagittal": 2.0, "knee": 1.0, **(kd or {})}
        self.vlip_kp = tuple(float(x) for x in vlip_kp)
        self.vlip_kd = tuple(float(x) for x in vlip_kd)
        self.use_thrust = bool(thrust)
        self.thrust_from = thrust_from
        self.thrust_budget = float(thrust_budget)
        self.use_erg = bool(erg)
        self.erg_alpha = float(erg_alpha)
        self.erg_rate_hz = float(erg_rate_hz)
        self.mu = float(mu)
        self.min_normal_force = float(min_normal_force)
        self.reference_steps = sorted(tuple(map(float, row)) for row in reference_steps)
        if any(len(row) != 3 for row in self.reference_steps):
            raise ValueError("reference_steps rows must be [t, dx, dz]")
        if stand_reference not in ("gait", "support"):
            raise ValueError(f"stand_reference = {stand_reference!r}: 'gait' or 'support'")
        self.stand_reference = stand_reference
        if finish not in ("gait", "together"):
            raise ValueError(f"finish = {finish!r}: 'gait' or 'together'")
        self.finish = finish
        self.rate_hz = rate_hz

    def parameters(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "stand_time": self.stand_time,
            "period": self.gait.period,
            "foot_y": self.gait.foot_y,
            "kp": dict(self.kp),
            "kd": dict(self.kd),
            "vlip_kp": self.vlip_kp,
            "vlip_kd": self.vlip_kd,
            "thrust": self.use_thrust,
            "thrust_from": self.thrust_from,
            "thrust_budget": self.thrust_budget,
            "erg": self.use_erg,
            "erg_alpha": self.erg_alpha,
            "erg_rate_hz": self.erg_rate_hz,
            "mu": self.mu,
            "min_normal_force": self.min_normal_force,
            "reference_steps": [list(r) for r in self.reference_steps],
            "stand_reference": self.stand_reference,
            "finish": self.finish,
            "rate_hz": self.rate_hz,
        }

    # ------------------------------------------------------------------ set-up
    def initial_posture(self, robot: HarpyModel) -> np.ndarray:
        return gait_posture(robot, self.gait, centred=self.stand_reference == "support")

    def reset(self, robot: HarpyModel, observation: Observation) -> None:
        self.robot = robot
        self.data = robot.model.createData()
        self.ik = LegIK(robot)
        self.vlip = VLIP(
            robot.params.total_mass,
            robot.params.gravity,
            self.vlip_kp,
            self.vlip_kd,
            thrust_from=self.thrust_from,
            thrust_budget=self.thrust_budget,
        )
        self._mask_outer = np.outer(self.vlip.mask, self.vlip.mask)
        tick = 1.0 / self.rate_hz if self.rate_hz else 5e-4
        self._tick = tick
        self.erg_every = max(1, round(1.0 / (self.erg_rate_hz * tick)))
        self.erg = ExplicitReferenceGovernor(3, alpha=self.erg_alpha, dt=self.erg_every * tick)
        self.ticks = 0
        self.x_w: np.ndarray | None = None
        self._erg_support: np.ndarray | None = None
        self.erg_signals: dict[str, Any] = {}
        n = robot.nv - 6
        self.kp_vec, self.kd_vec = np.zeros(n), np.zeros(n)
        self.leg_slices = []
        for leg in robot.params.legs:
            i = leg.v_index[0] - 6
            self.leg_slices.append(slice(i, i + 3))
            for kind, vi in zip(_KINDS, leg.v_index, strict=True):
                self.kp_vec[vi - 6] = self.kp[kind]
                self.kd_vec[vi - 6] = self.kd[kind]
        self.ik_joints = [observation.q[7:][s].copy() for s in self.leg_slices]
        self.ik_rates = [np.zeros(3) for _ in self.leg_slices]  # the last joint-rate refs
        self.leg_jacobians: list[np.ndarray | None] = [None, None]
        # the latest tick's view, for the ERG's model
        self.feet_now = observation.foot_position
        self.feet_force_now = observation.foot_force
        self._mode, self._stance = "stand", self.gait.first_stance
        self.support_x = float(observation.foot_position[:, 0].mean())
        self.cycle = -1
        self.touchdown: tuple[np.ndarray, np.ndarray] | None = None
        self.touchdown_load = 0.1 * robot.params.total_mass * robot.params.gravity
        self.stance_foot = observation.foot_position[self.gait.first_stance].copy()
        self.n_thrusters = len(robot.thruster_ids)
        self.start_offset = self._start_offset(observation)
        self.end_offset = self._end_offset() if self.finish == "together" else np.zeros((2, 3))

    def _start_offset(self, observation: Observation) -> np.ndarray:
        """Where each foot is, relative to where the gait's first posture puts it (gait
        coordinates, (2, 3)): zero when the run starts in :func:`gait_posture`. A walk
        started from another posture (feet side by side, after a landing) keeps each foot's
        offset until that foot's first swing, and blends it out during the swing."""
        robot = self.robot
        q = observation.q
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        rel0, _, _ = self.gait.targets(0.0)
        out = np.zeros((2, 3))
        for k, leg in enumerate(robot.params.legs):
            local = rot.T @ (observation.foot_position[k] - q[:3])
            actual = np.array([local[0] - leg.l1[0], local[1], local[2] - leg.l1[2]])
            out[k] = actual - rel0[k]
        return out

    def _end_offset(self) -> np.ndarray:
        """Where the standing posture (feet side by side, the gait's lateral positions, CoM
        over them) puts each foot, relative to where the gait ends (gait coordinates)."""
        robot = self.robot
        left_y, right_y = self.gait.foot_y
        joints = standing_posture(
            robot, float(self.gait.stance.points[0][1]), foot_y=(left_y, right_y)
        )
        q = robot.configuration(joints=joints)
        feet = robot.frame_positions(q, robot.foot_ids)
        end, _, _ = self.gait.targets(self.steps * self.gait.period)
        out = np.zeros((2, 3))
        for k, leg in enumerate(robot.params.legs):
            actual = np.array([feet[k, 0] - leg.l1[0], feet[k, 1], feet[k, 2] - leg.l1[2]])
            out[k] = actual - end[k]
        return out

    def _end_weight(self, tg: float) -> tuple[float, float]:
        """Weight of the end offsets (both feet, over the last cycle) and its rate [1/s]."""
        period = self.gait.period
        _, f, df, _ = smoothstep(tg / period - (self.steps - 1))
        inside = 0.0 < tg / period - (self.steps - 1) < 1.0
        return f, (df / period if inside else 0.0)

    def _offset_weights(self, tg: float) -> tuple[np.ndarray, np.ndarray]:
        """Weight of each foot's start offset, and its rate [1/s], at gait time ``tg``."""
        period = self.gait.period
        w, dw = np.ones(2), np.zeros(2)
        for k in range(2):
            first_swing = 0 if k != self.gait.first_stance else 1  # the cycle it first swings
            s = tg / period - first_swing
            if s >= 1.0:
                w[k] = 0.0
            elif s > 0.0:
                _, f, df, _ = smoothstep(s)
                w[k], dw[k] = 1.0 - f, -df / period
        return w, dw

    # ------------------------------------------------------------------ schedule
    def _gait_time(self, t: float) -> tuple[float, str]:
        tg = t - self.stand_time
        if tg < 0.0:
            return 0.0, "stand"
        end = self.steps * self.gait.period
        if tg >= end:
            return end, "stand"
        return tg, "walk"

    # ------------------------------------------------------------------ reference
    def _reference_offset(self, t: float) -> np.ndarray:
        offset = np.zeros(3)
        for t0, dx, dz in self.reference_steps:
            if t >= t0:
                offset[:] = (dx, 0.0, dz)
        return offset

    def _leg_stiffness(self, k: int) -> np.ndarray:
        """Stiffness [N/m] with which leg ``k``'s joint PD pushes the body toward its
        reference through a planted foot: ``J^-T K_p J^-1`` (torso axes)."""
        jac = self.leg_jacobians[k]
        if jac is None:
            return np.zeros((3, 3))
        try:  # square: the inverse (the pseudo-inverse only at a singular posture)
            jinv = inv3(jac)
        except np.linalg.LinAlgError:
            jinv = np.linalg.pinv(jac)
        return (jinv.T * self.kp_vec[self.leg_slices[k]]) @ jinv

    def _erg_update(self, p_b, v_b, pivot, x_r, v_r, a_r, share) -> None:
        """One ERG step on the GRF constraints at the current state (eq:erg_constraints)."""
        start = time.perf_counter()
        if self.x_w is None:
            self.x_w = x_r.copy()
        x_w = self.x_w
        # support feet: both while standing; the stance foot alone while walking (the other
        # must be free to lift off and to land)
        support = share > 0.0 if self._mode == "stand" else np.arange(2) == self._stance
        forces, jacobians = self._foot_force_model(p_b, v_b, pivot, x_w, v_r, a_r, share, support)
        constraints = GRFConstraints.from_affine_feet(
            forces, jacobians, x_w, self.mu, self.min_normal_force, support
        )
        res = self.erg.update(x_w, x_r, constraints.J, constraints.d, x_r_rate=v_r)
        self.x_w = res.x_w
        # a new support set (a step boundary): the feet's measured forces, which anchor the
        # prediction, belong to the previous one (the foot that just landed carries less
        # than u_z,min), so no applied reference can satisfy the new set at once
        changed = self._erg_support is not None and bool(np.any(support != self._erg_support))
        self._erg_support = support.copy()
        elapsed = (time.perf_counter() - start) * 1e6
        h_r = np.full(_H_ROWS, np.nan)  # fixed size for the record: 5 rows per foot
        h_w = np.full(_H_ROWS, np.nan)
        h_r[: len(res.h_r)] = res.h_r
        h_w[: len(res.h_w)] = res.h_w
        self.erg_signals = {
            "h_r": h_r,
            "h_w": h_w,
            "erg_branch": float(res.branch.code),
            "erg_us": elapsed,
            "erg_support_changed": float(changed),
        }

    def _foot_force_model(
        self,
        p_b: np.ndarray,
        v_b: np.ndarray,
        pivot: np.ndarray,
        x_w: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        share: np.ndarray,
        support: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each foot's predicted force as an affine function of the applied reference, about
        the current one ``x_w``: its value (2, 3) there and its Jacobian (2, 3, 3), in closed
        form.

        Anchored to the measured forces (the value is them): the change a different applied
        reference would make, from the VLIP's leg force (shared by load between the support
        feet) and each leg's joint PD; in double support the normal forces by statics
        (:func:`double_support_split_matrix`, the load transfer). The model is affine in the
        reference (but for a binding thrust budget's curvature): this is what finite
        differences of it gave, without their four evaluations.
        """
        on = support.tolist()
        loads = [s if o else 0.0 for s, o in zip(share.tolist(), on, strict=True)]
        total = sum(loads)
        weights = [s / total for s in loads] if total > 0.0 else [o / max(sum(on), 1) for o in on]
        _, d_leg = self.vlip.leg_force_jacobian(p_b, v_b, pivot, x_w, v_r, a_r)
        mask2 = self._mask_outer  # the VLIP's plane, on both sides of the stiffness
        jacobians = np.empty((2, 3, 3))
        for k in range(2):
            jacobians[k] = weights[k] * d_leg + self._leg_stiffness(k) * mask2
        if support.all():  # double support: normal forces by statics (load transfer)
            split = double_support_split_matrix(p_b, self.feet_now)
            if split is not None:
                jacobians[:, 2] = split @ jacobians.sum(axis=0)
        return self.feet_force_now, jacobians

    # ------------------------------------------------------------------ tick
    def _early_touchdown(
        self, observation: Observation, ph: GaitPhase, rel: np.ndarray, rel_vel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A swing foot that lands before the step ends stops swinging: from then on it
        moves with the stance foot (double support) instead of being dragged forward."""
        sw = ph.swing
        loaded = (
            observation.foot_contact[sw] and observation.foot_force[sw, 2] > self.touchdown_load
        )
        if self.touchdown is None and loaded and ph.s > 0.5:
            self.touchdown = (rel[sw].copy(), rel[ph.stance].copy())
        if self.touchdown is None:
            return rel, rel_vel
        sw0, st0 = self.touchdown
        rel, rel_vel = rel.copy(), rel_vel.copy()
        rel[sw] = sw0 + (rel[ph.stance] - st0)
        rel_vel[sw] = rel_vel[ph.stance]
        return rel, rel_vel

    def step(self, observation: Observation) -> Command:
        robot = self.robot
        q, v = observation.q, observation.v
        tg, mode = self._gait_time(observation.t)
        rel, rel_vel, ph = self.gait.targets(tg)
        w_off, dw_off = self._offset_weights(tg)
        w_end, dw_end = self._end_weight(tg) if mode == "walk" or tg > 0.0 else (0.0, 0.0)
        rel = rel + w_off[:, None] * self.start_offset + w_end * self.end_offset
        rel_vel = rel_vel + dw_off[:, None] * self.start_offset + dw_end * self.end_offset
        if mode == "stand":
            rel_vel = np.zeros_like(rel_vel)
        if ph.cycle != self.cycle:  # a new step: the new stance foot is the pivot
            self.cycle = ph.cycle
            self.stance_foot = observation.foot_position[ph.stance].copy()
            self.support_x = float(observation.foot_position[:, 0].mean())
            self.touchdown = None
        if mode == "walk":
            rel, rel_vel = self._early_touchdown(observation, ph, rel, rel_vel)

        # body reference x_r from the stance curve: p_B = c - (l_1 + B_st(s))
        leg = robot.params.legs[ph.stance]
        bez, dbez, ddbez = self.gait.stance_curve(ph.s)
        off = self.start_offset[ph.stance, [0, 2]]
        off_end = self.end_offset[ph.stance, [0, 2]]
        bez = bez + w_off[ph.stance] * off + w_end * off_end
        dbez = dbez + dw_off[ph.stance] * off + dw_end * off_end
        if mode == "stand":
            dbez, ddbez = np.zeros(2), np.zeros(2)
        x_r = self.stance_foot - np.array([leg.l1[0] + bez[0], 0.0, leg.l1[2] + bez[1]])
        v_r = -np.array([dbez[0], 0.0, dbez[1]])
        a_r = -np.array([ddbez[0], 0.0, ddbez[1]])
        x_r[1] = 0.0
        x_gait = x_r.copy()  # the body position the gait's foot targets imply
        if mode == "stand" and self.stand_reference == "support":
            # the whole-body CoM over the middle of the feet: balanced without thrust
            com = pin.centerOfMass(robot.model, self.data, q)
            x_r[0] = self.support_x - (float(com[0]) - float(q[0]))
        x_r += self._reference_offset(observation.t)

        # body state (base origin = body CoM), world frame
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        p_b = q[:3]
        v_b = rot @ v[:3]
        loads = np.maximum(observation.foot_force[:, 2], 0.0)
        share = loads / loads.sum() if loads.sum() > 1.0 else np.eye(2)[ph.stance]
        pivot = self.stance_foot
        if mode == "stand":
            # double support: the feet carry the weight straight up (no pendulum about the
            # centre of pressure, which would push the body further over the loaded foot);
            # the thrust does the horizontal part, as in the standing controller
            pivot = np.array([p_b[0], p_b[1], float(observation.foot_position[:, 2].mean())])

        self.feet_now = observation.foot_position
        self._mode, self._stance = mode, ph.stance
        self.feet_force_now = observation.foot_force
        # applied reference: the ERG's (at its own rate, held between), or x_r itself
        if self.use_erg:
            if self.ticks % self.erg_every == 0 or self.x_w is None:
                self._erg_update(p_b, v_b, pivot, x_r, v_r, a_r, share)
            assert self.x_w is not None
            x_w = self.x_w
        else:
            x_w = x_r
        self.ticks += 1
        vl = self.vlip.command(p_b, v_b, pivot, x_w, v_r, a_r)
        # the support feet follow the applied reference: shift their targets by x_w - x_gait
        shift = np.array([x_w[0] - x_gait[0], 0.0, x_w[2] - x_gait[2]])
        if np.any(shift):
            rel = rel.copy()
            for k in range(2):  # standing: both feet; walking: the stance foot
                if mode == "stand" or k == ph.stance:
                    rel[k] -= shift

        # IK and joint references; each solve starts where the last tick's joint rates
        # lead (one Gauss-Newton iteration fewer than from the last solution)
        foot_targets = _foot_targets_torso(robot, rel)
        q_ref = np.zeros(robot.nv - 6)
        qd_ref = np.zeros(robot.nv - 6)
        unreachable = 0
        for k, sl in enumerate(self.leg_slices):
            guess = self.ik_joints[k] + self._tick * self.ik_rates[k]
            res = self.ik.solve(k, foot_targets[k], guess)
            self.ik_joints[k] = res.joints
            self.leg_jacobians[k] = res.jacobian
            unreachable += not res.reachable
            q_ref[sl] = res.joints
            try:
                qd_ref[sl] = solve3(res.jacobian, rel_vel[k])
            except np.linalg.LinAlgError:
                qd_ref[sl] = 0.0
            self.ik_rates[k] = qd_ref[sl]

        # static feed-forward: gravity, and the feet carrying the predicted GRF, shared by
        # their measured normal loads (so the hand-over at a step boundary is smooth)
        data = self.data
        tau_ff = pin.computeGeneralizedGravity(robot.model, data, q).copy()
        for k in range(2):
            if share[k] <= 0.0:
                continue
            jac = pin.computeFrameJacobian(
                robot.model, data, q, robot.foot_ids[k], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3]
            tau_ff -= share[k] * (jac.T @ vl.leg_force)
        # the joint PD runs in the loop's servo, every simulation step (JointTargets)
        targets = JointTargets(q_ref, qd_ref, self.kp_vec, self.kd_vec)

        thrust = np.zeros((self.n_thrusters, 3))
        if self.use_thrust:
            thrust[:] = vl.thrust / self.n_thrusters  # eq:thruster_walking, central part
        return Command(
            joint_torques=tau_ff[6:],
            joint_targets=targets,
            thrust=thrust,
            mode=mode,
            signals={
                "x_r": x_r,
                "x_w": x_w,
                "p_B": p_b,
                "cycle": float(ph.cycle),
                "stance": float(ph.stance),
                "vlip_lambda": vl.lam,
                "vlip_grf": vl.leg_force,
                "ik_unreachable": float(unreachable),
                **self.erg_signals,
            },
        )
