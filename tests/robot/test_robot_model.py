"""The loaded model: derived parameters, kinematics, J^T f and ABA against independent checks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.robot.leg_kinematics import sagittal_leg_fk, sagittal_leg_ik

RNG = np.random.default_rng(7)


def random_state(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    joints = RNG.uniform(robot.params.lower_limits, robot.params.upper_limits)
    q = robot.configuration(RNG.normal(size=3), RNG.uniform(-0.5, 0.5, 3), joints)
    return q, RNG.normal(size=robot.nv)


def test_derived_parameters_follow_the_urdf(robot: RobotModel) -> None:
    p = robot.params
    # masses of the paper (m_B = 2, m_H = m_K = 0.5) plus the 50 g shanks
    assert p.total_mass == pytest.approx(2.0 + 2 * (0.5 + 0.5 + 0.05))
    assert p.torso_mass == pytest.approx(2.0)
    assert p.leg_masses == pytest.approx((1.05, 1.05))
    assert p.total_mass == pytest.approx(sum(i.mass for i in robot.model.inertias))
    left, right = p.legs
    np.testing.assert_allclose(left.l1, [0.0, 0.1, -0.1])
    np.testing.assert_allclose(right.l1, [0.0, -0.1, -0.1])
    np.testing.assert_allclose(left.l2, [0.0, 0.05, 0.0])
    np.testing.assert_allclose(left.l3, [0.0, 0.0, -0.3])
    np.testing.assert_allclose(left.l4a, [-0.1, 0.0, 0.0])
    np.testing.assert_allclose(left.l4b, [0.0, 0.0, -0.36])
    assert left.max_reach == pytest.approx(np.hypot(0.3, 0.1) + 0.36)
    np.testing.assert_allclose(p.thruster_offsets, [[0, 0.15, 0], [0, -0.15, 0]])
    np.testing.assert_allclose(p.thrust_limits, [40.0, 40.0])
    assert p.joint_names[:3] == ("left_hip_frontal", "left_hip_sagittal", "left_knee")


def test_editing_the_urdf_changes_the_parameters(urdf_text: str) -> None:
    heavier = urdf_text.replace('<mass value="2.0"/>', '<mass value="2.5"/>', 1)
    longer = heavier.replace('<origin xyz="-0.1 0 -0.3"', '<origin xyz="-0.1 0 -0.32"')
    robot = RobotModel.load(longer)
    assert robot.params.total_mass == pytest.approx(4.6)
    assert robot.params.legs[0].max_reach == pytest.approx(np.hypot(0.32, 0.1) + 0.36)


def test_point_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    q, _ = random_state(robot)
    eps = 1e-6
    for fid in robot.foot_ids + robot.thruster_ids:
        jac = robot.point_jacobian(q, fid)
        fd = np.zeros_like(jac)
        for i in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[i] = eps
            plus = robot.frame_positions(pin.integrate(robot.model, q, dq), [fid])[0]
            minus = robot.frame_positions(pin.integrate(robot.model, q, -dq), [fid])[0]
            fd[:, i] = (plus - minus) / (2 * eps)
        np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_generalized_force_is_virtual_work(robot: RobotModel) -> None:
    """B u = J^T f: the power of f on any velocity v equals v . (J^T f) (virtual work)."""
    q, _ = random_state(robot)
    ids = robot.foot_ids + robot.thruster_ids
    forces = RNG.normal(size=(len(ids), 3))
    tau = robot.generalized_force(q, ids, forces)
    eps = 1e-6
    for _ in range(5):
        dv = RNG.normal(size=robot.nv)
        plus = robot.frame_positions(pin.integrate(robot.model, q, eps * dv), ids)
        minus = robot.frame_positions(pin.integrate(robot.model, q, -eps * dv), ids)
        work = np.sum(forces * (plus - minus)) / (2 * eps)
        assert work == pytest.approx(float(dv @ tau), rel=1e-7, abs=1e-9)


def test_frame_velocity_is_jacobian_times_v(robot: RobotModel) -> None:
    q, v = random_state(robot)
    vel = robot.frame_velocities(q, v, robot.foot_ids)
    for k, fid in enumerate(robot.foot_ids):
        np.testing.assert_allclose(vel[k], robot.point_jacobian(q, fid) @ v, atol=1e-12)


def test_aba_agrees_with_crba_and_rnea(robot: RobotModel) -> None:
    model, data = robot.model, robot.model.createData()
    for _ in range(5):
        q, v = random_state(robot)
        tau = RNG.normal(size=robot.nv - 6)
        thrust = RNG.normal(size=(2, 3)) * 10
        grf = RNG.normal(size=(2, 3)) * 20
        a = robot.forward_dynamics(q, v, tau, thrust, grf)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        bias = pin.rnea(model, data, q, v, np.zeros(robot.nv))
        gen = np.zeros(robot.nv)
        gen[6:] = tau
        gen += robot.generalized_force(q, robot.thruster_ids, thrust)
        gen += robot.generalized_force(q, robot.foot_ids, grf)
        np.testing.assert_allclose(a, np.linalg.solve(mass, gen - bias), rtol=1e-9, atol=1e-9)
        # and RNEA inverts it: M a + b = tau + B_t u_t + B_g u_g
        np.testing.assert_allclose(pin.rnea(model, data, q, v, a), gen, atol=1e-8)


def test_sagittal_ik_is_the_inverse_of_pinocchio_fk(robot: RobotModel) -> None:
    leg = robot.params.legs[0]
    lo, hi = robot.params.lower_limits[2], robot.params.upper_limits[2]
    hip_frame = robot.model.getFrameId(robot.description.legs[0].hip_sagittal)
    for x, z in [(-0.21, -0.60), (0.10, -0.60), (0.01, -0.63), (-0.20, -0.50), (0.0, -0.45)]:
        sol = sagittal_leg_ik(leg, x, z, (lo, hi))
        assert sol.reachable and lo <= sol.knee <= hi
        q = robot.configuration(joints=[0.0, sol.hip, sol.knee, 0.0, 0.0, 1.0])
        foot = robot.frame_positions(q, [robot.foot_ids[0]])[0]
        hip = robot.frame_placement(q, hip_frame).translation
        np.testing.assert_allclose((foot - hip)[[0, 2]], [x, z], atol=1e-12)
        np.testing.assert_allclose(sagittal_leg_fk(leg, sol.hip, sol.knee), [x, z], atol=1e-12)


def test_unreachable_target_gives_the_closest_posture(robot: RobotModel) -> None:
    leg = robot.params.legs[0]
    sol = sagittal_leg_ik(leg, 0.0, -1.0, (0.35, 2.6))
    assert not sol.reachable
    x, z = sagittal_leg_fk(leg, sol.hip, sol.knee)
    assert np.hypot(x, z) == pytest.approx(leg.max_reach)
    assert x == pytest.approx(0.0, abs=1e-12)


def _bezier(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    from math import comb

    n = len(points) - 1
    basis = np.stack([comb(n, i) * s**i * (1 - s) ** (n - i) for i in range(n + 1)], axis=1)
    return basis @ points


@pytest.mark.parametrize(
    "p0, p2, p4",
    [
        ((-0.21, -0.60), (-0.20, -0.50), (0.10, -0.60)),  # swing (section III-A)
        ((0.10, -0.60), (0.01, -0.63), (-0.21, -0.60)),  # stance
    ],
)
def test_every_bezier_target_is_reachable_with_margin(robot: RobotModel, p0, p2, p4) -> None:
    """The legs are sized so the paper's gait stays 3 cm inside the workspace."""
    pts = np.array([p0, p0, p2, p4, p4], dtype=float)
    curve = _bezier(pts, np.linspace(0.0, 1.0, 201))
    for leg in robot.params.legs:
        rel = curve - np.array([leg.l2[0], leg.l2[2]])
        dist = np.hypot(rel[:, 0], rel[:, 1])
        assert dist.max() <= leg.max_reach - 0.03
        assert dist.min() >= leg.min_reach + 0.1
        i = leg.v_index[2] - 6
        bounds = (robot.params.lower_limits[i], robot.params.upper_limits[i])
        for x, z in rel[::10]:
            sol = sagittal_leg_ik(leg, x, z, bounds)
            assert sol.reachable
            assert bounds[0] + 0.2 <= sol.knee <= bounds[1] - 0.2
            j = leg.v_index[1] - 6
            assert robot.params.lower_limits[j] < sol.hip < robot.params.upper_limits[j]
