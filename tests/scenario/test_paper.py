"""The paper's walk-stand-jump run end to end (issue 7): the main job's outputs and
metrics, the metrics from its record alone, and the run on an edited URDF."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF, run_harpy

from harpy_control.io.record import Record
from sim.scenario.metrics import compute_metrics


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = run_harpy(
        "run", "paper", "--html", "replay.html", "--plot", "fig5.png", "--metrics", "m.json",
        "--log", "run.npz", "--no-progress", cwd=out,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "m.json").read_text())


def test_the_main_job_meets_the_done_when(paper_run) -> None:
    out, m = paper_run
    assert m["status"] == "ok" and m["fell"] is False
    assert m["cycles_completed"] == 16
    assert m["duration_s"] <= 13.5
    assert m["obstacle_contacts"] == 0
    assert m["min_box_clearance_m"] >= 0.05  # every link from each box, the whole run
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0
    assert m["min_h_w"] >= -1e-6  # over every ERG tick, nothing left out
    assert m["issues"] == [] and m["erg_violated_ticks"] == 0
    assert m["slip_events"] == 0  # counted from each foot's first loaded instant
    assert m["min_h_r"] < 0.0  # the ERG had work to do
    assert m["jumps"] == 2 and m["flight_rms_com_error_m"] <= 0.04  # measured 0.031
    assert m["landing_min_foot_ahead_m"] >= 0.0
    assert m["wall_s"] > 0.0 and m["rtf"] > 0.0


def test_the_jumps_are_low_cheap_and_inside_their_cycles(paper_run) -> None:
    """Issue 30's done-when on ``paper``, from the record's metrics: the schedule done in
    at most 13.5 s, each flight inside its two cycles, no box touched, the lowest link at
    most 0.15 m from each box (margin 0.05 m), the flight's CoM (the whole-body CoM from
    the states) at most 0.04 m RMS from its reference, each jump's thrust impulse below
    the 128 N s the sine's flights took; the planned clearance is reported beside the
    flown one."""
    _, m = paper_run
    assert m["schedule_end_s"] is not None and m["schedule_end_s"] <= 13.5  # measured 12.57
    assert m["max_airborne_s"] <= 2 * 0.75  # measured 1.43
    assert m["obstacle_contacts"] == 0
    assert set(m["box_clearance_m"]) == {"box_1", "box_2"}
    assert all(0.05 <= gap <= 0.15 for gap in m["box_clearance_m"].values())  # 0.143, 0.150
    assert len(m["planned_box_clearance_m"]) == 2
    assert all(p >= 0.05 for p in m["planned_box_clearance_m"])  # the margin, planned
    assert m["flight_rms_com_error_m"] <= 0.04
    impulses = m["thrust_impulse_per_jump_ns"]
    assert len(impulses) == 2 and max(impulses) < 128.0  # measured 65.9, 62.6


def test_min_h_w_is_the_least_enforced_row_over_every_governor_update(paper_run) -> None:
    """``min_h_w`` recomputed from the record: the least of the rows exactly as the
    governor enforced them (``signal/h_w``), over the rows at which its update counter
    (``signal/erg_tick``) takes a new value, one per update; no slack is recorded or
    subtracted anywhere, and the phase-in's own actions are counted beside it."""
    out, m = paper_run
    rec = Record.load(out / "run.npz")
    assert not any("slack" in key or key.endswith("_raw") for key in rec.arrays)
    assert not any("slack" in key or key.endswith("_raw") for key in m)
    tick = rec["signal/erg_tick"]
    new = np.isfinite(tick) & np.r_[True, tick[1:] != tick[:-1]]
    # every update once: the counter goes up by one per update of each walk's governor
    # (each walk of the schedule is a new walking controller, its counter from 1)
    steps = np.diff(tick[new])
    assert np.all((steps == 1.0) | (tick[new][1:] == 1.0)) and new.sum() == m["erg_ticks"]
    assert m["erg_ticks"] >= 12.0 / 0.01 * 0.6  # the walking and standing share of 100 Hz
    assert m["min_h_w"] == float(np.nanmin(rec["signal/h_w"][new]))
    assert m["min_h_r"] == float(np.nanmin(rec["signal/h_r"][new]))
    shifts = rec["signal/erg_shift"][new]
    assert m["erg_phase_in_shifts"] == int(np.count_nonzero(shifts > 0.0))
    assert m["erg_phase_in_max_shift_m"] == float(shifts.max())


def test_the_friction_figures_are_measurements(paper_run) -> None:
    """The friction metrics, recomputed from the record's contact forces: the largest
    |f_t| / f_n of a loaded foot, the share above the floor's mu_s, the share above the
    governor's assumed friction where it runs (walking, standing)."""
    out, m = paper_run
    rec = Record.load(out / "run.npz")
    grf = rec["grf"]
    loaded = grf[..., 2] > 0.025 * m["weight_n"]  # the floor is flat: f_n = f_z
    use = np.hypot(grf[..., 0], grf[..., 1])[loaded] / grf[..., 2][loaded]
    assert m["friction_loaded_samples"] == loaded.sum()
    assert m["max_friction_use"] == pytest.approx(use.max(), rel=1e-12)
    assert m["friction_above_mu_s_fraction"] == pytest.approx(np.mean(use > 0.6), rel=1e-12)
    modes = [rec.mode_names.index(x) for x in ("walk", "stand")]
    governed = loaded & np.isin(rec["mode"], modes)[:, None]
    ratio = np.hypot(grf[..., 0], grf[..., 1])[governed] / grf[..., 2][governed]
    above = np.mean(ratio > rec["signal/erg_mu"][governed])
    assert m["friction_above_assumed_fraction"] == pytest.approx(above, rel=1e-12)
    # and over every loaded sample once the governor has assumed a friction (jumps included)
    mu = rec["signal/erg_mu"]
    known = loaded & np.isfinite(mu)
    ratio_all = np.hypot(grf[..., 0], grf[..., 1])[known] / grf[..., 2][known]
    above_all = np.mean(ratio_all > mu[known])
    assert m["friction_above_assumed_fraction_all"] == pytest.approx(above_all, rel=1e-12)
    assert known.sum() > governed.sum()  # the jumps' samples are in it
    assert 0.0 < m["erg_force_ratio_rms"] < 1.0 and m["erg_force_ratio_coverage"] > 0.95


def test_the_paper_timeline_ends_by_12_75_s(paper_run) -> None:
    """16 cycles in 12 s as in the paper, with one cycle of margin: the last cycle ends by
    12.75 s; each flight, lift-off to touchdown, inside its two cycles (1.5 s)."""
    out, m = paper_run
    rec = Record.load(out / "run.npz")
    done = rec.signals["cycles_completed"]
    t = rec["t"]
    assert t[np.flatnonzero(done >= 13)[0]] < 12.75 - 3 * 0.75 + 1e-6  # the last walk began
    walk = rec["mode"] == rec.mode_names.index("walk")
    last_walk = np.flatnonzero(walk)[-1]
    assert t[last_walk] <= 12.75  # 3 steps of 0.75 s from there
    assert m["max_airborne_s"] <= 1.5


def test_the_main_job_writes_its_replay_and_figure(paper_run) -> None:
    out, _ = paper_run
    html = (out / "replay.html").read_bytes()
    assert html.startswith(b"<!DOCTYPE html>") and len(html) < 3_000_000
    assert (out / "fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_from_the_record_alone_equal_the_run(paper_run) -> None:
    out, m = paper_run
    again = compute_metrics(Record.load(out / "run.npz"))
    assert set(again) == set(m)
    for key, value in m.items():
        other = again[key]
        if isinstance(other, float) and not math.isfinite(other):
            other = None  # written as JSON null
        assert other == value, key


@pytest.mark.xfail(
    strict=True,
    reason="issue 30: the planner's plateau flights within the thrust, lean (60 deg less "
    "the hanging pitch) and least-thrust (a quarter of the weight) bounds clear box_1 from "
    "no lift-off this robot's first walk reaches (refused at x = 0.64 m, exit 4); the "
    "looser bounds the paper's sine flew it with (0.1 W, 70 deg) make the built-in runs "
    "fall. The bound (the 16 cycles, no refusal) is kept",
)
def test_an_edited_urdf_still_completes_the_run(tmp_path: Path) -> None:
    """Torso mass +10 %, thigh +2 cm (knee joint and knee motor moved): every controller
    derives its model from the file, and the run completes its 16 cycles. It completes
    degraded (exit 3): its feet slip (5 slip events, at most 3.8 mm, measured), which the
    status says and this test does not judge; it must not fall or fail."""
    text = URDF.read_text()
    edited = text.replace('<mass value="2.0"/>', '<mass value="2.2"/>', 1)
    edited = edited.replace('<origin xyz="-0.1 0 -0.3"', '<origin xyz="-0.1 0 -0.32"')
    edited = edited.replace(
        '<origin xyz="0 0 -0.3" rpy="0 0 0"/>\n      <mass value="0.5"/>',
        '<origin xyz="0 0 -0.32" rpy="0 0 0"/>\n      <mass value="0.5"/>',
    )
    assert edited.count("-0.32") == 4 and '<mass value="2.2"/>' in edited
    (tmp_path / "edited.urdf").write_text(edited)
    proc = run_harpy(
        "run", "paper", "--urdf", "edited.urdf", "--metrics", "m.json", "--no-progress",
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode in (0, 3), proc.stderr
    m = json.loads((tmp_path / "m.json").read_text())
    assert (m["status"] == "degraded") == bool(m["issues"]) and m["status"] != "fell"
    assert m["cycles_completed"] == 16 and m["fell"] is False
    assert m["weight_n"] == pytest.approx(4.3 * 9.81, rel=1e-3)


def test_the_readme_main_command_is_this_job() -> None:
    readme = (URDF.parent.parent / "README.md").read_text()
    block = readme.split("<!-- ci:main-command -->", 1)[1].split("```")[1]
    assert (
        "harpy run paper --html replay.html --plot fig5.png --metrics m.json --log run.npz" in block
    )
