"""What the figures read from a record beyond its arrays: the torso's attitude in degrees."""

from __future__ import annotations

import numpy as np

__all__ = ["rpy_deg"]


def rpy_deg(quat_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch and yaw [deg] of base quaternions ``(N, 4)`` (x, y, z, w), the yaw
    unwrapped: ``(N, 3)``."""
    x, y, z, w = (quat_xyzw[:, i] for i in range(4))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return np.degrees(np.stack((roll, pitch, yaw), axis=1))
