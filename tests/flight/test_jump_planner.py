"""Jumps planned from the terrain (issue 13): the flight reference against finite
differences and the paper's closed form, the paper run with box_1 moved, the tall box, an
impossible box refused before the run, and 200 throws at boxes that never diverge, keep
friction within the cone and (not met: a strict xfail) sink at most 1 cm."""

from __future__ import annotations

import functools
import json
import logging
import math
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control import RobotModel
from harpy_control.control.registry import make_controller
from harpy_control.flight.jump_planner import FlightReference
from sim.loop.simulator import Simulator
from sim.physics.ground import GroundParams
from sim.physics.terrain import Box, Terrain

SCENARIOS = Path(__file__).resolve().parents[2] / "sim" / "scenario" / "builtin"


def test_the_flight_reference_is_the_integral_of_its_rates() -> None:
    ref = FlightReference((0.6, 0.7), a=1.3, b=0.9, period=1.5, t_takeoff=0.45, t_landing=0.6)
    h = 1e-6
    for t in np.linspace(0.01, 1.49, 37):
        x0, z0, vx, vz, ax, az = ref.state_tuple(t)
        x1, z1, vx1, vz1, _, _ = ref.state_tuple(t + h)
        assert (x1 - x0) / h == pytest.approx(vx, abs=1e-5)
        assert (z1 - z0) / h == pytest.approx(vz, abs=1e-5)
        assert (vx1 - vx) / h == pytest.approx(ax, abs=1e-4)
        assert (vz1 - vz) / h == pytest.approx(az, abs=1e-4)
    # between the easings: the paper's reference, p' = [a, b sin(2 pi t / T)]
    w = 2 * math.pi / 1.5
    for t in (0.5, 0.75, 0.85):
        _, z, vx, vz, _, _ = ref.state_tuple(t)
        assert vx == pytest.approx(1.3, abs=1e-12)
        assert vz == pytest.approx(0.9 * math.sin(w * t), abs=1e-12)
        assert z == pytest.approx(0.7 + 0.9 * (1 - math.cos(w * t)) / w, abs=1e-12)
    x_end = ref.state_tuple(1.5)[0]
    assert x_end - 0.6 == pytest.approx(ref.distance(), abs=1e-12)  # a (T - (t1 + t2) / 2)
    assert ref.state_tuple(1.5)[1] == pytest.approx(0.7 - ref.sink, abs=1e-12)


# box_1 of `paper` moved: the four (x, height) and four more across the range
VARIANTS = [(1.52, 0.25), (1.32, 0.25), (1.72, 0.25), (1.52, 0.40),
            (1.20, 0.05), (1.40, 0.35), (1.85, 0.15), (2.00, 0.10)]  # fmt: skip


def _variant(tmp: Path, x: float, height: float) -> dict:
    text = (SCENARIOS / "paper.toml").read_text()
    text, n = re.subn(
        r'name = "box_1"\ncenter = \[[^\]]*\]\nsize = \[[^\]]*\]',
        f'name = "box_1"\ncenter = [{x}, 0.0, {height / 2}]\nsize = [0.3, 0.6, {height}]',
        text,
    )
    assert n == 1
    name = f"paper_{x}_{height}"
    (tmp / f"{name}.toml").write_text(text)
    proc = run_harpy("run", f"{name}.toml", "--metrics", f"{name}.json", "--no-progress", cwd=tmp)
    assert proc.returncode == 0, (name, proc.stderr)
    return json.loads((tmp / f"{name}.json").read_text())


def test_box_1_anywhere_in_reach_is_cleared(tmp_path: Path) -> None:
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda v: _variant(tmp_path, *v), VARIANTS))
    for (x, height), m in zip(VARIANTS, results, strict=True):
        where = f"box_1 at x = {x}, {height} m tall"
        # the schedule ran to its end (its walks shaped: the cycles may differ from 16)
        assert m["status"] == "ok" and m["schedule_end_s"] is not None, where
        assert m["obstacle_contacts"] == 0, where
        assert m["min_box_clearance_m"] >= 0.05, (where, m["min_box_clearance_m"])
        assert m["landing_min_foot_ahead_m"] >= 0.0, where


def test_a_box_taller_than_the_leg_is_cleared(tmp_path: Path) -> None:
    proc = run_harpy("run", "jump_tall", "--metrics", "m.json", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["jumps"] == 1 and m["obstacle_contacts"] == 0
    assert m["min_box_clearance_m"] >= 0.05  # measured 0.28 m
    assert m["landing_min_foot_ahead_m"] >= 0.0
    assert m["status"] == "ok" and m["cycles_completed"] >= 5  # landed and stood


def test_an_impossible_box_is_refused_before_the_run(tmp_path: Path) -> None:
    text = (SCENARIOS / "jump_tall.toml").read_text()
    text = text.replace("center = [0.85, 0.0, 0.3]\nsize = [0.3, 0.6, 0.6]",
                        "center = [0.85, 0.0, 1.5]\nsize = [0.3, 0.6, 3.0]")  # fmt: skip
    (tmp_path / "wall.toml").write_text(text)
    proc = run_harpy("run", "wall.toml", "--metrics", "m.json", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "tall_box" in lines[0] and "3.00 m tall" in lines[0]
    assert "N of thrust" in lines[0]
    assert not (tmp_path / "m.json").exists()  # refused before the run


def test_a_jump_over_a_missing_obstacle_is_refused(tmp_path: Path) -> None:
    text = (SCENARIOS / "jump_tall.toml").read_text().replace('over = "tall_box"', 'over = "nope"')
    (tmp_path / "bad.toml").write_text(text)
    proc = run_harpy("run", "bad.toml", cwd=tmp_path)
    assert proc.returncode == 2 and "nope" in proc.stderr and "tall_box" in proc.stderr


PENETRATION_BOUND = 0.01
"""Largest depth of a contact point in a surface in the throws [m]."""


@functools.cache
def _throws() -> tuple[list[str], list[dict[str, float]]]:
    """200 seeded throws at a box (face, edge or corner; up to 4 m/s and 3 rad/s, tilted up
    to 0.5 rad), 0.25 s each with the standing controller: each run's status and, from its
    record, its deepest contact point, its largest friction over ``mu_s f_n`` (every
    contact, from ``grf`` and the surface's normal), its largest ``friction_use`` over
    ``foot_mu_s`` and its substeps."""
    logging.disable(logging.WARNING)
    try:
        robot = RobotModel.load()
        rng = np.random.default_rng(13)
        boxes = [Box((1.0, 0.0, 0.2), (0.3, 0.6, 0.4), "low"),
                 Box((1.0, 0.0, 0.3), (0.3, 0.6, 0.6), "tall")]  # fmt: skip
        statuses, figures = [], []
        for i in range(200):
            terrain = Terrain([boxes[i % 2]])
            ctrl = make_controller("standing_pd", {})
            sim = Simulator(robot, [ctrl], terrain, GroundParams(), dt=5e-4)
            pos = (rng.uniform(0.4, 1.6), rng.uniform(-0.3, 0.3), rng.uniform(0.5, 1.4))
            q = robot.configuration(pos, rng.uniform(-0.5, 0.5, 3), ctrl.initial_posture(robot))
            feet = robot.frame_positions(q, robot.foot_ids)
            # start in the air: no foot in the ground or a box
            while feet[:, 2].min() < 0.02 or any(terrain.contact(f).surface >= 0 for f in feet):
                q[2] += 0.05
                feet = robot.frame_positions(q, robot.foot_ids)
            v = np.zeros(robot.nv)
            v[:3] = rng.uniform(-4.0, 4.0, 3)
            v[3:6] = rng.uniform(-3.0, 3.0, 3)
            rec = sim.run(q, v, 0.25)
            assert np.isfinite(rec["q"]).all() and np.isfinite(rec["v"]).all(), i
            statuses.append(rec.status)
            figures.append(_contact_figures(rec, terrain, GroundParams().mu_s))
    finally:
        logging.disable(logging.NOTSET)
    return statuses, figures


def _contact_figures(rec, terrain: Terrain, mu_s: float) -> dict[str, float]:
    """A throw's deepest contact point [m], largest ``|f_t| / (mu_s f_n)`` over its
    contacts, largest ``friction_use / foot_mu_s`` and its substeps (the most and how many
    steps were retaken)."""
    depth, cone = 0.0, 0.0
    for i, k in zip(*np.nonzero(rec["foot_surface"] >= 0), strict=True):
        contact = terrain.contact(rec["foot_pos"][i, k])
        assert contact.surface == rec["foot_surface"][i, k]
        depth = max(depth, contact.depth)
        f = rec["grf"][i, k]
        fn = float(f @ contact.normal)
        ft = float(np.linalg.norm(f - fn * contact.normal))
        if ft > 0.0:
            cone = max(cone, ft / (mu_s * fn) if fn > 0.0 else math.inf)
    use = rec["friction_use"] / rec["foot_mu_s"]
    substeps = rec["substeps"]
    return {
        "depth": depth,
        "cone": cone,
        "use": float(np.nanmax(use)) if np.isfinite(use).any() else 0.0,
        "substeps": int(substeps.max()),
        "retaken": int((substeps > 1).sum()),
    }


def test_throws_at_boxes_end_ok_or_fell_never_diverge() -> None:
    """The 200 throws (:func:`_throws`): every run ends ok or fell, both occur, and each
    step's record says how many substeps it took (1, or 10 and 100 where retaken)."""
    statuses, figures = _throws()
    assert set(statuses) <= {"ok", "fell"}, [s for s in statuses if s not in ("ok", "fell")]
    assert "ok" in statuses and "fell" in statuses  # both outcomes occur
    assert {f["substeps"] for f in figures} <= {1, 10, 100}
    assert any(f["retaken"] for f in figures)  # the stiff step's retakes are recorded


def test_throws_at_boxes_keep_friction_within_the_cone() -> None:
    """In every throw, on every contact (floor, box faces and edges) and at every step,
    the friction force is at most ``mu_s`` times the normal force (to rounding), from the
    record's ``grf`` and the surface's normal, and so is ``friction_use``."""
    _, figures = _throws()
    assert max(f["cone"] for f in figures) <= 1.0 + 1e-9
    assert max(f["use"] for f in figures) <= 1.0 + 1e-9


@pytest.mark.xfail(
    strict=True,
    reason="issue 30: on the paper's soft contact (k = 8000 N/m, no depth cap) a foot "
    "taking a throw at 4 m/s alone sinks 3.0 cm (throw 56: onto the low box's top, 440 N); "
    "the 1 cm bound is kept",
)
def test_throws_at_boxes_sink_at_most_a_centimetre() -> None:
    """No contact point of any throw is deeper than :data:`PENETRATION_BOUND` in a surface."""
    _, figures = _throws()
    deepest = max(range(len(figures)), key=lambda i: figures[i]["depth"])
    assert figures[deepest]["depth"] <= PENETRATION_BOUND, (deepest, figures[deepest])


def _planner():
    from harpy_control.flight.jump_planner import JumpPlanner, RobotEnvelope

    env = RobotEnvelope(below=0.65, front=0.15, rear=0.14, half_width=0.2)
    return JumpPlanner(env, mass=4.1, gravity=9.81, thrust_limit=80.0,
                       mpc_bounds=(35.0, 75.0), hang_pitch=0.62)  # fmt: skip


@pytest.mark.parametrize(("x", "height"), [(1.3, 0.25), (1.6, 0.4), (1.2, 0.05)])
def test_a_plan_meets_what_it_promises(x: float, height: float) -> None:
    """The plan from the preferred lift-off, its reference sampled through its own scalar
    law (not the planner's vectorised one): the robot's extent is margin + allowance
    above the box wherever it is over it (the box widened fore and aft by the margin and
    the fore-aft allowance at the plan's speed), it lands past the box, and its peak
    thrust is the one reported and within every limit; its energy is the planner's
    :meth:`energy` of it."""
    from harpy_control.control.terrain_view import Obstacle

    planner = _planner()
    box = Obstacle("b", (x - 0.15, -0.3, 0.0), (x + 0.15, 0.3, height))
    best = planner.preferred_lift_off(box, 0.70, 1.5, [box])
    assert best is not None
    plan = planner.plan((best[0], 0.70), 1.5, [box], target=box)
    assert plan.found, plan.reason
    ref, env, p = plan.reference, planner.envelope, planner.params
    assert ref is not None and ref.period <= 1.5 + 1e-12
    m_z = p.margin + p.allowance
    m_x = p.margin + float(planner.fore_aft_allowance(ref.a))
    peak = 0.0
    lean = math.radians(p.max_pitch_deg) - 0.62
    for t in np.arange(0.0, ref.period + 1e-9, 0.001):  # 10 times finer than the planner's
        x_c, z_c, _, _, ax, az = ref.state_tuple(float(t))
        over = x_c + env.front + m_x > box.lower[0] and x_c - env.rear - m_x < box.upper[0]
        if over:
            assert z_c - env.below >= box.upper[2] + m_z - 1e-9, t
        fx, fz = 4.1 * ax, 4.1 * (az + 9.81)
        peak = max(peak, math.hypot(fx, fz))
        assert abs(fx) <= 35.0 + 1e-6 and p.min_thrust * 4.1 * 9.81 - 1e-6 <= fz <= 75.0 + 1e-6
        assert math.atan2(abs(fx), fz) <= lean + 1e-3
    assert ref.state_tuple(ref.period)[0] - env.rear - m_x >= box.upper[0]
    assert peak == pytest.approx(plan.peak_thrust, rel=2e-3)
    assert peak <= 0.9 * 80.0 + 1e-6
    assert planner.energy(ref) == pytest.approx(plan.cost, rel=1e-9)


def test_a_wall_is_no_plan_and_says_what_it_needs() -> None:
    from harpy_control.control.terrain_view import Obstacle

    planner = _planner()
    wall = Obstacle("wall", (1.2, -0.3, 0.0), (1.5, 0.3, 3.0))
    plan = planner.feasible_somewhere(wall, 0.70, 1.5)
    assert not plan.found and "N of thrust" in plan.reason
    assert plan.peak_thrust > 72.0
    err = planner.refuse(wall, plan)
    assert "'wall'" in str(err) and "3.00 m tall" in str(err)


def test_the_preferred_lift_off_is_the_cheapest_with_clearing_neighbours() -> None:
    """Where the walk should end: of the lift-offs from which a plateau clears (scanned
    here by hand, 5 cm apart) and whose neighbours ``lift_off_margin_steps`` either side
    clear too (a walk ends where it is told only to a few centimetres), the one whose plan
    costs the least energy; moving the box moves it by as much (nothing depends on where
    x = 0 is)."""
    from harpy_control.control.terrain_view import Obstacle

    planner = _planner()
    box = Obstacle("b", (1.15, -0.3, 0.0), (1.45, 0.3, 0.25))
    x0, plan = planner.preferred_lift_off(box, 0.70, 1.5)
    assert plan.found and plan.reference.start[0] == x0
    gaps = np.arange(0.1, 1.5001, 0.05)
    plans = [planner.plan((box.lower[0] - 0.15 - g, 0.70), 1.5, [box], target=box) for g in gaps]
    good = [q.found and q.reference.shape == "plateau" for q in plans]
    w = planner.params.lift_off_margin_steps
    robust = [
        i for i in range(len(plans))
        if all(good[j] for j in range(max(0, i - w), min(len(plans), i + w + 1)))
    ]  # fmt: skip
    assert robust, "no lift-off with clearing neighbours"
    cheapest = min(robust, key=lambda i: plans[i].cost)
    assert x0 == pytest.approx(box.lower[0] - 0.15 - gaps[cheapest], abs=1e-9)
    assert plan.cost == pytest.approx(plans[cheapest].cost, rel=1e-12)
    moved = Obstacle("b", (1.45, -0.3, 0.0), (1.75, 0.3, 0.25))
    x1, plan1 = planner.preferred_lift_off(moved, 0.70, 1.5)
    assert x1 == pytest.approx(x0 + 0.3, abs=1e-9)
    assert plan1.cost == pytest.approx(plan.cost, rel=1e-9)


def test_the_walk_before_a_jump_ends_nearer_the_planned_lift_off() -> None:
    """The supervisor shapes the walk before a planned jump (its steps and stride) toward
    the lift-off it chose: the first walk of ``paper`` ends nearer that point than the
    walk as scheduled, unshaped, does (both runs' records: the feet at lift-off)."""
    import copy

    from harpy_control import RobotModel
    from sim.scenario.loader import load_scenario, parse_scenario

    robot = RobotModel.load()

    def lift_off(stride_range, slack):
        raw = copy.deepcopy(load_scenario("paper").raw)
        raw["controllers"][0]["params"]["stride_range"] = list(stride_range)
        raw["controllers"][0]["params"]["step_slack"] = slack
        sc = parse_scenario(raw, "paper")
        ctrls = sc.build_controllers()
        q0, v0 = sc.initial.state(robot, sc.ground, ctrls)
        rec = sc.simulator(robot, ctrls).run(q0, v0, 3.1, scenario=raw)  # to the lift-off
        names = [rec.mode_names[i] for i in rec["mode"]]
        row = names.index("flight")
        com_x = float(robot.com(rec["q"][row])[0][0])
        goal = rec.signals.get("lift_off_goal")  # absent where the walk could not aim
        goal = float(goal[1]) if goal is not None else math.nan
        return com_x, goal, float(np.nanmax(rec["signal/stride_scale"]))

    free_x, _, free_scale = lift_off((1.0, 1.0), 0)
    shaped_x, goal, scale = lift_off((0.8, 1.2), 3)
    assert free_scale == 1.0 and scale != 1.0 and np.isfinite(goal)
    assert abs(shaped_x - goal) < abs(free_x - goal), (free_x, shaped_x, goal, scale)
    assert abs(shaped_x - goal) <= 2 * 0.05  # within the lift-off's clearing neighbours


def test_a_second_run_reuses_the_plans_and_records_the_same(monkeypatch) -> None:
    """The process keeps the lift-offs' plans by planner identity
    (``jump_planner._SHARED_PLANS``): a second ``jump`` run plans nothing (no lift-off is
    searched) and its record is the first one's bit for bit; so is a run with the shared
    plans cleared. Another robot (Bolt: another envelope, mass and power) plans anew."""
    from records import record_differences

    import harpy_control.flight.jump_planner as jp
    from sim.scenario.run import run_scenario

    monkeypatch.setattr(jp, "_SHARED_PLANS", {})
    first = run_scenario("jump", duration=1.5)
    kept = dict(jp._SHARED_PLANS)
    assert kept
    searched = []
    original = jp.JumpPlanner._lift_offs
    monkeypatch.setattr(jp.JumpPlanner, "_lift_offs",
                        lambda self, *a: searched.append(a) or original(self, *a))  # fmt: skip
    second = run_scenario("jump", duration=1.5)
    assert searched == []
    assert record_differences(first, second) == []
    jp._SHARED_PLANS.clear()
    fresh = run_scenario("jump", duration=1.5)
    assert searched
    assert record_differences(first, fresh) == []
    searched.clear()
    run_scenario("jump", robot="bolt", duration=0.2)
    assert searched  # not the same planner
