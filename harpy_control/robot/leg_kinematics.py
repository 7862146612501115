"""Closed-form sagittal kinematics of one leg (hip frontal angle zero).

In the x-z plane of the hip frame, write a vector ``(x, z)`` as the complex number
``w = z + i x``; then ``R_y(phi)`` is multiplication by ``exp(i phi)`` and the foot of
eq:pos_other, in its equivalent serial chain, is

    w_F = exp(i phi_h) (w_a + exp(i phi_k) w_b),

with ``w_a`` the hip-to-knee-joint vector (``l_3 + l_4a``, thigh frame) and ``w_b`` the shank
(``l_4b``, shank frame). The leg lengths come from :class:`LegGeometry`, so the solution
follows the URDF. This is the standing posture's solver and an independent check of the
Jacobian-based IK.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from harpy_control.robot.model import LegGeometry

__all__ = ["SagittalIKResult", "sagittal_leg_fk", "sagittal_leg_ik"]


@dataclass(frozen=True)
class SagittalIKResult:
    """Result of :func:`sagittal_leg_ik`.

    Attributes:
        hip: Hip sagittal angle phi_h [rad].
        knee: Knee angle phi_k [rad].
        reachable: False when the target was outside the leg's reach and the closest
            reachable point along the same direction was used.
    """

    hip: float
    knee: float
    reachable: bool


def _leg_vectors(leg: LegGeometry) -> tuple[complex, complex]:
    a = leg.l3 + leg.l4a
    b = leg.l4b
    return complex(a[2], a[0]), complex(b[2], b[0])


def sagittal_leg_fk(leg: LegGeometry, hip: float, knee: float) -> tuple[float, float]:
    """Foot ``(x, z)`` relative to the hip sagittal joint H, hip frame [m]."""
    wa, wb = _leg_vectors(leg)
    w = cmath.exp(1j * hip) * (wa + cmath.exp(1j * knee) * wb)
    return w.imag, w.real


def sagittal_leg_ik(
    leg: LegGeometry, x: float, z: float, knee_bounds: tuple[float, float]
) -> SagittalIKResult:
    """Hip and knee angles that put the foot at ``(x, z)`` relative to H (hip frame).

    Of the two knee solutions, the one inside ``knee_bounds`` (the knee's joint limits) is
    returned; if both or neither are, the one nearer the middle of the range.
    """
    wa, wb = _leg_vectors(leg)
    target = complex(z, x)
    dist = abs(target)
    reachable = leg.min_reach <= dist <= leg.max_reach
    if not reachable:
        clamped = min(max(dist, leg.min_reach), leg.max_reach)
        target = target / dist * clamped if dist > 0.0 else complex(-clamped, 0.0)
        dist = clamped
    cross = wa.conjugate() * wb
    rho, beta = abs(cross), cmath.phase(cross)
    c = (dist**2 - abs(wa) ** 2 - abs(wb) ** 2) / (2.0 * rho)
    base = math.acos(max(-1.0, min(1.0, c)))
    lo, hi = knee_bounds
    mid = 0.5 * (lo + hi)

    def wrap(angle: float) -> float:
        return (angle - mid + math.pi) % (2.0 * math.pi) - math.pi + mid

    candidates = [wrap(base - beta), wrap(-base - beta)]
    inside = [k for k in candidates if lo <= k <= hi]
    pool = inside if len(inside) == 1 else candidates
    knee = min(pool, key=lambda k: abs(k - mid))
    hip = cmath.phase(target) - cmath.phase(wa + cmath.exp(1j * knee) * wb)
    hip = (hip + math.pi) % (2.0 * math.pi) - math.pi
    return SagittalIKResult(hip=hip, knee=knee, reachable=reachable)
