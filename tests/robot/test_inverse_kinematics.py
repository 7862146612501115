"""The Jacobian IK (LegIK) step by step: each posture it evaluates, recorded, against the
damped least-squares law computed here with numpy on Pinocchio's own kinematics.

The solver's laws (harpy_control/robot/leg_ik.py): a step is
``J^T (J J^T + d^2 I)^-1 e`` for the error ``e`` capped at 5 cm of foot motion; a joint at a
limit that the step would push past is dropped from it; a step that makes the error grow is
undone and the cap halved; the result is the best posture seen, projected on the limits.
"""

from __future__ import annotations

import dataclasses
import itertools
import types

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.robot.leg_ik import IK_ENV, LegIK

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_JACOBIAN = pin.computeFrameJacobian  # the library's, before any test wraps it


def _q(robot: RobotModel, leg: int, joints) -> np.ndarray:
    q = robot.neutral()
    q[list(robot.params.legs[leg].q_index)] = joints
    return q


def _fk(robot: RobotModel, leg: int, joints) -> np.ndarray:
    """Foot position in the torso frame, straight from Pinocchio [m]."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, _q(robot, leg, joints))
    return np.array(pin.updateFramePlacement(robot.model, data, robot.foot_ids[leg]).translation)


def _jac(robot: RobotModel, leg: int, joints) -> np.ndarray:
    """The foot's 3x3 translation Jacobian w.r.t. the leg's joints, torso frame."""
    data = robot.model.createData()
    full = _JACOBIAN(robot.model, data, _q(robot, leg, joints), robot.foot_ids[leg], _LWA)
    return np.array(full[:3, list(robot.params.legs[leg].v_index)])


def _limits(robot: RobotModel, leg: int) -> tuple[np.ndarray, np.ndarray]:
    """The leg's joint limits as Pinocchio read them from the URDF."""
    idx = list(robot.params.legs[leg].q_index)
    return robot.model.lowerPositionLimit[idx], robot.model.upperPositionLimit[idx]


def _dls(jac: np.ndarray, err: np.ndarray, damping: float) -> np.ndarray:
    """The damped least-squares step, by numpy's LU."""
    return jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(3), err)


@pytest.fixture
def postures(monkeypatch, robot: RobotModel):
    """Every leg posture the solver evaluates (one Jacobian each), in order: on the Python
    IK, the reference (``tests/twins/test_ik_kernel.py`` holds the compiled one to it)."""
    monkeypatch.setenv(IK_ENV, "python")
    seen: list[np.ndarray] = []

    def recording(model, data, q, frame, ref):
        for leg, foot in zip(robot.params.legs, robot.foot_ids, strict=True):
            if frame == foot:
                seen.append(np.array(q[list(leg.q_index)]))
        return _JACOBIAN(model, data, q, frame, ref)

    monkeypatch.setattr(pin, "computeFrameJacobian", recording)
    return seen


def test_a_step_is_the_damped_least_squares_step_of_the_error_capped_at_5_cm(
    robot: RobotModel, postures: list
) -> None:
    """From a start 30 cm off and 2 cm off the target: the joint step equals numpy's
    ``J^T (J J^T + d^2 I)^-1 e`` with ``e`` scaled to 5 cm (the far one) or whole (the near
    one), for the default damping and a heavy one; a second solve on the same solver caps its
    step the same way (nothing carries over)."""
    start = np.array([0.1, -0.5, 1.0])
    p0, j0 = _fk(robot, 0, start), _jac(robot, 0, start)
    for damping in (1e-3, 5e-2):
        ik = LegIK(robot, damping=damping, max_iterations=2)
        for offset in (np.array([0.2, 0.1, 0.2]), np.array([0.012, -0.01, 0.012])):
            target = p0 + offset
            e = target - p0
            capped = e * min(1.0, 0.05 / np.linalg.norm(e))
            expected = _dls(j0, capped, damping)
            for _ in range(2):  # the same solver twice
                postures.clear()
                ik.solve(0, target, start)
                assert len(postures) == 2
                np.testing.assert_array_equal(postures[0], start)
                np.testing.assert_allclose(postures[1] - start, expected, rtol=1e-9, atol=1e-15)
            if damping == 1e-3 and np.linalg.norm(e) > 0.05:  # the linearised foot motion
                assert np.linalg.norm(j0 @ (postures[1] - start)) == pytest.approx(0.05, rel=1e-4)


def _step_cases(robot: RobotModel):
    """(start, target) pairs with joints on their limits, some pushed past, some not."""
    lo, hi = _limits(robot, 0)
    mid = 0.5 * (lo + hi)
    for joint, bound in itertools.product(range(3), (lo, hi)):
        for direction in (-1.0, 1.0):
            start = mid.copy()
            start[joint] = bound[joint]
            wanted = start.copy()
            wanted[joint] += direction * 0.1
            wanted[(joint + 1) % 3] += 0.05
            # a target whose linearised joint change moves this joint by +-0.1 rad
            yield start, _fk(robot, 0, start) + _jac(robot, 0, start) @ (wanted - start)


def test_a_joint_at_a_limit_is_dropped_from_a_step_that_would_push_it_past(
    robot: RobotModel, postures: list
) -> None:
    """Each joint in turn on each of its limits, the target asking it inward or outward:
    the step is numpy's damped least squares with the columns of the joints that the full
    step pushes past their limit zeroed (those joints stay), the others' steps whole."""
    lo, hi = _limits(robot, 0)
    ik = LegIK(robot, max_iterations=2)
    kinds = set()
    for start, target in _step_cases(robot):
        jac = _jac(robot, 0, start)
        e = target - _fk(robot, 0, start)
        e = e * min(1.0, 0.05 / np.linalg.norm(e))
        full = _dls(jac, e, 1e-3)
        blocked = ((start <= lo) & (full < 0.0)) | ((start >= hi) & (full > 0.0))
        for j in range(3):
            if start[j] in (lo[j], hi[j]):
                kinds.add((start[j] == hi[j], bool(blocked[j])))
        step = _dls(jac * ~blocked, e, 1e-3) if blocked.any() else full
        postures.clear()
        ik.solve(0, target, start)
        np.testing.assert_allclose(
            postures[1], np.clip(start + step, lo, hi), rtol=1e-9, atol=1e-13
        )
        assert np.all(postures[1][blocked] == start[blocked])
    # both limits met, each both pushed past and left
    assert kinds == {(False, False), (False, True), (True, False), (True, True)}


@pytest.mark.parametrize("leg", [0, 1])
def test_from_every_corner_of_the_limits_an_inner_target_is_reached(
    robot: RobotModel, leg: int
) -> None:
    """Started with all three joints on limits (the eight corners), the solver leaves them
    and puts the foot on a target inside the workspace (Pinocchio's FK of the result)."""
    lo, hi = _limits(robot, leg)
    target = _fk(robot, leg, np.array([0.1, -0.3, 1.1]))
    ik = LegIK(robot)
    for corner in itertools.product(*zip(lo, hi, strict=True)):
        res = ik.solve(leg, target, np.array(corner))
        assert res.reachable, corner
        assert np.linalg.norm(_fk(robot, leg, res.joints) - target) < 1e-9
        assert np.all((lo <= res.joints) & (res.joints <= hi))


def test_a_target_that_every_limit_blocks_stops_at_the_start(
    robot: RobotModel, postures: list
) -> None:
    """At each corner of the limits, a target 30 cm away in the direction of the linearised
    motion that pushes all three joints outward: every joint is dropped, the step is nil,
    and the solver stops after the one Jacobian with the corner, not at its cap."""
    lo, hi = _limits(robot, 0)
    ik = LegIK(robot, max_iterations=40)
    for corner in itertools.product(*zip(lo, hi, strict=True)):
        corner = np.array(corner)
        outward = np.where(corner == hi, 1.0, -1.0)
        push = _jac(robot, 0, corner) @ outward
        target = _fk(robot, 0, corner) + 0.3 * push / np.linalg.norm(push)
        full = _dls(_jac(robot, 0, corner), 0.05 * push / np.linalg.norm(push), 1e-3)
        if not np.all(np.sign(full) == outward):
            continue  # the least-squares step does not push all three out from this corner
        postures.clear()
        res = ik.solve(0, target, corner)
        assert res.iterations == len(postures) == 1, corner
        np.testing.assert_array_equal(res.joints, corner)
        assert not res.reachable
        assert res.error == pytest.approx(np.linalg.norm(target - _fk(robot, 0, corner)))
        break
    else:
        pytest.fail("no corner where the step pushes every joint out")


@pytest.mark.parametrize("leg", [0, 1])
def test_the_start_is_projected_on_the_urdf_limits(robot: RobotModel, leg: int) -> None:
    """With no iteration (a cap of 0) or one, the result is the start clipped to the limits
    Pinocchio read from the URDF, below and above; a cap of 0 evaluates nothing."""
    lo, hi = _limits(robot, leg)
    for start in (
        np.array([5.0, 5.0, 5.0]),
        np.array([-5.0, -5.0, -5.0]),
        np.array([5.0, -5.0, 0.5]),
    ):
        for cap in (0, 1):
            res = LegIK(robot, max_iterations=cap).solve(
                leg, _fk(robot, leg, [0.0, -0.3, 1.0]), start
            )
            np.testing.assert_array_equal(res.joints, np.clip(start, lo, hi))
            assert res.iterations == cap and not res.reachable
            assert res.jacobian.shape == (3, 3)
            if cap == 1:  # the Jacobian at the (clipped) start
                np.testing.assert_allclose(res.jacobian, _jac(robot, leg, np.clip(start, lo, hi)))


def test_iterations_count_the_jacobians_up_to_the_cap(robot: RobotModel, postures: list) -> None:
    """A far target with 5 cm steps takes more than a few iterations: with a cap of k the
    solver evaluates exactly k postures and reports k; by default an unreachable target is
    given up within 50 (the controller's per-leg budget), each reported iteration one
    Jacobian."""
    start = np.array([0.0, -0.8, 1.2])
    far = _fk(robot, 0, start) + np.array([0.25, 0.0, 0.2])
    for cap in (1, 2, 3, 7):
        postures.clear()
        res = LegIK(robot, max_iterations=cap).solve(0, far, start)
        assert res.iterations == len(postures) == cap
    leg = robot.params.legs[0]
    out_of_reach = leg.l1 + leg.l2 + np.array([0.22, -0.22, -0.83])  # 0.89 m from H
    postures.clear()
    res = LegIK(robot).solve(0, out_of_reach, np.array([-0.58, 1.0, 2.4]))
    assert not res.reachable
    assert res.iterations == len(postures) <= 50
    assert res.iterations == 50  # it creeps along the limits: the budget is what ends it


def test_a_step_that_makes_the_error_grow_is_undone_and_the_cap_halved(
    robot: RobotModel, postures: list
) -> None:
    """With the 5 cm cap lifted to 10 m, whole Gauss-Newton steps overshoot: after each
    posture worse than the best so far, the next one evaluated is that best posture again,
    and every later step's linearised foot motion (where no limit clipped it) is within the
    cap halved once per such back-off; the solve still converges, to the best posture it saw."""
    rng = np.random.default_rng(1)
    lo, hi = _limits(robot, 0)
    backoffs_seen = checked = 0
    for _ in range(40):
        target = _fk(robot, 0, rng.uniform(lo + 0.1, hi - 0.1))
        start = rng.uniform(lo, hi)
        ik = LegIK(robot)
        ik.max_step = 10.0
        postures.clear()
        res = ik.solve(0, target, start)
        errors = [float(np.linalg.norm(target - _fk(robot, 0, p))) for p in postures]
        best, best_i, cap = np.inf, -1, 10.0
        for i, err in enumerate(errors):
            if i > 0 and err > best + 1e-12:  # worse: the next posture is the best again
                backoffs_seen += 1
                cap *= 0.5
                if i + 1 < len(postures):
                    np.testing.assert_array_equal(postures[i + 1], postures[best_i])
                continue
            if err < best:
                best, best_i = err, i
            nxt = postures[i + 1] if i + 1 < len(postures) else None
            if nxt is not None and np.all((lo < nxt) & (nxt < hi)):  # a step, not clipped
                move = _jac(robot, 0, postures[i]) @ (nxt - postures[i])
                assert np.linalg.norm(move) <= cap * (1 + 1e-6)
                checked += 1
        assert res.reachable and res.error < 1e-9
        assert np.linalg.norm(_fk(robot, 0, res.joints) - target) < 1e-9
        np.testing.assert_array_equal(res.joints, postures[best_i])
    assert backoffs_seen >= 40 and checked >= 200  # the laws were exercised, repeatedly


def test_an_unreachable_solve_ends_when_halving_no_longer_helps(
    robot: RobotModel, postures: list
) -> None:
    """Out of reach, with a generous cap of 200 iterations: the solver stops on its own once
    twenty halvings of the step found nothing better (before the cap), and returns the best
    posture it evaluated, finite and flagged."""
    leg = robot.params.legs[0]
    target = leg.l1 + leg.l2 + np.array([0.22, -0.22, -0.83])
    postures.clear()
    res = LegIK(robot, max_iterations=200).solve(0, target, np.array([-0.58, 1.0, 2.4]))
    assert not res.reachable and np.all(np.isfinite(res.joints))
    assert res.iterations == len(postures) < 200
    errors = [float(np.linalg.norm(target - _fk(robot, 0, p))) for p in postures]
    assert res.error == pytest.approx(min(errors), abs=1e-15)
    np.testing.assert_array_equal(res.joints, postures[int(np.argmin(errors))])
    worse = sum(e > min(errors[:i]) + 1e-12 for i, e in enumerate(errors) if i > 0)
    assert worse >= 20


def test_limits_hold_at_the_least_squares_optimum_the_free_joint_stationary(
    robot: RobotModel,
) -> None:
    """A target 15 cm below the hip joint H, closer than the knee's upper limit lets the leg
    fold: the solver stops on its own (before its cap of 200) with the knee on its upper
    limit and the hip sagittal joint on its lower one, the gradient of |err|^2 pushing each
    past its limit, and the free frontal joint's gradient zero (KKT)."""
    leg = robot.params.legs[0]
    target = leg.l1 + leg.l2 + np.array([0.0, 0.0, -0.15])
    res = LegIK(robot, max_iterations=200).solve(0, target, np.array([0.0, -0.5, 1.5]))
    lo, hi = _limits(robot, 0)
    assert not res.reachable and res.iterations < 200
    assert res.joints[2] == hi[2] and res.joints[1] == lo[1]
    err = target - _fk(robot, 0, res.joints)
    gradient = _jac(robot, 0, res.joints).T @ err  # descent direction of |err|^2 / 2
    assert gradient[2] > 1e-2  # the knee wants to fold further than its limit allows
    assert gradient[1] < -1e-6  # the hip wants to swing further back than its limit allows
    assert abs(gradient[0]) < 1e-9


def test_the_tolerance_is_a_strict_bound(robot: RobotModel) -> None:
    """An error exactly equal to the tolerance is not convergence: the solve neither reports
    the start reachable nor stops at it."""
    start = np.array([0.1, -0.5, 1.0])
    target = _fk(robot, 0, start) + np.array([0.0, 0.0, 1e-3])
    first = LegIK(robot, max_iterations=1).solve(0, target, start)
    assert first.error == pytest.approx(1e-3, rel=1e-9)  # |target - FK(start)|
    at = LegIK(robot, tolerance=first.error, max_iterations=1).solve(0, target, start)
    assert not at.reachable and at.error == first.error
    on = LegIK(robot, tolerance=first.error, max_iterations=2).solve(0, target, start)
    assert on.iterations == 2 and on.error < first.error and on.reachable


def test_a_start_of_the_wrong_length_is_refused(robot: RobotModel) -> None:
    ik = LegIK(robot)
    target = _fk(robot, 0, [0.0, -0.3, 1.0])
    for start in (np.zeros(2), np.zeros(4)):
        with pytest.raises(ValueError):
            ik.solve(0, target, start)


def test_legs_whose_joints_are_not_consecutive_are_refused_naming_the_leg(
    robot: RobotModel,
) -> None:
    params = robot.params
    left = dataclasses.replace(params.legs[0], q_index=(7, 9, 8))
    fake = types.SimpleNamespace(
        model=robot.model,
        params=dataclasses.replace(params, legs=(left, params.legs[1])),
        neutral=robot.neutral,
        foot_ids=robot.foot_ids,
    )
    with pytest.raises(ValueError, match="left leg joints are not consecutive in q/v"):
        LegIK(fake)
