"""The right-hand side of the simulation: kinematics, ground forces, ABA.

One evaluation (the data flow of DESIGN.md, "One simulation step"):

1. forward kinematics of ``(q, v)`` (once);
2. world position and velocity of each foot; the terrain query and the ground force of
   eq:ground_model with its bristle-state derivative;
3. thruster and ground forces as joint-local spatial forces (the generalized force
   ``B_t u_t + B_g u_g`` of eq:generalized_forces, applied inside ABA);
4. ABA (eq:eom_accel).

:class:`Dynamics` owns its own ``pin.Data`` and buffers, so nothing else can leave stale
kinematics in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.robot_model import HarpyModel
from sim.ground import GroundModel
from sim.terrain import NO_CONTACT, Terrain

__all__ = ["ContactState", "Dynamics"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class ContactState:
    """Foot quantities of one evaluation, world frame.

    Attributes:
        position: Foot positions [m], (n_feet, 3).
        velocity: Foot velocities [m/s], (n_feet, 3).
        force: Ground forces on the feet [N], (n_feet, 3).
        normal_force: Normal force magnitude per foot [N].
        surface: Surface id touched per foot (``-1``: none, ``0``: ground, ``k+1``: box k).
        bristle_rate: Time derivative of the bristle deflections [m/s], (n_feet, 2).
    """

    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    normal_force: np.ndarray
    surface: np.ndarray
    bristle_rate: np.ndarray


class Dynamics:
    """Forward dynamics of Harpy on a terrain."""

    def __init__(self, robot: HarpyModel, terrain: Terrain, ground: GroundModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.terrain = terrain
        self.ground = ground
        self.n_feet = len(robot.foot_ids)
        frames = self.model.frames
        self._foot_joint = [frames[i].parentJoint for i in robot.foot_ids]
        # Feet and thrusters as (joint, point in joint coordinates); the frames' own
        # rotations do not matter for a point force.
        self._foot_offset = [
            tuple(frames[i].placement.translation.tolist()) for i in robot.foot_ids
        ]
        self._thr_joint = [frames[i].parentJoint for i in robot.thruster_ids]
        self._thr_offset = [
            tuple(frames[i].placement.translation.tolist()) for i in robot.thruster_ids
        ]
        self._fext = pin.StdVec_Force()
        self._fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))
        self._tau = np.zeros(self.model.nv)
        self._zero_force = pin.Force.Zero()
        self._touched = sorted(set(self._foot_joint) | set(self._thr_joint))

    def contacts(self, q: np.ndarray, v: np.ndarray, bristle: np.ndarray) -> ContactState:
        """Run forward kinematics at ``(q, v)`` and compute the ground forces.

        Leaves the kinematics in ``self.data`` for :meth:`acceleration` at the same state.
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v)
        n = self.n_feet
        pos = np.empty((n, 3))
        vel = np.empty((n, 3))
        force = np.zeros((n, 3))
        fn = np.zeros(n)
        surface = np.full(n, NO_CONTACT, dtype=np.int64)
        zdot = np.empty((n, 2))
        for k, fid in enumerate(self.robot.foot_ids):
            pk = pin.updateFramePlacement(model, data, fid).translation
            vk = pin.getFrameVelocity(model, data, fid, _LWA).linear
            pos[k] = pk
            vel[k] = vk
            contact = self.terrain.contact(pk)
            if contact.surface == NO_CONTACT:
                rate = -1.0 / self.ground.params.release_time
                zdot[k] = rate * bristle[k]
                continue
            f, dz, fnk = self.ground.force(contact, vk.tolist(), bristle[k].tolist())
            force[k] = f
            zdot[k] = dz
            fn[k] = fnk
            surface[k] = contact.surface
        return ContactState(pos, vel, force, fn, surface, zdot)

    def acceleration(
        self,
        q: np.ndarray,
        v: np.ndarray,
        joint_torques: np.ndarray,
        thrust: np.ndarray,
        foot_force: np.ndarray,
    ) -> np.ndarray:
        """ABA with joint torques and world-frame thruster and foot forces.

        Must follow :meth:`contacts` at the same ``(q, v)``: it reads the joint placements
        that call left in ``self.data``. A world force ``f`` at a point ``r`` of joint
        ``j`` (joint coordinates) is the joint-local spatial force ``(R^T f, r x R^T f)``.
        """
        data, fext = self.data, self._fext
        sums: dict[int, list[float]] = {}
        for joints, offsets, forces in (
            (self._foot_joint, self._foot_offset, foot_force),
            (self._thr_joint, self._thr_offset, thrust),
        ):
            for j, (rx, ry, rz), f in zip(joints, offsets, forces, strict=True):
                fx, fy, fz = (f @ data.oMi[j].rotation).tolist()  # R^T f
                w = sums.get(j)
                if w is None:
                    w = sums[j] = [0.0] * 6
                w[0] += fx
                w[1] += fy
                w[2] += fz
                w[3] += ry * fz - rz * fy
                w[4] += rz * fx - rx * fz
                w[5] += rx * fy - ry * fx
        for j in self._touched:
            w = sums.get(j)
            fext[j] = pin.Force(np.array(w)) if w is not None else self._zero_force
        tau = self._tau
        tau[6:] = joint_torques
        return pin.aba(self.model, data, q, v, tau, fext)
