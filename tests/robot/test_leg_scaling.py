"""Nothing in the controllers assumes Harpy's size (issue 16).

Harpy is scaled by 0.7 and 1.3 in every length and every mass (a generated URDF,
:func:`sim.sweep.urdf_scaling.scale_urdf` on every link) and walks the ``walk`` scenario as it
is: the gait's lengths follow the leg's (:func:`harpy_control.walking.bezier_gait.leg_scale`).
Checked independently of the controllers: the leg length against the scaled joint origins,
the posture's foot height against the scale, and the walking speed against the scaled
gait's step length over its period.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control import RobotModel
from harpy_control.control.standing import StandingController
from harpy_control.exceptions import ScenarioError
from harpy_control.robot.urdf_validation import parse_urdf_tree
from harpy_control.walking.bezier_gait import (
    PAPER_LEG_LENGTH,
    PAPER_STANCE,
    BezierGait,
    leg_length,
    leg_scale,
)
from harpy_control.walking.controller import WalkingController
from sim.scenario.loader import load_scenario
from sim.scenario.metrics import compute_metrics
from sim.sweep.urdf_scaling import scale_urdf

WALK_S = 4.0  # [s] of the walk scenario: a quarter cycle standing, then five steps


def scaled_harpy(s: float) -> RobotModel:
    """Harpy with every link's lengths and every mass times ``s``."""
    text = RobotModel.load().urdf_text
    links = parse_urdf_tree(text).findall("link")
    scalings = [("length", str(link.get("name")), s) for link in links]
    scalings += [("mass", str(link.get("name")), s) for link in links if link.find("inertial")
                 is not None]  # fmt: skip
    return RobotModel(scale_urdf(text, scalings))


def test_the_paper_leg_is_harpys_and_scaling_is_exact_on_it() -> None:
    harpy = RobotModel.load()
    leg = harpy.params.legs[0]
    # thigh H -> knee joint (l3 + l4a) plus shank l4b, from the joint origins
    assert leg_length(harpy) == pytest.approx(
        float(np.linalg.norm(leg.l3 + leg.l4a) + np.linalg.norm(leg.l4b)), abs=1e-15
    )
    assert leg_scale(harpy, PAPER_LEG_LENGTH) == 1.0  # exactly: Harpy's records are unchanged
    gait = BezierGait()
    assert gait.scaled(1.0).swing.points.tobytes() == gait.swing.points.tobytes()
    with pytest.raises(ScenarioError, match="design_leg_length"):
        leg_scale(harpy, 0.0)


@pytest.mark.parametrize("s", [0.7, 1.3])
def test_scaled_harpy_has_scaled_legs_and_posture(s: float) -> None:
    robot, harpy = scaled_harpy(s), RobotModel.load()
    assert robot.params.total_mass == pytest.approx(s * harpy.params.total_mass, rel=1e-12)
    assert leg_length(robot) == pytest.approx(s * leg_length(harpy), rel=1e-12)
    # the standing controller's posture puts the foot s * 0.60 below the hip frontal joint
    ctrl = StandingController()
    q = robot.configuration(joints=ctrl.initial_posture(robot))
    feet = robot.frame_positions(q, robot.foot_ids)
    hip_z = robot.params.legs[0].l1[2] + float(q[2])
    assert float(feet[0, 2]) - hip_z == pytest.approx(-0.60 * s, abs=1e-6)


@pytest.mark.parametrize("s", [0.7, 1.3])
def test_scaled_harpy_walks_the_walk_scenario(s: float) -> None:
    robot = scaled_harpy(s)
    scenario = load_scenario("walk")
    controllers = scenario.build_controllers()
    sim = scenario.simulator(robot, controllers)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    record = sim.run(q0, v0, WALK_S, scenario=scenario.raw)
    m = compute_metrics(record)
    assert record.status == "ok" and not m["fell"], m["message"]
    assert m["cycles_completed"] >= 5
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0
    # the legs carry the weight: net vertical thrust at most a tenth of it
    assert m["mean_walking_vertical_thrust_to_weight"] <= 0.1
    # the body moves at the scaled gait's speed: s times Harpy's step over the period
    step = s * (PAPER_STANCE[0][0] - PAPER_STANCE[2][0])
    period = float(scenario.controllers[0].params["period"])
    t, q = record["t"], record["q"]
    walking = record["mode"] == record.mode_names.index("walk")
    i0, i1 = np.flatnonzero(walking)[[0, -1]]
    speed = (q[i1, 0] - q[i0, 0]) / (t[i1] - t[i0])
    assert math.isclose(speed, step / period, rel_tol=0.1), (speed, step / period)


@pytest.mark.parametrize("name", ["harpy", "bolt"])
def test_the_standing_posture_holds_the_com_over_the_feet(name: str) -> None:
    """On Harpy and on Bolt (whose knees turn +-10 rad: both knee solutions are in range),
    the standing posture has the whole-body CoM over the feet, the knee bent the way the
    gait's IK bends it (positive), at the scaled foot height."""
    robot = RobotModel.load(robot=name)
    ctrl = StandingController()
    joints = ctrl.initial_posture(robot)
    q = robot.configuration(joints=joints)
    com, _ = robot.com(q)
    feet = robot.frame_positions(q, robot.foot_ids)
    assert float(com[0]) == pytest.approx(float(feet[:, 0].mean()), abs=1e-9)
    knees = [joints[leg.v_index[2] - 6] for leg in robot.params.legs]
    assert all(0.0 < k < math.pi for k in knees)
    hip_z = robot.params.legs[0].l1[2] + float(q[2])
    assert float(feet[0, 2]) - hip_z == pytest.approx(-0.60 * leg_scale(robot, PAPER_LEG_LENGTH))


def test_the_walk_reports_its_lengths_as_given_and_runs_them_scaled() -> None:
    bolt = RobotModel.load(robot="bolt")
    scale = leg_scale(bolt, PAPER_LEG_LENGTH)
    ctrl = WalkingController()
    ctrl.initial_posture(bolt)
    params = ctrl.parameters()
    assert params["foot_y"] == (0.04, -0.04) and params["descent_rate"] == 0.15
    assert ctrl.gait.foot_y == pytest.approx((0.04 * scale, -0.04 * scale))
    assert ctrl.descent_rate == pytest.approx(0.15 * scale)
    np.testing.assert_allclose(ctrl.gait.stance.points, scale * BezierGait().stance.points)


@pytest.mark.parametrize("s", [0.7, 1.3])
def test_the_supervisors_stride_is_the_scaled_gaits(s: float) -> None:
    """The supervisor sizes the walk before a jump by the gait's stride on the robot it
    drives: the stance foot's sweep of the walking controller fitted to that robot, not the
    paper leg's."""
    from harpy_control.control.supervisor import ModeSupervisor

    robot = scaled_harpy(s)
    sup = ModeSupervisor(schedule=[{"mode": "walk", "steps": 2}])
    sup.robot = robot
    walker = WalkingController()
    walker.initial_posture(robot)  # fits the gait's lengths to the robot's leg
    back, _, _ = walker.gait.stance_curve(1.0)
    front, _, _ = walker.gait.stance_curve(0.0)
    assert sup._stride() == pytest.approx(float(front[0] - back[0]), rel=1e-12)
    assert sup._stride() == pytest.approx(s * BezierGait().step_length, rel=1e-9)
