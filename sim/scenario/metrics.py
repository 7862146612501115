"""Metrics of a run, computed from its record alone (so a saved ``.npz`` reproduces them).

Values that a run has no data for (no ERG signals, no walking) are ``None`` (JSON null).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.io.atomic_file import write_atomic
from harpy_control.io.record import Record
from sim.loop.noise import noise_metrics
from sim.scenario.box_clearance import min_box_clearance

__all__ = ["SLIP_DISTANCE", "compute_metrics", "write_metrics", "quaternion_to_rpy"]

SLIP_DISTANCE = 0.002
"""A loaded stance foot that slides farther than this from where it settled slips [m]."""
_MIN_LOAD = 1.0  # [N] normal force for a foot to count as loaded


def quaternion_to_rpy(quat_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] (Z-Y-X convention) of unit quaternions, shape (N, 3)."""
    x, y, z, w = (quat_xyzw[:, i] for i in range(4))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack((roll, pitch, yaw), axis=1)


def _finite_min(values: np.ndarray | None) -> float | None:
    if values is None:
        return None
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def _percentile(values: np.ndarray | None, p: float) -> float | None:
    if values is None:
        return None
    finite = values[np.isfinite(values)]
    return float(np.percentile(finite, p)) if finite.size else None


def _stance_analysis(record: Record, dt: float) -> tuple[int, float]:
    """Slip events and the largest slide of a loaded stance foot [m].

    A stance phase is a run of steps in which a foot is loaded (in contact, > 1 N). Its
    anchor is where the foot is at the first loaded instant (nothing of the touchdown is
    left out); the phase slips once if the foot later slides more than ``SLIP_DISTANCE``
    from it, in the ground plane.
    """
    pos = record["foot_pos"][:, :, :2]
    grf = record["grf"]
    surface = record["foot_surface"]
    events = 0
    worst = 0.0
    for k in range(pos.shape[1]):
        loaded = (surface[:, k] >= 0) & (np.linalg.norm(grf[:, k], axis=1) > _MIN_LOAD)
        edges = np.flatnonzero(np.diff(np.r_[0, loaded.astype(np.int8), 0]))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            slide = np.linalg.norm(pos[start:stop, k] - pos[start, k], axis=1)
            worst = max(worst, float(slide.max()))
            events += int(slide.max() > SLIP_DISTANCE)
    return events, worst


def _forward_speed(x: np.ndarray, walking: np.ndarray, dt: float) -> float:
    """Mean forward speed over the walking rows (the whole run if it never walks) [m/s]."""
    if walking.any():
        rows = np.flatnonzero(walking)
        return float((x[rows[-1]] - x[rows[0]]) / ((rows[-1] - rows[0] + 1) * dt))
    return float((x[-1] - x[0]) / (len(x) * dt))


def _erg_metrics(signals: dict[str, np.ndarray]) -> dict[str, Any]:
    """The ERG's constraint values over every one of its ticks, nothing left out: of the
    applied reference (``h_w``, on the rows the governor enforced, a new support set's
    phase-in slack included) and of the target (``h_r``); ``min_h_w_raw`` is the applied
    reference on the rows without that slack, the same ticks."""
    h_w, h_r = signals.get("h_w"), signals.get("h_r")
    changed = signals.get("erg_support_changed")
    return {
        "min_h_w": _finite_min(h_w),
        "min_h_w_raw": _finite_min(signals.get("h_w_raw")),
        "min_h_r": _finite_min(h_r),
        "erg_support_changes": (
            int(np.count_nonzero(np.diff(np.r_[0.0, changed]) > 0)) if changed is not None else None
        ),
    }


def _flight_metrics(record: Record, modes: np.ndarray, dt: float) -> dict[str, Any]:
    """Jumps: take-offs, time in the air, CoM tracking in the air, landing, the MPC."""
    signals = record.signals
    needed = ("flight_com", "flight_com_ref", "mpc_solve_us", "mpc_tick_us", "mpc_fallbacks")
    if "flight" not in record.mode_names or any(k not in signals for k in needed):
        return {
            "jumps": 0,
            "max_airborne_s": 0.0,
            "flight_rms_com_error_m": None,
            "flight_max_com_error_m": None,
            "landing_min_foot_ahead_m": None,
            "mpc_solve_us_p50": None,
            "mpc_solve_us_p99": None,
            "mpc_tick_us_p50": None,
            "mpc_fallbacks": None,
        }
    flight = modes == record.mode_names.index("flight")
    contact = (record["foot_surface"] >= 0).any(axis=1)
    airborne = flight & ~contact
    edges = np.flatnonzero(np.diff(np.r_[0, airborne.astype(np.int8), 0]))
    spans = [(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if (b - a) * dt > 0.1]
    err = np.linalg.norm(signals["flight_com"] - signals["flight_com_ref"], axis=1)
    in_air = err[airborne]
    landing = signals.get("landing_foot_ahead_m")
    return {
        "jumps": len(spans),
        "max_airborne_s": max(((b - a) * dt for a, b in spans), default=0.0),
        "flight_rms_com_error_m": float(np.sqrt(np.mean(in_air**2))) if in_air.size else None,
        "flight_max_com_error_m": float(in_air.max()) if in_air.size else None,
        "landing_min_foot_ahead_m": _finite_min(landing),
        "mpc_solve_us_p50": _percentile(signals["mpc_solve_us"][flight], 50),
        "mpc_solve_us_p99": _percentile(signals["mpc_solve_us"][flight], 99),
        "mpc_tick_us_p50": _percentile(signals["mpc_tick_us"][flight], 50),
        "mpc_fallbacks": int(np.nanmax(signals["mpc_fallbacks"])),
    }


def compute_metrics(record: Record) -> dict[str, Any]:
    """Every metric of DESIGN.md "Contracts", plus standing and creep figures."""
    dt = float(record.meta["dt"])
    t = record["t"]
    q = record["q"]
    n = len(t)
    if n == 0:  # failed before its first step: only what the record can say
        return _empty_run_metrics(record)
    duration = n * dt
    period = float(record.scenario.get("cycle_period", 0.75))
    rpy = quaternion_to_rpy(q[:, 3:7])
    yaw = np.unwrap(rpy[:, 2]) - rpy[0, 2]
    weight = float(record.meta["total_mass"]) * float(record.meta["gravity"])
    grf_z = record["grf"][:, :, 2].sum(axis=1)
    tail = slice(max(0, n - max(1, int(round(0.5 / dt)))), n)
    z = q[:, 2]
    settled = float(z[tail].mean())
    signals = record.signals
    modes = record["mode"]
    walk_rows = _walking_rows(record, modes, n)
    thrust_sum = record["thrust"].sum(axis=1)  # net thruster force: differential parts cancel
    thrust_total = np.linalg.norm(thrust_sum, axis=1)
    slips, slip = _stance_analysis(record, dt)
    obstacle = _obstacle_contacts(record)
    metrics: dict[str, Any] = {
        **_run_outcome(record, signals, duration, period),
        "max_abs_roll_deg": float(np.degrees(np.abs(rpy[:, 0]).max())),
        "max_abs_pitch_deg": float(np.degrees(np.abs(rpy[:, 1]).max())),
        "max_abs_yaw_deg": float(np.degrees(np.abs(yaw).max())),
        "mean_forward_speed_mps": _forward_speed(q[:, 0], walk_rows, dt),
        "base_height_settled_m": settled,
        "max_base_height_deviation_m": float(np.abs(z - settled).max()),
        "settled_total_grf_z_n": float(grf_z[tail].mean()),
        "weight_n": weight,
        **_erg_metrics(signals),
        "slip_events": slips,
        "max_stance_slip_m": slip,
        "obstacle_contacts": obstacle,
        "min_box_clearance_m": min_box_clearance(record),
        **_effort_metrics(record, thrust_sum, thrust_total, walk_rows, weight),
        **_flight_metrics(record, modes, dt),
        "erg_us_p50": _percentile(signals.get("erg_us"), 50),
        # per thruster: the delivered impulse, integral of |f| dt [N s] (shows a fault)
        "thrust_impulse_ns": [
            float(x) for x in np.linalg.norm(record["thrust"], axis=2).sum(0) * dt
        ],
        **noise_metrics(signals),
        "wall_s": float(record.meta["wall_s"]),
        "rtf": float(record.meta["rtf"]),
    }
    return metrics


def _empty_run_metrics(record: Record) -> dict[str, Any]:
    """The metrics of a run that failed before its first step: only what the record can
    say."""
    return {
        "scenario": record.scenario.get("name"),
        "status": record.status,
        "message": record.message,
        "duration_s": 0.0,
        "cycles_completed": 0,
        "fell": record.status == "fell",
        "diverged": record.status == "diverged",
        "wall_s": float(record.meta.get("wall_s", 0.0)),
        "rtf": 0.0,
    }


def _walking_rows(record: Record, modes: np.ndarray, n: int) -> np.ndarray:
    """Which of the ``n`` rows are in the ``walk`` mode (none if the run has no such mode).

    Args:
        record: The run.
        modes: The record's mode index per row, (n,).
        n: The number of rows.

    Returns:
        A boolean mask, (n,).
    """
    walk_rows = np.zeros(n, dtype=bool)
    if "walk" in record.mode_names:
        walk_rows = modes == record.mode_names.index("walk")
    return walk_rows


def _obstacle_contacts(record: Record) -> int:
    """How many times a foot lands on an obstacle box (a foot on one at the start counts)."""
    obstacle = 0
    surf = record["foot_surface"]
    for k in range(surf.shape[1]):
        on_box = surf[:, k] >= 1
        obstacle += int(on_box[0]) + int(np.count_nonzero(on_box[1:] & ~on_box[:-1]))
    return obstacle


def _run_outcome(
    record: Record, signals: dict[str, np.ndarray], duration: float, period: float
) -> dict[str, Any]:
    """The run's name, status, length and whether it fell or diverged.

    Args:
        record: The run.
        signals: The record's controller signals.
        duration: The run's length [s].
        period: One gait cycle [s], for ``cycles_completed`` when no controller counts
            them.

    Returns:
        ``scenario``, ``status``, ``message``, ``duration_s``, ``cycles_completed``,
        ``fell`` and ``diverged``, in that order.
    """
    return {
        "scenario": record.scenario.get("name"),
        "status": record.status,
        "message": record.message,
        "duration_s": duration,
        "cycles_completed": (
            int(np.nanmax(signals["cycles_completed"]))
            if "cycles_completed" in signals
            else int(math.floor(duration / period + 1e-9))
        ),
        "fell": record.status == "fell",
        "diverged": record.status == "diverged",
    }


def _effort_metrics(
    record: Record,
    thrust_sum: np.ndarray,
    thrust_total: np.ndarray,
    walk_rows: np.ndarray,
    weight: float,
) -> dict[str, Any]:
    """The thrust used, relative to the weight, and the steps at a torque or thrust limit.

    Args:
        record: The run.
        thrust_sum: The net thruster force per row [N], (n, 3).
        thrust_total: Its magnitude per row [N], (n,).
        walk_rows: Which rows are in the ``walk`` mode, (n,).
        weight: The robot's weight [N].

    Returns:
        ``mean_walking_thrust_to_weight``, ``mean_walking_vertical_thrust_to_weight``,
        ``max_thrust_to_weight``, ``torque_limit_steps`` and ``thrust_limit_steps``, in that
        order.
    """
    return {
        "mean_walking_thrust_to_weight": (
            float(thrust_total[walk_rows].mean() / weight) if walk_rows.any() else None
        ),
        "mean_walking_vertical_thrust_to_weight": (
            float(np.abs(thrust_sum[walk_rows, 2]).mean() / weight) if walk_rows.any() else None
        ),
        "max_thrust_to_weight": float(thrust_total.max() / weight),
        "torque_limit_steps": int(np.count_nonzero(record["tau_saturated"].any(axis=1))),
        "thrust_limit_steps": int(np.count_nonzero(record["thrust_saturated"].any(axis=1))),
    }


def write_metrics(metrics: dict[str, Any], path: str | Path) -> Path:
    """Write metrics as JSON (atomically, NaN as null)."""
    clean = {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in metrics.items()
    }
    text = json.dumps(clean, indent=2, sort_keys=True) + "\n"
    return write_atomic(path, lambda fh: fh.write(text.encode("utf-8")), "metrics")
