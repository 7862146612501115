"""The closed-form sagittal leg kinematics against rotation matrices, Pinocchio and a
numerical root search, for Harpy's leg and for legs of other proportions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.robot.leg_kinematics import sagittal_leg_fk, sagittal_leg_ik
from harpy_control.robot.model import LegGeometry


def _ry(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _foot(leg: LegGeometry, hip: float, knee: float) -> np.ndarray:
    """Foot relative to H in the hip frame, by rotation matrices: R_y(hip) (l3 + l4a +
    R_y(knee) l4b) (the paper's serial chain), as (x, z) [m]."""
    p = _ry(hip) @ (leg.l3 + leg.l4a + _ry(knee) @ leg.l4b)
    return p[[0, 2]]


def _legs(robot: RobotModel, n: int) -> list[LegGeometry]:
    """Harpy's left leg and ``n`` others (seeded): thigh and shank of other lengths, each
    segment with a fore-aft component, reaches as the model derives them."""
    rng = np.random.default_rng(11)
    legs = [robot.params.legs[0]]
    for _ in range(n):
        l3 = np.array([rng.uniform(-0.1, 0.1), 0.0, rng.uniform(-0.4, -0.1)])
        l4a = np.array([rng.uniform(-0.15, 0.15), 0.0, rng.uniform(-0.05, 0.05)])
        l4b = np.array([rng.uniform(-0.1, 0.1), 0.0, rng.uniform(-0.4, -0.1)])
        upper, lower = np.linalg.norm(l3 + l4a), np.linalg.norm(l4b)
        legs.append(
            dataclasses.replace(
                legs[0],
                l3=l3,
                l4a=l4a,
                l4b=l4b,
                max_reach=float(upper + lower),
                min_reach=float(abs(upper - lower)),
            )
        )
    return legs


def test_fk_equals_rotation_matrices_and_pinocchio(robot: RobotModel) -> None:
    """The complex-number FK equals the rotation-matrix chain for legs of any proportions,
    and for Harpy's two legs Pinocchio's foot (frontal angle 0) relative to H."""
    rng = np.random.default_rng(2)
    for leg in _legs(robot, 12):
        for hip, knee in rng.uniform(-math.pi, math.pi, size=(20, 2)):
            np.testing.assert_allclose(
                sagittal_leg_fk(leg, hip, knee), _foot(leg, hip, knee), rtol=0, atol=1e-15
            )
    data = robot.model.createData()
    for index, leg in enumerate(robot.params.legs):
        for hip, knee in rng.uniform(-1.5, 1.5, size=(10, 2)):
            q = robot.neutral()
            q[list(leg.q_index)] = (0.0, hip, knee)
            pin.forwardKinematics(robot.model, data, q)
            foot = pin.updateFramePlacement(robot.model, data, robot.foot_ids[index]).translation
            rel = foot - leg.l1 - leg.l2
            np.testing.assert_allclose(sagittal_leg_fk(leg, hip, knee), rel[[0, 2]], atol=1e-14)


def test_ik_round_trips_for_legs_of_any_proportions_up_to_the_ends_of_their_reach(
    robot: RobotModel,
) -> None:
    """Inside the reach, the rotation-matrix FK of the IK's angles is the target; exactly at
    the largest and the smallest reach (along the axes, so the distance is exact) the target
    is reachable and met, the cosine of the knee rounded onto [-1, 1] rather than failing."""
    rng = np.random.default_rng(4)
    for leg in _legs(robot, 20):
        for _ in range(10):
            dist = rng.uniform(leg.min_reach, leg.max_reach)
            angle = rng.uniform(-math.pi, math.pi)
            x, z = dist * math.sin(angle), -dist * math.cos(angle)
            res = sagittal_leg_ik(leg, x, z, (-math.pi, math.pi))
            assert res.reachable
            np.testing.assert_allclose(_foot(leg, res.hip, res.knee), (x, z), atol=1e-12)
        for reach in (leg.max_reach, leg.min_reach):
            for x, z in ((0.0, -reach), (reach, 0.0), (0.0, reach), (-reach, 0.0)):
                res = sagittal_leg_ik(leg, x, z, (-math.pi, math.pi))
                assert res.reachable
                np.testing.assert_allclose(_foot(leg, res.hip, res.knee), (x, z), atol=1e-7)


def _knee_roots(leg: LegGeometry, dist: float) -> list[float]:
    """The knee angles in [-pi, pi) that put the foot at ``dist`` from H: sign changes of
    |H->foot|^2 - dist^2 of the rotation-matrix chain on a fine grid, then bisection."""
    a, b = leg.l3 + leg.l4a, leg.l4b

    def f(k):  # the chain a + R_y(k) b, written out for arrays of k
        c, s = np.cos(k), np.sin(k)
        x, z = a[0] + c * b[0] + s * b[2], a[2] - s * b[0] + c * b[2]
        return x * x + a[1] ** 2 + z * z - dist**2

    grid = np.linspace(-math.pi, math.pi, 2001)
    values = f(grid)
    roots = []
    for i in np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:])):
        k0, k1, negative = grid[i], grid[i + 1], values[i] < 0.0
        for _ in range(60):
            km = 0.5 * (k0 + k1)
            if (f(km) < 0.0) == negative:
                k0 = km
            else:
                k1 = km
        roots.append(float(0.5 * (k0 + k1)))
    return roots


@pytest.mark.parametrize(
    "bounds",
    [
        (-math.pi, math.pi),  # both solutions inside, middle 0
        (-math.pi + 1.0, math.pi + 1.0),  # both inside, middle 1
        (-math.pi - 1.2, math.pi - 1.2),  # both inside, middle -1.2
        (0.35, 2.6),  # Harpy's knee: one inside
        (-2.6, -0.35),  # a knee bending the other way
        (0.35 + 2 * math.pi, 2.6 + 2 * math.pi),  # Harpy's, one turn on
        (2.9, 3.1),  # neither inside: the one nearer 3.0
        (-3.1, -2.9),
        (4.4, 4.6),
    ],
)
def test_the_knee_solution_follows_the_bounds(robot: RobotModel, bounds) -> None:
    """The two knee angles found by a root search on the rotation-matrix chain, each taken
    as its turn nearest the middle of the bounds: the IK returns the one inside the bounds,
    or, with both or neither inside, the one nearer the middle; its hip then meets the
    target."""
    lo, hi = bounds
    mid = 0.5 * (lo + hi)
    rng = np.random.default_rng(6)
    for leg in _legs(robot, 4):
        for _ in range(6):
            dist = rng.uniform(leg.min_reach + 0.02, leg.max_reach - 0.02)
            angle = rng.uniform(-1.0, 1.0)
            x, z = dist * math.sin(angle), -dist * math.cos(angle)
            roots = [
                (k - mid + math.pi) % (2 * math.pi) - math.pi + mid for k in _knee_roots(leg, dist)
            ]
            assert len(roots) == 2
            inside = [k for k in roots if lo <= k <= hi]
            pool = inside if len(inside) == 1 else roots
            expected = min(pool, key=lambda k: abs(k - mid))
            res = sagittal_leg_ik(leg, x, z, bounds)
            assert res.knee == pytest.approx(expected, abs=1e-9)
            np.testing.assert_allclose(_foot(leg, res.hip, res.knee), (x, z), atol=1e-12)
            assert -math.pi <= res.hip < math.pi


@pytest.mark.parametrize("scale", [1e-170, 1e-3, 10.0, 1e170])
def test_out_of_reach_keeps_the_direction_at_any_scale(robot: RobotModel, scale: float) -> None:
    """Targets along one direction at 1e-170 m (the hip joint itself, but for a direction)
    up to 1e170 m: the foot goes to the reach's boundary along that same direction."""
    leg = robot.params.legs[0]
    bounds = (float(robot.params.lower_limits[2]), float(robot.params.upper_limits[2]))
    x, z = 0.3 * scale, -0.9 * scale
    res = sagittal_leg_ik(leg, x, z, bounds)
    assert not res.reachable
    fx, fz = _foot(leg, res.hip, res.knee)
    edge = leg.min_reach if scale < leg.min_reach else leg.max_reach
    assert math.hypot(fx, fz) == pytest.approx(edge, rel=1e-9)
    assert math.atan2(fx, -fz) == pytest.approx(math.atan2(0.3, 0.9), abs=1e-9)
