"""Controllers that know their thrusters (issue 31): the walking thrust's lift into the
cone, and the lead that makes a slow thruster deliver in time, each against an independent
check (the cone's surface and the plant's own first-order response)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from harpy_control.control.thrust_lead import LagCompensator, ThrustShaper
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel, lift_into_cone
from sim.loop.thrusters import ThrusterDynamics
from sim.scenario.metrics import compute_metrics
from sim.scenario.run import run_scenario


def _angle(w: np.ndarray, axis: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, float(w @ axis) / float(np.linalg.norm(w)))))


def test_the_lift_is_the_least_that_reaches_the_cone() -> None:
    """For forces outside the cone, ``f + beta d`` lies on the cone's surface and any less
    of ``d`` leaves it outside (the angle falls monotonically in ``beta``); a force inside
    needs none; a direction outside the cone is refused."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        half = rng.uniform(0.05, 1.4)
        off = rng.uniform(0.0, 0.8 * half)  # the direction strictly inside the cone
        side = np.cross(axis, rng.normal(size=3))
        side /= np.linalg.norm(side)
        d = math.cos(off) * axis + math.sin(off) * side
        f = rng.normal(scale=10.0, size=3)
        beta = lift_into_cone(f, d, axis, half)
        if _angle(f, axis) <= half:
            assert beta == 0.0
            continue
        assert beta > 0.0
        assert _angle(f + beta * d, axis) == pytest.approx(half, abs=1e-9)
        assert _angle(f + 0.999 * beta * d, axis) > half
    with pytest.raises(ValueError, match="outside the 10.0 deg cone"):
        lift_into_cone(np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.eye(3)[2],
                       math.radians(10.0))  # fmt: skip


def _plant(tau: float, dt: float) -> tuple[ThrusterDynamics, np.ndarray, ThrusterModel]:
    robot = RobotModel.load()
    model = ThrusterModel.ideal(tuple(robot.params.thrust_limits)).with_table(
        {"time_constant_s": tau}
    )
    return ThrusterDynamics(model, robot, dt), pin.neutral(robot.model), model


@pytest.mark.parametrize(("tau", "tick"), [(0.05, 0.01), (0.08, 0.001), (0.02, 0.0005)])
def test_the_lead_makes_the_plant_respond_at_the_aimed_time(tau: float, tick: float) -> None:
    """The simulator's thruster (:class:`sim.loop.thrusters.ThrusterDynamics`, first order
    of ``tau``, stepped at 0.5 ms) driven by the lead's commands held over each tick
    delivers a step as a first-order response of the lead's 10 ms (its closed form at the
    tick boundaries), where the plain command would take ``tau``."""
    dt = 5e-4
    plant, q, model = _plant(tau, dt)
    lead = LagCompensator(model, tick, 2)
    assert lead.active and lead.gain > 1.0
    aim = max(tick, 0.01)
    wanted = np.array([[3.0, -1.0, 12.0], [-2.0, 0.5, 8.0]])
    wanted *= 0.9 * 40.0 / (lead.gain * np.linalg.norm(wanted[0]))  # the lead under the limit
    per_tick = round(tick / dt)
    got = []
    for _ in range(round(0.1 / tick)):
        command = lead.command(wanted)
        for _ in range(per_tick):
            out = plant.deliver(q, command)
        got.append(out)
    k = np.arange(1, len(got) + 1)[:, None, None]
    expected = wanted[None] * (1.0 - np.exp(-k * tick / aim))
    np.testing.assert_allclose(np.array(got), expected, atol=1e-9)
    np.testing.assert_allclose(lead.delivered, got[-1], atol=1e-9)  # the model is the plant's


def test_no_lead_where_the_thruster_is_as_fast_as_the_aim() -> None:
    """A thruster faster than the aimed response (or none) gets its command unchanged."""
    for tau in (0.0, 0.005):
        model = ThrusterModel((40.0, 40.0), time_constant_s=tau)
        lead = LagCompensator(model, 0.01, 2)
        wanted = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
        assert not lead.active
        np.testing.assert_array_equal(lead.command(wanted), wanted)
    with pytest.raises(ValueError, match="tick"):
        LagCompensator(ThrusterModel((40.0,)), 0.0, 1)


def _scenario(tmp_path: Path, base: str, duration: float, **table: float) -> Path:
    lines = "".join(f"{k} = {v!r}\n" for k, v in table.items())
    path = tmp_path / f"{base}.toml"
    path.write_text(f'base = "{base}"\nname = "{base}_thr"\nduration = {duration}\n'
                    f"[thrusters]\n{lines}")  # fmt: skip
    return path


def test_the_walking_commands_stay_inside_a_narrow_cone(tmp_path: Path) -> None:
    """``walk`` with fans that push only inside a 30 deg cone: every thrust command the
    controllers summed (the record's ``thrust_command``, the walking thrust lifted into the
    cone plus the frontal stabiliser's differential over its bias) is within 30 deg of its
    thruster's axis at that row's attitude, so the simulator cuts none of it; and the whole
    walk completes without a slip (before the lift, it fell within two steps)."""
    path = _scenario(tmp_path, "walk", 10.5, vectoring_deg=30.0, min_force=0.0)
    record = run_scenario(path)
    robot = RobotModel.load()
    data = robot.model.createData()
    command, q = record["thrust_command"], record["q"]
    worst = 0.0
    for i in range(0, len(q), 5):
        pin.forwardKinematics(robot.model, data, q[i])
        for k, fid in enumerate(robot.thruster_ids):
            pin.updateFramePlacement(robot.model, data, fid)
            if np.linalg.norm(command[i, k]) > 1e-9:
                worst = max(worst, _angle(command[i, k], data.oMf[fid].rotation[:, 2]))
    assert worst <= math.radians(30.0) + 1e-9
    assert float(np.max(record["signal/thrust_lift"])) > 1.0  # the lift did the work
    m = compute_metrics(record)
    assert m["status"] == "ok", m["message"]
    assert m["slip_events"] == 0 and m["cycles_completed"] >= 13


def test_a_walk_on_slow_thrusters_completes_with_the_lead(tmp_path: Path) -> None:
    """``walk`` with a 50 ms thruster response (any direction): with the lead on both the
    walking thrust and the stabiliser's differential the whole walk completes, level and
    without a slip (without it, the roll loop fell at 7.4 s)."""
    record = run_scenario(_scenario(tmp_path, "walk", 10.5, time_constant_s=0.05))
    m = compute_metrics(record)
    assert m["status"] == "ok", m["message"]
    assert m["slip_events"] == 0
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0


def test_the_shaper_leaves_the_ideal_thrusters_alone_and_leads_slow_ones() -> None:
    """:class:`ThrustShaper` hands the paper's ideal thruster its command as it is (the
    same object), and a slow one the lead's command, inside the cone about each thruster's
    axis at the torso's attitude."""
    robot = RobotModel.load()
    wanted = np.array([[2.0, 0.0, 9.0], [2.0, 0.0, 9.0]])
    q = pin.neutral(robot.model)
    assert ThrustShaper(robot, 0.01).shape(wanted, q) is wanted
    limits = tuple(robot.params.thrust_limits)
    robot.thruster_model = ThrusterModel(limits, time_constant_s=0.05, vectoring_deg=30.0,
                                         min_force=0.0)  # fmt: skip
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.2, 0.0)).coeffs()  # pitched 0.2 rad
    shaper = ThrustShaper(robot, 0.01)
    lead = LagCompensator(robot.thruster_model, 0.01, 2)
    wanted = np.array([[-4.0, 0.0, 9.0], [-4.0, 0.0, 9.0]])  # 36 deg off the pitched axis
    got = shaper.shape(wanted, q)
    axis = pin.rpy.rpyToMatrix(0.0, 0.2, 0.0)[:, 2]
    assert max(_angle(row, axis) for row in got) <= robot.thruster_model.aimed_half_angle + 1e-12
    assert not np.allclose(got, lead.command(wanted))  # the plain lead leaves the cone


def test_paper_on_slow_thrusters_flies_both_boxes(tmp_path: Path) -> None:
    """``paper`` with a 50 ms thruster response (any direction): with the leads (walking,
    stabiliser, the jump's crouch and flight) the whole schedule completes, 16 cycles,
    without a fall or a box contact (before them it fell in the first jump, 4 cycles)."""
    record = run_scenario(_scenario(tmp_path, "paper", 13.0, time_constant_s=0.05))
    m = compute_metrics(record)
    assert m["status"] != "fell", m["message"]
    assert m["cycles_completed"] == 16 and m["obstacle_contacts"] == 0
