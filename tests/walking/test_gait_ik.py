"""Bezier gait and Pinocchio IK."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control import RobotModel, ScenarioError
from harpy_control.robot.leg_ik import LegIK
from harpy_control.robot.leg_kinematics import sagittal_leg_ik
from harpy_control.walking.bezier_gait import PAPER_STANCE, PAPER_SWING, BezierCurve, BezierGait
from harpy_control.walking.controller import _foot_targets_torso


@pytest.mark.parametrize("points", [PAPER_SWING, PAPER_STANCE])
def test_bezier_curve_ends_and_derivatives(points) -> None:
    curve = BezierCurve.zero_end_velocity(*points)
    np.testing.assert_allclose(curve.position(0.0), points[0])
    np.testing.assert_allclose(curve.position(1.0), points[2])
    np.testing.assert_allclose(curve.derivative(0.0), 0.0, atol=1e-15)  # P0 = P1
    np.testing.assert_allclose(curve.derivative(1.0), 0.0, atol=1e-15)  # P3 = P4
    h = 1e-6
    for s in np.linspace(0.05, 0.95, 7):
        fd = (curve.position(s + h) - curve.position(s - h)) / (2 * h)
        np.testing.assert_allclose(curve.derivative(s), fd, atol=1e-8)
        fd2 = (curve.derivative(s + h) - curve.derivative(s - h)) / (2 * h)
        np.testing.assert_allclose(curve.second_derivative(s), fd2, atol=1e-6)
    # the middle point of a 4th-order curve with doubled ends: B(1/2) = (5 P0 + 6 P2 + 5 P4)/16
    mid = (5 * np.array(points[0]) + 6 * np.array(points[1]) + 5 * np.array(points[2])) / 16
    np.testing.assert_allclose(curve.position(0.5), mid)


def test_gait_alternates_stance_and_swing_every_cycle() -> None:
    gait = BezierGait()
    assert gait.period == 0.75
    assert gait.step_length == pytest.approx(0.31)
    assert gait.speed == pytest.approx(0.31 / 0.75)
    assert gait.phase(12.0 - 1e-9).cycle == 15  # 16 cycles in 12 s
    stances = [gait.phase(0.75 * k + 0.3).stance for k in range(6)]
    assert stances == [0, 1, 0, 1, 0, 1]
    pos, vel, ph = gait.targets(0.75 * 3 + 0.375)
    np.testing.assert_allclose(pos[ph.stance, [0, 2]], gait.stance.position(0.5))
    np.testing.assert_allclose(pos[ph.swing, [0, 2]], gait.swing.position(0.5))
    np.testing.assert_allclose(vel[ph.swing, [0, 2]], gait.swing.derivative(0.5) / 0.75)
    # the feet swap roles where their curves meet: positions are continuous across cycles
    before, _, _ = gait.targets(0.75 - 1e-9)
    after, _, _ = gait.targets(0.75 + 1e-9)
    np.testing.assert_allclose(before, after, atol=1e-6)


def test_gait_rejects_curves_that_do_not_meet() -> None:
    with pytest.raises(ScenarioError, match="swing must start"):
        BezierGait(swing=((-0.2, -0.6), (-0.2, -0.5), (0.1, -0.6)))


def test_ik_reaches_every_target_of_the_gait(robot: RobotModel) -> None:
    """FK(IK(p)) = p within 1e-6 m over two whole cycles, both legs, warm-started."""
    ik = LegIK(robot)
    gait = BezierGait()
    joints = [np.array([0.0, -0.8, 1.2])] * 2
    worst = 0.0
    for t in np.linspace(0.0, 1.5, 151):
        rel, _, _ = gait.targets(t)
        targets = _foot_targets_torso(robot, rel)
        for leg in range(2):
            res = ik.solve(leg, targets[leg], joints[leg])
            assert res.reachable
            joints[leg] = res.joints
            worst = max(
                worst, float(np.linalg.norm(ik.foot_position(leg, res.joints) - targets[leg]))
            )
    assert worst < 1e-6


def test_ik_agrees_with_the_closed_form_in_the_sagittal_plane(robot: RobotModel) -> None:
    """With the foot straight below H laterally, the frontal angle is 0 and the DLS solution
    equals the complex-number closed form of leg_kinematics."""
    ik = LegIK(robot)
    leg = robot.params.legs[0]
    lateral = leg.l1[1] + leg.l2[1]
    bounds = (robot.params.lower_limits[2], robot.params.upper_limits[2])
    for x, z in [(-0.21, -0.60), (0.10, -0.60), (0.0, -0.55)]:
        target = np.array([leg.l1[0] + x, lateral, leg.l1[2] + z])
        res = ik.solve(0, target, np.array([0.1, -0.5, 1.0]))
        closed = sagittal_leg_ik(leg, x - leg.l2[0], z - leg.l2[2], bounds)
        np.testing.assert_allclose(res.joints, [0.0, closed.hip, closed.knee], atol=1e-7)


def test_unreachable_target_gives_the_closest_posture_and_a_flag(robot: RobotModel) -> None:
    """Far below the hip: the solver stops at a constrained least-squares optimum (KKT):
    the knee held at its limit by a gradient pushing past it, the free joints' gradient
    zero; finite, flagged, and no closer than the leg's reach allows."""
    ik = LegIK(robot)
    leg = robot.params.legs[0]
    hip = leg.l1 + leg.l2
    target = hip + np.array([0.0, 0.0, -1.2])
    res = ik.solve(0, target, np.array([0.0, -0.8, 1.2]))
    assert not res.reachable
    assert np.all(np.isfinite(res.joints))
    err = target - ik.foot_position(0, res.joints)
    assert np.linalg.norm(err) == pytest.approx(res.error)
    assert res.error >= 1.2 - leg.max_reach - np.linalg.norm(leg.l2)  # reach is bounded
    gradient = res.jacobian.T @ err  # descent direction of |err|^2 / 2
    knee_lo = robot.params.lower_limits[2]
    assert res.joints[2] == pytest.approx(knee_lo)
    assert gradient[2] < 0.0  # wants to extend further than the limit allows
    np.testing.assert_allclose(gradient[:2], 0.0, atol=1e-4)  # |err| = 0.52 m: 1e-4 rad


@pytest.mark.parametrize("period", [0.6, 0.75, 1.3])
def test_gait_time_derivatives_equal_finite_differences_in_time(period: float) -> None:
    """The gait's velocities and the stance curve's acceleration are derivatives in *time*:
    central differences of the positions over t (not over the phase) give them, for
    periods below and above 1 s (where dividing by T instead of T^2 is visible)."""
    gait = BezierGait(period=period)
    h = 1e-5 * period
    for t in np.linspace(0.07, 0.93, 9) * period + period:  # inside the second cycle
        s = (t - period) / period
        pos, vel, _ = gait.stance_curve(s)
        p_plus = gait.stance_curve((t + h - period) / period)[0]
        p_minus = gait.stance_curve((t - h - period) / period)[0]
        np.testing.assert_allclose(vel, (p_plus - p_minus) / (2 * h), rtol=1e-6, atol=1e-8)
        v_plus = gait.stance_curve((t + h - period) / period)[1]
        v_minus = gait.stance_curve((t - h - period) / period)[1]
        acc = gait.stance_curve(s)[2]
        np.testing.assert_allclose(acc, (v_plus - v_minus) / (2 * h), rtol=1e-5, atol=1e-6)
        # the second difference of the positions alone (no derivative of the code's own)
        acc_fd = (p_plus - 2 * pos + p_minus) / h**2
        np.testing.assert_allclose(acc, acc_fd, rtol=1e-3, atol=2e-3)
        # targets(): both feet's velocities are the time derivatives of their positions
        tp, tv, _ = gait.targets(t)
        plus, _, _ = gait.targets(t + h)
        minus, _, _ = gait.targets(t - h)
        np.testing.assert_allclose(tv, (plus - minus) / (2 * h), rtol=1e-6, atol=1e-8)


def test_sagittal_ik_round_trips_and_clamps_to_the_reach(robot: RobotModel) -> None:
    """FK(IK(p)) = p across the leg's reach; beyond it, the closest point along the same
    direction (on the reach's boundary) and the flag; the knee solution inside its limits."""
    from harpy_control.robot.leg_kinematics import sagittal_leg_fk

    leg = robot.params.legs[0]
    bounds = (float(robot.params.lower_limits[2]), float(robot.params.upper_limits[2]))
    rng = np.random.default_rng(8)
    for _ in range(40):
        dist = rng.uniform(0.3, leg.max_reach - 1e-3)  # the knee within its limits there
        angle = rng.uniform(-0.6, 0.6)  # from straight down, forward positive
        x, z = dist * np.sin(angle), -dist * np.cos(angle)
        res = sagittal_leg_ik(leg, x, z, bounds)
        assert res.reachable and bounds[0] <= res.knee <= bounds[1]
        np.testing.assert_allclose(sagittal_leg_fk(leg, res.hip, res.knee), (x, z), atol=1e-12)
        assert -np.pi <= res.hip < np.pi
    for dist, edge in ((1.5 * leg.max_reach, leg.max_reach), (0.5 * leg.min_reach, leg.min_reach)):
        x, z = 0.3 * dist, -0.9 * dist
        res = sagittal_leg_ik(leg, x, z, bounds)
        assert not res.reachable
        fx, fz = sagittal_leg_fk(leg, res.hip, res.knee)
        assert np.hypot(fx, fz) == pytest.approx(edge, rel=1e-9)
        np.testing.assert_allclose(np.arctan2(fx, -fz), np.arctan2(x, -z), atol=1e-9)


def test_sagittal_ik_corners(robot: RobotModel) -> None:
    """Exactly at the reach's ends (reachable, the leg straight or folded), at the hip joint
    itself (no direction: straight down at the shortest reach), and with limits that admit
    both knee solutions or neither (the one nearer the middle of the range)."""
    from harpy_control.robot.leg_kinematics import sagittal_leg_fk

    leg = robot.params.legs[0]
    bounds = (float(robot.params.lower_limits[2]), float(robot.params.upper_limits[2]))
    for reach in (leg.max_reach, leg.min_reach):
        res = sagittal_leg_ik(leg, 0.0, -reach, (-np.pi, np.pi))
        assert res.reachable
        np.testing.assert_allclose(
            sagittal_leg_fk(leg, res.hip, res.knee), (0.0, -reach), atol=1e-7
        )
    res = sagittal_leg_ik(leg, 0.0, 0.0, bounds)
    assert not res.reachable
    np.testing.assert_allclose(
        sagittal_leg_fk(leg, res.hip, res.knee), (0.0, -leg.min_reach), atol=1e-9
    )
    x, z = 0.1, -0.5
    both = sagittal_leg_ik(leg, x, z, (-np.pi, np.pi))  # both solutions inside: nearer 0
    other = sagittal_leg_ik(leg, x, z, bounds)  # the positive knee, inside the real limits
    assert both.reachable and other.reachable
    for r in (both, other):
        np.testing.assert_allclose(sagittal_leg_fk(leg, r.hip, r.knee), (x, z), atol=1e-12)
    assert abs(both.knee) <= abs(other.knee) and both.knee * other.knee < 0.0
    neither = sagittal_leg_ik(leg, x, z, (2.9, 3.1))  # no solution inside: nearer 3.0
    assert neither.knee == pytest.approx(other.knee)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"period": 0.0}, "gait period 0.0 s must be positive"),
        ({"period": float("nan")}, "gait period nan s must be positive"),
        ({"first_stance": 2}, "first_stance 2 must be 0 (left) or 1 (right)"),
        ({"swing": ((0.1, -0.6), (0.0, -0.5))}, "three (x, z) pairs"),
        ({"swing": ((-0.21, -0.6, 0.0), (-0.2, -0.5, 0.0), (0.1, -0.6, 0.0))}, "pairs each"),
        ({"swing": ((-0.21, -0.60), (-0.20, -0.50), (0.12, -0.60))}, "swing must start"),
    ],
)
def test_gait_rejects_bad_parameters_naming_them(kwargs, needle: str) -> None:
    with pytest.raises(ScenarioError) as info:
        BezierGait(**kwargs)
    assert needle in str(info.value)


def test_gait_phase_from_either_first_stance() -> None:
    """Cycle, phase in [0, 1) and stance leg at hand-picked times, both first legs; the
    feet's lateral rates are zero (a planar gait)."""
    for first in (0, 1):
        gait = BezierGait(period=0.5, first_stance=first)
        for t, cycle, s in ((0.0, 0, 0.0), (0.2, 0, 0.4), (0.5, 1, 0.0), (1.3, 2, 0.6)):
            ph = gait.phase(t)
            assert (ph.cycle, ph.stance, ph.swing) == (cycle, (first + cycle) % 2, 1 - ph.stance)
            assert ph.s == pytest.approx(s)
        assert gait.phase(-1.0).s == 0.0 and gait.phase(-1.0).cycle == 0
        _, vel, _ = gait.targets(0.13)
        np.testing.assert_array_equal(vel[:, 1], 0.0)
    curve = BezierGait().stance
    assert not curve.points.flags.writeable  # the control points cannot be changed by accident
