"""A thruster-assisted jump over a box (issue 6): the scenario end to end, the hand-overs,
the thrust split of eq:combined_thruster_force, and bad schedules."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy, run_scenario

from harpy_control import RobotModel
from harpy_control.control.registry import make_controller
from harpy_control.control.supervisor import ModeSupervisor, Segment
from harpy_control.io.record import Record
from sim.scenario.metrics import compute_metrics


@pytest.fixture(scope="module")
def jump_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("jump")
    proc = run_harpy("run", "jump", "--metrics", "m.json", "--log", "j.npz", cwd=out)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "m.json").read_text())
    return metrics, Record.load(out / "j.npz")


def test_jump_scenario_meets_the_done_when(jump_run) -> None:
    m, _ = jump_run
    assert m["status"] == "ok" and not m["fell"]
    # took off and flew the planned reference, lift-off to touchdown inside its 2 cycles
    assert m["jumps"] == 1 and 1.0 < m["max_airborne_s"] <= 1.5  # measured 1.36 s
    assert m["flight_rms_com_error_m"] < 0.12  # measured 0.096 (a 1.5 s flight of 1.5 m)
    assert m["obstacle_contacts"] == 0
    assert m["min_box_clearance_m"] >= 0.05  # every link, the whole run: measured 0.36 m
    assert m["landing_min_foot_ahead_m"] >= 0.0  # measured 0.084
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0
    # every solve within ProxQP's iteration budget (a count, not a time: load-independent)
    assert m["mpc_fallbacks"] == 0
    assert m["cycles_completed"] >= 5  # stand 1, jump 2, walk 2


def test_the_modes_follow_the_schedule_and_it_walks_on(jump_run) -> None:
    _, rec = jump_run
    names = [rec.mode_names[i] for i in rec["mode"]]
    order = [names[0]] + [b for a, b in zip(names, names[1:], strict=False) if a != b]
    assert order == ["stand", "crouch", "flight", "recover", "walk", "stand"]
    walk = np.flatnonzero(np.array(names) == "walk")
    assert rec["q"][walk[-1], 0] - rec["q"][walk[0], 0] > 0.4  # two steps forward
    # both feet take a step after landing: each leaves the ground during the walk
    contact = rec["foot_surface"][walk] >= 0
    assert (~contact).any(axis=0).all()


def test_the_feet_clear_the_box(jump_run) -> None:
    _, rec = jump_run
    box = rec.scenario["terrain"]["boxes"][0]
    x0 = box["center"][0] - box["size"][0] / 2
    x1 = box["center"][0] + box["size"][0] / 2
    feet = rec["foot_pos"]
    over = (feet[:, :, 0] > x0) & (feet[:, :, 0] < x1)
    assert over.any()
    assert feet[:, :, 2][over].min() > box["size"][2] + 0.05


def test_flight_thrust_is_the_mpc_input_split_over_the_thrusters(jump_run) -> None:
    """eq:combined_thruster_force: the thrusters sum to (u_x, u_z), their difference is the
    frontal stabiliser's; the hip sagittal torques sum to u_h (unsaturated steps)."""
    _, rec = jump_run
    flight = rec["mode"] == rec.mode_names.index("flight")
    ok = flight & ~rec["thrust_saturated"].any(axis=1) & ~rec["tau_saturated"].any(axis=1)
    assert ok.sum() > 1000
    u = rec.signals["mpc_u"][ok]
    total = rec["thrust"][ok].sum(axis=1)
    np.testing.assert_allclose(total[:, [0, 2]], u[:, :2], atol=1e-9)
    np.testing.assert_allclose(total[:, 1], 0.0, atol=1e-9)
    robot = RobotModel.load()
    hips = [leg.v_index[1] - 6 for leg in robot.params.legs]
    np.testing.assert_allclose(rec["tau"][ok][:, hips].sum(axis=1), u[:, 2], atol=1e-9)


def test_metrics_recomputed_from_the_record_equal_the_run(jump_run) -> None:
    m, rec = jump_run
    again = compute_metrics(rec)
    for key in ("flight_rms_com_error_m", "landing_min_foot_ahead_m", "jumps", "cycles_completed"):
        assert again[key] == m[key]


@pytest.mark.parametrize(
    ("schedule", "needle"),
    [
        ([{"mode": "fly"}], "mode"),
        ([{"mode": "walk", "steps": 0}], "steps"),
        ([{"mode": "stand", "cycles": 1, "a": 0.9}], "unknown keys"),
        ([{"mode": "jump", "a": 0.9, "b": 0.8, "steps": 2}], "unknown keys"),
        ([{"mode": "jump", "a": 0.9}], "both"),
        ([{"mode": "jump", "over": 3}], "over"),
        ([], "empty"),
    ],
)
def test_a_bad_schedule_names_the_segment(schedule, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        ModeSupervisor(schedule=schedule)


def test_a_bad_schedule_in_a_scenario_exits_2(tmp_path: Path) -> None:
    scenario = (Path(__file__).resolve().parents[2] / "sim/scenario/builtin/jump.toml").read_text()
    bad = scenario.replace('{ mode = "walk", steps = 2 }', '{ mode = "walk", steps = -1 }')
    (tmp_path / "bad.toml").write_text(bad)
    proc = run_harpy("run", "bad.toml", cwd=tmp_path)
    assert proc.returncode == 2
    assert "schedule[2]" in proc.stderr and "steps" in proc.stderr


def test_segments_count_cycles() -> None:
    assert Segment.parse({"mode": "jump", "a": 1.2, "b": 0.3}, 0).count == 2
    assert Segment.parse({"mode": "stand"}, 0).count == 1
    sup = make_controller(
        "supervisor", {"schedule": [{"mode": "walk", "steps": 3}, {"mode": "stand"}]}
    )
    assert sup.parameters()["schedule"] == [
        {"mode": "walk", "steps": 3},
        {"mode": "stand", "cycles": 1},
    ]


def test_a_later_jump_keeps_what_derives_from_the_robot_and_starts_afresh() -> None:
    """The supervisor resets the jump controller at every jump: the flight stack, its MPC
    and the planner built at the first reset on a robot are kept, with the flight's state
    back to a new stack's; another robot gets its own."""
    from harpy_control.control.contract import Observation

    robot = RobotModel.load()
    jump = make_controller("jump")
    q = robot.configuration(joints=jump.initial_posture(robot))
    feet = np.zeros((len(robot.foot_ids), 3))
    obs = Observation(0.0, q, np.zeros(robot.nv), feet, feet, feet, np.ones(2, dtype=bool))
    jump.reset(robot, obs)
    flight, planner, mpc = jump.flight, jump.planner, jump.flight.mpc
    fresh = (jump.flight.u.copy(), jump.flight.reference, mpc.plan.copy())
    flight.fallbacks, flight.late_solves, flight.u = 3, 2, np.ones(3)
    mpc.plan = np.ones((mpc.N, 3))
    jump.phase, jump.done = "flight", True
    jump.reset(robot, obs)
    assert jump.flight is flight and jump.planner is planner and jump.flight.mpc is mpc
    assert (flight.fallbacks, flight.late_solves, jump.phase, jump.done) == (0, 0, "stand", False)
    np.testing.assert_array_equal(flight.u, fresh[0])
    assert flight.reference is fresh[1]
    np.testing.assert_array_equal(mpc.plan, fresh[2])
    jump.reset(RobotModel.load(), obs)
    assert jump.flight is not flight and jump.planner is not planner


@pytest.mark.parametrize("fixed", [False, True], ids=["planned", "fixed_a_b"])
def test_every_jump_is_built_before_the_run_not_in_a_tick(monkeypatch, fixed: bool) -> None:
    """The supervisor builds each jump segment's controller (its flight MPC, planner and
    envelope) at its reset, before the loop's first step: the crouch that starts during
    the stand takes that controller, and no tick builds one."""
    from harpy_control.flight.jump import JumpController
    from sim.loop.simulator import Simulator
    from sim.scenario.loader import load_scenario

    controllers = load_scenario("jump").build_controllers()
    sup = next(c for c in controllers if isinstance(c, ModeSupervisor))
    if fixed:
        sup.segments[1] = Segment("jump", 2, {"a": 0.9, "b": 0.8})
    builds: list[bool] = []
    running = {"now": False}
    build, reset = JumpController._build, Simulator._reset_controllers

    def counted(self, robot_):
        builds.append(running["now"])
        build(self, robot_)

    def then_running(self, obs):
        out = reset(self, obs)
        running["now"] = True
        return out

    monkeypatch.setattr(JumpController, "_build", counted)
    monkeypatch.setattr(Simulator, "_reset_controllers", then_running)
    record, robot, _ = run_scenario("jump", 1.0, controllers)  # the stand; crouch from 0.15 s
    assert record.status == "ok"
    assert "crouch" in {record.mode_names[int(m)] for m in record["mode"]}
    assert builds and not any(builds)  # built, and only before the loop
    assert sup.prepared == {} and sup.active.robot is robot
