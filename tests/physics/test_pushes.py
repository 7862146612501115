"""Pushes on the walking robot (issue 14): 2 N s (20 N for 0.1 s) forward, backward, left
and right at eight phases of the gait cycle, 32 short walks."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from harpy_control import RobotModel
from harpy_control.control.registry import make_controller
from harpy_control.walking.bezier_gait import BezierGait
from sim.loop.simulator import Simulator
from sim.physics.disturbances import Disturbance
from sim.scenario.loader import load_scenario
from sim.scenario.metrics import quaternion_to_rpy

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels

STEPS = 3
STAND = 0.25  # [s] before the first step
PUSHED_STEP = 1  # the step whose phases are pushed (the robot is walking by then)
FORCE = 20.0  # [N]
DURATION = 0.1  # [s]
DIRECTIONS = {"forward": (1, 0), "backward": (-1, 0), "left": (0, 1), "right": (0, -1)}
RECOVERY = 1.0  # [s] after the push, by which roll and yaw are back under 5 deg


def push_times() -> list[float]:
    """Eight phases of the gait cycle, from the gait's own period: the start of the pushed
    step plus k/8 of a cycle (the nominal schedule; touchdowns move it by a few ms)."""
    period = BezierGait().period
    return [STAND + (PUSHED_STEP + k / 8.0) * period for k in range(8)]


def walk_pushed(direction: str, t_push: float) -> dict:
    scenario = load_scenario("walk")
    robot = RobotModel.load()
    params = dict(scenario.controllers[0].params, steps=STEPS, stand_time=STAND, rate_hz=100.0)
    frontal = make_controller("frontal_stabilizer", dict(scenario.controllers[1].params))
    controllers = [make_controller("walking", params), frontal]
    dx, dy = DIRECTIONS[direction]
    push = Disturbance(t_push, DURATION, (FORCE * dx, FORCE * dy, 0.0))
    sim = Simulator(
        robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt, disturbances=[push]
    )
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    end = max(STAND + STEPS * BezierGait().period + 0.3, t_push + DURATION + RECOVERY + 0.05)
    record = sim.run(q0, v0, end, scenario=scenario.raw)
    t = record["t"]
    rpy = np.degrees(np.abs(quaternion_to_rpy(record["q"][:, 3:7])))
    after = t >= t_push + DURATION + RECOVERY
    impulse = record["disturbance_force"][:, 0].sum(axis=0) * float(record.meta["dt"])
    return {
        "status": record.status,
        "impulse": impulse,
        "late_roll": float(rpy[after, 0].max()) if after.any() else np.inf,
        "late_yaw": float(rpy[after, 2].max()) if after.any() else np.inf,
        "max_roll": float(rpy[:, 0].max()),
        "max_yaw": float(rpy[:, 2].max()),
        "steps": int(np.nanmax(record.signals["cycle"])),
        "walking_at_end": record.mode_names[record["mode"][-1]],
    }


@pytest.fixture(scope="module")
def pushed(kernel_path):
    cases = [(d, t) for d in DIRECTIONS for t in push_times()]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(walk_pushed, *zip(*cases, strict=True)))
    return dict(zip(cases, results, strict=True))


def test_the_push_is_the_impulse_asked_for(pushed) -> None:
    for (direction, _), r in pushed.items():
        dx, dy = DIRECTIONS[direction]
        np.testing.assert_allclose(r["impulse"], [2.0 * dx, 2.0 * dy, 0.0], atol=1e-9)


def test_pushed_at_every_phase_the_robot_recovers_and_completes_its_steps(pushed) -> None:
    assert len(pushed) == 32
    for case, r in pushed.items():
        assert r["status"] == "ok", case
        assert r["late_roll"] < 5.0 and r["late_yaw"] < 5.0, (case, r)
        assert r["steps"] == STEPS and r["walking_at_end"] == "stand", (case, r)
