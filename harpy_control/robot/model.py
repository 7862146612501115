"""Harpy's Pinocchio model: loading, derived parameters, kinematics and dynamics.

Conventions (see DESIGN.md): ``q = [p_world(3), quat_xyzw(4), joints(6)]``,
``v = [v_base_local(3), omega_base_local(3), joint_rates(6)]``. Point forces are world-frame
3-vectors applied at a frame's origin; point Jacobians are LOCAL_WORLD_ALIGNED, so the
generalized force of a point force ``f`` at frame ``i`` is ``J_i(q)^T f`` (the paper's
``B_t u_t`` and ``B_g u_g``, eq:generalized_forces).

Every public method takes the configuration it works on and updates the kinematics itself:
no result is ever read from stale data.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import MissingRoleError, RobotDescriptionError, URDFParseError
from harpy_control.robot.description import SIDES, RobotDescription, parse_description
from harpy_control.robot.thrusters import ThrusterModel
from harpy_control.robot.urdf_validation import read_urdf, validate_urdf

__all__ = ["LegGeometry", "RobotParameters", "RobotModel", "HarpyModel", "DEFAULT_URDF"]

DEFAULT_URDF = Path(__file__).resolve().parents[2] / "urdf" / "harpy.urdf"
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class LegGeometry:
    """One leg's conformation, read from the model (paper notation, section II-A).

    All vectors are [m] in the frame of the joint they start from, at zero joint angles.

    Attributes:
        side: ``"left"`` or ``"right"``.
        q_index: Indices of (hip frontal, hip sagittal, knee) in ``q``.
        v_index: Indices of the same joints in ``v``.
        l1: Body CoM to the hip frontal joint P, torso frame.
        l2: P to the hip sagittal joint H, hip frame.
        l3: H to the knee motor mass K, thigh frame.
        l4a: K to the knee joint of the equivalent serial chain, thigh frame.
        l4b: Knee joint to the foot, shank frame.
        max_reach: Largest distance from H to the foot the leg can make [m].
        min_reach: Smallest such distance [m].
    """

    side: str
    q_index: tuple[int, int, int]
    v_index: tuple[int, int, int]
    l1: np.ndarray
    l2: np.ndarray
    l3: np.ndarray
    l4a: np.ndarray
    l4b: np.ndarray
    max_reach: float
    min_reach: float


@dataclass(frozen=True)
class RobotParameters:
    """Everything the controllers need, derived from the loaded URDF.

    Attributes:
        total_mass: [kg].
        torso_mass: Mass of the floating body (pelvis motors included) [kg].
        leg_masses: Mass of each leg below the torso, left then right [kg].
        gravity: Magnitude of gravity [m/s^2].
        body_com: Torso CoM in the torso frame [m].
        thruster_offsets: Thruster positions relative to the torso CoM, torso frame,
            shape (n_thrusters, 3) [m].
        thrust_limits: Maximum force magnitude per thruster [N].
        joint_names: The actuated joints in ``v`` order.
        effort_limits: Torque limit per actuated joint [N m].
        velocity_limits: Speed limit per actuated joint [rad/s].
        lower_limits: Lower position limit per actuated joint [rad].
        upper_limits: Upper position limit per actuated joint [rad].
        legs: Geometry of each leg, left then right.
    """

    total_mass: float
    torso_mass: float
    leg_masses: tuple[float, ...]
    gravity: float
    body_com: np.ndarray
    thruster_offsets: np.ndarray
    thrust_limits: np.ndarray
    joint_names: tuple[str, ...]
    effort_limits: np.ndarray
    velocity_limits: np.ndarray
    lower_limits: np.ndarray
    upper_limits: np.ndarray
    legs: tuple[LegGeometry, ...]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class RobotModel:
    """The robot: a Pinocchio model with a free-flyer root, its roles and parameters.

    Build it with :meth:`load`. Attributes ``model`` (``pin.Model``), ``description``
    (:class:`RobotDescription`) and ``params`` (:class:`RobotParameters`) are public; treat
    them as read-only.
    """

    def __init__(self, urdf_text: str, origin: str = "<string>") -> None:
        root = validate_urdf(urdf_text)
        self.description: RobotDescription = parse_description(root)
        try:
            self.model: pin.Model = pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:
            raise URDFParseError(f"Pinocchio cannot build a model from '{origin}': {exc}") from exc
        self.urdf_text = urdf_text
        self.origin = origin
        self.data: pin.Data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.foot_ids: tuple[int, ...] = tuple(self._frame_id(n) for n in self.description.feet)
        self.thruster_ids: tuple[int, ...] = tuple(
            self._frame_id(n) for n in self.description.thruster_frames
        )
        self.params: RobotParameters = self._derive_parameters()
        # how the thrusters respond (harpy_control/robot/thrusters.py): the paper's ideal
        # thruster unless the run's robot file or scenario says otherwise
        limits = tuple(float(f) for f in self.params.thrust_limits)
        self.thruster_model = ThrusterModel.ideal(limits)

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(
        cls,
        source: str | Path | None = None,
        *,
        robot: str | None = None,
        roles: str | Path | None = None,
    ) -> RobotModel:
        """Load and validate a robot from a path, an XML string or a name.

        Args:
            source: A URDF path, the URDF XML text, or ``None`` for ``urdf/harpy.urdf``.
            robot: A robot's name instead (``"harpy"``, ``"bolt"``: see
                :mod:`harpy_control.robot.library`); not with ``source``.
            roles: A roles overlay TOML for a URDF without a ``<harpy>`` element (see
                :mod:`harpy_control.robot.overlay`); not with ``robot``.

        Raises:
            RobotDescriptionError: Any subclass; the message names the element at fault.
        """
        from harpy_control.robot.library import robot_source
        from harpy_control.robot.overlay import apply_overlay, load_overlay

        if robot is not None:
            if source is not None or roles is not None:
                raise RobotDescriptionError("give a robot by name or by URDF (and roles), not both")
            urdf = robot_source(robot)
            return cls(urdf.text, urdf.origin)
        urdf = read_urdf(DEFAULT_URDF if source is None else source)
        if roles is None:
            return cls(urdf.text, urdf.origin)
        text = apply_overlay(urdf.text, load_overlay(roles), str(roles))
        return cls(text, f"{urdf.origin} + {Path(roles).name}")

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise MissingRoleError(f"frame '{name}' is not in the Pinocchio model")
        return int(self.model.getFrameId(name))

    def _joint(self, name: str) -> pin.JointModel:
        return self.model.joints[self.model.getJointId(name)]

    def _derive_parameters(self) -> RobotParameters:
        model = self.model
        if model.nv != 6 + 3 * len(SIDES) or model.njoints != 2 + 3 * len(SIDES):
            raise URDFParseError(
                f"expected a torso with two 3-joint legs ({6 + 3 * len(SIDES)} velocities), "
                f"the model has {model.nv} velocities over {model.njoints - 1} joints"
            )
        data = self.data
        q0 = pin.neutral(model)
        pin.forwardKinematics(model, data, q0)
        pin.updateFramePlacements(model, data)
        total_mass = float(pin.computeTotalMass(model))
        torso = model.inertias[1]
        body_com = np.array(torso.lever)

        legs = []
        leg_masses = []
        for leg in self.description.legs:
            jf, js, jk = (self._joint(n) for n in leg.names)
            ids = [model.getJointId(n) for n in leg.names]
            if [model.parents[i] for i in ids] != [1, ids[0], ids[1]]:
                raise URDFParseError(
                    f"{leg.side} leg joints {leg.names} do not form a chain torso -> hip "
                    "frontal -> hip sagittal -> knee"
                )
            foot = self.foot_ids[SIDES.index(leg.side)]
            if model.frames[foot].parentJoint != ids[2]:
                raise MissingRoleError(
                    f"{leg.side} foot frame '{model.frames[foot].name}' is not carried by the "
                    f"knee joint '{leg.knee}'"
                )
            l1 = np.array(model.jointPlacements[ids[0]].translation) - body_com
            l2 = np.array(model.jointPlacements[ids[1]].translation)
            l3 = np.array(model.inertias[ids[1]].lever)
            knee_joint = np.array(model.jointPlacements[ids[2]].translation)
            l4a = knee_joint - l3
            l4b = np.array(model.frames[foot].placement.translation)
            upper, lower = np.linalg.norm(knee_joint), np.linalg.norm(l4b)
            legs.append(
                LegGeometry(
                    side=leg.side,
                    q_index=(jf.idx_q, js.idx_q, jk.idx_q),
                    v_index=(jf.idx_v, js.idx_v, jk.idx_v),
                    l1=_frozen(l1),
                    l2=_frozen(l2),
                    l3=_frozen(l3),
                    l4a=_frozen(l4a),
                    l4b=_frozen(l4b),
                    max_reach=float(upper + lower),
                    min_reach=float(abs(upper - lower)),
                )
            )
            leg_masses.append(float(sum(model.inertias[i].mass for i in ids)))

        offsets = np.array(
            [np.array(model.frames[i].placement.translation) - body_com for i in self.thruster_ids]
        )
        for tid in self.thruster_ids:
            if model.frames[tid].parentJoint != 1:
                raise MissingRoleError(
                    f"thruster frame '{model.frames[tid].name}' is not fixed to the torso"
                )
        names = tuple(model.names)[2:]
        return RobotParameters(
            total_mass=total_mass,
            torso_mass=float(torso.mass),
            leg_masses=tuple(leg_masses),
            gravity=float(np.linalg.norm(model.gravity.linear)),
            body_com=_frozen(body_com),
            thruster_offsets=_frozen(offsets),
            thrust_limits=_frozen(self.description.thrust_limits),
            joint_names=names,
            effort_limits=_frozen(model.effortLimit[6:]),
            velocity_limits=_frozen(model.velocityLimit[6:]),
            lower_limits=_frozen(model.lowerPositionLimit[7:]),
            upper_limits=_frozen(model.upperPositionLimit[7:]),
            legs=tuple(legs),
        )

    # ------------------------------------------------------------------ configurations
    def neutral(self) -> np.ndarray:
        """The neutral configuration (base at the origin, identity orientation)."""
        return np.array(pin.neutral(self.model))

    def configuration(
        self,
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        base_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        joints: Sequence[float] | np.ndarray | None = None,
    ) -> np.ndarray:
        """Build ``q`` from a base position [m], roll-pitch-yaw [rad] and joint angles [rad]."""
        q = self.neutral()
        q[:3] = base_position
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(*map(float, base_rpy)))
        q[3:7] = quat.coeffs()
        if joints is not None:
            q[7:] = joints
        return q

    # ------------------------------------------------------------------ kinematics
    def _kinematics(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        if v is None:
            pin.forwardKinematics(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)

    def frame_placement(self, q: np.ndarray, frame_id: int) -> pin.SE3:
        """Placement of a frame in the world at configuration ``q``."""
        self._kinematics(q)
        return self.data.oMf[frame_id].copy()

    def frame_positions(self, q: np.ndarray, frame_ids: Sequence[int]) -> np.ndarray:
        """World positions of several frames [m], shape (len(frame_ids), 3)."""
        self._kinematics(q)
        return np.array([self.data.oMf[i].translation for i in frame_ids])

    def frame_velocities(
        self, q: np.ndarray, v: np.ndarray, frame_ids: Sequence[int]
    ) -> np.ndarray:
        """World-frame linear velocities of frame origins [m/s], shape (n, 3)."""
        self._kinematics(q, v)
        return np.array(
            [pin.getFrameVelocity(self.model, self.data, i, _LWA).linear for i in frame_ids]
        )

    def point_jacobian(self, q: np.ndarray, frame_id: int) -> np.ndarray:
        """LOCAL_WORLD_ALIGNED Jacobian of a frame origin's velocity, shape (3, nv).

        ``J @ v`` is the frame origin's velocity in world axes [m/s].
        """
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return np.array(pin.getFrameJacobian(self.model, self.data, frame_id, _LWA)[:3])

    def generalized_force(
        self, q: np.ndarray, frame_ids: Sequence[int], forces: np.ndarray
    ) -> np.ndarray:
        """Generalized force ``sum_i J_i(q)^T f_i`` of world-frame point forces [N, N m].

        This is ``B_t u_t`` for thrusters and ``B_g u_g`` for feet (eq:generalized_forces).

        Args:
            q: Configuration.
            frame_ids: Frames the forces act at (their origins).
            forces: World-frame forces [N], shape (len(frame_ids), 3).
        """
        forces = np.asarray(forces, dtype=float).reshape(len(frame_ids), 3)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        out = np.zeros(self.nv)
        for fid, f in zip(frame_ids, forces, strict=True):
            out += pin.getFrameJacobian(self.model, self.data, fid, _LWA)[:3].T @ f
        return out

    def com(self, q: np.ndarray, v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Whole-body CoM position [m] and velocity [m/s], world frame."""
        if v is None:
            v = np.zeros(self.nv)
        pin.centerOfMass(self.model, self.data, q, v)
        return np.array(self.data.com[0]), np.array(self.data.vcom[0])

    # ------------------------------------------------------------------ dynamics
    def external_forces(
        self, q: np.ndarray, frame_ids: Sequence[int], forces: np.ndarray
    ) -> pin.StdVec_Force:
        """World-frame point forces as Pinocchio joint-local spatial forces (for ABA)."""
        self._kinematics(q)
        fext = pin.StdVec_Force()
        fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))
        forces = np.asarray(forces, dtype=float).reshape(len(frame_ids), 3)
        for fid, f in zip(frame_ids, forces, strict=True):
            joint = self.model.frames[fid].parentJoint
            oMi = self.data.oMi[joint]
            arm = self.data.oMf[fid].translation - oMi.translation
            local_f = oMi.rotation.T @ f
            local_tau = oMi.rotation.T @ np.cross(arm, f)
            fext[joint] = fext[joint] + pin.Force(local_f, local_tau)
        return fext

    def forward_dynamics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        joint_torques: np.ndarray | None = None,
        thrust: np.ndarray | None = None,
        foot_forces: np.ndarray | None = None,
    ) -> np.ndarray:
        """Generalized acceleration by ABA (eq:eom_accel).

        Args:
            q, v: State.
            joint_torques: Actuated joint torques [N m], shape (nv - 6,).
            thrust: World-frame thruster forces [N], shape (n_thrusters, 3).
            foot_forces: World-frame ground forces at the feet [N], shape (n_feet, 3).

        Returns:
            ``dv/dt``, shape (nv,).
        """
        tau = np.zeros(self.nv)
        if joint_torques is not None:
            tau[6:] = joint_torques
        ids: list[int] = []
        forces: list[np.ndarray] = []
        if thrust is not None:
            ids += self.thruster_ids
            forces += list(np.asarray(thrust, dtype=float).reshape(-1, 3))
        if foot_forces is not None:
            ids += self.foot_ids
            forces += list(np.asarray(foot_forces, dtype=float).reshape(-1, 3))
        if not ids:
            return np.array(pin.aba(self.model, self.data, q, v, tau))
        fext = self.external_forces(q, ids, np.array(forces))
        return np.array(pin.aba(self.model, self.data, q, v, tau, fext))


HarpyModel = RobotModel
"""The old name of :class:`RobotModel` (it loads any robot with roles, not only Harpy)."""
