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

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot_model import HarpyModel
from sim.disturbances import Push
from sim.friction_patches import patch_at
from sim.ground import GroundModel, GroundParams, yield_fraction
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


def _ground_constants(p: GroundParams) -> tuple[float, ...]:
    """The ground law's constants, in the order :meth:`Dynamics.evaluate` unpacks them."""
    return (
        p.k, p.d, p.sigma0, p.sigma1, p.mu_v, p.mu_c, p.mu_s - p.mu_c, p.v_s, p.depth_cap,
        p.elastic_fraction,
    )  # fmt: skip


class Dynamics:
    """Forward dynamics of Harpy on a terrain."""

    def __init__(self, robot: HarpyModel, terrain: Terrain, ground: GroundModel) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self._oMi = self.data.oMi  # the joints' placements (held: the lookup costs)
        self.terrain = terrain
        self.ground = ground
        self.n_feet = len(robot.foot_ids)
        frames = self.model.frames
        self._foot_joint = [frames[i].parentJoint for i in robot.foot_ids]
        if len(set(self._foot_joint)) != len(self._foot_joint):
            raise RobotDescriptionError(
                "two feet hang from the same joint: each foot must end its own leg"
            )
        # Feet and thrusters as (joint, point in joint coordinates); the frames' own
        # rotations do not matter for a point force.
        self._foot_offset = [
            tuple(frames[i].placement.translation.tolist()) for i in robot.foot_ids
        ]
        self._thr_joint = [frames[i].parentJoint for i in robot.thruster_ids]
        self._thr_offset = [
            tuple(frames[i].placement.translation.tolist()) for i in robot.thruster_ids
        ]
        skews = [pin.skew(np.array(r)) for r in self._thr_offset]
        self._thr_skew = np.array(skews).reshape(-1, 3, 3)  # r_i x, per thruster
        self._fext = pin.StdVec_Force()
        self._fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))
        self._tau = np.zeros(self.model.nv)
        n = self.n_feet
        self._pos: list[tuple[float, ...]] = [(0.0, 0.0, 0.0)] * n
        self._vel: list[tuple[float, ...] | None] = [(0.0, 0.0, 0.0)] * n
        self._force: list[tuple[float, ...]] = [(0.0, 0.0, 0.0)] * n
        self._surface: list[int] = [NO_CONTACT] * n
        self._normal: list[float] = [0.0] * n
        self._loaded = [True] * n  # whether the foot's joint force may be nonzero
        self._foot_aligned = [
            bool(np.allclose(frames[i].placement.rotation, np.eye(3), atol=0.0))
            for i in robot.foot_ids
        ]
        # evaluate() writes the feet's joint forces in place: each needs its own object
        for j in set(self._foot_joint):
            self._fext[j] = pin.Force.Zero()
        self._foot_wrench = [self._fext[j].vector for j in self._foot_joint]
        self._foot_loop = list(
            zip(
                robot.foot_ids,
                self._foot_wrench,
                self._foot_aligned,
                self._foot_offset,
                strict=True,
            )
        )
        self._ground_c = _ground_constants(ground.params)
        # friction patches, the one on top first: (x0, x1, y0, y1, the ground law's constants)
        self._patches = [
            (p.x[0], p.x[1], p.y[0], p.y[1], _ground_constants(p.ground(ground.params)))
            for p in reversed(terrain.patches)
        ]
        self._release_rate = -1.0 / ground.params.release_time
        self._thrust_one_joint = len(set(self._thr_joint)) == 1 and self._thr_joint[0] == 1
        boxes = terrain.boxes
        self._box_top = max((b.upper[2] for b in boxes), default=-np.inf)
        self._box_xy = [(b.lower[0], b.lower[1], b.upper[0], b.upper[1]) for b in boxes]
        # the boxes' extent along x, all together: most feet are outside it
        self._box_x = (
            min((b[0] for b in self._box_xy), default=np.inf),
            max((b[2] for b in self._box_xy), default=-np.inf),
        )
        self.hold(np.zeros((len(robot.thruster_ids), 3)))
        self._pushes: tuple[Push, ...] = ()
        self._pushed: set[int] = set()  # joints whose force a push wrote

    def push(self, pushes: Sequence[Push]) -> None:
        """Hold these pushes (world forces at link points) for the evaluations that follow;
        an empty sequence ends them. Each acts as the spatial force of
        :meth:`Push.wrench` on its joint, the generalized force ``J^T f``."""
        self._pushes = tuple(pushes)
        for j in self._pushed - {p.joint for p in self._pushes}:
            if j not in self._foot_joint:  # a foot's joint force is rewritten anyway
                self._fext[j].vector[:] = 0.0
        self._pushed = {p.joint for p in self._pushes}

    def _apply_pushes(self) -> None:
        """Add the held pushes to the joints' forces (after the feet's are written)."""
        sums: dict[int, np.ndarray] = {}
        for p in self._pushes:
            w = p.wrench(self.data)
            sums[p.joint] = sums[p.joint] + w if p.joint in sums else w
        for j, w in sums.items():
            if j in self._foot_joint:
                k = self._foot_joint.index(j)
                self._foot_wrench[k][:] += w
                self._loaded[k] = True  # so the next evaluation clears it
            else:
                self._fext[j].vector[:] = w

    # ------------------------------------------------------------------ the hot path
    def hold(self, thrust: np.ndarray) -> None:
        """Hold world-frame thruster forces ``(n_thrusters, 3)`` for the evaluations that
        follow (a zero-order hold, as the simulation loop's between controller ticks).

        On the free-flyer root, the thrusters' wrench in the root's frame is linear in its
        rotation ``R``: ``(R^T F, sum_i r_i x R^T f_i)`` with ``F = sum_i f_i``, so it is
        kept as the (6, 9) map ``W`` with ``wrench = W vec(R)`` (``vec`` column by column),
        one product per evaluation.
        """
        thrust = np.array(thrust, dtype=float)
        self._thrust = thrust
        if not self._thrust_one_joint:
            return
        # (R^T f)_b = sum_a R[a, b] f_a: column b of R, entries 3 b .. 3 b + 2 of vec(R)
        local = np.zeros((len(thrust), 3, 9))  # per thruster: R^T f_i = local[i] @ vec(R)
        for b in range(3):
            local[:, b, 3 * b : 3 * b + 3] = thrust
        W = np.empty((6, 9))
        W[:3] = local.sum(axis=0)
        W[3:] = (self._thr_skew @ local).sum(axis=0)  # r_i x R^T f_i
        self._thrust_map = W

    def evaluate(
        self, q: np.ndarray, v: np.ndarray, bristle: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(dv/dt, d bristle/dt)`` at ``(q, v, bristle)`` with the :meth:`hold` thrust:
        :meth:`contacts` and :meth:`acceleration` fused, on scalars, with nothing allocated
        but the results.

        Args:
            bristle: Bristle deflections, flat ``(2 n_feet,)`` (or ``(n_feet, 2)``).
            tau: Generalized forces, full size ``nv``; the base's six entries are
                overwritten with the thrust's wrench (a work buffer the caller owns).

        Returns:
            The acceleration and the bristle rates, flat ``(2 n_feet,)``.

        The foot quantities of the evaluation are kept for :meth:`last_contacts`; the
        results equal :meth:`contacts` and :meth:`acceleration` to rounding
        (``tests/test_dynamics.py``).
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v)
        k_g, d_g, s0, s1, mu_v, mu_c, dmu, v_s, cap, el = self._ground_c
        zdot: list[float] = []
        pos, vel, force, surfaces = self._pos, self._vel, self._force, self._surface
        normal, loaded = self._normal, self._loaded
        box_top, boxes = self._box_top, self._box_xy
        box_x0, box_x1 = self._box_x
        patches = self._patches
        bristles = bristle.ravel().tolist()
        for k, (fid, wrench, aligned, (rx, ry, rz)) in enumerate(self._foot_loop):
            # the foot frame's placement, rotation and position in one read
            (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz), _ = (
                pin.updateFramePlacement(model, data, fid).homogeneous.tolist()
            )
            pos[k] = (px, py, pz)
            z1, z2 = bristles[2 * k], bristles[2 * k + 1]
            surface = NO_CONTACT
            near_box = False
            if pz < box_top and box_x0 < px < box_x1:  # over a box: the terrain's own query
                for x0, y0, x1, y1 in boxes:
                    if x0 < px < x1 and y0 < py < y1:
                        near_box = True
                        break
            if near_box:
                contact = self.terrain.contact((px, py, pz))
                if contact.surface != NO_CONTACT:
                    vx, vy, vz = pin.getFrameVelocity(model, data, fid, _LWA).linear.tolist()
                    vel[k] = (vx, vy, vz)
                    (fx, fy, fz), (dz1, dz2), fn = self.ground.force(
                        contact, (vx, vy, vz), (z1, z2)
                    )
                    surface = contact.surface
            elif pz < 0.0:  # flat ground: the normal is z, the tangents x and y
                vx, vy, vz = pin.getFrameVelocity(model, data, fid, _LWA).linear.tolist()
                vel[k] = (vx, vy, vz)
                surface = 0
                if patches:  # a friction patch under the foot: its constants
                    for x0, x1, y0, y1, consts in patches:
                        if x0 <= px <= x1 and y0 <= py <= y1:
                            k_g, d_g, s0, s1, mu_v, mu_c, dmu, v_s, cap, el = consts
                            break
                    else:
                        k_g, d_g, s0, s1, mu_v, mu_c, dmu, v_s, cap, el = self._ground_c
                # GroundModel.force on flat ground (normal z, tangents x and y), the same
                # arithmetic in the same order, the Stribeck curve inlined
                fz = k_g * min(-pz, cap)  # the spring's depth capped (sim/ground.py)
                if -vz > 0.0:  # undamped rebound: damping only while going in
                    fz += d_g * -vz
                g1 = mu_c + dmu * math.exp(-((vx / v_s) ** 2))
                g2 = mu_c + dmu * math.exp(-((vy / v_s) ** 2))
                dz1 = vx - yield_fraction(z1, vx, g1, s0, el) * s0 * abs(vx) * z1 / g1
                dz2 = vy - yield_fraction(z2, vy, g2, s0, el) * s0 * abs(vy) * z2 / g2
                fx = -fz * (s0 * z1 + s1 * dz1) - mu_v * vx
                fy = -fz * (s0 * z2 + s1 * dz2) - mu_v * vy
            surfaces[k] = surface
            if surface == NO_CONTACT:
                vel[k] = None  # a free foot's velocity only if asked (last_contacts)
                rate = self._release_rate
                zdot += (rate * z1, rate * z2)
                force[k] = (0.0, 0.0, 0.0)
                normal[k] = 0.0
                if loaded[k]:
                    wrench[:] = 0.0  # the joint's own force, written in place
                    loaded[k] = False
                continue
            zdot += (dz1, dz2)
            force[k] = (fx, fy, fz)
            normal[k] = fn if surface else fz
            # joint-local spatial force of a world force at the foot: (R^T f, r x R^T f),
            # R the joint's rotation: the foot frame's when they are aligned
            if not aligned:
                rot = self._oMi[self._foot_joint[k]].rotation
                (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot.tolist()
            lx = r00 * fx + r10 * fy + r20 * fz
            ly = r01 * fx + r11 * fy + r21 * fz
            lz = r02 * fx + r12 * fy + r22 * fz
            wrench[:] = (lx, ly, lz, ry * lz - rz * ly, rz * lx - rx * lz, rx * ly - ry * lx)
            loaded[k] = True
        if self._pushes:
            self._apply_pushes()
        if self._thrust_one_joint:  # as accelerate(), inlined: this is the hot path
            np.dot(self._thrust_map, self._oMi[1].rotation.T.reshape(9), out=tau[:6])
            return pin.aba(model, data, q, v, tau, self._fext), np.array(zdot)
        return self.accelerate(q, v, tau), np.array(zdot)

    def accelerate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ABA at ``(q, v)`` with the ground forces of the last :meth:`evaluate` (at the
        same state: it reads the kinematics left in ``self.data``) and the :meth:`hold`
        thrust; ``tau[:6]`` is overwritten with the thrust's root wrench."""
        if self._thrust_one_joint:
            # on the free-flyer root, a local wrench is its generalized force
            np.dot(self._thrust_map, self._oMi[1].rotation.T.reshape(9), out=tau[:6])  # W vec(R)
        else:  # thrusters on several joints (a user's URDF): the general mapping
            tau[:6] = 0.0
            self._thrust_general(self._thrust)
        return pin.aba(self.model, self.data, q, v, tau, self._fext)

    def _thrust_general(self, thrust: np.ndarray) -> None:
        data, fext = self.data, self._fext
        sums: dict[int, list[float]] = {}
        for j, (rx, ry, rz), f in zip(self._thr_joint, self._thr_offset, thrust, strict=True):
            fx, fy, fz = (f @ data.oMi[j].rotation).tolist()
            w = sums.setdefault(j, [0.0] * 6)
            w[0] += fx
            w[1] += fy
            w[2] += fz
            w[3] += ry * fz - rz * fy
            w[4] += rz * fx - rx * fz
            w[5] += rx * fy - ry * fx
        for j, w in sums.items():  # in place: the feet's force objects stay the same
            if j in self._foot_joint:  # a thruster on a foot's joint: add to its force
                k = self._foot_joint.index(j)
                fext[j].vector[:] += np.array(w)
                self._loaded[k] = True  # so the next evaluation clears it
            else:
                fext[j].vector[:] = w

    def last_contacts(self, zdot: np.ndarray) -> ContactState:
        """The foot quantities of the last :meth:`evaluate`, as arrays (right after it:
        a free foot's velocity is read from the kinematics it left)."""
        for k, fid in enumerate(self.robot.foot_ids):
            if self._vel[k] is None:
                velocity = pin.getFrameVelocity(self.model, self.data, fid, _LWA).linear
                self._vel[k] = tuple(velocity.tolist())
        return ContactState(
            np.array(self._pos),
            np.array(self._vel),
            np.array(self._force),
            np.array(self._normal),
            np.array(self._surface, dtype=np.int64),
            np.asarray(zdot).reshape(-1, 2),
        )

    def thrust_wrench(self, q: np.ndarray, thrust: np.ndarray) -> tuple[float, ...]:
        """The thrusters' world forces as one spatial force on the torso joint (the root),
        in its local frame, thruster by thruster (the two-call path's; :meth:`hold` keeps
        the same as a linear map); reads the kinematics computed at ``q``."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.data.oMi[1].rotation.tolist()
        fx_, fy_, fz_, mx, my, mz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for (rx, ry, rz), (fx, fy, fz) in zip(self._thr_offset, thrust.tolist(), strict=True):
            lx = r00 * fx + r10 * fy + r20 * fz
            ly = r01 * fx + r11 * fy + r21 * fz
            lz = r02 * fx + r12 * fy + r22 * fz
            fx_ += lx
            fy_ += ly
            fz_ += lz
            mx += ry * lz - rz * ly
            my += rz * lx - rx * lz
            mz += rx * ly - ry * lx
        return fx_, fy_, fz_, mx, my, mz

    def contacts(self, q: np.ndarray, v: np.ndarray, bristle: np.ndarray) -> ContactState:
        """Run forward kinematics at ``(q, v)`` and compute the ground forces (bristles
        ``(n_feet, 2)`` or flat).

        Leaves the kinematics in ``self.data`` for :meth:`acceleration` at the same state.
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v)
        n = self.n_feet
        bristle = np.asarray(bristle).reshape(n, 2)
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
            params = None
            if contact.surface == 0:  # the floor: a friction patch there, if any
                patch = patch_at(self.terrain.patches, float(pk[0]), float(pk[1]))
                params = None if patch is None else patch.ground(self.ground.params)
            f, dz, fnk = self.ground.force(contact, vk.tolist(), bristle[k].tolist(), params)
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
        data = self.data
        for k, (j, (rx, ry, rz), f) in enumerate(
            zip(self._foot_joint, self._foot_offset, foot_force, strict=True)
        ):
            fx, fy, fz = (f @ data.oMi[j].rotation).tolist()  # R^T f
            self._foot_wrench[k][:] = (
                fx,
                fy,
                fz,
                ry * fz - rz * fy,
                rz * fx - rx * fz,
                rx * fy - ry * fx,
            )
            self._loaded[k] = True
        if self._pushes:
            self._apply_pushes()
        tau = self._tau
        tau[6:] = joint_torques
        if self._thrust_one_joint:
            tau[:6] = self.thrust_wrench(q, thrust)
        else:
            tau[:6] = 0.0
            self._thrust_general(thrust)
        return pin.aba(self.model, data, q, v, tau, self._fext)
