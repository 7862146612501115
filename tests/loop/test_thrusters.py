"""Thrusters as they are built (issue 31): the cone, the limits, the response and the rate,
each against a closed form; what a run's thrusters delivered stays inside the model; the
ideal thruster simulates nothing; bad values are refused in one line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import run_harpy

from harpy_control.exceptions import HarpyError
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel, parse_thruster_table, project_to_cone
from sim.loop.thrusters import ThrusterDynamics
from sim.scenario.run import prepare_run, run_scenario

Z = np.array([0.0, 0.0, 1.0])


def test_the_cone_projection_is_the_nearest_point_of_the_cone() -> None:
    half = math.radians(30.0)
    inside = np.array([0.2, 0.0, 1.0])  # 11 deg off the axis
    np.testing.assert_array_equal(project_to_cone(inside, Z, half, 10.0), inside)
    # 60 deg off: onto the surface ray, |f| cos(60 - 30)
    f = np.array([math.sin(math.radians(60)), 0.0, math.cos(math.radians(60))]) * 2.0
    ray = np.array([math.sin(half), 0.0, math.cos(half)])
    np.testing.assert_allclose(project_to_cone(f, Z, half, 10.0), 2.0 * math.cos(half) * ray)
    # more than 90 deg past the surface: the apex
    np.testing.assert_array_equal(project_to_cone(-Z, Z, half, 10.0), np.zeros(3))
    # a fixed thruster: the part along its axis, never negative
    np.testing.assert_allclose(project_to_cone(np.array([3.0, 1.0, 2.0]), Z, 0.0, 10.0), 2 * Z)
    # the limit
    np.testing.assert_allclose(project_to_cone(5 * Z, Z, half, 2.0), 2 * Z)
    # the nearest point: no point of the cone sampled around it is nearer
    rng = np.random.default_rng(0)
    for _ in range(200):
        f = rng.normal(size=3)
        p = project_to_cone(f, Z, half, 10.0)
        for _ in range(20):
            d = rng.normal(size=3)
            c = project_to_cone(d, Z, half, 10.0)  # a point of the cone
            assert np.sum((p - f) ** 2) <= np.sum((c - f) ** 2) + 1e-12


def test_a_reversing_thruster_takes_the_nearer_cone() -> None:
    model = ThrusterModel((40.0,), vectoring_deg=30.0, min_force=-10.0)
    down = model.feasible(0, np.array([0.0, 0.0, -25.0]), np.eye(3))
    np.testing.assert_allclose(down, [0.0, 0.0, -10.0])  # the reverse limit
    up = model.feasible(0, np.array([0.0, 0.0, 25.0]), np.eye(3))
    np.testing.assert_allclose(up, [0.0, 0.0, 25.0])
    push_only = ThrusterModel((40.0,), vectoring_deg=30.0, min_force=0.0)
    np.testing.assert_array_equal(push_only.feasible(0, -Z, np.eye(3)), np.zeros(3))


def _dynamics(**table) -> tuple[ThrusterDynamics, np.ndarray]:
    robot = RobotModel.load()
    model = ThrusterModel.ideal(tuple(robot.params.thrust_limits)).with_table(table)
    return ThrusterDynamics(model, robot, 5e-4), pin.neutral(robot.model)


def test_the_response_is_first_order_with_its_time_constant() -> None:
    tau, dt = 0.05, 5e-4
    dyn, q = _dynamics(time_constant_s=tau)
    command = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]])
    out = [dyn.deliver(q, command if i == 0 else None)[0, 2] for i in range(400)]
    t = dt * np.arange(1, 401)
    np.testing.assert_allclose(out, 10.0 * (1.0 - np.exp(-t / tau)), rtol=1e-12, atol=1e-12)


def test_the_rate_limit_bounds_each_step_and_the_response_reaches_the_command() -> None:
    rate, dt = 400.0, 5e-4
    dyn, q = _dynamics(rate_limit_n_per_s=rate)
    command = np.array([[5.0, 0.0, 30.0], [0.0, 0.0, 0.0]])
    out = np.array([dyn.deliver(q, command if i == 0 else None)[0] for i in range(400)])
    steps = np.linalg.norm(np.diff(np.vstack((np.zeros(3), out)), axis=0), axis=1)
    assert steps.max() <= rate * dt + 1e-12
    n = math.ceil(np.linalg.norm(command[0]) / (rate * dt))  # a straight line at the rate
    np.testing.assert_allclose(out[n:], np.tile(command[0], (400 - n, 1)), atol=1e-12)


HW = {"time_constant_s": 0.05, "rate_limit_n_per_s": 400.0, "vectoring_deg": 30.0, "min_force": 0.0}


def test_what_a_run_delivered_stays_in_the_cone_the_limits_and_the_rate(tmp_path: Path) -> None:
    """``walk`` with the issue's thrusters (the run may fall, which does not matter here;
    the command is the controllers', its lead on the lag aimed past it): at every step,
    each thruster's delivered force (the record's ``thrust``, delivered with the robot at
    that row's state) is within 30 deg of its frame's axis, pushes only, stays under its
    limit and, in its frame, changes by at most 400 N/s; the command is recorded beside
    it."""
    lines = "".join(f"{k} = {v}\n" for k, v in HW.items())
    (tmp_path / "s.toml").write_text(
        f'base = "walk"\nname = "walk_hw"\nduration = 1.5\n[thrusters]\n{lines}'
    )
    record = run_scenario(tmp_path / "s.toml")
    robot = RobotModel.load()
    thrust, q = record["thrust"], record["q"]
    assert "thrust_command" in record.arrays
    assert not np.array_equal(record["thrust_command"], thrust)  # the model acted
    data = robot.model.createData()
    local = np.empty_like(thrust)
    for i in range(len(q)):
        pin.forwardKinematics(robot.model, data, q[i])
        for k, fid in enumerate(robot.thruster_ids):
            pin.updateFramePlacement(robot.model, data, fid)
            local[i, k] = data.oMf[fid].rotation.T @ thrust[i, k]
    size = np.linalg.norm(local, axis=2)
    assert (size <= robot.params.thrust_limits[None, :] + 1e-9).all()
    lit = size > 1e-9
    angle = np.arccos(np.clip(local[..., 2][lit] / size[lit], -1.0, 1.0))
    assert angle.max() <= math.radians(30.0) + 1e-9
    change = np.linalg.norm(np.diff(local, axis=0), axis=2)
    assert change.max() <= 400.0 * 5e-4 + 1e-9


def test_the_ideal_thruster_simulates_nothing_and_records_as_before(tmp_path: Path) -> None:
    """Harpy's default is the paper's ideal thruster: no thruster state, no
    ``thrust_command``, and the record of a scenario equals the one with an explicit
    ideal ``[thrusters]`` table bit for bit."""
    run = prepare_run("stand", duration=0.3)
    assert run.robot.thruster_model.is_ideal
    plain = run_scenario("stand", duration=0.3)
    (tmp_path / "s.toml").write_text(
        'base = "stand"\nname = "stand"\n'
        "[thrusters]\nvectoring_deg = 180.0\ntime_constant_s = 0.0\n"
    )
    explicit = run_scenario(tmp_path / "s.toml", duration=0.3)
    assert "thrust_command" not in plain.arrays
    for key in plain.arrays:
        np.testing.assert_array_equal(plain.arrays[key], explicit.arrays[key], err_msg=key)


def test_the_hardware_profile_carries_the_realistic_thrusters() -> None:
    run = prepare_run("stand", robot="harpy_hw", duration=0.1)
    model = run.robot.thruster_model
    assert not model.is_ideal
    assert (model.time_constant_s, model.rate_limit_n_per_s, model.vectoring_deg) == (
        0.05, 400.0, 30.0,
    )  # fmt: skip
    assert model.min_force == 0.0


@pytest.mark.parametrize(
    ("line", "names"),
    [
        ("vectoring_deg = 200.0", "vectoring_deg"),
        ("min_force = 5.0", "min_force"),
        ("time_constant_s = -0.1", "time_constant_s"),
        ("rate_limit_n_per_s = 0.0", "rate_limit_n_per_s"),
        ("spin = 1.0", "spin"),
        ("axis = [0.0, 0.0, 0.0]", "axis"),
    ],
)
def test_a_malformed_thruster_table_is_one_line_and_exit_2(
    tmp_path: Path, line: str, names: str
) -> None:
    (tmp_path / "s.toml").write_text(f'base = "stand"\nname = "bad"\n[thrusters]\n{line}\n')
    proc = run_harpy("run", "s.toml", "--duration", "0.01", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0]
    with pytest.raises(HarpyError):
        parse_thruster_table({line.split(" = ")[0]: eval(line.split(" = ")[1])}, (40.0,))
