"""Fourth-order Runge-Kutta on the configuration manifold (Runge-Kutta-Munthe-Kaas).

The state is ``(q, v, z)``: Pinocchio's configuration (free-flyer root), velocity, and the
ground model's bristle deflections. Configurations are only ever moved by
``pin.integrate``. The stages are taken in the Lie algebra of the free-flyer: each stage's
base velocity ``w`` (expressed at its own configuration ``q exp(theta)``) is carried back to
the algebra at ``q`` with ``dexp^{-1}_{-theta} w ~ w + [theta, w]/2 + [theta, [theta, w]]/12``,
which keeps the scheme fourth order (RKMK4); the joints are Euclidean.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["Derivative", "rk4_step"]

Derivative = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``f(q, v, z) -> (dv/dt, dz/dt)``."""


def _dexpinv(theta: np.ndarray, w: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """``scale`` times ``w`` with its free-flyer block mapped by ``dexp^{-1}_{-theta}`` (to
    second order).

    The se(3) bracket in Pinocchio's layout (linear, angular), as ``Motion.cross``:
    ``[(v1, o1), (v2, o2)] = (o1 x v2 + v1 x o2, o1 x o2)``; on scalars (the bracket's
    Motion objects cost twice as much; ``tests/physics/test_integrator.py`` checks it against
    ``pin.Motion.cross``).
    """
    v1x, v1y, v1z, o1x, o1y, o1z = theta[:6].tolist()
    v2x, v2y, v2z, o2x, o2y, o2z = w[:6].tolist()
    bvx = o1y * v2z - o1z * v2y + v1y * o2z - v1z * o2y  # b = [theta, w]
    bvy = o1z * v2x - o1x * v2z + v1z * o2x - v1x * o2z
    bvz = o1x * v2y - o1y * v2x + v1x * o2y - v1y * o2x
    box = o1y * o2z - o1z * o2y
    boy = o1z * o2x - o1x * o2z
    boz = o1x * o2y - o1y * o2x
    cvx = o1y * bvz - o1z * bvy + v1y * boz - v1z * boy  # c = [theta, b]
    cvy = o1z * bvx - o1x * bvz + v1z * box - v1x * boz
    cvz = o1x * bvy - o1y * bvx + v1x * boy - v1y * box
    cox = o1y * boz - o1z * boy
    coy = o1z * box - o1x * boz
    coz = o1x * boy - o1y * box
    out = scale * w
    out[:6] = (
        scale * (v2x + 0.5 * bvx + cvx / 12.0),
        scale * (v2y + 0.5 * bvy + cvy / 12.0),
        scale * (v2z + 0.5 * bvz + cvz / 12.0),
        scale * (o2x + 0.5 * box + cox / 12.0),
        scale * (o2y + 0.5 * boy + coy / 12.0),
        scale * (o2z + 0.5 * boz + coz / 12.0),
    )
    return out


def rk4_step(
    model: pin.Model,
    f: Derivative,
    q: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    dt: float,
    first: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One RK4 step of ``dq = v`` (on the manifold), ``dv = a``, ``dz = zdot``.

    Args:
        model: The Pinocchio model (for ``pin.integrate``).
        f: The derivative ``f(q, v, z) -> (a, zdot)``.
        q, v, z: State at the start of the step.
        dt: Step [s].
        first: ``f(q, v, z)`` if the caller already evaluated it.

    Returns:
        ``(q, v, z)`` after the step.

    The stage increments ``theta_i = c_i dt k_i`` are formed directly (``k_1 = v``,
    ``k_i = dexp^{-1}(theta_{i-1}, v_i)``), so that the update
    ``dt/6 (k_1 + 2 k_2 + 2 k_3 + k_4)`` is ``(theta_2 + 2 theta_3 + theta_4) / 3 + dt/6 k_4``.
    """
    a1, zd1 = f(q, v, z) if first is None else first
    h = 0.5 * dt
    integrate = pin.integrate
    th2 = h * v
    v2 = v + h * a1
    a2, zd2 = f(integrate(model, q, th2), v2, z + h * zd1)
    th3 = _dexpinv(th2, v2, h)
    v3 = v + h * a2
    a3, zd3 = f(integrate(model, q, th3), v3, z + h * zd2)
    th4 = _dexpinv(th3, v3, dt)
    v4 = v + dt * a3
    a4, zd4 = f(integrate(model, q, th4), v4, z + dt * zd3)
    s = dt / 6.0
    q_next = integrate(model, q, (th2 + 2.0 * th3 + th4) / 3.0 + _dexpinv(th4, v4, s))
    v_next = v + s * (a1 + 2.0 * (a2 + a3) + a4)
    z_next = z + s * (zd1 + 2.0 * (zd2 + zd3) + zd4)
    return q_next, v_next, z_next
