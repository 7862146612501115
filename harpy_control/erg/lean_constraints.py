"""Friction rows for a point foot in single support, on the lean of the centre of mass.

A point foot transmits no moment, and the thrusters act through the body with no pitch
authority: while one foot carries the robot, the ground force that keeps the robot from
pitching points from the foot ``c`` to the whole-body centre of mass ``p_G``, whatever the
thrust does (a horizontal thrust changes the force's size, not its direction). Its friction
ratio is then the lean of the CoM over the foot, ``(p_G - c)_x / (p_G - c)_z``, and the
applied reference ``x_w`` changes it only by where it puts the robot. (The swing leg's and
the torso's motion tilt the force for a moment; held still, the robot settles to the lean.)
These rows keep the lean of the CoM that ``x_w`` puts over the stance foot's anchor inside
the friction assumed there, ``p_G = x_w + o`` with ``o`` the CoM's offset from the body's
origin when the stance began. Scaled by the robot's weight over the CoM's height, they are in
newtons and read ``mu f_z -/+ f_x`` of the weight carried along the lean::

    h = (m g / l_z0) (mu (x_wz + o_z - c_z) -/+ (x_wx + o_x - c_x)) >= 0

``l_z0`` the CoM's height over the foot when the stance began. The rows stay the same
through a stance (a governor keeps fixed rows exactly, tick after tick) and are affine in
``x_w`` with the slope of the closed loop (the robot follows the reference): not the
degenerate rows of a force taken along the leg at the current state, which no reference
changes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["lean_rows"]


def lean_rows(
    mu: float, foot: np.ndarray, offset: np.ndarray, weight: float, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """The two fore-aft lean rows ``J x_w + d >= 0`` (lean forward, lean backward) [N].

    Args:
        mu: Friction coefficient assumed under the foot.
        foot: The foot's anchor ``c`` (world frame) [m].
        offset: ``o``, the whole-body CoM minus the point the applied reference places
            (world frame) [m].
        weight: ``m g`` [N].
        height: ``l_z0`` [m] (at least 1 cm is used).

    Returns:
        ``J`` (2, 3) and ``d`` (2,): rows ``mu l_z - l_x`` and ``mu l_z + l_x`` of the lean
        ``l = x_w + o - c``, times ``m g / l_z0``.
    """
    c = np.asarray(foot, dtype=float) - np.asarray(offset, dtype=float)
    scale = float(weight) / max(float(height), 0.01)
    J = scale * np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu]])
    d = scale * np.array([c[0] - mu * c[2], -c[0] - mu * c[2]])
    return J, d
