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
        self._foot_offset = [np.array(frames[i].placement.translation) for i in robot.foot_ids]
        self._thr_joint = [frames[i].parentJoint for i in robot.thruster_ids]
        self._thr_offset = [np.array(frames[i].placement.translation) for i in robot.thruster_ids]
        self._fext = pin.StdVec_Force()
        self._fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))
        self._tau = np.zeros(self.model.nv)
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
        for k in range(n):
            j = self._foot_joint[k]
            oMi = data.oMi[j]
            rot = oMi.rotation
            r = self._foot_offset[k]
            pos[k] = oMi.translation + rot @ r
            vj = data.v[j]
            vel[k] = rot @ (vj.linear + np.cross(vj.angular, r))
            contact = self.terrain.contact(pos[k])
            f, dz, fnk = self.ground.force(contact, tuple(vel[k]), (bristle[k, 0], bristle[k, 1]))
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
        that call left in ``self.data``.
        """
        data, fext = self.data, self._fext
        local: dict[int, np.ndarray] = {}
        for joints, offsets, forces in (
            (self._foot_joint, self._foot_offset, foot_force),
            (self._thr_joint, self._thr_offset, thrust),
        ):
            for j, r, f in zip(joints, offsets, forces, strict=True):
                fl = data.oMi[j].rotation.T @ f
                w = np.concatenate((fl, np.cross(r, fl)))
                local[j] = local[j] + w if j in local else w
        for j in self._touched:
            fext[j] = pin.Force(local[j]) if j in local else pin.Force.Zero()
        tau = self._tau
        tau[6:] = joint_torques
        return pin.aba(self.model, data, q, v, tau, fext)
