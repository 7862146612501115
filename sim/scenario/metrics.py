"""Metrics of a run, computed from its record alone (so a saved ``.npz`` reproduces them).

Values that a run has no data for (no ERG signals, no walking) are ``None`` (JSON null).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.io.atomic_file import write_atomic
from harpy_control.io.record import Record
from harpy_control.robot.energy import energy_by_mode, thrust_impulse_per_jump
from harpy_control.robot.model import RobotModel
from harpy_control.walking.controller import GOVERNED_MODES
from sim.loop.noise import noise_metrics
from sim.physics.terrain import EDGE_RADIUS
from sim.scenario.box_clearance import box_clearances, min_box_clearance

__all__ = [
    "ENERGY_GROUPS",
    "ROW_TOLERANCE",
    "SLIP_DISTANCE",
    "compute_metrics",
    "force_ratio_error",
    "judged",
    "judged_status",
    "quaternion_to_rpy",
    "run_issues",
    "write_metrics",
]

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


def _stance_analysis(record: Record, dt: float) -> dict[str, Any]:
    """Slip events and the slide of each loaded stance foot.

    A stance phase is a run of steps in which a foot is loaded (in contact, > 1 N). Its
    anchor is where the foot is at the first loaded instant (nothing of the touchdown is
    left out); its slide is the farthest the foot gets from it in the ground plane, and
    the phase slips once if that exceeds ``SLIP_DISTANCE``.

    Returns:
        ``stances``, ``slip_events``, ``max_stance_slip_m`` (the largest slide) and
        ``total_stance_slide_m`` (the sum of every stance's slide).
    """
    pos = record["foot_pos"][:, :, :2]
    grf = record["grf"]
    surface = record["foot_surface"]
    slides: list[float] = []
    for k in range(pos.shape[1]):
        loaded = (surface[:, k] >= 0) & (np.linalg.norm(grf[:, k], axis=1) > _MIN_LOAD)
        edges = np.flatnonzero(np.diff(np.r_[0, loaded.astype(np.int8), 0]))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            slide = np.linalg.norm(pos[start:stop, k] - pos[start, k], axis=1)
            slides.append(float(slide.max()))
    return {
        "stances": len(slides),
        "slip_events": sum(x > SLIP_DISTANCE for x in slides),
        "max_stance_slip_m": max(slides, default=0.0),
        "total_stance_slide_m": float(sum(slides)),
    }


def _forward_speed(x: np.ndarray, walking: np.ndarray, dt: float) -> float:
    """Mean forward speed over the walking rows (the whole run if it never walks) [m/s]."""
    if walking.any():
        rows = np.flatnonzero(walking)
        return float((x[rows[-1]] - x[rows[0]]) / ((rows[-1] - rows[0] + 1) * dt))
    return float((x[-1] - x[0]) / (len(x) * dt))


ROW_TOLERANCE = 1e-6
"""An enforced row above ``-ROW_TOLERANCE`` [N] holds (the governor's clipped step ends on
its boundary to round-off)."""


def _erg_ticks(signals: dict[str, np.ndarray]) -> np.ndarray | None:
    """The rows at which the governor updated (a new ``erg_tick``), ``None`` without it."""
    tick = signals.get("erg_tick")
    if tick is None:
        return None
    finite = np.isfinite(tick)
    new = finite & np.r_[True, tick[1:] != tick[:-1]]
    return np.flatnonzero(new)


def _erg_metrics(record: Record, signals: dict[str, np.ndarray]) -> dict[str, Any]:
    """The governor's own figures, over every one of its updates, nothing added or left
    out: ``min_h_w`` the least of the rows exactly as it enforced them at the applied
    reference it chose, ``min_h_r`` at the desired one; how often and how much a new
    support set's phase-in acted (moved the applied reference, lowered a load threshold)."""
    ticks = _erg_ticks(signals)
    h_w, h_r = signals.get("h_w"), signals.get("h_r")
    if ticks is None or h_w is None or h_r is None or not ticks.size:
        return {
            "erg_ticks": 0, "min_h_w": None, "min_h_w_t": None, "min_h_r": None,
            "erg_violated_ticks": None, "erg_support_changes": None,
            "erg_phase_in_shifts": None, "erg_phase_in_max_shift_m": None,
            "erg_phase_in_relieved_ticks": None, "erg_phase_in_max_relief_n": None,
        }  # fmt: skip
    t = record["t"]
    least = np.where(np.isfinite(h_w[ticks]), h_w[ticks], np.inf).min(axis=1)
    worst = int(np.argmin(least))
    # a record from before the phase-in was counted has none of its signals
    none = np.full(len(record["t"]), np.nan)
    shift = signals.get("erg_shift", none)[ticks]
    relief = signals.get("erg_load_relief", none)[ticks]
    started = signals.get("erg_support_started", none)[ticks]
    return {
        "erg_ticks": int(ticks.size),
        "min_h_w": _finite_min(h_w[ticks]),
        "min_h_w_t": float(t[ticks[worst]]) if np.isfinite(least[worst]) else None,
        "min_h_r": _finite_min(h_r[ticks]),
        "erg_violated_ticks": int(np.count_nonzero(least < -ROW_TOLERANCE)),
        "erg_support_changes": int(np.count_nonzero(np.diff(started) != 0)) + 1,
        "erg_phase_in_shifts": int(np.count_nonzero(shift > 0.0)),
        "erg_phase_in_max_shift_m": _finite_max(shift),
        "erg_phase_in_relieved_ticks": int(np.count_nonzero(relief > 0.0)),
        "erg_phase_in_max_relief_n": _finite_max(relief),
    }


def force_ratio_error(predicted: np.ndarray, grf: np.ndarray) -> np.ndarray:
    """``|r_pred - r_meas|`` per row and foot, ``r = (f_x, f_y) / f_z`` (NaN where either
    force has no positive normal part)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        rp = predicted[..., :2] / predicted[..., 2:3]
        rm = grf[..., :2] / grf[..., 2:3]
    bad = ~(predicted[..., 2] > 0.0) | ~(grf[..., 2] > 0.0)
    err = np.linalg.norm(rp - rm, axis=-1)
    err[bad] = np.nan
    return err


def _friction_metrics(record: Record, modes: np.ndarray) -> dict[str, Any]:
    """What the feet's contact forces did (the record's contact truth): the largest
    friction use, the fractions of loaded samples above the friction the governor assumed
    (where it runs; and ``_all``: every loaded sample once it has assumed one, its
    assumption held) and above the surface's ``mu_s`` (everywhere); the governor's
    predicted against the measured force ratio of each loaded foot it governs, over every
    such sample (its prediction held from the update before) and at each update (the
    prediction of the update before against the force measured there)."""
    use = record.arrays.get("friction_use")
    if use is None:  # a record from before the contact truth was recorded
        keys = ("friction_loaded_samples", "max_friction_use", "friction_above_mu_s_fraction",
                "friction_governed_samples", "friction_above_assumed_fraction",
                "friction_above_assumed_fraction_all",
                "erg_force_ratio_rms", "erg_force_ratio_max", "erg_force_ratio_coverage",
                "erg_force_ratio_tick_rms", "erg_force_ratio_tick_max")  # fmt: skip
        return dict.fromkeys(keys)
    loaded = np.isfinite(use)
    mu_s = record["foot_mu_s"]
    out: dict[str, Any] = {
        "friction_loaded_samples": int(loaded.sum()),
        "max_friction_use": _finite_max(use),
        "friction_above_mu_s_fraction": (
            float(np.mean(use[loaded] > mu_s[loaded])) if loaded.any() else None
        ),
    }
    signals = record.signals
    assumed = signals.get("erg_mu")
    names = record.mode_names
    governed_modes = [names.index(m) for m in GOVERNED_MODES if m in names]
    governed = np.isin(modes, governed_modes)[:, None] & loaded
    if assumed is not None:
        governed &= np.isfinite(assumed)
    out["friction_governed_samples"] = int(governed.sum())
    out["friction_above_assumed_fraction"] = (
        float(np.mean(use[governed] > assumed[governed]))
        if assumed is not None and governed.any()
        else None
    )
    # the same over every loaded sample once the governor has assumed a friction (its last
    # assumption held through the jumps, where it does not run): nothing left out
    known = loaded & np.isfinite(assumed) if assumed is not None else None
    out["friction_above_assumed_fraction_all"] = (
        float(np.mean(use[known] > assumed[known])) if known is not None and known.any() else None
    )
    out.update(_prediction_metrics(record, signals, governed))
    return out


def _prediction_metrics(
    record: Record, signals: dict[str, np.ndarray], governed: np.ndarray
) -> dict[str, Any]:
    """:func:`_friction_metrics`'s prediction figures."""
    predicted = signals.get("erg_force_pred")
    ticks = _erg_ticks(signals)
    if predicted is None or ticks is None or not governed.any():
        return {"erg_force_ratio_rms": None, "erg_force_ratio_max": None,
                "erg_force_ratio_coverage": None, "erg_force_ratio_tick_rms": None,
                "erg_force_ratio_tick_max": None}  # fmt: skip
    err = force_ratio_error(predicted, record["grf"])
    held = governed & np.isfinite(predicted[..., 2])
    samples = err[held & np.isfinite(err)]
    # at each update: the previous update's prediction against the force measured there
    before = np.full_like(predicted, np.nan)
    before[ticks[1:]] = predicted[ticks[1:] - 1]
    tick_err = force_ratio_error(before[ticks], record["grf"][ticks])
    tick_err = tick_err[governed[ticks] & np.isfinite(tick_err)]
    return {
        "erg_force_ratio_rms": _rms(samples),
        "erg_force_ratio_max": float(samples.max()) if samples.size else None,
        "erg_force_ratio_coverage": float(held.sum() / governed.sum()),
        "erg_force_ratio_tick_rms": _rms(tick_err),
        "erg_force_ratio_tick_max": float(tick_err.max()) if tick_err.size else None,
    }


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def _finite_max(values: np.ndarray | None) -> float | None:
    if values is None:
        return None
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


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
            "flight_max_com_error_x_m": None,
            "flight_max_com_error_z_m": None,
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
    gap = flight_com_error(record, airborne)
    in_air = np.linalg.norm(gap, axis=1)
    landing = signals.get("landing_foot_ahead_m")
    return {
        "jumps": len(spans),
        "max_airborne_s": max(((b - a) * dt for a, b in spans), default=0.0),
        "flight_rms_com_error_m": float(np.sqrt(np.mean(in_air**2))) if in_air.size else None,
        "flight_max_com_error_m": float(in_air.max()) if in_air.size else None,
        "flight_max_com_error_x_m": float(np.abs(gap[:, 0]).max()) if in_air.size else None,
        "flight_max_com_error_z_m": float(np.abs(gap[:, 1]).max()) if in_air.size else None,
        "landing_min_foot_ahead_m": _finite_min(landing),
        "mpc_solve_us_p50": _percentile(signals["mpc_solve_us"][flight], 50),
        "mpc_solve_us_p99": _percentile(signals["mpc_solve_us"][flight], 99),
        "mpc_tick_us_p50": _percentile(signals["mpc_tick_us"][flight], 50),
        "mpc_fallbacks": int(np.nanmax(signals["mpc_fallbacks"])),
    }


@functools.lru_cache(maxsize=4)
def _robot(urdf: str) -> RobotModel:
    """The model of a record's URDF (kept: records of one robot share it)."""
    return RobotModel.load(urdf)


def flight_com_error(record: Record, rows: np.ndarray) -> np.ndarray:
    """The whole-body CoM (from the record's states, Pinocchio) less the flight's CoM
    reference, world (x, z) [m], at each controller tick among ``rows`` (bool, per row):
    the rows where the reference signal was computed (it changes), so that the reference
    held between ticks is not compared with the state that moved on. (k, 2)."""
    ref = record.signals["flight_com_ref"]
    ticked = np.ones(len(ref), dtype=bool)
    ticked[1:] = np.any(ref[1:] != ref[:-1], axis=1)
    idx = np.flatnonzero(ticked & rows & np.isfinite(ref).all(axis=1))
    if not idx.size:
        return np.zeros((0, 2))
    robot = _robot(record.urdf)
    q = record["q"]
    com = np.array([robot.com(q[i])[0][[0, 2]] for i in idx])
    return com - ref[idx]


def _per_jump(record: Record, name: str) -> list[float]:
    """A flight signal's value at each flight's start (one per jump, in order; NaN where
    it was not set, e.g. a fixed reference's planned clearance)."""
    values = record.signals.get(name)
    if values is None or "flight" not in record.mode_names:
        return []
    flight = record["mode"] == record.mode_names.index("flight")
    starts = np.flatnonzero(flight & ~np.r_[False, flight[:-1]])
    # the signal is set from the flight's first tick on
    return [float(values[min(i + 1, len(values) - 1)]) for i in starts]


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
        **_erg_metrics(record, signals),
        **_friction_metrics(record, modes),
        **_stance_analysis(record, dt),
        "obstacle_contacts": obstacle,
        **_substep_metrics(record),
        "min_box_clearance_m": min_box_clearance(record),
        "box_clearance_m": box_clearances(record),
        "planned_box_clearance_m": _per_jump(record, "jump_planned_clearance"),
        **_effort_metrics(record, thrust_sum, thrust_total, walk_rows, weight),
        **_flight_metrics(record, modes, dt),
        **_energy_metrics(record),
        "erg_us_p50": _percentile(signals.get("erg_us"), 50),
        # per thruster: the delivered impulse, integral of |f| dt [N s] (shows a fault)
        "thrust_impulse_ns": [
            float(x) for x in np.linalg.norm(record["thrust"], axis=2).sum(0) * dt
        ],
        **noise_metrics(signals),
        "wall_s": float(record.meta["wall_s"]),
        "rtf": float(record.meta["rtf"]),
    }
    metrics["issues"] = run_issues(metrics)
    metrics["status"] = judged_status(record.status, metrics["issues"])
    return metrics


def run_issues(metrics: dict[str, Any]) -> list[str]:
    """What went wrong in a run that did not fall, one short phrase each: feet that
    slipped, obstacles touched, governor rows that did not hold. Empty for a clean run."""
    issues = []
    slips = metrics.get("slip_events") or 0
    if slips:
        slide = 1e3 * metrics["max_stance_slip_m"]
        issues.append(f"{slips} slip event{'s' * (slips > 1)} (largest slide {slide:.1f} mm)")
    contacts = metrics.get("obstacle_contacts") or 0
    if contacts:
        issues.append(f"{contacts} obstacle contact{'s' * (contacts > 1)}")
    violated = metrics.get("erg_violated_ticks") or 0
    if violated:
        issues.append(
            f"governor rows violated at {violated} update{'s' * (violated > 1)} "
            f"(min h_w {metrics['min_h_w']:.3g} N at t = {metrics['min_h_w_t']:.3f} s)"
        )
    return issues


def judged_status(status: str, issues: list[str]) -> str:
    """A run's status from the loop's and its issues: ``degraded`` for an ``ok`` run with
    issues, the loop's otherwise."""
    return "degraded" if status == "ok" and issues else status


def judged(record: Record) -> Record:
    """The record with its status judged: an ``ok`` run with issues (:func:`run_issues`:
    slips, obstacle contacts, governor rows that did not hold) becomes ``degraded``, its
    message the issues in one line; any other record as it is. Computes only what the
    issues need (not every metric)."""
    if record.status != "ok" or len(record["t"]) == 0:
        return record
    facts = {
        **_stance_analysis(record, float(record.meta["dt"])),
        "obstacle_contacts": _obstacle_contacts(record),
        **_erg_metrics(record, record.signals),
    }
    issues = run_issues(facts)
    if not issues:
        return record
    return dataclasses.replace(record, status="degraded", message="; ".join(issues))


ENERGY_GROUPS = ("walk", "stand", "jump", "flight", "all")
"""The modes (and groups of modes) whose energy the metrics give
(:mod:`harpy_control.robot.energy`)."""

_ENERGY_KEYS = {
    "energy_{}_j": "energy_j",
    "thrust_energy_{}_j": "thrust_energy_j",
    "joint_energy_{}_j": "joint_energy_j",
    "distance_{}_m": "distance_m",
    "speed_{}_mps": "speed_mps",
    "cost_of_transport_{}": "cost_of_transport",
}


def _energy_metrics(record: Record) -> dict[str, Any]:
    """What the run cost per mode (:data:`ENERGY_GROUPS`; ``None`` for a mode it never
    entered) and each jump's thrust impulse."""
    by_mode = energy_by_mode(record)
    out: dict[str, Any] = {}
    for group in ENERGY_GROUPS:
        figures = by_mode.get(group, {})
        for key, field in _ENERGY_KEYS.items():
            out[key.format(group)] = figures.get(field)
    out["thrust_impulse_per_jump_ns"] = thrust_impulse_per_jump(record)
    return out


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
        "issues": [],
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


def _substep_metrics(record: Record) -> dict[str, Any]:
    """The steps the integrator took again in substeps (a stiff contact's entry,
    ``sim.physics.stiff_step``): how many, and the most substeps one took (``None`` for a
    record without the count)."""
    substeps = record.arrays.get("substeps")
    if substeps is None:
        return {"retaken_steps": None, "max_substeps": None}
    return {
        "retaken_steps": int(np.count_nonzero(substeps > 1)),
        "max_substeps": int(substeps.max(initial=0)),
    }


def _obstacle_contacts(record: Record) -> int:
    """How many times a foot lands on an obstacle box (a foot on one at the start counts).
    A ``walkable`` box (a tread) is an obstacle only through its sides: a contact counts
    there when the foot is more than the edges' rounding below the tread's top."""
    obstacle = 0
    surf = record["foot_surface"]
    boxes = record.scenario.get("terrain", {}).get("boxes", [])
    tops = np.full(len(boxes) + 1, np.inf)  # by surface id; inf: any contact counts
    for k, box in enumerate(boxes):
        if box.get("walkable", False):
            tops[k + 1] = float(box["center"][2]) + 0.5 * float(box["size"][2])
    z = record["foot_pos"][:, :, 2]
    for k in range(surf.shape[1]):
        ids = np.clip(surf[:, k], 0, len(boxes))
        on_box = (surf[:, k] >= 1) & (z[:, k] < tops[ids] - EDGE_RADIUS)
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
        ``schedule_end_s`` (when the supervisor's schedule ended, its last segment done;
        ``None`` where it did not, or no supervisor ran), ``fell`` and ``diverged``, in
        that order.
    """
    done = signals.get("schedule_done")
    ended = np.flatnonzero(done >= 1.0) if done is not None else np.zeros(0, dtype=int)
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
        "schedule_end_s": float(record["t"][ended[0]]) if ended.size else None,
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
