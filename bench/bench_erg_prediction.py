"""How well the governor's force model predicts the feet's forces, in ``paper``.

    python -m bench.bench_erg_prediction [--scenario NAME] [--json out.json]

At every update the walking governor records the force it predicts for each foot it
governs under the applied reference it chose (``signal/erg_force_pred``: the anchored model
with each leg's servo and the VLIP's leg force; in single support the moment balance about
the CoM, with the VLIP's thrust at the thrusters); the simulator records the force each foot
got. This prints the error of the predicted tangential ratio ``(f_x, f_y) / f_z`` against the
measured one, ``|r_pred - r_meas|``, over every loaded sample (more than 2.5 % of the weight)
while the governor runs, its prediction held from the update before (the figure the issue's
goal is on: at most 0.03 RMS), and, to say where it comes from, the same split by support
(one governed foot or two) and by the time since the last touchdown (the impact of a
landing foot is not in the model); and at each update, the previous update's prediction
against the force measured there.

It also prints two floors that no prediction held through an update's hold can beat, taken
from the measured ratios themselves: the best constant over each hold (each foot's mean
measured ratio over the hold) and the best affine function of the time in the hold (a
least-squares line per hold). A model that predicts one force per update is bounded below
by the first; the second is what predicting the force's course over the hold could reach.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.walking.controller import GOVERNED_MODES
from sim.loop.contact_truth import LOADED_FRACTION
from sim.scenario.metrics import compute_metrics, force_ratio_error
from sim.scenario.run import run_scenario

GOAL_RMS = 0.03
"""The issue's bound on the RMS error of the predicted ratio."""


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def hold_floors(
    ratio: np.ndarray, mask: np.ndarray, ticks: np.ndarray, t: np.ndarray
) -> tuple[float | None, float | None]:
    """The RMS of the measured ratio ``ratio`` (samples, feet, 2) about its best constant
    and its best affine function of time within each hold (updates at sample indices
    ``ticks``), over the samples in ``mask`` (samples, feet): the least error a prediction
    held through each hold, and one affine in the hold's time, could have."""
    bounds = np.r_[ticks, len(t)]
    const_sq: list[np.ndarray] = []
    line_sq: list[np.ndarray] = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        for k in range(ratio.shape[1]):
            sel = mask[a:b, k]
            if not sel.any():
                continue
            y = ratio[a:b, k][sel]
            const_sq.append(np.sum((y - y.mean(axis=0)) ** 2, axis=-1))
            tt = t[a:b][sel] - t[a]
            if len(tt) > 2:
                basis = np.column_stack([np.ones_like(tt), tt])
                coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
                line_sq.append(np.sum((y - basis @ coef) ** 2, axis=-1))
            else:  # two points or one: a line goes through them
                line_sq.append(np.zeros(len(tt)))
    if not const_sq:
        return None, None
    return (
        float(np.sqrt(np.mean(np.concatenate(const_sq)))),
        float(np.sqrt(np.mean(np.concatenate(line_sq)))),
    )


def run(scenario: str = "paper") -> dict[str, Any]:
    """The prediction figures of one run of ``scenario``."""
    record = run_scenario(scenario)
    m = compute_metrics(record)
    predicted = record["signal/erg_force_pred"]
    grf = record["grf"]
    weight = m["weight_n"]
    names = record.mode_names
    governed = np.isin(record["mode"], [names.index(x) for x in GOVERNED_MODES if x in names])
    err = force_ratio_error(predicted, grf)
    ok = governed[:, None] & (grf[..., 2] > LOADED_FRACTION * weight) & np.isfinite(err)
    single = (np.isfinite(predicted[..., 2]).sum(axis=1) == 1)[:, None]
    touching = record["foot_surface"] >= 0
    touchdown = np.zeros(len(grf), dtype=bool)
    touchdown[1:] = (touching[1:] & ~touching[:-1]).any(axis=1)
    t = record["t"]
    last = np.maximum.accumulate(np.where(touchdown, np.arange(len(t)), -(10**9)))
    since = np.where(last >= 0, t - t[np.maximum(last, 0)], np.inf)[:, None]
    parts = {
        "all": ok,
        "single support": ok & single,
        "double support": ok & ~single,
        "within 0.1 s of a touchdown": ok & (since < 0.1),
        "later than 0.1 s after a touchdown": ok & ~(since < 0.1),
    }
    ticks = np.flatnonzero(np.diff(record["signal/erg_tick"]) != 0) + 1
    with np.errstate(invalid="ignore", divide="ignore"):
        measured = grf[..., :2] / grf[..., 2:3]
    floor_const, floor_line = hold_floors(measured, ok, ticks, t)
    return {
        "scenario": scenario,
        "status": m["status"],
        "samples": {k: int(v.sum()) for k, v in parts.items()},
        "rms": {k: _rms(err[v]) for k, v in parts.items()},
        # each part's share of the squared error over all the samples
        "share": {k: float(np.sum(err[v] ** 2) / np.sum(err[ok] ** 2)) for k, v in parts.items()},
        "metric_rms": m["erg_force_ratio_rms"],
        "metric_max": m["erg_force_ratio_max"],
        "tick_rms": m["erg_force_ratio_tick_rms"],
        "coverage": m["erg_force_ratio_coverage"],
        "floor_constant_per_hold": floor_const,
        "floor_affine_per_hold": floor_line,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper", help="the run to measure")
    parser.add_argument("--json", default=None, help="write the figures to this file")
    args = parser.parse_args(argv)
    res = run(args.scenario)
    print(f"{res['scenario']}: {res['status']}; predicted against measured f_t/f_z of each")
    print("loaded governed foot, |r_pred - r_meas| (prediction held from the update before):")
    for key, n in res["samples"].items():
        rms = res["rms"][key]
        share = 100.0 * res["share"][key]
        print(
            f"  {key:<36} {n:>6} samples  RMS {'-' if rms is None else f'{rms:.4f}'}"
            f"  {share:5.1f} % of the squared error"
        )
    verdict = "met" if res["metric_rms"] <= GOAL_RMS else "not met"
    print(
        f"goal: RMS over all <= {GOAL_RMS}: {res['metric_rms']:.4f} ({verdict}); largest "
        f"{res['metric_max']:.3f}; at each update {res['tick_rms']:.4f} RMS; "
        f"{100 * res['coverage']:.1f} % of loaded governed samples predicted"
    )
    if res["floor_constant_per_hold"] is not None:
        print(
            f"floors from the measured ratios: the best constant over each hold "
            f"{res['floor_constant_per_hold']:.4f} RMS, the best line in time over each hold "
            f"{res['floor_affine_per_hold']:.4f} RMS"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
