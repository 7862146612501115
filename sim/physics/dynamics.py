"""The right-hand side of the simulation: kinematics, ground forces, ABA (the reference).

One evaluation (the data flow of DESIGN.md, "One simulation step"):

1. forward kinematics of ``(q, v)`` (once);
2. world position and velocity of each foot; the terrain query and the ground force of
   eq:ground_model (:meth:`sim.physics.ground.GroundModel.force`, the one ground law) with its
   bristle-state derivative;
3. the feet's, thrusters' and pushes' world forces as joint-local spatial forces (the
   generalized force ``B_t u_t + B_g u_g`` of eq:generalized_forces, applied inside ABA);
4. ABA (eq:eom_accel).

This module is written for reading: it is the oracle the compiled step kernel
(``sim/_kernel``) is held equal to, and the path taken where that kernel is not built
(:mod:`sim.physics.step_kernel`). :class:`Dynamics` owns its own ``pin.Data``, so nothing else can
leave stale kinematics in it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.model import RobotModel
from sim.physics.disturbances import Push
from sim.physics.friction_patches import patch_at
from sim.physics.ground import GroundModel
from sim.physics.terrain import NO_CONTACT, Terrain

__all__ = ["ContactState", "Dynamics", "joint_wrench"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

Vec3 = tuple[float, float, float]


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


def joint_wrench(rotation: np.ndarray, point: Vec3, force: Vec3) -> tuple[float, ...]:
    """A world force ``f`` at the point ``r`` of a joint (joint coordinates) as the
    joint-local spatial force ``(R^T f, r x R^T f)``, ``R`` the joint's rotation."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation.tolist()
    fx, fy, fz = force
    rx, ry, rz = point
    lx = r00 * fx + r10 * fy + r20 * fz
    ly = r01 * fx + r11 * fy + r21 * fz
    lz = r02 * fx + r12 * fy + r22 * fz
    return (lx, ly, lz, ry * lz - rz * ly, rz * lx - rx * lz, rx * ly - ry * lx)


class Dynamics:
    """Forward dynamics of Harpy on a terrain, with held thrust and pushes."""

    def __init__(self, robot: RobotModel, terrain: Terrain, ground: GroundModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.terrain = terrain
        self.ground = ground
        self.n_feet = len(robot.foot_ids)
        frames = self.model.frames
        self.foot_joint = [frames[i].parentJoint for i in robot.foot_ids]
        if len(set(self.foot_joint)) != len(self.foot_joint):
            raise RobotDescriptionError(
                "two feet hang from the same joint: each foot must end its own leg"
            )
        # feet and thrusters as points of their joints (joint coordinates); the frames' own
        # rotations do not matter for a point force
        self.foot_offset = [_point(frames[i]) for i in robot.foot_ids]
        self.thruster_joint = [frames[i].parentJoint for i in robot.thruster_ids]
        self.thruster_offset = [_point(frames[i]) for i in robot.thruster_ids]
        self._fext = pin.StdVec_Force()
        self._fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))
        self._thrust = np.zeros((len(robot.thruster_ids), 3))
        self._pushes: tuple[Push, ...] = ()
        self._last: ContactState | None = None

    def hold(self, thrust: np.ndarray) -> None:
        """Hold world-frame thruster forces ``(n_thrusters, 3)`` for the evaluations that
        follow (a copy: the zero-order hold of the simulation loop between ticks)."""
        self._thrust = np.array(thrust, dtype=float)

    def push(self, pushes: Sequence[Push]) -> None:
        """Hold these pushes (world forces at link points) for the evaluations that follow;
        an empty sequence ends them."""
        self._pushes = tuple(pushes)

    def contacts(self, q: np.ndarray, v: np.ndarray, bristle: np.ndarray) -> ContactState:
        """Forward kinematics at ``(q, v)`` and the ground force on each foot (bristles
        ``(n_feet, 2)`` or flat).

        Leaves the kinematics in ``self.data`` for :meth:`acceleration` at the same state.
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v)
        n = self.n_feet
        bristle = np.asarray(bristle, dtype=float).reshape(n, 2)
        pos, vel, force = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        fn = np.zeros(n)
        surface = np.full(n, NO_CONTACT, dtype=np.int64)
        zdot = np.zeros((n, 2))
        for k, fid in enumerate(self.robot.foot_ids):
            pos[k] = pin.updateFramePlacement(model, data, fid).translation
            vel[k] = pin.getFrameVelocity(model, data, fid, _LWA).linear
            contact = self.terrain.contact(pos[k])
            params = None
            if contact.surface == 0:  # the floor: a friction patch there, if any
                patch = patch_at(self.terrain.patches, float(pos[k, 0]), float(pos[k, 1]))
                params = None if patch is None else patch.ground(self.ground.params)
            f, dz, fnk = self.ground.force(
                contact, tuple(vel[k].tolist()), tuple(bristle[k].tolist()), params
            )
            force[k], zdot[k], fn[k], surface[k] = f, dz, fnk, contact.surface
        return ContactState(pos, vel, force, fn, surface, zdot)

    def acceleration(
        self,
        q: np.ndarray,
        v: np.ndarray,
        joint_torques: np.ndarray,
        thrust: np.ndarray,
        foot_force: np.ndarray,
    ) -> np.ndarray:
        """ABA with joint torques, world-frame thruster and foot forces and the held pushes.

        Must follow :meth:`contacts` at the same ``(q, v)``: it reads the joint placements
        that call left in ``self.data``. Each point force enters as :func:`joint_wrench` on
        its joint; per joint they are summed feet first, then thrusters, then pushes.
        """
        oMi = self.data.oMi
        points = [
            *zip(self.foot_joint, self.foot_offset, np.asarray(foot_force).tolist(), strict=True),
            *zip(
                self.thruster_joint, self.thruster_offset, np.asarray(thrust).tolist(), strict=True
            ),
            *((p.joint, p.point, p.disturbance.force) for p in self._pushes),
        ]
        sums: dict[int, list[float]] = {}
        for j, r, f in points:
            w = sums.setdefault(j, [0.0] * 6)
            for i, wi in enumerate(joint_wrench(oMi[j].rotation, r, f)):
                w[i] += wi
        for j in range(self.model.njoints):
            self._fext[j].vector[:] = sums.get(j, 0.0)
        tau = np.zeros(self.model.nv)
        tau[6:] = joint_torques  # the free-flyer root is unactuated: thrust acts in fext
        return pin.aba(self.model, self.data, q, v, tau, self._fext)

    def evaluate(
        self, q: np.ndarray, v: np.ndarray, bristle: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(dv/dt, d bristle/dt)`` at ``(q, v, bristle)`` with the held thrust and
        pushes: :meth:`contacts`, then :meth:`acceleration`.

        Args:
            bristle: Bristle deflections, flat ``(2 n_feet,)`` (or ``(n_feet, 2)``).
            tau: Generalized forces, full size ``nv``: the joint torques are ``tau[6:]``.

        Returns:
            The acceleration and the bristle rates, flat ``(2 n_feet,)``; the foot
            quantities are kept for :meth:`last_contacts`.
        """
        cs = self.contacts(q, v, bristle)
        self._last = cs
        a = self.acceleration(q, v, np.asarray(tau)[6:], self._thrust, cs.force)
        return a, cs.bristle_rate.ravel()

    def last_contacts(self, zdot: np.ndarray | None = None) -> ContactState:
        """The foot quantities of the last :meth:`evaluate`."""
        if self._last is None:
            raise RuntimeError("last_contacts() before any evaluate()")
        return self._last


def _point(frame: pin.Frame) -> Vec3:
    x, y, z = frame.placement.translation.tolist()
    return (x, y, z)
