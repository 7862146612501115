"""Thruster-assisted walking: Bezier gait, Pinocchio IK, joint tracking, VLIP thrust.

Each tick:

1. the step clock (:class:`~harpy_control.walking.step_clock.StepClock`) says where the walk is: a
   step ends when its swing foot touches and carries load, early or late, not on the clock;
   the new stance foot is anchored where it landed;
2. the body reference ``x_r`` (world frame) follows the stance curve about the stance
   foot's anchor (section III-A, ``p_B = c - (l_1 + B_st(s))``); the offset that keeps it
   continuous when the support switches is blended out over the step, so neither ``x_r``
   nor its rates jump;
3. with ``erg=True``, the Explicit Reference Governor (100 Hz, zero-order hold) turns
   ``x_r`` into the applied reference ``x_w`` that keeps the predicted force of every loaded
   foot in the friction pyramid of the surface under it (eq:erg_constraints), a new support
   set phased in (:class:`~harpy_control.erg.support_phase_in.SupportPhaseIn`); in single
   support the fore-aft rows are on the lean of the CoM over the point foot
   (:mod:`~harpy_control.erg.lean_constraints`), and ``x_w`` comes to rest on a boundary no
   harder than ``erg_deceleration_g``; otherwise ``x_w = x_r``. ``x_w`` is applied with
   its own rates (the part of ``x_r``'s motion it followed);
4. foot targets: a support foot's is its anchor relative to ``x_w`` with the torso upright
   (the joint PD holds the pitch); the swing foot's is the swing curve about ``x_w`` in the
   gravity-aligned frame, turned into the torso frame by the measured pitch, so it lands
   where the gait puts it. Its height is taken about ``x_r``'s, so a body the governor holds
   higher or lower still sets the foot down on time. A late foot keeps descending; the
   landing height comes from the terrain under the landing point (``Observation.terrain``);
5. the IK (:class:`LegIK`) turns the foot targets into joint angles, and their rates through
   the foot Jacobians; joint tracking is a PD with velocity feed-forward, run by the loop's
   joint servo at every simulation step (:class:`~harpy_control.control.contract.JointTargets`),
   and a static feed-forward (gravity, and the support feet's share of the VLIP's predicted
   ground force, ``g(q) - J_st^T f``);
6. the VLIP (eq:model_vlip) gives the central thrust ``u_t,c`` that tracks ``x_w``, split
   over the two thrusters as in eq:thruster_walking; the frontal stabiliser adds the
   differential part when it runs beside this controller.

Schedule: ``stand_time`` seconds of quiet standing in the gait's double-support posture,
then ``steps`` steps, then standing again. A walk that starts elsewhere (feet side by side)
starts its body reference where the body is, and lifts each foot from where it stands;
``finish = "together"`` ends with a shorter step that brings the feet side by side.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import (
    Command,
    Controller,
    JointTargets,
    Observation,
    loaded_force,
)
from harpy_control.control.registry import register_controller
from harpy_control.control.standing import standing_posture
from harpy_control.control.terrain_view import TerrainView
from harpy_control.erg.governor import ERG, ExplicitReferenceGovernor
from harpy_control.erg.grf_constraints import GRFConstraints, double_support_split_matrix
from harpy_control.erg.lean_constraints import lean_rows
from harpy_control.erg.support_phase_in import SupportPhaseIn
from harpy_control.numerics.linalg3 import inv3, solve3
from harpy_control.numerics.profiles import smoothstep
from harpy_control.robot.leg_ik import LegIK
from harpy_control.robot.model import RobotModel
from harpy_control.walking.bezier_gait import (
    PAPER_LEG_LENGTH,
    PAPER_STANCE,
    PAPER_SWING,
    BezierGait,
    leg_scale,
)
from harpy_control.walking.step_clock import StepClock, StepPhase
from harpy_control.walking.vlip import VLIP

__all__ = ["WalkingController", "gait_posture"]

_KINDS = ("hip_frontal", "hip_sagittal", "knee")
_H_ROWS = 10  # constraint rows recorded: friction pyramid and minimum load, per foot
_NO_JACOBIAN = np.zeros(0)  # a leg without a Jacobian yet, to the compiled rows


def _foot_targets_torso(robot: RobotModel, rel: np.ndarray) -> np.ndarray:
    """Gait targets (x, z relative to each pelvis point; y from the centreline) in the torso
    frame, relative to the torso origin [m]."""
    out = rel.copy()
    for k, leg in enumerate(robot.params.legs):
        out[k, 0] += leg.l1[0]
        out[k, 2] += leg.l1[2]
    return out


def _static_share(body: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """Each foot's share of the weight by statics in double support: the lever rule along
    the line between the feet in the ground plane (the body projected on it), clipped to
    [0, 1]. A foot that has just landed carries almost nothing; sharing the legs'
    feed-forward by the measured loads would keep it so."""
    d = feet[0, :2] - feet[1, :2]
    dd = float(d.dot(d))
    if dd < 1e-8:
        return np.array([0.5, 0.5])
    w0 = min(max(float((body[:2] - feet[1, :2]).dot(d)) / dd, 0.0), 1.0)
    return np.array([w0, 1.0 - w0])


def _clear_of_edges(terrain: TerrainView, x: float, y: float, margin: float) -> float:
    """How far to move a landing point along x [m] so that the surface is level within
    ``margin`` of it on either side: the smallest shift (in 5 mm steps, up to three margins,
    forward first) that keeps a point foot off a step's edge; 0 where the ground is level
    or no such point is near. The 5 mm is the search's resolution, not a robot's length
    (``margin``, the edge margin, is scaled by the leg)."""
    if margin <= 0.0:
        return 0.0
    for i in range(int(round(3.0 * margin / 0.005)) + 1):
        for shift in (0.005 * i, -0.005 * i) if i else (0.0,):
            h = terrain.height_at(x + shift, y)
            if (
                terrain.height_at(x + shift - margin, y) == h
                and terrain.height_at(x + shift + margin, y) == h
            ):
                return shift
    return 0.0


def gait_posture(
    robot: RobotModel, gait: BezierGait, t: float = 0.0, centred: bool = False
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
        design_leg_length: The leg length the gait's lengths (``swing``, ``stance``,
            ``foot_y``, ``descent_rate``, ``max_descent``, ``edge_margin``) are given for
            [m]; on a robot they are scaled by its leg length over this one
            (:func:`~harpy_control.walking.bezier_gait.leg_scale`). Default: the paper's leg, for
            which the paper's points are drawn.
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
        friction_margin: The ERG assumes this fraction of the static friction of the
            surface under each foot (``Observation.terrain.friction_at``): 0.75 leaves a
            quarter of the friction for what its model does not see (impacts, the swing
            leg's reaction, the body's pitch).
        mu: Optional cap on the friction the ERG assumes (``None``: the terrain's alone).
        min_normal_force: ``u_z,min`` per supporting foot [N].
        erg_phase_in: Time over which a new support set's rows tighten to their true
            value (:class:`~harpy_control.erg.support_phase_in.SupportPhaseIn`) [s].
        erg_lean: In single support, the ERG's fore-aft friction rows are on the lean of
            the whole-body CoM that ``x_w`` puts over the stance foot
            (:func:`~harpy_control.erg.lean_constraints.lean_rows`) instead of on the force
            predicted at the current state.
        erg_deceleration_g: The applied reference nears a constraint boundary no faster
            than a stop at this deceleration allows, and catches up with ``x_r`` changing
            its own speed by no more than it (``ExplicitReferenceGovernor.update``'s
            ``deceleration``) [g]; 0: the paper's law, which may stop it dead.
        touchdown_phase: Smallest step phase at which a touch ends the step.
        descent_rate: Speed at which a late swing foot keeps descending [m/s].
        max_descent: How far below the swing curve's end it descends at most [m].
        edge_margin: A landing point is moved fore-aft until the terrain is level this far
            on either side of it (a point foot on a step's edge slides off it) [m].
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
        design_leg_length: float = PAPER_LEG_LENGTH,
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
        friction_margin: float = 0.75,
        mu: float | None = None,
        min_normal_force: float = 5.0,
        erg_phase_in: float = 0.1,
        erg_lean: bool = True,
        erg_deceleration_g: float = 0.3,
        touchdown_phase: float = 0.5,
        descent_rate: float = 0.15,
        max_descent: float = 0.08,
        edge_margin: float = 0.04,
        reference_steps: Sequence[Sequence[float]] = (),
        stand_reference: str = "gait",
        finish: str = "gait",
        rate_hz: float | None = 1000.0,
    ) -> None:
        self.steps = int(steps)
        self.stand_time = float(stand_time)
        self.gait = BezierGait(swing, stance, period, foot_y)
        self.design_leg_length = float(design_leg_length)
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
        self.friction_margin = float(friction_margin)
        if not 0.0 < self.friction_margin <= 1.0:
            raise ValueError(f"friction_margin = {friction_margin!r} must be in (0, 1]")
        self.mu = None if mu is None else float(mu)
        self.min_normal_force = float(min_normal_force)
        self.erg_phase_in = float(erg_phase_in)
        self.erg_lean = bool(erg_lean)
        self.erg_deceleration_g = float(erg_deceleration_g)
        if not self.erg_deceleration_g >= 0.0:
            raise ValueError(f"erg_deceleration_g = {erg_deceleration_g!r} must be >= 0")
        self.touchdown_phase = float(touchdown_phase)
        self.descent_rate = float(descent_rate)
        self.max_descent = float(max_descent)
        self.edge_margin = float(edge_margin)
        # the gait's lengths as given, for a leg of design_leg_length (scaled by _fit)
        self._given = (self.gait, self.descent_rate, self.max_descent, self.edge_margin)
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
            "foot_y": self._given[0].foot_y,  # as given: for a leg of design_leg_length
            "design_leg_length": self.design_leg_length,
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
            "friction_margin": self.friction_margin,
            "mu": self.mu,
            "min_normal_force": self.min_normal_force,
            "erg_phase_in": self.erg_phase_in,
            "erg_lean": self.erg_lean,
            "erg_deceleration_g": self.erg_deceleration_g,
            "touchdown_phase": self.touchdown_phase,
            "descent_rate": self._given[1],
            "max_descent": self._given[2],
            "edge_margin": self._given[3],
            "reference_steps": [list(r) for r in self.reference_steps],
            "stand_reference": self.stand_reference,
            "finish": self.finish,
            "rate_hz": self.rate_hz,
        }

    # ------------------------------------------------------------------ set-up
    def _fit(self, robot: RobotModel) -> None:
        """The gait's lengths for ``robot``'s legs: as given, times its leg length over
        ``design_leg_length``."""
        scale = leg_scale(robot, self.design_leg_length)
        gait, descent_rate, max_descent, edge_margin = self._given
        self.gait = gait.scaled(scale)
        self.descent_rate = scale * descent_rate
        self.max_descent = scale * max_descent
        self.edge_margin = scale * edge_margin

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        self._fit(robot)
        return gait_posture(robot, self.gait, centred=self.stand_reference == "support")

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.robot = robot
        self._fit(robot)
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
        self.erg_signals: dict[str, Any] = {}
        self.phase_in = SupportPhaseIn(self.erg_phase_in)
        # the lean rows of the current stance: (foot, step), the CoM's offset from the
        # body's origin and the CoM's height over the foot when the stance began [m]
        self.lean_foot: tuple[int, int] | None = None
        self.lean_height: float | None = None
        self.lean_offset = np.zeros(3)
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
        self._rows_kernel = None  # the constraint rows compiled, beside the compiled update
        if self.erg.compiled:
            v = self.vlip
            self._rows_kernel = ERG.load().FootRows(
                v.mass, v.mask, v.kp, v.kd, v.g, v.thrust_budget, v.thrust_from == "demand",
                np.array([self.kp_vec[sl] for sl in self.leg_slices]), self.min_normal_force,
            )  # fmt: skip
        self.leg_rotation = np.eye(3)  # torso to world, at the last tick
        # the latest tick's view, for the ERG's model
        self.feet_now = observation.foot_position
        self.feet_force_now = observation.foot_force
        self.touchdown_load = 0.1 * robot.params.total_mass * robot.params.gravity
        self.loaded_force = loaded_force(robot)
        self.n_thrusters = len(robot.thruster_ids)
        self.end_offset = self._end_offset() if self.finish == "together" else np.zeros((2, 3))
        self.clock = StepClock(
            self.gait.period,
            self.steps,
            self.stand_time,
            self.gait.first_stance,
            self.touchdown_phase,
        )
        # where each foot became a support (world): the support feet's targets and the
        # stance curve are taken from it
        self.anchor = np.array(observation.foot_position, dtype=float)
        self.support_x = float(self.anchor[:, 0].mean())
        # each foot's lateral offset from the gait's foot_y (torso frame): kept while it
        # supports, blended out during its next swing (a walk may start with the feet
        # closer than the gait's, after a jump's landing)
        rot = pin.Quaternion(observation.q[6], *observation.q[3:6]).toRotationMatrix()
        local = (self.anchor - observation.q[:3]) @ rot
        self.lateral_offset = local[:, 1] - np.asarray(self.gait.foot_y)
        self.swing_offset = np.zeros(3)  # the swing foot's start, relative to the curve's
        self.step_rise = 0.0  # terrain height at the landing point over the stance foot's [m]
        self.step_shift = 0.0  # landing point moved fore-aft, clear of terrain edges [m]
        # the body reference starts where the body is; the stance curve takes over during
        # the first step (offset e, blended out)
        q = observation.q
        start = np.array([float(q[0]), 0.0, float(q[2])])
        cand, _, _ = self._stance_reference(self.gait.first_stance, 0.0, 0.0, False)
        self.ref_offset = cand - start
        self.x_r_gait = start  # the last tick's gait reference (without reference_steps)
        self.x_w: np.ndarray | None = None
        self.v_w = np.zeros(3)
        self.a_w = np.zeros(3)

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

    # ------------------------------------------------------------------ reference
    def _reference_offset(self, t: float) -> np.ndarray:
        offset = np.zeros(3)
        for t0, dx, dz in self.reference_steps:
            if t >= t0:
                offset[:] = (dx, 0.0, dz)
        return offset

    def _leg_stiffness(self, k: int) -> np.ndarray:
        """Stiffness [N/m] with which leg ``k``'s joint PD pushes the body toward its
        reference through a planted foot: ``R J^-T K_p J^-1 R^T``, world axes (``J`` the
        leg's Jacobian in the torso frame, ``R`` the torso's measured rotation)."""
        jac = self.leg_jacobians[k]
        if jac is None:
            return np.zeros((3, 3))
        try:  # square: the inverse (the pseudo-inverse only at a singular posture)
            jinv = inv3(jac)
        except np.linalg.LinAlgError:
            jinv = np.linalg.pinv(jac)
        stiff = (jinv.T * self.kp_vec[self.leg_slices[k]]) @ jinv
        rot = self.leg_rotation  # torso axes to world axes (pitch and roll included)
        return rot @ stiff @ rot.T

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

    def _constraint_rows(
        self,
        p_b: np.ndarray,
        v_b: np.ndarray,
        pivot: np.ndarray,
        x_w: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        share: np.ndarray,
        support: np.ndarray,
        carrying: np.ndarray,
        mus: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The governor's rows ``J x_w + d >= 0`` on the feet's forces: each support foot's
        friction pyramid, and ``u_z,min`` on those ``carrying``
        (:meth:`GRFConstraints.from_affine_feet` on :meth:`_foot_force_model`). Compiled
        beside the compiled governor (``kernel/erg_kernel.cpp``, ``FootRows``; held to
        :meth:`_constraint_rows_python` by ``tests/twins/test_erg_kernel.py``)."""
        if self._rows_kernel is None:
            return self._constraint_rows_python(
                p_b, v_b, pivot, x_w, v_r, a_r, share, support, carrying, mus
            )
        jacobians = [
            _NO_JACOBIAN if j is None else np.ascontiguousarray(j) for j in self.leg_jacobians
        ]
        return self._rows_kernel.rows(
            *(
                np.ascontiguousarray(a, dtype=float)
                for a in (p_b, v_b, pivot, x_w, v_r, a_r, share)
            ),
            np.ascontiguousarray(support, dtype=bool),
            np.ascontiguousarray(carrying, dtype=bool),
            *jacobians,
            np.ascontiguousarray(self.leg_rotation, dtype=float),
            np.ascontiguousarray(self.feet_now, dtype=float),
            np.ascontiguousarray(self.feet_force_now, dtype=float),
            np.ascontiguousarray(mus, dtype=float),
        )

    def _constraint_rows_python(
        self,
        p_b: np.ndarray,
        v_b: np.ndarray,
        pivot: np.ndarray,
        x_w: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        share: np.ndarray,
        support: np.ndarray,
        carrying: np.ndarray,
        mus: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_constraint_rows` in Python, the reference."""
        feet, jacobians = self._foot_force_model(p_b, v_b, pivot, x_w, v_r, a_r, share, support)
        rows = GRFConstraints.from_affine_feet(
            feet, jacobians, x_w, mus, self.min_normal_force, support, normal_rows=carrying
        )
        return rows.J, rows.d

    # ------------------------------------------------------------------ references
    def _stance_reference(
        self, stance: int, s: float, tg: float, moving: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The body position the stance curve puts the body at, relative to the stance
        foot's anchor (world frame, the torso upright), and its two rates:
        ``p_B = c - (l_1 + B_st(s))`` (the finish's end offset blended in over the last
        step). No rates while standing (``moving`` false)."""
        leg = self.robot.params.legs[stance]
        bez, dbez, ddbez = self.gait.stance_curve(s)
        w_end, dw_end = self._end_weight(tg) if tg > 0.0 else (0.0, 0.0)
        off_end = self.end_offset[stance, [0, 2]]
        bez = bez + w_end * off_end
        dbez = dbez + dw_end * off_end
        c = self.anchor[stance]
        x = np.array([c[0] - leg.l1[0] - bez[0], 0.0, c[2] - leg.l1[2] - bez[1]])
        if not moving:
            return x, np.zeros(3), np.zeros(3)
        return x, -np.array([dbez[0], 0.0, dbez[1]]), -np.array([ddbez[0], 0.0, ddbez[1]])

    def _body_reference(self, ph: StepPhase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``x_r`` and its rates (world frame): the stance curve about the stance foot's
        anchor, minus the offset ``e`` that made it continuous when the step began, blended
        out over the step with a quintic smoothstep (zero rate and curvature at both ends,
        so neither ``x_r`` nor its rates jump at a support switch)."""
        period = self.gait.period
        tg = (ph.cycle + ph.s) * period
        moving = ph.mode == "walk"
        x, v, a = self._stance_reference(ph.stance, ph.s, tg, moving)
        _, f, df, ddf = smoothstep(ph.s) if moving else (0.0, 0.0, 0.0, 0.0)
        e = self.ref_offset
        x = x - (1.0 - f) * e
        if moving:
            v = v + (df / period) * e
            a = a + (ddf / period**2) * e
        return x, v, a

    def _start_step(self, observation: Observation, ph: StepPhase) -> None:
        """A step begins (a touchdown, or the walk's start): the new stance foot is
        anchored where it is, the body reference's offset is set so that ``x_r`` goes on
        from where it was, and the new swing foot's start and landing height are set."""
        st, sw = ph.stance, ph.swing
        self.anchor[st] = observation.foot_position[st]
        self.support_x = float(observation.foot_position[:, 0].mean())
        if ph.cycle > 0:  # the foot that landed swung onto the gait's foot_y
            self.lateral_offset[st] = 0.0
        tg = (ph.cycle + ph.s) * self.gait.period
        cand, _, _ = self._stance_reference(st, 0.0, tg, False)
        self.ref_offset = cand - self.x_r_gait
        if ph.mode != "walk":
            return
        # the swing foot lifts from its support target: that offset from the swing curve's
        # start is blended out during the swing
        x_w = self.x_w if self.x_w is not None else self.x_r_gait
        here = self._support_target(sw, x_w)
        curve, _ = self._swing_curve(sw, 0.0, tg)
        self.swing_offset = here - curve
        # where the foot will land (the curve's end about the stance curve's end), and the
        # terrain's height there over the height under the stance foot
        leg = self.robot.params.legs[sw]
        end_body, _, _ = self._stance_reference(st, 1.0, tg + self.gait.period, False)
        land_x = float(end_body[0] + leg.l1[0] + self.gait.swing.points[4][0])
        land_y = float(self.anchor[sw, 1])
        terrain = observation.terrain
        self.step_shift = _clear_of_edges(terrain, land_x, land_y, self.edge_margin)
        self.step_rise = terrain.height_at(land_x + self.step_shift, land_y) - terrain.height_at(
            float(self.anchor[st, 0]), float(self.anchor[st, 1])
        )

    def _support_target(self, k: int, x_w: np.ndarray) -> np.ndarray:
        """A support foot's target relative to its pelvis point (gait coordinates, torso
        upright): where its anchor is relative to the applied body reference; laterally at
        the gait's ``foot_y`` plus the offset it started the walk with."""
        leg = self.robot.params.legs[k]
        c = self.anchor[k]
        lateral = self.gait.foot_y[k] + float(self.lateral_offset[k])
        return np.array([c[0] - x_w[0] - leg.l1[0], lateral, c[2] - x_w[2] - leg.l1[2]])

    def _swing_curve(self, k: int, s: float, tg: float) -> tuple[np.ndarray, np.ndarray]:
        """The swing curve of leg ``k`` at phase ``s`` (with the finish's end offset) and its
        rate, relative to the pelvis point (gait coordinates)."""
        period = self.gait.period
        xz = self.gait.swing.position(s)
        dxz = self.gait.swing.derivative(s) / period
        w_end, dw_end = self._end_weight(tg) if tg > 0.0 else (0.0, 0.0)
        pos = np.array([xz[0], self.gait.foot_y[k], xz[1]]) + w_end * self.end_offset[k]
        vel = np.array([dxz[0], 0.0, dxz[1]]) + dw_end * self.end_offset[k]
        return pos, vel

    def _swing_target(self, ph: StepPhase) -> tuple[np.ndarray, np.ndarray]:
        """The swing foot's target relative to its pelvis point and its rate (gait
        coordinates): the swing curve, its start offset blended out, the landing
        height's change blended in, and, once the curve has ended without a touchdown,
        a steady descent."""
        period = self.gait.period
        tg = (ph.cycle + ph.s) * period
        pos, vel = self._swing_curve(ph.swing, ph.s, tg)
        _, f, df, _ = smoothstep(ph.s)
        pos = pos + (1.0 - f) * self.swing_offset
        vel = vel - (df / period) * self.swing_offset
        pos[2] += f * self.step_rise
        vel[2] += (df / period) * self.step_rise
        pos[0] += f * self.step_shift
        vel[0] += (df / period) * self.step_shift
        if ph.late > 0.0:
            depth = self.descent_rate * ph.late
            if depth < self.max_descent:
                vel[2] -= self.descent_rate
            pos[2] -= min(depth, self.max_descent)
        return pos, vel

    # ------------------------------------------------------------------ governor
    def _erg_update(
        self,
        observation: Observation,
        mode: str,
        stance: int,
        p_b: np.ndarray,
        v_b: np.ndarray,
        pivot: np.ndarray,
        x_r: np.ndarray,
        v_r: np.ndarray,
        a_r: np.ndarray,
        share: np.ndarray,
    ) -> None:
        """One ERG step on the GRF constraints of every loaded foot (eq:erg_constraints):
        the friction pyramid of each foot that carries load or is scheduled to, with the
        friction of the surface under it; ``u_z,min`` on the feet that must carry the body
        (the stance foot, both while standing). A new support set is phased in
        (:class:`SupportPhaseIn`)."""
        start = time.perf_counter()
        if self.x_w is None:
            self.x_w = x_r.copy()
        x_w = self.x_w
        contact = observation.foot_contact
        forces = observation.foot_force
        floor = self.loaded_force  # a foot above it is loaded: the ERG governs it
        loaded = np.array([bool(contact[k]) and forces[k, 2] > floor for k in range(2)])
        carrying = np.ones(2, bool) if mode == "stand" else np.arange(2) == stance
        support = loaded | carrying
        mus = self._assumed_friction(observation)
        J, d0 = self._constraint_rows(p_b, v_b, pivot, x_w, v_r, a_r, share, support, carrying, mus)
        if self.erg_lean and mode == "walk" and int(support.sum()) == 1:
            # one point foot: its force leans as the whole-body CoM over it, whatever the
            # thrust; its fore-aft rows on the lean of the CoM that x_w puts over its
            # anchor (lean_constraints), fixed through the stance
            k = int(np.flatnonzero(support)[0])
            c = self.anchor[k]
            if self.lean_height is None or self.lean_foot != (k, self.clock.cycle):
                self.lean_foot = (k, self.clock.cycle)
                com = pin.centerOfMass(self.robot.model, self.data, observation.q)
                self.lean_offset = np.array([com[0] - p_b[0], 0.0, com[2] - p_b[2]])
                self.lean_height = float(x_w[2] + self.lean_offset[2] - c[2])
            weight = self.robot.params.total_mass * self.robot.params.gravity
            lj, ld = lean_rows(float(mus[k]), c, self.lean_offset, weight, self.lean_height)
            J, d0 = J.copy(), d0.copy()
            J[0:2], d0[0:2] = lj, ld
        key = (tuple(support.tolist()), tuple(carrying.tolist()))
        h_now = J.dot(x_w) + d0
        slack = self.phase_in.slack(observation.t, key, h_now, self.min_normal_force)
        d = d0 + slack
        # x_w comes to rest on a boundary and catches up with x_r no harder than this
        brake = self.erg_deceleration_g * self.robot.params.gravity or None
        res = self.erg.update(x_w, x_r, J, d, x_r_rate=v_r, deceleration=brake)
        # the applied reference's rates: the part of the desired reference's motion that
        # it followed (the governor's own slow correction toward x_r is not fed forward)
        self.v_w = res.carried * v_r
        self.a_w = res.carried * a_r
        self.x_w = res.x_w
        elapsed = (time.perf_counter() - start) * 1e6
        # fixed slots for the record: 5 rows per foot (4 friction, 1 load), NaN if absent
        h_r = np.full(_H_ROWS, np.nan)
        h_w = np.full(_H_ROWS, np.nan)
        h_w_raw = np.full(_H_ROWS, np.nan)
        slots = [5 * k + j for k in range(2) if support[k] for j in range(5 if carrying[k] else 4)]
        h_r[slots] = res.h_r
        h_w[slots] = res.h_w
        h_w_raw[slots] = res.h_w - slack  # the same rows without the phase-in's slack
        self.erg_signals = {
            "h_r": h_r,
            "h_w": h_w,
            "h_w_raw": h_w_raw,
            "h_slack": float(slack.max(initial=0.0)),
            "erg_mu": mus,
            "erg_branch": float(res.branch.code),
            "erg_us": elapsed,
            "erg_support_changed": float(self.phase_in.started == observation.t),
        }

    def _assumed_friction(self, observation: Observation) -> np.ndarray:
        """The friction coefficient the ERG assumes under each foot: the margin times the
        static friction of the surface there (capped by ``mu`` when given)."""
        out = np.empty(2)
        for k in range(2):
            x, y = float(observation.foot_position[k, 0]), float(observation.foot_position[k, 1])
            mu = self.friction_margin * observation.terrain.friction_at(x, y).mu_s
            out[k] = mu if self.mu is None else min(mu, self.mu)
        return out

    # ------------------------------------------------------------------ tick
    def step(self, observation: Observation) -> Command:
        robot = self.robot
        q, v = observation.q, observation.v
        sw_now = 1 - self.clock.stance_of(self.clock.cycle)
        touched = bool(observation.foot_contact[sw_now]) and (
            observation.foot_force[sw_now, 2] > self.touchdown_load
        )
        ph = self.clock.advance(observation.t, touched)
        if ph.started:
            self._start_step(observation, ph)
        mode = ph.mode

        # body reference x_r (world frame, continuous across steps)
        x_gait, v_r, a_r = self._body_reference(ph)
        self.x_r_gait = x_gait
        x_r = x_gait.copy()
        if mode == "stand" and self.stand_reference == "support":
            # the whole-body CoM over the middle of the feet: balanced without thrust
            com = pin.centerOfMass(robot.model, self.data, q)
            x_r[0] = self.support_x - (float(com[0]) - float(q[0]))
        x_r += self._reference_offset(observation.t)

        # body state (base origin = body CoM), world frame
        quat = pin.Quaternion(q[6], q[3], q[4], q[5])
        rot = quat.toRotationMatrix()
        p_b = q[:3]
        v_b = rot @ v[:3]
        loads = np.maximum(observation.foot_force[:, 2], 0.0)
        share = loads / loads.sum() if loads.sum() > self.loaded_force else np.eye(2)[ph.stance]
        pivot = self.anchor[ph.stance]
        if mode == "stand":
            share = _static_share(p_b, self.anchor)
            # double support: the feet carry the weight straight up (no pendulum about the
            # centre of pressure, which would push the body further over the loaded foot);
            # the thrust does the horizontal part, as in the standing controller
            pivot = np.array([p_b[0], p_b[1], float(observation.foot_position[:, 2].mean())])

        self.feet_now = observation.foot_position
        self.feet_force_now = observation.foot_force
        self.leg_rotation = rot
        # applied reference: the ERG's (at its own rate, held between), or x_r itself
        if self.use_erg:
            if self.ticks % self.erg_every == 0 or self.x_w is None:
                self._erg_update(
                    observation, mode, ph.stance, p_b, v_b, pivot, x_r, v_r, a_r, share
                )
            assert self.x_w is not None
            x_w, v_w, a_w = self.x_w, self.v_w, self.a_w
        else:
            x_w, v_w, a_w = x_r, v_r, a_r
        self.ticks += 1
        vl = self.vlip.command(p_b, v_b, pivot, x_w, v_w, a_w)

        # foot targets, torso frame, relative to the torso origin: the support feet where
        # their anchors are relative to the applied reference (torso upright: the joints
        # hold the pitch); the swing foot on its curve in the gravity-aligned frame, turned
        # into the torso frame by the measured pitch so that it lands where the gait puts it
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q[6] * q[4] - q[5] * q[3]))))
        cp, sp = math.cos(pitch), math.sin(pitch)
        targets = np.zeros((2, 3))
        rates = np.zeros((2, 3))
        for k, leg in enumerate(robot.params.legs):
            if mode == "walk" and k == ph.swing:
                rel, rel_vel = self._swing_target(ph)
                if self.use_erg:
                    # the curve's height is relative to the body at x_r: where the governor
                    # holds the body higher or lower, the foot still lands on the ground
                    _, f, df, _ = smoothstep(ph.s)
                    lag = x_r[2] - x_w[2]
                    rel[2] += f * lag
                    rel_vel[2] += (df / self.gait.period) * lag + f * (v_r[2] - v_w[2])
                # planned about the applied reference, so it lands where the gait puts it
                # in the world whatever the body's tracking error
                u = np.array(
                    [
                        x_w[0] - p_b[0] + leg.l1[0] + rel[0],
                        rel[1],
                        x_w[2] - p_b[2] + leg.l1[2] + rel[2],
                    ]
                )
                # R_y(pitch)^T u: the gait frame's vector in torso axes
                targets[k] = (cp * u[0] - sp * u[2], u[1], sp * u[0] + cp * u[2])
                dx, dz = rel_vel[0], rel_vel[2]
                rates[k] = (cp * dx - sp * dz, 0.0, sp * dx + cp * dz)
            else:
                rel = self._support_target(k, x_w)
                targets[k] = (rel[0] + leg.l1[0], rel[1], rel[2] + leg.l1[2])
                rates[k] = (-v_w[0], 0.0, -v_w[2])

        # IK and joint references; each solve starts where the last tick's joint rates
        # lead (one Gauss-Newton iteration fewer than from the last solution)
        q_ref = np.zeros(robot.nv - 6)
        qd_ref = np.zeros(robot.nv - 6)
        unreachable = 0
        for k, sl in enumerate(self.leg_slices):
            guess = self.ik_joints[k] + self._tick * self.ik_rates[k]
            res = self.ik.solve(k, targets[k], guess)
            self.ik_joints[k] = res.joints
            self.leg_jacobians[k] = res.jacobian
            unreachable += not res.reachable
            q_ref[sl] = res.joints
            try:
                qd_ref[sl] = solve3(res.jacobian, rates[k])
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
        joint_targets = JointTargets(q_ref, qd_ref, self.kp_vec, self.kd_vec)

        thrust = np.zeros((self.n_thrusters, 3))
        if self.use_thrust:
            thrust[:] = vl.thrust / self.n_thrusters  # eq:thruster_walking, central part
        return Command(
            joint_torques=tau_ff[6:],
            joint_targets=joint_targets,
            thrust=thrust,
            mode=mode,
            signals={
                "x_r": x_r,
                "x_w": x_w,
                "v_w": v_w,
                "p_B": p_b,
                "cycle": float(ph.cycle),
                "stance": float(ph.stance),
                "step_phase": ph.s,
                "late_s": ph.late,
                "vlip_lambda": vl.lam,
                "vlip_grf": vl.leg_force,
                "ik_unreachable": float(unreachable),
                **self.erg_signals,
            },
        )
