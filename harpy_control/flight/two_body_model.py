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

import functools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import MissingRoleError
from harpy_control.robot.model import RobotModel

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


def _features(q: float, th: float) -> tuple[float, ...]:
    """The functions of the configuration that ``M_dp`` and ``h_dp`` are linear in (see
    :attr:`TwoBodyModel._mass_bias_basis`)."""
    return (1.0, math.cos(th), math.sin(th), math.cos(th + q), math.sin(th + q), math.cos(q),
            math.sin(q))  # fmt: skip


def _feature_derivatives(q: float, th: float) -> tuple[tuple[float, ...], ...]:
    """``_features(q, theta)`` and its derivatives in ``q`` and in ``theta`` (3 rows of 7)."""
    c1, s1 = math.cos(th), math.sin(th)
    c2, s2 = math.cos(th + q), math.sin(th + q)
    c3, s3 = math.cos(q), math.sin(q)
    return ((1.0, c1, s1, c2, s2, c3, s3), (0.0, 0.0, 0.0, -s2, c2, -s3, c3),
            (0.0, -s1, c1, -s2, c2, 0.0, 0.0))  # fmt: skip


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

    @functools.cached_property
    def _xz(self) -> tuple[tuple[float, float], ...]:
        """The lever vectors as Python floats, converted once: :meth:`com_lever` runs every
        MPC tick, and indexing the arrays costs as much as its algebra. (The instance is
        frozen, so the cache cannot go stale.)"""
        return (
            (float(self.a1[0]), float(self.a1[1])),
            (float(self.hip[0]), float(self.hip[1])),
            (float(self.a2[0]), float(self.a2[1])),
        )

    @classmethod
    def from_robot(
        cls, robot: RobotModel, knee: float, hip_frontal: tuple[float, float] = (0.0, 0.0)
    ) -> TwoBodyModel:
        """Derive the model from the URDF with the knees held at ``knee`` and the hip frontal
        joints at ``hip_frontal`` (left, right) [rad].

        With the frontal joints at zero the model is exact for the full model held in that
        posture. Otherwise the hip sagittal axes are tilted by the frontal angles, and the
        model treats the legs as turning about the torso's y axis (for the 0.18 rad that
        puts the feet 4 cm either side of the centreline, the hip torque and thrust terms
        stay within 0.2 % of Pinocchio's, ``tests/flight/test_two_body_model.py``).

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

    # ------------------------------------------------------------------ the MPC's form
    def mass_bias_table(self, q: float, th: float) -> np.ndarray:
        """``T = [M_dp | h_0 | h_1 | h_2]`` at ``(q, theta)``, (4, 7), with ``h_dp = h_0 + h_1
        theta'^2 + h_2 (theta' + q')^2``: one product of the configuration's trigonometric
        features with a fixed basis (see :attr:`_mass_bias_basis`)."""
        return (np.array(_features(q, th)) @ self._mass_bias_basis).reshape(4, 7)

    def mass_bias_jacobian(self, q: float, th: float) -> np.ndarray:
        """``T`` (:meth:`mass_bias_table`) and its exact derivatives ``dT/dq`` and
        ``dT/dtheta`` at ``(q, theta)``, (3, 4, 7), in one product: ``T`` is linear in the
        features, so its derivatives are the features' derivatives on the same basis (the
        MPC's linearisation, with no finite difference)."""
        features = np.array(_feature_derivatives(q, th))
        return np.dot(features, self._mass_bias_basis).reshape(3, 4, 7)

    @property
    def mass_bias_basis(self) -> np.ndarray:
        """The basis of :meth:`mass_bias_table` (7, 28), read-only (the compiled MPC tick
        takes it once)."""
        basis = self._mass_bias_basis.view()
        basis.setflags(write=False)
        return basis

    @functools.cached_property
    def _mass_bias_basis(self) -> np.ndarray:
        """(7, 28): the rows of :meth:`mass_bias_table` (flattened) as ``_features(q, theta)
        @ basis``.

        Each entry of ``M_dp`` and ``h_dp`` is a sum of constants and of products of at most
        two rotated levers, ``R(a) u . R(b) w``, which depend on ``a - b`` alone; with the
        bodies at ``theta`` and ``theta + q`` that makes every entry linear in ``(1, cos
        theta, sin theta, cos(theta + q), sin(theta + q), cos q, sin q)``. The coefficients
        are identified once from :meth:`mass_matrix` and :meth:`bias` at configurations
        that span those features (least squares, exact to rounding: the representation has
        no remainder), so the table has no second copy of the algebra."""
        angles = np.linspace(0.0, 2.0 * math.pi, 5, endpoint=False) + 0.3
        grid = [(float(q), float(th)) for q in angles for th in angles]
        rows = []
        for q, th in grid:
            qdp = np.array([0.0, 0.0, q, th])
            h0 = self.bias(qdp, np.zeros(4))
            # unit squares of the torso's and of the legs' absolute rate, scaled by 100 so
            # that the differences lose less to h_0's rounding
            h1 = (self.bias(qdp, np.array([0.0, 0.0, -10.0, 10.0])) - h0) / 100.0
            h2 = (self.bias(qdp, np.array([0.0, 0.0, 10.0, 0.0])) - h0) / 100.0
            rows.append(np.column_stack((self.mass_matrix(qdp), h0, h1, h2)).ravel())
        features = np.array([_features(q, th) for q, th in grid])
        basis, *_ = np.linalg.lstsq(features, np.array(rows), rcond=None)
        return basis

    def com_lever(self, q: float, th: float) -> tuple[float, float, float, float, float, float]:
        """The whole CoM from the torso origin, ``(d_x, d_z)``, and its derivatives in ``q``,
        ``(l_x, l_z)``, and in ``theta``, ``(t_x, t_z)``, on scalars: the CoM is ``(x + d_x,
        z + d_z)`` and its Jacobian w.r.t. ``(x, z, q, theta)`` ``[[1, 0, l_x, t_x], [0, 1,
        l_z, t_z]]`` (the MPC's error map places these itself)."""
        c1, s1 = math.cos(th), math.sin(th)
        c2, s2 = math.cos(th + q), math.sin(th + q)
        (a1x, a1z), (hx, hz), (a2x, a2z) = self._xz
        f1, f2 = self.m1 / (self.m1 + self.m2), self.m2 / (self.m1 + self.m2)
        # positions R(a) v and their derivatives dR(a) v
        dx = f1 * (c1 * a1x + s1 * a1z) + f2 * (c1 * hx + s1 * hz + c2 * a2x + s2 * a2z)
        dz = f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz - s2 * a2x + c2 * a2z)
        lx, lz = f2 * (-s2 * a2x + c2 * a2z), f2 * (-c2 * a2x - s2 * a2z)
        tx = f1 * (-s1 * a1x + c1 * a1z) + f2 * (-s1 * hx + c1 * hz) + lx
        tz = f1 * (-c1 * a1x - s1 * a1z) + f2 * (-c1 * hx - s1 * hz) + lz
        return dx, dz, lx, lz, tx, tz
