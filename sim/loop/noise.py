"""Sensor noise: what the controllers observe, never what the physics integrates.

A scenario names the standard deviations of zero-mean Gaussian noise, drawn afresh for
every observation (each controller tick), from a generator seeded by the run's ``seed``::

    seed = 7                   # the run's seed (top level; default 0)

    [noise]                    # the documented levels: a joint encoder, a MEMS IMU
    joint_angle = 0.002        # [rad] on each joint angle (q[7:])
    joint_rate = 0.05          # [rad/s] on each joint rate (v[6:])
    base_attitude = 0.01       # [rad] per axis of a small rotation of the base, in the
                               # base frame: q_obs = q * exp(dtheta)
    base_rate = 0.05           # [rad/s] on each base angular rate (v[3:6], base frame)

Each key defaults to 0 (that channel exact).

The base position and linear velocity, and the feet's positions, velocities and forces,
are observed exactly. Each draw is recorded as the signals ``sensor_noise/joint_angle``
(n_joints), ``sensor_noise/joint_rate`` (n_joints), ``sensor_noise/base_attitude`` (3) and
``sensor_noise/base_rate`` (3), so a record shows what the controllers were shown, and the
metrics give each one's measured standard deviation (:func:`noise_metrics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import ScenarioError

__all__ = ["NOISE_SIGNAL", "NoisySensors", "SensorNoise", "noise_metrics", "parse_noise"]

NOISE_SIGNAL = "sensor_noise/"
"""Prefix of the signals that record each draw."""

# metric name, unit suffix of each channel
_METRICS = {
    "joint_angle": "rad",
    "joint_rate": "radps",
    "base_attitude": "rad",
    "base_rate": "radps",
}


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the observation noise (see the module docstring).

    Attributes:
        joint_angle: On each joint angle [rad].
        joint_rate: On each joint rate [rad/s].
        base_attitude: Per axis of the base's attitude error, base frame [rad].
        base_rate: On each base angular rate, base frame [rad/s].
    """

    joint_angle: float = 0.0
    joint_rate: float = 0.0
    base_attitude: float = 0.0
    base_rate: float = 0.0


def parse_noise(raw: Any) -> SensorNoise | None:
    """Validate a scenario's ``[noise]`` table (``None``: no noise).

    Raises:
        ScenarioError: Not a table, an unknown key, or a value that is not a finite
            number >= 0.
    """
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ScenarioError("[noise] must be a table")
    unknown = sorted(set(raw) - set(_METRICS))
    if unknown:
        raise ScenarioError(f"[noise]: unknown key(s) {unknown}; allowed: {sorted(_METRICS)}")
    values = {}
    for key, value in raw.items():
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise ScenarioError(f"noise.{key} = {value!r} must be a finite number >= 0 [SI]")
        values[key] = float(value)
    return SensorNoise(**values)


class NoisySensors:
    """Draws the noise of each observation.

    Args:
        noise: The standard deviations.
        seed: The run's seed (the same seed, the same draws).
    """

    def __init__(self, noise: SensorNoise, seed: int) -> None:
        self.noise = noise
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5E2503]))
        self.signals: dict[str, np.ndarray] = {}

    def observe(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The observed ``(q, v)`` for the true state; the draws go to :attr:`signals`."""
        nj = v.shape[0] - 6
        s = self.noise
        rng = self._rng
        d_angle = rng.normal(0.0, 1.0, nj) * s.joint_angle
        d_rate = rng.normal(0.0, 1.0, nj) * s.joint_rate
        d_att = rng.normal(0.0, 1.0, 3) * s.base_attitude
        d_omega = rng.normal(0.0, 1.0, 3) * s.base_rate
        q_obs = np.array(q, dtype=float)
        v_obs = np.array(v, dtype=float)
        q_obs[7:] += d_angle
        v_obs[6:] += d_rate
        v_obs[3:6] += d_omega
        if s.base_attitude > 0.0:
            quat = pin.Quaternion(q[6], q[3], q[4], q[5])  # (w, x, y, z)
            rot = quat.toRotationMatrix() @ pin.exp3(d_att)
            coeffs = pin.Quaternion(rot).coeffs()  # (x, y, z, w)
            if float(coeffs @ q[3:7]) < 0.0:  # the same hemisphere as the true one
                coeffs = -coeffs
            q_obs[3:7] = coeffs
        self.signals = {
            NOISE_SIGNAL + "joint_angle": d_angle,
            NOISE_SIGNAL + "joint_rate": d_rate,
            NOISE_SIGNAL + "base_attitude": d_att,
            NOISE_SIGNAL + "base_rate": d_omega,
        }
        return q_obs, v_obs


def noise_metrics(signals: dict[str, np.ndarray]) -> dict[str, float | None]:
    """The measured standard deviation (root mean square about zero) of each noise channel
    over the run's draws, one per controller tick (the rows where the recorded draw
    changes); ``None`` without noise."""
    out: dict[str, float | None] = {}
    for key, unit in _METRICS.items():
        draws = signals.get(NOISE_SIGNAL + key)
        measured = None
        if draws is not None:
            rows = draws[np.isfinite(draws).all(axis=1)]
            if rows.size:
                fresh = np.r_[True, (np.diff(rows, axis=0) != 0.0).any(axis=1)]
                measured = float(np.sqrt(np.mean(rows[fresh] ** 2)))
        out[f"noise_{key}_std_{unit}"] = measured
    return out
