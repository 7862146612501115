"""Time the walking stack: one IK solve, one controller tick; and the thrust the gait needs.

    python -m bench.bench_walking [--repeats N] [--json out.json]

The thrust figure is analytic, not timed: the least net thrust (the VLIP allocation, which
is the minimum-norm one) with which a point-mass VLIP tracks the paper's stance curve
exactly, as a fraction of the weight, averaged over a step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.report import emit, parse_args, per_call_us
from harpy_control import RobotModel
from harpy_control.control.contract import Observation
from harpy_control.control.frontal import FrontalStabilizer
from harpy_control.control.registry import make_controller
from harpy_control.robot.leg_ik import LegIK
from harpy_control.walking.bezier_gait import BezierGait
from harpy_control.walking.controller import _foot_targets_torso
from harpy_control.walking.vlip import VLIP
from sim.physics.dynamics import Dynamics
from sim.physics.ground import GroundModel
from sim.scenario.loader import load_scenario


def least_thrust_for_exact_tracking(robot: RobotModel, gait: BezierGait) -> float:
    """Mean over a step of |u_t,c| / (m g) for exact tracking of the stance curve."""
    vlip = VLIP(robot.params.total_mass, robot.params.gravity, kp=(0, 0, 0), kd=(0, 0, 0))
    leg = robot.params.legs[0]
    values = []
    for s in np.linspace(0.0, 1.0, 2001):
        b, db, ddb = gait.stance_curve(s)
        p = -np.array([leg.l1[0] + b[0], 0.0, leg.l1[2] + b[1]])  # body, foot at origin
        a = -np.array([ddb[0], 0.0, ddb[1]])
        cmd = vlip.command(p, np.zeros(3), np.zeros(3), p, np.zeros(3), a)
        values.append(np.linalg.norm(cmd.thrust))
    return float(np.mean(values) / (robot.params.total_mass * robot.params.gravity))


def run(repeats: int = 5, quick: bool = False) -> dict[str, Any]:
    robot = RobotModel.load()
    gait = BezierGait()
    ik = LegIK(robot)
    rel, _, _ = gait.targets(0.3)
    target = _foot_targets_torso(robot, rel)[0]
    warm = ik.solve(0, target, np.array([0.0, -0.8, 1.2])).joints
    rel2, _, _ = gait.targets(0.301)  # the next 1 ms tick's target
    nxt = _foot_targets_torso(robot, rel2)[0]
    scenario = load_scenario("walk")
    controllers = scenario.build_controllers()
    q, v = scenario.initial.state(robot, scenario.ground, controllers)
    dyn = Dynamics(robot, scenario.terrain, GroundModel(scenario.ground))
    cs = dyn.contacts(q, v, np.zeros((2, 2)))
    obs = Observation(0.5, q, v, cs.position, cs.velocity, cs.force, cs.surface >= 0)
    walking = make_controller("walking", scenario.controllers[0].params)
    walking.reset(robot, obs)
    frontal = FrontalStabilizer()
    frontal.reset(robot, obs)
    calls = 20 if quick else 2000
    return {
        "ik_warm_us": per_call_us(lambda: ik.solve(0, nxt, warm), calls, repeats),
        "ik_cold_us": per_call_us(
            lambda: ik.solve(0, target, np.array([0.0, -0.8, 1.2])), calls // 4, repeats
        ),
        "walking_tick_us": per_call_us(lambda: walking.step(obs), calls, repeats),
        "frontal_tick_us": per_call_us(lambda: frontal.step(obs), calls, repeats),
        "least_thrust_to_weight_exact_tracking": least_thrust_for_exact_tracking(robot, gait),
    }


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=5)
    res = run(args.repeats, args.quick)
    rows = [
        ("one IK solve, warm (next tick's target)", f"{res['ik_warm_us']:.1f} us"),
        ("one IK solve, cold", f"{res['ik_cold_us']:.1f} us"),
        ("one walking tick (gait, 2 IK, VLIP, PD)", f"{res['walking_tick_us']:.1f} us"),
        ("one frontal stabiliser tick", f"{res['frontal_tick_us']:.1f} us"),
        (
            "least thrust/weight, exact VLIP track",
            f"{res['least_thrust_to_weight_exact_tracking']:.3f}",
        ),
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
