"""The two-body pendulum of section II-B (eq:eom_accel_dp), derived from the loaded URDF.

In flight the hip frontal and knee joints are held and the legs move together, so Harpy in
its sagittal plane is two rigid bodies joined at the hip axis:

* body 1, everything fixed to the torso (torso with pelvis motors, and the hip links that
  carry the hip motors): mass ``m_1``, CoM ``a_1`` from the torso origin, inertia ``I_1``;
* body 2, everything the hip sagittal joints turn (thighs with knee motors, shanks, at the
  held knee angle): mass ``m_2``, CoM ``a_2`` from the hip axis, inertia ``I_2``.

The paper lumps the hip motors with the legs at the knee; here they stay where the URDF
puts them (on the hip axis, moving with the torso), which makes the model exact for the
full model restricted to the flight posture (checked against Pinocchio's RNEA).

States ``q_dp = [p_Bx, p_Bz, q, theta]`` (torso origin in the world x-z plane, hip angle,
torso pitch), inputs ``u_dp = [u_x, u_z, u_h]`` (total thrust at the torso origin, summed
hip torque):

    M_dp(q_dp) q_dp'' + h_dp(q_dp, q_dp') = B_dp u_dp,      B_dp = [I_3; 0_{1x3}]

Rotations follow the robot's convention: pitch ``theta`` about +y maps the body x axis to
``(cos theta, -sin theta)`` in world (x, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import MissingRoleError
from harpy_control.robot_model import HarpyModel

__all__ = ["TwoBodyModel", "B_DP"]

B_DP = np.vstack((np.eye(3), np.zeros((1, 3))))
B_DP.setflags(write=False)


def _rot(angle: float, v: np.ndarray) -> np.ndarray:
    """``R_y(angle)`` on an (x, z) vector."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def _drot(angle: float, v: np.ndarray) -> np.ndarray:
    """``d/d angle`` of ``R_y(angle) v``."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([-s * v[0] + c * v[1], -c * v[0] - s * v[1]])


@dataclass(frozen=True)
class TwoBodyModel:
    """Parameters of the two-body pendulum (all x-z vectors, [m], [kg], [kg m^2]).

    Attributes:
        m1, m2: Masses of body 1 (torso side) and body 2 (legs).
        a1: Body 1's CoM from the torso origin, torso frame.
        hip: Hip axis from the torso origin, torso frame.
        a2: Body 2's CoM from the hip axis, thigh frame.
        I1, I2: Inertias about y, about each body's CoM.
        knee: Knee angle held in flight [rad].
        gravity: [m/s^2].
    """

    m1: float
    m2: float
    a1: np.ndarray
    hip: np.ndarray
    a2: np.ndarray
    I1: float
    I2: float
    knee: float
    gravity: float

    @property
    def _xz(self) -> tuple[tuple[float, float], ...]:
        return (
            (float(self.a1[0]), float(self.a1[1])),
            (float(self.hip[0]), float(self.hip[1])),
            (float(self.a2[0]), float(self.a2[1])),
        )

    @classmethod
    def from_robot(
        cls, robot: HarpyModel, knee: float, hip_frontal: tuple[float, float] = (0.0, 0.0)
    ) -> TwoBodyModel:
        """Derive the model from the URDF with the knees held at ``knee`` and the hip frontal
        joints at ``hip_frontal`` (left, right) [rad].

        With the frontal joints at zero the model is exact for the full model held in that
        posture. Otherwise the hip sagittal axes are tilted by the frontal angles, and the
        model treats the legs as turning about the torso's y axis (for the 0.18 rad that
        puts the feet 4 cm either side of the centreline, the hip torque and thrust terms
        stay within 0.2 % of Pinocchio's, ``tests/test_two_body_model.py``).

        Raises:
            MissingRoleError: The legs' hip axes are not aligned in the sagittal plane.
        """
        model = robot.model
        legs = robot.description.legs
        body1 = model.inertias[1].copy()  # torso (pelvis motors included)
        body2 = pin.Inertia.Zero()
        hips = []
        for leg, gamma in zip(legs, hip_frontal, strict=True):
            jf, js, jk = (model.getJointId(n) for n in leg.names)
            frontal = model.jointPlacements[jf] * pin.SE3(
                pin.rpy.rpyToMatrix(float(gamma), 0.0, 0.0), np.zeros(3)
            )
            # hip link: fixed to the torso with the frontal joint held
            body1 += frontal.act(model.inertias[jf])
            # thigh and shank, knee held, in a frame at the hip axis aligned with the torso
            knee_pose = model.jointPlacements[jk] * pin.SE3(
                pin.rpy.rpyToMatrix(0.0, knee, 0.0), np.zeros(3)
            )
            legs_local = model.inertias[js] + knee_pose.act(model.inertias[jk])
            hip_pose = frontal * model.jointPlacements[js]
            aligned = pin.SE3(hip_pose.rotation, np.zeros(3))
            body2 += aligned.act(legs_local)
            hips.append(hip_pose)
        hip_xz = [np.array(h.translation)[[0, 2]] for h in hips]
        if np.abs(hip_xz[0] - hip_xz[1]).max() > 1e-9:
            raise MissingRoleError(
                "the two hip sagittal axes are not at the same fore-aft position and height"
            )
        c1 = np.array(body1.lever)
        c2 = np.array(body2.lever)
        # inertia about y through each CoM (lateral offsets do not enter I_yy)
        I1 = float(body1.inertia[1, 1])
        I2 = float(body2.inertia[1, 1])
        return cls(
            m1=float(body1.mass),
            m2=float(body2.mass),
            a1=c1[[0, 2]],
            hip=hip_xz[0],
            a2=c2[[0, 2]],
            I1=I1,
            I2=I2,
            knee=float(knee),
            gravity=robot.params.gravity,
        )

    # ------------------------------------------------------------------ kinematics
    def _jacobians(self, qdp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians of the two CoMs w.r.t. ``(x, z, q, theta)``, shape (2, 4) each."""
        _, _, q, th = qdp
        j1 = np.zeros((2, 4))
        j1[:, :2] = np.eye(2)
        j1[:, 3] = _drot(th, self.a1)
        j2 = np.zeros((2, 4))
        j2[:, :2] = np.eye(2)
        d_leg = _drot(th + q, self.a2)
        j2[:, 2] = d_leg
        j2[:, 3] = _drot(th, self.hip) + d_leg
        return j1, j2

    def leg_com(self, qdp: np.ndarray) -> np.ndarray:
        """World (x, z) of the legs' CoM [m]."""
        x, z, q, th = qdp
        return np.array([x, z]) + _rot(th, self.hip) + _rot(th + q, self.a2)

    def com(self, qdp: np.ndarray) -> np.ndarray:
        """World (x, z) of the whole robot's CoM [m]."""
        x, z, _, th = qdp
        c1 = np.array([x, z]) + _rot(th, self.a1)
        return (self.m1 * c1 + self.m2 * self.leg_com(qdp)) / (self.m1 + self.m2)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, qdp: np.ndarray) -> np.ndarray:
        """``M_dp(q_dp)``, (4, 4)."""
        j1, j2 = self._jacobians(qdp)
        M = self.m1 * j1.T @ j1 + self.m2 * j2.T @ j2
        M[3, 3] += self.I1
        rot2 = np.array([0.0, 0.0, 1.0, 1.0])
        M += self.I2 * np.outer(rot2, rot2)
        return M

    def bias(self, qdp: np.ndarray, vdp: np.ndarray) -> np.ndarray:
        """``h_dp(q_dp, q_dp')``: Coriolis, centrifugal and gravity terms, (4,)."""
        _, _, q, th = qdp
        dq, dth = vdp[2], vdp[3]
        j1, j2 = self._jacobians(qdp)
        # J' v of each CoM: R''(a) v = -R(a) v
        acc1 = -_rot(th, self.a1) * dth**2
        acc2 = -_rot(th, self.hip) * dth**2 - _rot(th + q, self.a2) * (dth + dq) ** 2
        g = self.gravity
        return self.m1 * j1.T @ (acc1 + np.array([0.0, g])) + self.m2 * j2.T @ (
            acc2 + np.array([0.0, g])
        )

    def acceleration(self, qdp: np.ndarray, vdp: np.ndarray, udp: np.ndarray) -> np.ndarray:
        """``q_dp''`` (eq:eom_accel_dp)."""
        return np.linalg.solve(self.mass_matrix(qdp), B_DP @ udp - self.bias(qdp, vdp))

    def derivative(self, x: np.ndarray, udp: np.ndarray) -> np.ndarray:
        """State derivative of ``x = [q_dp, q_dp']`` (8,)."""
        return np.concatenate((x[4:], self.acceleration(x[:4], x[4:], udp)))

    def rk4_step(self, x: np.ndarray, udp: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of :meth:`derivative` with the input held [s]."""
        f = self.derivative
        k1 = f(x, udp)
        k2 = f(x + 0.5 * h * k1, udp)
        k3 = f(x + 0.5 * h * k2, udp)
        k4 = f(x + h * k3, udp)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    # ------------------------------------------------------------------ batched
    def mass_bias_terms(
        self, q: float, th: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``M_dp`` and the parts of ``h_dp = h_0 + h_1 theta'^2 + h_2 (theta' + q')^2`` at
        one configuration, on scalars (the MPC's linearisation calls this three times a
        tick): the same as :meth:`mass_matrix` and :meth:`bias`, written out."""
        c1, s1 = math.cos(th), math.sin(th)
        c2, s2 = math.cos(th + q), math.sin(th + q)
        (a1x, a1z), (hx, hz), (a2x, a2z) = self._xz
        m1, m2, g = self.m1, self.m2, self.gravity
        d1x, d1z = -s1 * a1x + c1 * a1z, -c1 * a1x - s1 * a1z
        dlx, dlz = -s2 * a2x + c2 * a2z, -c2 * a2x - s2 * a2z
        d2x, d2z = -s1 * hx + c1 * hz + dlx, -c1 * hx - s1 * hz + dlz
        m03, m13 = m1 * d1x + m2 * d2x, m1 * d1z + m2 * d2z
        m23 = m2 * (dlx * d2x + dlz * d2z) + self.I2
        M = np.array(
            (
                (m1 + m2, 0.0, m2 * dlx, m03),
                (0.0, m1 + m2, m2 * dlz, m13),
                (m2 * dlx, m2 * dlz, m2 * (dlx * dlx + dlz * dlz) + self.I2, m23),
                (
                    m03,
                    m13,
                    m23,
                    m1 * (d1x * d1x + d1z * d1z) + m2 * (d2x * d2x + d2z * d2z) + self.I1 + self.I2,
                ),
            )
        )
        # per unit square rate: centripetal accelerations -R(a) v of each CoM
        r1x, r1z = -(c1 * a1x + s1 * a1z), -(-s1 * a1x + c1 * a1z)
        rhx, rhz = -(c1 * hx + s1 * hz), -(-s1 * hx + c1 * hz)
        r2x, r2z = -(c2 * a2x + s2 * a2z), -(-s2 * a2x + c2 * a2z)

        def gen(e1x: float, e1z: float, e2x: float, e2z: float) -> np.ndarray:
            return np.array(
                (
                    m1 * e1x + m2 * e2x,
                    m1 * e1z + m2 * e2z,
                    m2 * (dlx * e2x + dlz * e2z),
                    m1 * (d1x * e1x + d1z * e1z) + m2 * (d2x * e2x + d2z * e2z),
                )
            )

        h0 = gen(0.0, g, 0.0, g)
        h1 = gen(r1x, r1z, rhx, rhz)  # the torso's rate moves body 1 and the hip
        h2 = gen(0.0, 0.0, r2x, r2z)  # the legs' absolute rate
        return M, h0, h1, h2

    def com_jacobian(self, qdp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The whole CoM (x, z) and its Jacobian w.r.t. ``(x, z, q, theta)``, (2, 4), on
        scalars."""
        x, z, q, th = (float(c) for c in qdp)
        c1, s1 = math.cos(th), math.sin(th)
        c2, s2 = math.cos(th + q), math.sin(th + q)
        (a1x, a1z), (hx, hz), (a2x, a2z) = self._xz
        f1, f2 = self.m1 / (self.m1 + self.m2), self.m2 / (self.m1 + self.m2)
        # positions R(a) v and their derivatives dR(a) v
        cx = x + f1 * (c1 * a1x + s1 * a1z) + f2 * (c1 * hx + s1 * hz + c2 * a2x + s2 * a2z)
        cz = z + f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz - s2 * a2x + c2 * a2z)
        lx, lz = f2 * (-s2 * a2x + c2 * a2z), f2 * (-c2 * a2x - s2 * a2z)
        tx = f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz) + lx
        tz = f1 * (-c1 * a1x - s1 * a1z) + f2 * (-c1 * hx - s1 * hz) + lz
        return np.array((cx, cz)), np.array(((1.0, 0.0, lx, tx), (0.0, 1.0, lz, tz)))
