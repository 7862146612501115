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
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.mask = np.array([1.0, 0.0, 1.0]) if sagittal else np.ones(3)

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
        thrust = raw * scale
        return VLIPCommand(
            acceleration=a,
            thrust=thrust,
            leg_force=force - thrust,
            lam=lam,
            leg_length_accel=float(r @ a),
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
        leg = force - raw * scale
        d_force = np.diag(self.mass * self.mask * self.kp)
        if self.thrust_from == "feedforward":
            return leg, d_force  # the thrust does not depend on x_ref
        r2 = float(r @ r)
        d_raw = d_force - np.outer(r, r @ d_force) / r2 if r2 > 1e-12 else d_force
        if scale < 1.0:
            t = raw / float(np.linalg.norm(raw))
            d_raw = scale * (d_raw - np.outer(t, t @ d_raw))
        return leg, d_force - d_raw

    def _law(
        self,
        p: np.ndarray,
        v: np.ndarray,
        c: np.ndarray,
        x_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, float]:
        """The tracking law's terms ``(a, F, r, lambda, T, s)``: the demanded acceleration
        and force, the leg, its multiplier, the thrust before the budget and the budget's
        scale on it (1 where it does not bind: the thrust is ``s T`` either way)."""
        m = self.mask
        a = m * (a_ref + self.kp * (x_ref - p) + self.kd * (v_ref - v))
        force = m * (self.mass * (a - self.g))
        r = m * (p - c)
        r2 = float(r @ r)
        basis = force if self.thrust_from == "demand" else m * (self.mass * (a_ref - self.g))
        lam = float(basis @ r) / r2 if r2 > 1e-12 else 0.0
        thrust = basis - lam * r
        size = float(np.linalg.norm(thrust))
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
