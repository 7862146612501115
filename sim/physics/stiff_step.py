"""A step that stays bounded through a stiff transient (an impact on a light link).

RK4 at the simulation's ``dt`` is stable for every contact the robot meets in normal use,
but a fast impact on a link whose effective mass along the contact normal is a few grams (a
shank meeting a box's edge sideways, a foot slammed into the ground with the leg across it)
has time constants below ``dt``, and one RK4 step then amplifies instead of damping. The
symptom is a step whose velocity change is far beyond anything the robot can do in ``dt``.
Such a step is taken again as ``substeps`` RK4 steps of ``dt / substeps`` (from the same
start, with the same held inputs), and again with ``substeps**2`` if that is still not
enough: a bounded cost, paid only in the steps that need it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from sim.physics.integrator import rk4_step

__all__ = ["MAX_STEP_DV", "SUBSTEPS", "bounded_step"]

MAX_STEP_DV = 5.0
"""Largest velocity change of one step taken as is [m/s, rad/s]; the robot's largest
accelerations (impacts included) change its rates by far less in 0.5 ms."""

SUBSTEPS = 10
"""Substeps of a step taken again (and their square, the second time)."""


def bounded_step(
    model: pin.Model,
    rhs: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    q: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    dt: float,
    first: tuple[np.ndarray, np.ndarray],
    substeps: int = SUBSTEPS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """One RK4 step of ``dt``, taken again in substeps when its velocity change exceeds
    :data:`MAX_STEP_DV` (see the module docstring).

    Returns:
        ``(q, v, z, n)``: the state after ``dt`` and the number of substeps used (1: the
        plain step).
    """
    q1, v1, z1 = rk4_step(model, rhs, q, v, z, dt, first=first)
    dv = v1 - v
    if dv.dot(dv) <= MAX_STEP_DV**2:  # NaN fails too
        return q1, v1, z1, 1
    for n in (substeps, substeps * substeps):
        h = dt / n
        qs, vs, zs = q, v, z
        ok = True
        for k in range(n):
            qs, vs, zs = rk4_step(model, rhs, qs, vs, zs, h, first=first if k == 0 else None)
            if not np.isfinite(vs).all():
                ok = False
                break
        if ok:
            dv = vs - v
            if dv.dot(dv) <= (MAX_STEP_DV * 4.0) ** 2 or n == substeps * substeps:
                return qs, vs, zs, n
    return q1, v1, z1, 1
