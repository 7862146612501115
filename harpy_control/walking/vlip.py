"""The variable-length inverted pendulum with thrusters (eq:model_vlip, eq:model_vlip_constraint).

    m p_B'' = m g + u_t,c + J_s^T lambda,      J_s (p_B'' - c'') = u_r,   J_s = (p_B - c)^T

``m`` is the robot's total mass, ``p_B`` the body position, ``c`` the centre of pressure. The
leg force ``J_s^T lambda`` acts along the leg ``r = p_B - c``; with thrust the model is fully
actuated. To track a body reference the tracking law asks for the acceleration
``a = x_r'' + K_p (x_r - p_B) + K_d (x_r' - p_B')`` and so for the total force
``F = m (a - g)``. The leg provides its component along ``r`` (through the leg length
acceleration ``u_r = r . a``, realised by the leg conformation), the thrusters the rest:

    lambda = F . r / |r|^2,     u_t,c = F - lambda r   (so that J_s u_t,c = 0).

The thrusters' share may be capped (``thrust_budget`` [N]): beyond it the leg must supply
the rest, tangential part included. Then a reference that moves too sharply asks the foot
for more tangential force than friction gives: the case the ERG governs. (With
``thrust_from="feedforward"`` the thrusters take only the perpendicular part of the
reference's own demand ``m (x_r'' - g)`` and the leg all the feedback.)

The model works in the sagittal plane (x, z) by default, as the paper's planar gait: the
frontal plane is the frontal stabiliser's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["VLIPCommand", "VLIP"]


@dataclass(frozen=True)
class VLIPCommand:
    """What the VLIP tracking law asks for at one instant (world frame).

    Attributes:
        acceleration: Demanded body acceleration ``a`` [m/s^2].
        thrust: Total thruster force ``u_t,c`` [N].
        leg_force: Predicted ground force on the stance foot, ``J_s^T lambda`` [N].
        lam: ``lambda`` [N/m].
        leg_length_accel: ``u_r = J_s p_B''`` [m^2/s^2].
    """

    acceleration: np.ndarray
    thrust: np.ndarray
    leg_force: np.ndarray
    lam: float
    leg_length_accel: float


class VLIP:
    """VLIP tracking law and ground-force prediction.

    Args:
        mass: Pendulum mass: the robot's total mass [kg].
        gravity: Magnitude of gravity [m/s^2].
        kp: Position gains per axis (x, y, z) [1/s^2].
        kd: Velocity gains per axis [1/s].
        sagittal: Work in the x-z plane only (y force and lever ignored).
        thrust_from: ``"demand"``: thrust takes the perpendicular part of the whole demand;
            ``"feedforward"``: only of the reference's feed-forward ``m (a_ref - g)``.
        thrust_budget: Largest VLIP thrust magnitude [N]; the leg takes what exceeds it.
    """

    def __init__(
        self,
        mass: float,
        gravity: float,
        kp: Sequence[float] = (60.0, 0.0, 60.0),
        kd: Sequence[float] = (15.0, 0.0, 15.0),
        sagittal: bool = True,
        thrust_from: str = "demand",
        thrust_budget: float = float("inf"),
    ) -> None:
        self.thrust_budget = float(thrust_budget)
        if thrust_from not in ("demand", "feedforward"):
            raise ValueError(f"thrust_from = {thrust_from!r}: 'demand' or 'feedforward'")
        self.thrust_from = thrust_from
        self.mass = float(mass)
        self.g = np.array([0.0, 0.0, -float(gravity)])
        self.kp = np.array(kp, dtype=float)
        self.kd = np.array(kd, dtype=float)
        self.mask = np.array([1.0, 0.0, 1.0]) if sagittal else np.ones(3)
        # the law's constants as floats: it runs on 3-vectors, where numpy's per-call cost
        # is most of the work (the arrays are read-only, so the two cannot part)
        for arr in (self.g, self.kp, self.kd, self.mask):
            arr.setflags(write=False)
        self._constants = tuple(tuple(a.tolist()) for a in (self.mask, self.kp, self.kd, self.g))

    def command(
        self,
        p: np.ndarray,
        v: np.ndarray,
        c: np.ndarray,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> VLIPCommand:
        """The tracking law's demands at body state ``(p, v)`` and centre of pressure ``c``.

        Every output is affine in ``(x_ref, v_ref, a_ref)`` at a given state (piecewise
        affine when the thrust budget binds).
        """
        a, force, r, lam, raw, scale = self._law(p, v, c, x_ref, v_ref, a_ref)
        thrust = [t * scale for t in raw]
        return VLIPCommand(
            acceleration=np.array(a),
            thrust=np.array(thrust),
            leg_force=np.array([f - t for f, t in zip(force, thrust, strict=True)]),
            lam=lam,
            leg_length_accel=r[0] * a[0] + r[1] * a[1] + r[2] * a[2],
        )

    def leg_force_jacobian(
        self,
        p: np.ndarray,
        v: np.ndarray,
        c: np.ndarray,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The predicted leg force (:meth:`command`'s) and its Jacobian (3, 3) with respect to
        the position reference ``x_ref``, in closed form: the ERG's constraints need the
        force's sensitivity, which finite differences would get from four evaluations.

        With the demand ``F`` (``dF/dx_ref = m diag(mask kp)``) and the thrust before the
        budget ``T = (I - r r^T / |r|^2) B``, whose basis ``B`` is ``F`` (``"demand"``) or
        independent of ``x_ref`` (``"feedforward"``), the leg force is ``F - s T``; where
        the budget binds, ``s = b / |T|`` and ``d(s T) = s (I - t t^T) dT`` (``t = T / |T|``).
        The exact derivative at ``x_ref`` (the force is affine in ``x_ref``, except where the
        budget binds: it curves there).
        """
        _, force, r, _, raw, scale = self._law(p, v, c, x_ref, v_ref, a_ref)
        leg = np.array([f - t * scale for f, t in zip(force, raw, strict=True)])
        mask, kp, _, _ = self._constants
        d = [self.mass * m * k for m, k in zip(mask, kp, strict=True)]  # dF/dx_ref, diagonal
        d_force = [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]
        if self.thrust_from == "feedforward":
            return leg, np.array(d_force)  # the thrust does not depend on x_ref
        r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        d_raw = d_force
        if r2 > 1e-12:  # (I - r r^T / |r|^2) dF/dx_ref
            d_raw = [[d_force[i][j] - r[i] * r[j] * d[j] / r2 for j in range(3)] for i in range(3)]
        if scale < 1.0:
            size = math.sqrt(raw[0] * raw[0] + raw[1] * raw[1] + raw[2] * raw[2])
            t = [x / size for x in raw]
            td = [t[0] * d_raw[0][j] + t[1] * d_raw[1][j] + t[2] * d_raw[2][j] for j in range(3)]
            d_raw = [[scale * (d_raw[i][j] - t[i] * td[j]) for j in range(3)] for i in range(3)]
        return leg, np.array([[d_force[i][j] - d_raw[i][j] for j in range(3)] for i in range(3)])

    def _law(
        self,
        p: np.ndarray,
        v: np.ndarray,
        c: np.ndarray,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> tuple[list[float], list[float], list[float], float, list[float], float]:
        """The tracking law's terms ``(a, F, r, lambda, T, s)``, on floats: the demanded
        acceleration and force, the leg, its multiplier, the thrust before the budget and
        the budget's scale on it (1 where it does not bind: the thrust is ``s T`` either
        way)."""
        mask, kp, kd, g = self._constants
        mass = self.mass
        p, v, c = (np.asarray(x, dtype=float).tolist() for x in (p, v, c))
        xr, vr, ar = (np.asarray(x, dtype=float).tolist() for x in (x_ref, v_ref, a_ref))
        a = [mask[i] * (ar[i] + kp[i] * (xr[i] - p[i]) + kd[i] * (vr[i] - v[i])) for i in range(3)]
        force = [mask[i] * (mass * (a[i] - g[i])) for i in range(3)]
        r = [mask[i] * (p[i] - c[i]) for i in range(3)]
        r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        if self.thrust_from == "demand":
            basis = force
        else:
            basis = [mask[i] * (mass * (ar[i] - g[i])) for i in range(3)]
        lam = (basis[0] * r[0] + basis[1] * r[1] + basis[2] * r[2]) / r2 if r2 > 1e-12 else 0.0
        thrust = [basis[i] - lam * r[i] for i in range(3)]
        size = math.sqrt(thrust[0] * thrust[0] + thrust[1] * thrust[1] + thrust[2] * thrust[2])
        scale = self.thrust_budget / size if size > self.thrust_budget else 1.0
        return a, force, r, lam, thrust, scale

    def ground_force(
        self,
        p: np.ndarray,
        v: np.ndarray,
        c: np.ndarray,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> np.ndarray:
        """The model's ground-force prediction ``J_s^T lambda`` [N], world frame."""
        return self.command(p, v, c, x_ref, v_ref, a_ref).leg_force

    def acceleration(self, p: np.ndarray, c: np.ndarray, thrust: np.ndarray, lam: float):
        """Forward model: ``p_B''`` for given inputs (eq:model_vlip) [m/s^2]."""
        return self.g + (thrust + lam * self.mask * (p - c)) / self.mass
