"""Compliant ground with Stribeck friction (eq:ground_model, eq:ground_forces).

Normal force: a unilateral spring-damper with undamped rebound,
``f_n = k delta + d max(d delta/dt, 0)`` for penetration ``delta > 0`` and 0 otherwise,
which is the paper's ``u_gz = -k_gp p_Fz - k_gd dp_Fz/dt`` with ``k_gd = 0`` while the foot
rises, times ``H(-p_Fz)``.

Friction, per tangent axis (x and y on the ground, as in the paper): a LuGre bristle model
whose steady state *is* eq:ground_model. With a load-normalised bristle deflection ``z`` [m]
per axis,

    g(v)   = mu_c + (mu_s - mu_c) exp(-(v / v_s)^2)          (Stribeck curve)
    dz/dt  = v - sigma0 |v| z / g(v)
    f_t    = -f_n (sigma0 z + sigma1 dz/dt) - mu_v v

While sliding steadily, ``dz/dt = 0`` and ``f_t = -g(v) f_n sgn(v) - mu_v v``: exactly the
paper's friction law, with no regularised ``sgn``. While the foot is loaded below
``mu_s f_n`` the bristle acts as a stiff spring (``sigma0 f_n`` [N/m]), so a stance foot
holds its place (true stiction) instead of creeping, and the ODE has no stiff ``sgn``
transition for RK4 to resolve. Without contact the deflection relaxes to zero with time
constant ``release_time``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from harpy_control.exceptions import ScenarioError
from sim.terrain import NO_CONTACT, Contact

__all__ = ["GroundParams", "GroundModel", "stribeck_coefficient"]


@dataclass(frozen=True)
class GroundParams:
    """Ground model parameters (paper section IV-A, plus the choices it leaves open).

    Attributes:
        k: Normal stiffness k_gp [N/m].
        d: Normal damping k_gd while penetrating [N s/m].
        mu_s: Static friction coefficient.
        mu_c: Coulomb friction coefficient.
        mu_v: Viscous friction coefficient [N s/m].
        v_s: Stribeck velocity [m/s] (not given in the paper).
        breakaway: Bristle deflection at breakaway [m]; the load-normalised bristle
            stiffness is ``sigma0 = mu_s / breakaway`` [1/m]. Fixing the deflection rather
            than ``sigma0`` keeps the bristle ODE equally fast on ice and on rubber.
        sigma1: Load-normalised bristle damping [s/m].
        release_time: Relaxation time of the bristle deflection out of contact [s].
    """

    k: float = 8000.0
    d: float = 268.0
    mu_s: float = 0.6
    mu_c: float = 0.54
    mu_v: float = 0.85
    v_s: float = 0.02
    breakaway: float = 6e-4
    sigma1: float = 0.1
    release_time: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0.0:
                raise ScenarioError(f"ground parameter {f.name} = {value!r} must be >= 0")
        for name in ("k", "v_s", "breakaway", "release_time"):
            if getattr(self, name) <= 0.0:
                raise ScenarioError(f"ground parameter {name} must be positive")
        if self.mu_c > self.mu_s:
            raise ScenarioError(
                f"ground mu_c = {self.mu_c} exceeds mu_s = {self.mu_s} (Coulomb above static)"
            )
        if self.mu_s <= 0.0:
            raise ScenarioError("ground parameter mu_s must be positive")

    @property
    def sigma0(self) -> float:
        """Load-normalised bristle stiffness ``mu_s / breakaway`` [1/m]."""
        return self.mu_s / self.breakaway


def stribeck_coefficient(speed: float, params: GroundParams) -> float:
    """The Stribeck curve ``g(v) = mu_c + (mu_s - mu_c) exp(-(v/v_s)^2)``."""
    return params.mu_c + (params.mu_s - params.mu_c) * math.exp(-((speed / params.v_s) ** 2))


class GroundModel:
    """Contact force of one point on a surface, and its bristle-state derivative."""

    def __init__(self, params: GroundParams | None = None) -> None:
        self.params = params if params is not None else GroundParams()

    def force(
        self,
        contact: Contact,
        velocity: tuple[float, float, float],
        bristle: tuple[float, float],
        params: GroundParams | None = None,
    ) -> tuple[tuple[float, float, float], tuple[float, float], float]:
        """Contact force on the point, world frame.

        Args:
            contact: The terrain query for the point.
            velocity: The point's world-frame velocity [m/s].
            bristle: Bristle deflections along the contact's two tangents [m].
            params: The surface's parameters where they differ from the model's own (a
                friction patch); ``None``: the model's.

        Returns:
            ``(force [N], d bristle/dt [m/s], normal force [N])``.
        """
        p = self.params if params is None else params
        z1, z2 = bristle
        if contact.surface == NO_CONTACT:
            rate = -1.0 / p.release_time
            return (0.0, 0.0, 0.0), (rate * z1, rate * z2), 0.0
        vx, vy, vz = velocity
        n = contact.normal
        t1, t2 = contact.tangents
        penetration_rate = -(n[0] * vx + n[1] * vy + n[2] * vz)
        fn = p.k * contact.depth
        if penetration_rate > 0.0:  # undamped rebound: damping only while going in
            fn += p.d * penetration_rate
        v1 = t1[0] * vx + t1[1] * vy + t1[2] * vz
        v2 = t2[0] * vx + t2[1] * vy + t2[2] * vz
        dz1 = v1 - p.sigma0 * abs(v1) * z1 / stribeck_coefficient(v1, p)
        dz2 = v2 - p.sigma0 * abs(v2) * z2 / stribeck_coefficient(v2, p)
        f1 = -fn * (p.sigma0 * z1 + p.sigma1 * dz1) - p.mu_v * v1
        f2 = -fn * (p.sigma0 * z2 + p.sigma1 * dz2) - p.mu_v * v2
        force = (
            fn * n[0] + f1 * t1[0] + f2 * t2[0],
            fn * n[1] + f1 * t1[1] + f2 * t2[1],
            fn * n[2] + f1 * t1[2] + f2 * t2[2],
        )
        return force, (dz1, dz2), fn
