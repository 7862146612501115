"""Thruster-assisted walking: Bezier gait, Pinocchio IK, joint tracking, VLIP thrust.

Each tick (:meth:`WalkingController.step`; the method of each stage in brackets):

1. the step clock (:class:`~harpy_control.walking.step_clock.StepClock`) says where the walk is: a
   step ends when its swing foot touches and carries load, early or late, not on the clock;
   the new stance foot is anchored where it landed (``_schedule``);
2. the body reference ``x_r`` (world frame) follows the stance curve about the stance
   foot's anchor (section III-A, ``p_B = c - (l_1 + B_st(s))``); the offset that keeps it
   continuous when the support switches is blended out over the step, so neither ``x_r``
   nor its rates jump (``_body_reference``; the measured body: ``_body_state``);
3. with ``erg=True``, the Explicit Reference Governor (100 Hz, zero-order hold) turns
   ``x_r`` into the applied reference ``x_w`` that keeps the predicted force of every loaded
   foot in the friction pyramid of the surface under it (eq:erg_constraints), a new support
   set phased in (:class:`~harpy_control.erg.support_phase_in.SupportPhaseIn`); in single
   support the fore-aft rows are on the lean of the CoM over the point foot
   (:mod:`~harpy_control.erg.lean_constraints`), and ``x_w`` comes to rest on a boundary no
   harder than ``erg_deceleration_g``; otherwise ``x_w = x_r``. ``x_w`` is applied with
   its own rates (the part of ``x_r``'s motion it followed) (``_applied_reference``);
4. foot targets: a support foot's is its anchor relative to ``x_w`` with the torso upright
   (the joint PD holds the pitch); the swing foot's is the swing curve about ``x_w`` in the
   gravity-aligned frame, turned into the torso frame by the measured pitch, so it lands
   where the gait puts it. Its height is taken about ``x_r``'s, so a body the governor holds
   higher or lower still sets the foot down on time. A late foot keeps descending; the
   landing height comes from the terrain under the landing point (``Observation.terrain``)
   (``_foot_targets``);
5. the IK (:class:`LegIK`) turns the foot targets into joint angles, and their rates through
   the foot Jacobians (``_joint_references``); joint tracking is a PD with velocity
   feed-forward, run by the loop's joint servo at every simulation step
   (:class:`~harpy_control.control.contract.JointTargets`), and a static feed-forward
   (gravity, and the support feet's share of the VLIP's predicted ground force,
   ``g(q) - J_st^T f``) (``_feedforward``);
6. the VLIP (eq:model_vlip) gives the central thrust ``u_t,c`` that tracks ``x_w``, split
   over the two thrusters as in eq:thruster_walking; the frontal stabiliser adds the
   differential part when it runs beside this controller (``step``; the record's signals:
   ``_signals``).

Schedule: ``stand_time`` seconds of quiet standing in the gait's double-support posture,
then ``steps`` steps, then standing again. A walk that starts elsewhere (feet side by side)
starts its body reference where the body is, and lifts each foot from where it stands;
``finish = "together"`` ends with a shorter step that brings the feet side by side. The
parameters: :class:`~harpy_control.walking.params.WalkingParams`.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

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
from harpy_control.control.terrain_view import TerrainView
from harpy_control.control.thrust_lead import LagCompensator
from harpy_control.erg.governor import ERG, ERGStep, ExplicitReferenceGovernor
from harpy_control.erg.grf_constraints import GRFConstraints, double_support_split_matrix
from harpy_control.erg.lean_constraints import lean_rows, moment_rows
from harpy_control.erg.projection import nearest_feasible
from harpy_control.erg.support_phase_in import SupportPhaseIn
from harpy_control.numerics.linalg3 import inv3, solve3
from harpy_control.numerics.profiles import smoothstep
from harpy_control.robot.leg_ik import LegIK
from harpy_control.robot.model import LegGeometry, RobotModel
from harpy_control.robot.thrusters import lift_into_cone, project_to_cone
from harpy_control.walking.bezier_gait import BezierGait, leg_scale
from harpy_control.walking.params import WalkingParams
from harpy_control.walking.step_clock import StepClock, StepPhase
from harpy_control.walking.vlip import VLIP, VLIPCommand

__all__ = ["GOVERNED_MODES", "WalkingController", "gait_posture"]

GOVERNED_MODES = ("walk", "stand")
"""The modes of this controller (the record's ``mode``): its governor runs in every one, with
``erg`` on; a record's friction figures against the governor's assumption are taken there."""

_KINDS = ("hip_frontal", "hip_sagittal", "knee")
_H_ROWS = 10  # constraint rows recorded: friction pyramid and minimum load, per foot
_NO_JACOBIAN = np.zeros(0)  # a leg without a Jacobian yet, to the compiled rows


def _predicted_forces(
    model: tuple[np.ndarray, np.ndarray],
    fore_aft: tuple[float, np.ndarray] | None,
    step: np.ndarray,
    support: np.ndarray,
) -> np.ndarray:
    """Each governed foot's force (2, 3) as the governor's model predicts it once the
    applied reference has moved by ``step`` (NaN for the feet it does not govern): the
    anchored model's (``model``: the forces and their Jacobians); in single support with
    the moment rows, the fore-aft part theirs (``fore_aft``: its value and gradient)."""
    feet, jac = model
    out = np.full((2, 3), np.nan)
    for k in range(2):
        if support[k]:
            out[k] = feet[k] + jac[k] @ step
    if fore_aft is not None:
        k = int(np.flatnonzero(support)[0])
        out[k, 0] = fore_aft[0] + float(fore_aft[1] @ step)
    return out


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


def _blocking_obstacle(
    terrain: TerrainView, x_from: float, x_to: float, y: float, margin: float
) -> str | None:
    """The name of the first obstacle (not a walkable tread) that a foot swinging from
    ``x_from`` to land at ``x_to`` at lateral ``y`` would land on or run into, its extent
    widened by ``margin`` fore and aft [m] (the foot's and shank's clearance); ``None``."""
    lo, hi = min(x_from, x_to), max(x_from, x_to)
    for box in terrain.obstacles:
        if box.walkable or not box.lower[1] <= y <= box.upper[1]:
            continue
        if box.lower[0] - margin <= hi and lo <= box.upper[0] + margin:
            return box.name
    return None


def gait_posture(
    robot: RobotModel,
    gait: BezierGait,
    t: float = 0.0,
    centred: bool = False,
    backend: str | None = None,
) -> np.ndarray:
    """Joint angles of the gait's posture at gait time ``t`` (default: the double-support
    posture at a step boundary) [rad]; ``centred`` moves the body fore-aft until the
    whole-body CoM is over the middle of the feet. ``backend``: the IK's
    (:class:`~harpy_control.robot.leg_ik.LegIK`)."""
    ik = LegIK(robot, backend=backend)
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


class Reference(NamedTuple):
    """A body reference and its two rates, world frame.

    Attributes:
        x: Position of the body (the base origin, the body CoM) [m].
        v: Its velocity [m/s].
        a: Its acceleration [m/s^2].
    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray


LEG_KEEPS = 0.25
"""The share of its load a leg keeps where the walking thrust is lifted into its
thrusters' cone (:meth:`WalkingController._thrust_in_cone`): on ``walk`` with a 30 deg cone
a floor of ``u_z,min`` (5 N) alone let the stance foot carry 4 N and the walk fell at 1.2 s;
half of it cut so much of the fore-aft thrust that it fell at 1.0 s; a quarter walks all
13 steps without a slip."""


class BodyState(NamedTuple):
    """The measured body at one tick, world frame, and the support the VLIP works on.

    Attributes:
        rotation: Torso to world rotation (the measured base orientation).
        p_b: Body position (base origin = body CoM) [m].
        v_b: Body velocity [m/s].
        share: Each foot's share (2,) of the legs' load, summing to 1.
        pivot: The point the VLIP's leg force acts from [m]: the stance foot's anchor, or
            while standing the point between the feet straight under the body.
    """

    rotation: np.ndarray
    p_b: np.ndarray
    v_b: np.ndarray
    share: np.ndarray
    pivot: np.ndarray


class FootTargets(NamedTuple):
    """Each foot's target in the torso frame, relative to the torso origin.

    Attributes:
        positions: Targets (2, 3), left then right [m].
        rates: Their rates (2, 3) [m/s].
    """

    positions: np.ndarray
    rates: np.ndarray


class JointReferences(NamedTuple):
    """The joint servo's references, from the IK.

    Attributes:
        q: Joint angles (nv - 6,) [rad].
        qd: Joint rates (nv - 6,) [rad/s].
        unreachable: How many legs' targets were out of reach.
    """

    q: np.ndarray
    qd: np.ndarray
    unreachable: int


@register_controller
class WalkingController(Controller):
    """Walk with the Bezier gait, tracking joints and the VLIP body reference.

    Takes the fields of :class:`~harpy_control.walking.params.WalkingParams` as keywords
    (their meaning, units and defaults are documented there), checked and normalised into
    :attr:`params`; :meth:`parameters` reports them. In brief:

    * the schedule: ``steps``, ``stand_time``, ``stand_reference``, ``finish``,
      ``rate_hz``;
    * the gait: ``period``, ``swing``, ``stance``, ``foot_y``, ``design_leg_length``,
      ``touchdown_phase``, ``descent_rate``, ``max_descent``, ``edge_margin``;
    * the tracking: ``kp``, ``kd`` (joints), ``vlip_kp``, ``vlip_kd``, ``thrust``,
      ``thrust_from``, ``thrust_budget`` (the VLIP);
    * the governor: ``erg``, ``erg_alpha``, ``erg_rate_hz``, ``friction_margin``, ``mu``,
      ``min_normal_force``, ``min_load_fraction``, ``erg_phase_in``, ``erg_lean``,
      ``erg_deceleration_g``;
    * ``reference_steps`` (stress tests).

    Args:
        backend: The leg IK's and the ERG update's: ``"compiled"``, ``"python"`` or
            ``"auto"``; ``None``: the environment's default (``$HARPY_IK``, ``$HARPY_ERG``;
            :mod:`harpy_control.backend`). Not a tuning parameter: not in :attr:`params`
            nor in :meth:`parameters`.
        **params: The fields of :class:`~harpy_control.walking.params.WalkingParams`.

    Attributes:
        params: The walk's parameters, normalised (its lengths as given, for a leg of
            ``design_leg_length``).
        backend: As given.
        gait: The Bezier gait, its lengths scaled to the robot's legs once
            :meth:`initial_posture` or :meth:`reset` has seen the robot.
        descent_rate: ``params.descent_rate``, scaled the same way [m/s].
        max_descent: ``params.max_descent``, scaled the same way [m].
        edge_margin: ``params.edge_margin``, scaled the same way [m].

    Raises:
        TypeError: A keyword that is not a parameter.
        ValueError: See :class:`~harpy_control.walking.params.WalkingParams`.
    """

    name = "walking"
    # what the registry and the supervisor read: the fields of WalkingParams, then backend
    __signature__ = keyword_signature(WalkingParams, BACKEND)
    #: the dataclass of its parameters (their docs: harpy_control.control.parameter_docs)
    params_type = WalkingParams

    def __init__(self, *, backend: str | None = None, **params: Any) -> None:
        self.params = parameters_from_keywords("WalkingController", WalkingParams, params)
        self.backend = check_backend(backend)
        self.rate_hz = self.params.rate_hz
        # the gait's lengths as given, for a leg of design_leg_length (scaled by _fit)
        self._given_gait = self.params.gait()
        self.gait = self._given_gait
        self.descent_rate = self.params.descent_rate
        self.max_descent = self.params.max_descent
        self.edge_margin = self.params.edge_margin

    # the parameters read on the controller itself, as before they moved into params
    @property
    def steps(self) -> int:
        """Gait cycles to walk after standing (``params.steps``)."""
        return self.params.steps

    @property
    def erg_rate_hz(self) -> float:
        """The ERG's rate [Hz] (``params.erg_rate_hz``)."""
        return self.params.erg_rate_hz

    def parameters(self) -> dict[str, Any]:
        return self.params.recorded()

    # ------------------------------------------------------------------ set-up
    def _fit(self, robot: RobotModel) -> None:
        """The gait's lengths for ``robot``'s legs: as given, times its leg length over
        ``design_leg_length``."""
        p = self.params
        scale = leg_scale(robot, p.design_leg_length)
        self.gait = self._given_gait.scaled(scale)
        self.descent_rate = scale * p.descent_rate
        self.max_descent = scale * p.max_descent
        self.edge_margin = scale * p.edge_margin

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        self._fit(robot)
        centred = self.params.stand_reference == "support"
        return gait_posture(robot, self.gait, centred=centred, backend=self.backend)

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        p = self.params
        self.robot = robot
        self._fit(robot)
        self.data = robot.model.createData()
        self.ik = LegIK(robot, backend=self.backend)
        self.vlip = VLIP(
            robot.params.total_mass,
            robot.params.gravity,
            p.vlip_kp,
            p.vlip_kd,
            thrust_from=p.thrust_from,
            thrust_budget=p.thrust_budget,
        )
        self._mask_outer = np.outer(self.vlip.mask, self.vlip.mask)
        self._tick = 1.0 / self.rate_hz if self.rate_hz else 5e-4
        weight = robot.params.total_mass * robot.params.gravity
        fraction = p.min_load_fraction
        # u_z,min per supporting foot [N]: the fraction of the weight, where one is given
        self.min_load = p.min_normal_force if fraction is None else fraction * weight
        self._reset_governor()
        self._reset_joints(robot, observation)
        self._rows_kernel = self._compiled_rows()
        self._reset_walk(robot, observation)
        self._reset_references(observation)
        self._reset_thrusters(robot)

    def _reset_thrusters(self, robot: RobotModel) -> None:
        """Each thruster's axis in the torso frame and the cone the walking thrust aims
        inside (``None``: the paper's thruster, any direction): the robot's
        :attr:`~harpy_control.robot.model.RobotModel.thruster_model`."""
        model = getattr(robot, "thruster_model", None)
        self.thrust_axes: list[np.ndarray] = []
        self.thrust_cone: float | None = None
        self.lag = None
        if model is not None and model.time_constant_s > 0.0 and robot.thruster_ids:
            self.lag = LagCompensator(model, self._tick, len(robot.thruster_ids))
        self.lift_held = 0.0
        tau = model.time_constant_s if model is not None else 0.0
        self.lift_decay = math.exp(-self._tick / tau) if tau > 0.0 else 0.0
        if model is None or model.vectoring_deg >= 180.0 or not robot.thruster_ids:
            return
        self.thrust_cone = model.aimed_half_angle
        for fid in robot.thruster_ids:  # fixed to the torso: the frame's rotation in it
            mount = np.array(robot.model.frames[fid].placement.rotation)
            self.thrust_axes.append(mount @ model.unit_axis)

    def _reset_governor(self) -> None:
        """The ERG at its own rate (a whole number of ticks), its phase-in of new support
        sets and the lean rows' state."""
        tick = self._tick
        self.erg_every = max(1, round(1.0 / (self.params.erg_rate_hz * tick)))
        self.erg = ExplicitReferenceGovernor(
            3, alpha=self.params.erg_alpha, dt=self.erg_every * tick, backend=self.backend
        )
        self.ticks = 0
        self.erg_signals: dict[str, Any] = {}
        self.erg_ticks = 0.0  # updates so far (the record's erg_tick: one value per update)
        weight = self.robot.params.total_mass * self.robot.params.gravity
        self.touchdown_load = 0.1 * weight  # the step clock's: a touch that carries this
        self.phase_in = SupportPhaseIn(self.params.erg_phase_in, self.touchdown_load, self.min_load)
        self.load_relief = 0.0  # how far the phase-in lowered a load threshold [N]
        # the lean rows of the current stance: (foot, step), the CoM's offset from the
        # body's origin and the CoM's height over the foot when the stance began [m]
        self.lean_foot: tuple[int, int] | None = None
        self.lean_height: float | None = None
        self.lean_offset = np.zeros(3)

    def _reset_joints(self, robot: RobotModel, observation: Observation) -> None:
        """The joint gains per joint, each leg's joint slice, and the IK's start: the
        measured joints, no rates, no Jacobians yet."""
        kp, kd = self.params.kp, self.params.kd
        assert kp is not None and kd is not None  # complete per-kind tables (WalkingParams)
        n = robot.nv - 6
        self.kp_vec, self.kd_vec = np.zeros(n), np.zeros(n)
        self.leg_slices = []
        for leg in robot.params.legs:
            i = leg.v_index[0] - 6
            self.leg_slices.append(slice(i, i + 3))
            for kind, vi in zip(_KINDS, leg.v_index, strict=True):
                self.kp_vec[vi - 6] = kp[kind]
                self.kd_vec[vi - 6] = kd[kind]
        self.ik_joints = [observation.q[7:][s].copy() for s in self.leg_slices]
        self.ik_rates = [np.zeros(3) for _ in self.leg_slices]  # the last joint-rate refs
        self.leg_jacobians: list[np.ndarray | None] = [None, None]

    def _compiled_rows(self) -> Any:
        """The constraint rows compiled, beside the compiled update (``None``: the Python
        rows, :meth:`_constraint_rows_python`)."""
        if not self.erg.compiled:
            return None
        module = ERG.load(self.backend)  # the one the governor's update runs on
        assert module is not None
        v = self.vlip
        return module.FootRows(
            v.mass, v.mask, v.kp, v.kd, v.g, v.thrust_budget, v.thrust_from == "demand",
            np.array([self.kp_vec[sl] for sl in self.leg_slices]), self.min_load,
        )  # fmt: skip

    def _reset_walk(self, robot: RobotModel, observation: Observation) -> None:
        """The step clock, the feet's anchors and offsets, and the loads that count."""
        self.leg_rotation = np.eye(3)  # torso to world, at the last tick
        # the latest tick's view, for the ERG's model
        self.feet_now = observation.foot_position
        self.feet_force_now = observation.foot_force
        self.loaded_force = loaded_force(robot)
        self.n_thrusters = len(robot.thruster_ids)
        together = self.params.finish == "together"
        self.end_offset = self._end_offset() if together else np.zeros((2, 3))
        self.clock = StepClock(
            self.gait.period,
            self.params.steps,
            self.params.stand_time,
            self.gait.first_stance,
            self.params.touchdown_phase,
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
        self.blocked_by: str | None = None  # the obstacle the next step would run into

    def _reset_references(self, observation: Observation) -> None:
        """The body reference starts where the body is; the stance curve takes over during
        the first step (offset e, blended out). No applied reference yet."""
        q = observation.q
        start = np.array([float(q[0]), 0.0, float(q[2])])
        at_start, _, _ = self._stance_reference(self.gait.first_stance, 0.0, 0.0, False)
        self.ref_offset = at_start - start
        self.x_r_gait = start  # the last tick's gait reference (without reference_steps)
        self.x_w: np.ndarray | None = None
        self.v_w = np.zeros(3)
        self.a_w = np.zeros(3)

    def _end_offset(self) -> np.ndarray:
        """Where the standing posture (feet side by side, the gait's lateral positions, CoM
        over them) puts each foot, relative to where the gait ends (gait coordinates)."""
        robot = self.robot
        left_y, right_y = self.gait.foot_y
        height = float(self.gait.stance.points[0][1])
        joints = standing_posture(robot, height, foot_y=(left_y, right_y), backend=self.backend)
        q = robot.configuration(joints=joints)
        feet = robot.frame_positions(q, robot.foot_ids)
        end, _, _ = self.gait.targets(self.params.steps * self.gait.period)
        out = np.zeros((2, 3))
        for k, leg in enumerate(robot.params.legs):
            actual = np.array([feet[k, 0] - leg.l1[0], feet[k, 1], feet[k, 2] - leg.l1[2]])
            out[k] = actual - end[k]
        return out

    def _end_weight(self, gait_time: float) -> tuple[float, float]:
        """Weight of the end offsets (both feet, over the last cycle) and its rate [1/s]."""
        period = self.gait.period
        steps = self.params.steps
        _, f, df, _ = smoothstep(gait_time / period - (steps - 1))
        inside = 0.0 < gait_time / period - (steps - 1) < 1.0
        return f, (df / period if inside else 0.0)

    # ------------------------------------------------------------------ reference
    def _reference_offset(self, t: float) -> np.ndarray:
        """The body reference's offset at time ``t`` [s] by ``reference_steps`` (world
        frame) [m]: the last row's whose time has come, zero before the first."""
        offset = np.zeros(3)
        for t0, dx, dz in self.params.reference_steps:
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
        beside the compiled governor (``kernel/erg/erg_kernel.cpp``, ``FootRows``; held to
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
            feet, jacobians, x_w, mus, self.min_load, support, normal_rows=carrying
        )
        return rows.J, rows.d

    # ------------------------------------------------------------------ references
    def _stance_reference(
        self, stance: int, s: float, gait_time: float, moving: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The body position the stance curve puts the body at, relative to the stance
        foot's anchor (world frame, the torso upright), and its two rates:
        ``p_B = c - (l_1 + B_st(s))`` (the finish's end offset blended in over the last
        step). No rates while standing (``moving`` false)."""
        leg = self.robot.params.legs[stance]
        bez, dbez, ddbez = self.gait.stance_curve(s)
        w_end, dw_end = self._end_weight(gait_time) if gait_time > 0.0 else (0.0, 0.0)
        off_end = self.end_offset[stance, [0, 2]]
        bez = bez + w_end * off_end
        dbez = dbez + dw_end * off_end
        c = self.anchor[stance]
        x = np.array([c[0] - leg.l1[0] - bez[0], 0.0, c[2] - leg.l1[2] - bez[1]])
        if not moving:
            return x, np.zeros(3), np.zeros(3)
        return x, -np.array([dbez[0], 0.0, dbez[1]]), -np.array([ddbez[0], 0.0, ddbez[1]])

    def _gait_reference(self, phase: StepPhase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``x_r`` and its rates (world frame): the stance curve about the stance foot's
        anchor, minus the offset ``e`` that made it continuous when the step began, blended
        out over the step with a quintic smoothstep (zero rate and curvature at both ends,
        so neither ``x_r`` nor its rates jump at a support switch)."""
        period = self.gait.period
        gait_time = (phase.cycle + phase.s) * period
        moving = phase.mode == "walk"
        x, v, a = self._stance_reference(phase.stance, phase.s, gait_time, moving)
        _, f, df, ddf = smoothstep(phase.s) if moving else (0.0, 0.0, 0.0, 0.0)
        e = self.ref_offset
        x = x - (1.0 - f) * e
        if moving:
            v = v + (df / period) * e
            a = a + (ddf / period**2) * e
        return x, v, a

    def _start_step(self, observation: Observation, phase: StepPhase) -> None:
        """A step begins (a touchdown, or the walk's start): the new stance foot is
        anchored where it is, the body reference's offset is set so that ``x_r`` goes on
        from where it was, and the new swing foot's start and landing height are set."""
        stance, swing = phase.stance, phase.swing
        self.anchor[stance] = observation.foot_position[stance]
        self.support_x = float(observation.foot_position[:, 0].mean())
        if phase.cycle > 0:  # the foot that landed swung onto the gait's foot_y
            self.lateral_offset[stance] = 0.0
        gait_time = (phase.cycle + phase.s) * self.gait.period
        at_start, _, _ = self._stance_reference(stance, 0.0, gait_time, False)
        self.ref_offset = at_start - self.x_r_gait
        if phase.mode != "walk":
            return
        # the swing foot lifts from its support target: that offset from the swing curve's
        # start is blended out during the swing
        x_w = self.x_w if self.x_w is not None else self.x_r_gait
        here = self._support_target(swing, x_w)
        curve, _ = self._swing_curve(swing, 0.0, gait_time)
        self.swing_offset = here - curve
        # where the foot will land (the curve's end about the stance curve's end), and the
        # terrain's height there over the height under the stance foot
        leg = self.robot.params.legs[swing]
        end_body, _, _ = self._stance_reference(stance, 1.0, gait_time + self.gait.period, False)
        land_x = float(end_body[0] + leg.l1[0] + self.gait.swing.points[4][0])
        land_y = float(self.anchor[swing, 1])
        terrain = observation.terrain
        self.step_shift = _clear_of_edges(terrain, land_x, land_y, self.edge_margin)
        self.step_rise = terrain.height_at(land_x + self.step_shift, land_y) - terrain.height_at(
            float(self.anchor[stance, 0]), float(self.anchor[stance, 1])
        )
        self.blocked_by = _blocking_obstacle(
            terrain, float(self.anchor[swing, 0]), land_x + self.step_shift, land_y,
            2.0 * self.edge_margin,
        )  # fmt: skip

    def _support_target(self, k: int, x_w: np.ndarray) -> np.ndarray:
        """A support foot's target relative to its pelvis point (gait coordinates, torso
        upright): where its anchor is relative to the applied body reference; laterally at
        the gait's ``foot_y`` plus the offset it started the walk with."""
        leg = self.robot.params.legs[k]
        c = self.anchor[k]
        lateral = self.gait.foot_y[k] + float(self.lateral_offset[k])
        return np.array([c[0] - x_w[0] - leg.l1[0], lateral, c[2] - x_w[2] - leg.l1[2]])

    def _swing_curve(self, k: int, s: float, gait_time: float) -> tuple[np.ndarray, np.ndarray]:
        """The swing curve of leg ``k`` at phase ``s`` (with the finish's end offset) and its
        rate, relative to the pelvis point (gait coordinates)."""
        period = self.gait.period
        xz = self.gait.swing.position(s)
        dxz = self.gait.swing.derivative(s) / period
        w_end, dw_end = self._end_weight(gait_time) if gait_time > 0.0 else (0.0, 0.0)
        pos = np.array([xz[0], self.gait.foot_y[k], xz[1]]) + w_end * self.end_offset[k]
        vel = np.array([dxz[0], 0.0, dxz[1]]) + dw_end * self.end_offset[k]
        return pos, vel

    def _swing_target(self, phase: StepPhase) -> tuple[np.ndarray, np.ndarray]:
        """The swing foot's target relative to its pelvis point and its rate (gait
        coordinates): the swing curve, its start offset blended out, the landing
        height's change blended in, and, once the curve has ended without a touchdown,
        a steady descent."""
        period = self.gait.period
        gait_time = (phase.cycle + phase.s) * period
        pos, vel = self._swing_curve(phase.swing, phase.s, gait_time)
        _, f, df, _ = smoothstep(phase.s)
        pos = pos + (1.0 - f) * self.swing_offset
        vel = vel - (df / period) * self.swing_offset
        pos[2] += f * self.step_rise
        vel[2] += (df / period) * self.step_rise
        pos[0] += f * self.step_shift
        vel[0] += (df / period) * self.step_shift
        if phase.late > 0.0:
            depth = self.descent_rate * phase.late
            if depth < self.max_descent:
                vel[2] -= self.descent_rate
            pos[2] -= min(depth, self.max_descent)
        return pos, vel

    # ------------------------------------------------------------------ governor
    def _erg_update(
        self, observation: Observation, phase: StepPhase, body: BodyState, desired: Reference
    ) -> None:
        """One ERG step on the GRF constraints of every loaded foot (eq:erg_constraints):
        the friction pyramid of each foot that carries load or is scheduled to, with the
        friction of the surface under it; a minimum load on the feet that must carry the
        body (the stance foot, both while standing). A new support set is phased in
        (:class:`SupportPhaseIn`: the load threshold of a new carrying foot rises from the
        touchdown threshold, and within the window the applied reference moves to where
        the rows hold). Sets the held applied reference (``x_w``, ``v_w``, ``a_w``), the
        governor's predicted foot forces and its signals."""
        start = time.perf_counter()
        x_r, v_r, a_r = desired
        if self.x_w is None:
            self.x_w = x_r.copy()
        x_before = self.x_w
        support, carrying = self._erg_support(observation, phase)
        self.phase_in.update(observation.t, support, carrying)
        mus = self._assumed_friction(observation)
        model = self._foot_force_model(
            body.p_b, body.v_b, body.pivot, x_before, v_r, a_r, body.share, support
        )
        J, d = self._enforced_rows(observation, body, desired, support, carrying, mus, model)
        fore_aft = None
        if self.params.erg_lean and phase.mode == "walk" and int(support.sum()) == 1:
            J, d, fore_aft = self._single_support_rows(
                observation, body, desired, support, mus, model, J, d
            )
        x_w, shift = self._phase_in_reference(observation.t, J, d, x_before)
        # x_w comes to rest on a boundary and catches up with x_r no harder than this
        brake = self.params.erg_deceleration_g * self.robot.params.gravity or None
        res = self.erg.update(x_w, x_r, J, d, x_r_rate=v_r, deceleration=brake)
        # the applied reference's rates: the part of the desired reference's motion that
        # it followed (the governor's own slow correction toward x_r is not fed forward)
        self.v_w = res.carried * v_r
        self.a_w = res.carried * a_r
        self.x_w = res.x_w
        predicted = _predicted_forces(model, fore_aft, res.x_w - x_before, support)
        elapsed = (time.perf_counter() - start) * 1e6
        self.erg_signals = self._erg_record(res, support, carrying, mus, predicted, shift, elapsed)

    def _enforced_rows(
        self,
        observation: Observation,
        body: BodyState,
        desired: Reference,
        support: np.ndarray,
        carrying: np.ndarray,
        mus: np.ndarray,
        model: tuple[np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows ``J x_w + d >= 0`` on the feet's anchored forces at this tick: each
        support foot's friction pyramid and each carrying foot's load row at its phased-in
        threshold. On the Python path from ``model`` (:meth:`_foot_force_model`'s, already
        taken for the prediction), else compiled (:meth:`_constraint_rows`)."""
        _, v_r, a_r = desired
        x_w = self.x_w
        assert x_w is not None
        if self._rows_kernel is None:
            rows = GRFConstraints.from_affine_feet(
                *model, x_w, mus, self.min_load, support, normal_rows=carrying
            )
            J, d = rows.J, rows.d
        else:
            J, d = self._constraint_rows(
                body.p_b, body.v_b, body.pivot, x_w, v_r, a_r, body.share, support, carrying,
                mus,
            )  # fmt: skip
        # the load rows at the phased-in thresholds (the rows hold u_z,min = min_load):
        # rows come foot by foot, four friction rows, then the load row of a carrying foot
        thresholds = self.phase_in.min_loads(observation.t)
        d = d.copy()
        row = 0
        for k in range(2):
            if support[k]:
                row += 4
                if carrying[k]:
                    d[row] += self.min_load - thresholds[k]
                    row += 1
        self.load_relief = float(max(
            (self.min_load - thresholds[k] for k in range(2) if carrying[k]), default=0.0
        ))  # fmt: skip
        return J, d

    def _phase_in_reference(
        self, t: float, J: np.ndarray, d: np.ndarray, x_w: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """The applied reference the update starts from, and how far the phase-in moved it
        [m]: within a new support set's window, where the rows do not hold at ``x_w``, the
        nearest point where they do (none: ``x_w`` as it is)."""
        if not self.phase_in.window(t):
            return x_w, 0.0
        moved = nearest_feasible(J, d, x_w, tol=self.erg.tol)
        if moved is None:
            return x_w, 0.0
        return moved, float(np.linalg.norm(moved - x_w))

    def _erg_support(
        self, observation: Observation, phase: StepPhase
    ) -> tuple[np.ndarray, np.ndarray]:
        """Which feet (2,) the governor constrains (those loaded, and those carrying) and
        which must carry the body (the stance foot, both while standing)."""
        contact = observation.foot_contact
        forces = observation.foot_force
        floor = self.loaded_force  # a foot above it is loaded: the ERG governs it
        loaded = np.array([bool(contact[k]) and forces[k, 2] > floor for k in range(2)])
        carrying = np.ones(2, bool) if phase.mode == "stand" else np.arange(2) == phase.stance
        return loaded | carrying, carrying

    def _single_support_rows(
        self,
        observation: Observation,
        body: BodyState,
        desired: Reference,
        support: np.ndarray,
        mus: np.ndarray,
        model: tuple[np.ndarray, np.ndarray],
        J: np.ndarray,
        d: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, tuple[float, np.ndarray]]:
        """The rows with the single support foot's fore-aft friction rows on the lean the
        applied reference leads to (:func:`lean_rows`), and the fore-aft force the
        governor's model predicts for the hold, with its gradient (:func:`moment_rows`).

        The lean rows are fixed through the stance (the CoM's offset from the body's
        origin and its height over the foot when the stance began): they depend on the
        applied reference alone, so the governor keeps them exactly while the state moves.
        The prediction is the moment balance about the CoM: the measured CoM over the
        foot's anchor where its velocity takes it midway through the hold, the anchored
        model's normal force, and the moment of the VLIP's thrust at the applied reference
        (the feed-forward thrust and the tracking law's; the stabiliser's differential
        parts cancel in the total) at the thrusters' mean point."""
        k = int(np.flatnonzero(support)[0])
        robot, data, x_w = self.robot, self.data, self.x_w
        assert x_w is not None
        pin.centerOfMass(robot.model, data, observation.q, observation.v)
        if self.lean_height is None or self.lean_foot != (k, self.clock.cycle):
            self.lean_foot = (k, self.clock.cycle)
            com = data.com[0]
            self.lean_offset = np.array([com[0] - body.p_b[0], 0.0, com[2] - body.p_b[2]])
            self.lean_height = float(x_w[2] + self.lean_offset[2] - self.anchor[k][2])
        weight = robot.params.total_mass * robot.params.gravity
        lj, ld = lean_rows(
            float(mus[k]), self.anchor[k], self.lean_offset, weight, self.lean_height
        )
        J, d = J.copy(), d.copy()
        J[0:2], d[0:2] = lj, ld
        return J, d, self._fore_aft_force(body, desired, k, mus, model)

    def _fore_aft_force(
        self,
        body: BodyState,
        desired: Reference,
        k: int,
        mus: np.ndarray,
        model: tuple[np.ndarray, np.ndarray],
    ) -> tuple[float, np.ndarray]:
        """:meth:`_single_support_rows`'s prediction of the stance foot ``k``'s fore-aft
        force [N] and its gradient [N/m] (the kinematics current, the CoM's velocity in
        ``self.data``)."""
        robot, data, x_w = self.robot, self.data, self.x_w
        assert x_w is not None
        hold = 0.5 * self.erg_every * self._tick
        com = data.com[0] + hold * data.vcom[0]
        moment, d_moment = 0.0, np.zeros(3)
        if self.params.thrust and robot.thruster_ids:
            points = [
                pin.updateFramePlacement(robot.model, data, fid).translation
                for fid in robot.thruster_ids
            ]
            arm = np.mean(points, axis=0) - data.com[0]
            _, v_r, a_r = desired
            vlip = self.vlip
            thrust = vlip.command(body.p_b, body.v_b, body.pivot, x_w, v_r, a_r).thrust
            _, d_leg = vlip.leg_force_jacobian(body.p_b, body.v_b, body.pivot, x_w, v_r, a_r)
            d_thrust = np.diag(vlip.mass * vlip.mask * vlip.kp) - d_leg  # demand minus leg
            moment = float(arm[2] * thrust[0] - arm[0] * thrust[2])
            d_moment = arm[2] * d_thrust[0] - arm[0] * d_thrust[2]
        feet, jac = model
        _, _, f_x0, d_f_x = moment_rows(
            float(mus[k]), com - self.anchor[k], float(feet[k, 2]), jac[k, 2], moment,
            d_moment, x_w,
        )  # fmt: skip
        return f_x0, d_f_x

    def _erg_record(
        self,
        res: ERGStep,
        support: np.ndarray,
        carrying: np.ndarray,
        mus: np.ndarray,
        predicted: np.ndarray,
        shift: float,
        elapsed: float,
    ) -> dict[str, Any]:
        """The governor's signals of an update that took ``elapsed`` microseconds (held
        until the next update): the rows exactly as it enforced them, at the desired
        (``h_r``) and the applied reference (``h_w``), what the phase-in did, the foot
        forces it predicted."""
        # fixed slots for the record: 5 rows per foot (4 friction, 1 load), NaN if absent
        h_r = np.full(_H_ROWS, np.nan)
        h_w = np.full(_H_ROWS, np.nan)
        slots = [5 * k + j for k in range(2) if support[k] for j in range(5 if carrying[k] else 4)]
        h_r[slots] = res.h_r
        h_w[slots] = res.h_w
        self.erg_ticks += 1.0
        return {
            "h_r": h_r,
            "h_w": h_w,
            "erg_tick": self.erg_ticks,
            "erg_mu": mus,
            "erg_force_pred": predicted,
            "erg_load_relief": self.load_relief,
            "erg_shift": shift,
            "erg_branch": float(res.branch.code),
            "erg_us": elapsed,
            "erg_support_started": self.phase_in.started,
        }

    def _assumed_friction(self, observation: Observation) -> np.ndarray:
        """The friction coefficient the ERG assumes under each foot: the margin times the
        static friction of the surface there (capped by ``mu`` when given)."""
        margin, cap = self.params.friction_margin, self.params.mu
        out = np.empty(2)
        for k in range(2):
            x, y = float(observation.foot_position[k, 0]), float(observation.foot_position[k, 1])
            mu = margin * observation.terrain.friction_at(x, y).mu_s
            out[k] = mu if cap is None else min(mu, cap)
        return out

    # ------------------------------------------------------------------ tick
    def step(self, observation: Observation) -> Command:
        """One tick, in the stages of the module's text: the step clock, the body reference
        ``x_r``, the applied reference ``x_w`` and the VLIP on it, the foot targets, their
        joint references (IK) and the static feed-forward."""
        phase = self._schedule(observation)
        desired = self._body_reference(phase, observation)
        body = self._body_state(phase, observation)
        applied = self._applied_reference(phase, observation, body, desired)
        vl = self.vlip.command(body.p_b, body.v_b, body.pivot, applied.x, applied.v, applied.a)
        feet = self._foot_targets(phase, observation.q, body.p_b, desired, applied)
        joints = self._joint_references(feet)
        central, leg_force, lift = vl.thrust, vl.leg_force, 0.0
        axes = [body.rotation @ a for a in self.thrust_axes]  # none for the ideal thruster
        if self.params.thrust and self.thrust_cone is not None:
            central, lift_force = self._thrust_in_cone(body, central, vl.leg_force, axes)
            leg_force = vl.leg_force - lift_force
            lift = float(np.linalg.norm(lift_force))
        tau_ff = self._feedforward(observation.q, body.share, leg_force)
        # the joint PD runs in the loop's servo, every simulation step (JointTargets)
        joint_targets = JointTargets(joints.q, joints.qd, self.kp_vec, self.kd_vec)
        thrust = np.zeros((self.n_thrusters, 3))
        if self.params.thrust:
            thrust[:] = central / self.n_thrusters  # eq:thruster_walking, central part
            if self.lag is not None:  # a lead on the thrusters' lag
                thrust = self.lag.command(thrust, axes or None, self.thrust_cone or math.pi)
        signals = self._signals(phase, desired, applied, body.p_b, vl, joints.unreachable)
        if self.thrust_cone is not None:
            signals["thrust_lift"] = lift
        return Command(
            joint_torques=tau_ff[6:],
            joint_targets=joint_targets,
            thrust=thrust,
            mode=phase.mode,
            signals=signals,
        )

    def _thrust_in_cone(
        self, body: BodyState, thrust: np.ndarray, leg_force: np.ndarray, axes: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The walking thrust ``thrust`` (3,) [N] brought inside the thrusters' cone
        (:meth:`_reset_thrusters`) about their world ``axes``, with the VLIP's leg force
        ``leg_force`` [N].

        The thrust takes on a share along the leg
        (:func:`~harpy_control.robot.thrusters.lift_into_cone`), the least that points every
        thruster's part inside its cone about its axis, and the leg carries that much less:
        the VLIP's sum ``F = lambda r + u_t,c`` holds as before and the ground force keeps
        its direction along the leg (its friction use), at a lower load. The share never
        drops faster than the thrusters' own response (a fan cannot brake: held, it decays
        by ``exp(-h / tau)`` a tick), and it is at most what leaves the leg a quarter of its
        load (:data:`LEG_KEEPS`, ``u_z,min`` at least): a leg that leans far from the cone's
        axis would need more than the robot weighs, and a foot with little load holds
        neither the torso's pitch nor its place. Where that is not enough (or the leg leans
        outside the cone, or the cone is a line) each thruster gives the nearest force its
        cone holds, and the leg is left the rest (a tangential part the VLIP does not plan:
        the friction the ERG guards).

        Returns:
            The thrust [N] and what it adds to the VLIP's (the leg carries that less) [N].
        """
        assert self.thrust_cone is not None
        leg = body.p_b - body.pivot
        leg[1] = 0.0  # the VLIP's sagittal leg
        length = float(np.linalg.norm(leg))
        n = self.n_thrusters
        total = np.array(thrust, dtype=float)
        if length > 1e-9:
            d = leg / length
            load = float(leg_force @ d)  # the leg's, along it [N]
            most = max(load - max(self.min_load, LEG_KEEPS * load), 0.0) / n  # per thruster
            try:
                beta = max(lift_into_cone(total / n, d, a, self.thrust_cone) for a in axes)
            except ValueError:  # the leg outside the cone: as far as the leg gives
                beta = most
            beta = min(max(beta, self.lift_held * self.lift_decay), most)
            self.lift_held = beta
            total = total + (beta * n) * d
        share = total / n
        cone = self.thrust_cone
        total = sum((project_to_cone(share, a, cone, math.inf) for a in axes), np.zeros(3))
        return total, total - thrust

    def _schedule(self, observation: Observation) -> StepPhase:
        """Where the walk is (the step clock): a step ends when its swing foot touches and
        carries load; a step that begins anchors its stance foot (:meth:`_start_step`)."""
        swing_now = 1 - self.clock.stance_of(self.clock.cycle)
        touched = bool(observation.foot_contact[swing_now]) and (
            observation.foot_force[swing_now, 2] > self.touchdown_load
        )
        phase = self.clock.advance(observation.t, touched)
        if phase.started:
            self._start_step(observation, phase)
            if phase.mode == "walk" and self.blocked_by is not None:
                # the step would land on or against an obstacle: the walk ends here, its
                # feet where they stand (a scheduled walk never runs into an obstacle)
                self.clock.steps = self.clock.cycle
                phase = self.clock.advance(observation.t, False)
        return phase

    def _body_reference(self, phase: StepPhase, observation: Observation) -> Reference:
        """The body reference ``x_r`` and its rates (world frame): the gait's, continuous
        across steps (:meth:`_gait_reference`); while standing with ``stand_reference =
        "support"``, fore-aft over the middle of the feet; offset by ``reference_steps``."""
        x_gait, v_r, a_r = self._gait_reference(phase)
        self.x_r_gait = x_gait
        x_r = x_gait.copy()
        if phase.mode == "stand" and self.params.stand_reference == "support":
            # the whole-body CoM over the middle of the feet: balanced without thrust
            q = observation.q
            com = pin.centerOfMass(self.robot.model, self.data, q)
            x_r[0] = self.support_x - (float(com[0]) - float(q[0]))
        x_r += self._reference_offset(observation.t)
        return Reference(x_r, v_r, a_r)

    def _body_state(self, phase: StepPhase, observation: Observation) -> BodyState:
        """The measured body (base origin = body CoM), world frame, and the VLIP's support:
        the feet's shares of the load and the pivot."""
        q, v = observation.q, observation.v
        quat = pin.Quaternion(q[6], q[3], q[4], q[5])
        rot = quat.toRotationMatrix()
        p_b = q[:3]
        v_b = rot @ v[:3]
        loads = np.maximum(observation.foot_force[:, 2], 0.0)
        share = loads / loads.sum() if loads.sum() > self.loaded_force else np.eye(2)[phase.stance]
        pivot = self.anchor[phase.stance]
        if phase.mode == "stand":
            share = _static_share(p_b, self.anchor)
            # double support: the feet carry the weight straight up (no pendulum about the
            # centre of pressure, which would push the body further over the loaded foot);
            # the thrust does the horizontal part, as in the standing controller
            pivot = np.array([p_b[0], p_b[1], float(observation.foot_position[:, 2].mean())])
        return BodyState(rot, p_b, v_b, share, pivot)

    def _applied_reference(
        self, phase: StepPhase, observation: Observation, body: BodyState, desired: Reference
    ) -> Reference:
        """The applied reference ``x_w`` and its rates: the ERG's (at its own rate, held
        between), or ``x_r`` itself."""
        # the latest tick's view, for the ERG's model (_foot_force_model)
        self.feet_now = observation.foot_position
        self.feet_force_now = observation.foot_force
        self.leg_rotation = body.rotation
        applied = desired
        if self.params.erg:
            if self.ticks % self.erg_every == 0 or self.x_w is None:
                self._erg_update(observation, phase, body, desired)
            assert self.x_w is not None
            applied = Reference(self.x_w, self.v_w, self.a_w)
        self.ticks += 1
        return applied

    def _foot_targets(
        self,
        phase: StepPhase,
        q: np.ndarray,
        p_b: np.ndarray,
        desired: Reference,
        applied: Reference,
    ) -> FootTargets:
        """Foot targets, torso frame, relative to the torso origin: the support feet where
        their anchors are relative to the applied reference (torso upright: the joints
        hold the pitch); the swing foot on its curve in the gravity-aligned frame, turned
        into the torso frame by the measured pitch so that it lands where the gait puts it
        (:meth:`_swing_foot`)."""
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q[6] * q[4] - q[5] * q[3]))))
        cp, sp = math.cos(pitch), math.sin(pitch)
        x_w, v_w = applied.x, applied.v
        targets = np.zeros((2, 3))
        rates = np.zeros((2, 3))
        for k, leg in enumerate(self.robot.params.legs):
            if phase.mode == "walk" and k == phase.swing:
                targets[k], rates[k] = self._swing_foot(phase, leg, p_b, desired, applied, cp, sp)
            else:
                rel = self._support_target(k, x_w)
                targets[k] = (rel[0] + leg.l1[0], rel[1], rel[2] + leg.l1[2])
                rates[k] = (-v_w[0], 0.0, -v_w[2])
        return FootTargets(targets, rates)

    def _swing_foot(
        self,
        phase: StepPhase,
        leg: LegGeometry,
        p_b: np.ndarray,
        desired: Reference,
        applied: Reference,
        cp: float,
        sp: float,
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The swing foot's target and its rate in the torso frame (relative to the torso
        origin), the torso pitched by ``cp = cos(pitch)``, ``sp = sin(pitch)``."""
        x_w, v_w = applied.x, applied.v
        rel, rel_vel = self._swing_target(phase)
        if self.params.erg:
            # the curve's height is relative to the body at x_r: where the governor
            # holds the body higher or lower, the foot still lands on the ground
            x_r, v_r = desired.x, desired.v
            _, f, df, _ = smoothstep(phase.s)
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
        target = (cp * u[0] - sp * u[2], u[1], sp * u[0] + cp * u[2])
        dx, dz = rel_vel[0], rel_vel[2]
        return target, (cp * dx - sp * dz, 0.0, sp * dx + cp * dz)

    def _joint_references(self, feet: FootTargets) -> JointReferences:
        """IK and joint references; each solve starts where the last tick's joint rates
        lead (one Gauss-Newton iteration fewer than from the last solution). The joint
        rates from the foot rates through the leg's Jacobian (none at a singular one)."""
        n = self.robot.nv - 6
        q_ref = np.zeros(n)
        qd_ref = np.zeros(n)
        unreachable = 0
        for k, sl in enumerate(self.leg_slices):
            guess = self.ik_joints[k] + self._tick * self.ik_rates[k]
            res = self.ik.solve(k, feet.positions[k], guess)
            self.ik_joints[k] = res.joints
            self.leg_jacobians[k] = res.jacobian
            unreachable += not res.reachable
            q_ref[sl] = res.joints
            try:
                qd_ref[sl] = solve3(res.jacobian, feet.rates[k])
            except np.linalg.LinAlgError:
                qd_ref[sl] = 0.0
            self.ik_rates[k] = qd_ref[sl]
        return JointReferences(q_ref, qd_ref, unreachable)

    def _feedforward(self, q: np.ndarray, share: np.ndarray, leg_force: np.ndarray) -> np.ndarray:
        """Static feed-forward (nv,): gravity, and the feet carrying the predicted GRF
        ``leg_force`` [N], shared by their measured normal loads (so the hand-over at a step
        boundary is smooth): ``g(q) - J_st^T f``."""
        robot, data = self.robot, self.data
        tau_ff = pin.computeGeneralizedGravity(robot.model, data, q).copy()
        for k in range(2):
            if share[k] <= 0.0:
                continue
            jac = pin.computeFrameJacobian(
                robot.model, data, q, robot.foot_ids[k], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3]
            tau_ff -= share[k] * (jac.T @ leg_force)
        return tau_ff

    def _signals(
        self,
        phase: StepPhase,
        desired: Reference,
        applied: Reference,
        p_b: np.ndarray,
        vl: VLIPCommand,
        unreachable: int,
    ) -> dict[str, Any]:
        """The tick's signals for the record, the governor's (held) among them."""
        return {
            "x_r": desired.x,
            "x_w": applied.x,
            "v_w": applied.v,
            "p_B": p_b,
            "cycle": float(phase.cycle),
            "stance": float(phase.stance),
            "step_phase": phase.s,
            "late_s": phase.late,
            "vlip_lambda": vl.lam,
            "vlip_grf": vl.leg_force,
            "ik_unreachable": float(unreachable),
            "walk_stopped_short": float(self.blocked_by is not None),
            **self.erg_signals,
        }
