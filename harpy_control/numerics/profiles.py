"""Smooth time profiles shared by the gait start, the jump reference and posture blends."""

from __future__ import annotations

__all__ = ["smoothstep"]


def smoothstep(u: float) -> tuple[float, float, float, float]:
    """Quintic ``f(u)`` rising 0 -> 1 on [0, 1] (clamped outside) with zero rate and
    curvature at both ends: ``(F, f, f', f'')``, ``F`` its integral from 0."""
    u = min(max(u, 0.0), 1.0)
    f = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    df = 30.0 * u * u * (1.0 - u) ** 2
    ddf = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    F = u**4 * (2.5 - 3.0 * u + u * u)
    return F, f, df, ddf
