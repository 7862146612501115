"""The ERG's constraints in closed form: the VLIP's leg-force Jacobian, the double-support
split's linear map, and the walking controller's rows against its finite-difference ones."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.erg.governor import ERG_ENV
from harpy_control.erg.grf_constraints import (
    GRFConstraints,
    double_support_split,
    double_support_split_matrix,
)
from harpy_control.walking.controller import WalkingController
from harpy_control.walking.vlip import VLIP
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario

RNG = np.random.default_rng(3)
MU = 0.45  # any friction coefficient: the rows are compared, not the run


def central_differences(vlip, p, v, c, x, v_r, a_r, delta=1e-6) -> np.ndarray:
    """d leg_force / d x_ref of :meth:`VLIP.command`, column by column."""
    columns = []
    for e in np.eye(3):
        plus = vlip.command(p, v, c, x + delta * e, v_r, a_r).leg_force
        minus = vlip.command(p, v, c, x - delta * e, v_r, a_r).leg_force
        columns.append((plus - minus) / (2.0 * delta))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize("thrust_from", ["demand", "feedforward"])
@pytest.mark.parametrize("binding", [False, True])
@pytest.mark.parametrize("on_the_leg", [False, True])
def test_leg_force_jacobian_equals_finite_differences(
    thrust_from: str, binding: bool, on_the_leg: bool
) -> None:
    """With and without a binding thrust budget, both thrust bases, and with the body over
    the centre of pressure in the sagittal plane (``|r|^2 = 0``: no leg force direction)."""
    for _ in range(10):
        p = np.array([0.03, 0.0, 0.7]) + RNG.normal(scale=0.03, size=3)
        c = p + np.array([0.0, 0.04, 0.0]) if on_the_leg else np.array([0.0, 0.04, 0.0])
        v, v_r = RNG.normal(scale=0.3, size=3), RNG.normal(scale=0.3, size=3)
        a_r = RNG.normal(scale=2.0, size=3)
        x = p + RNG.normal(scale=0.05, size=3)
        free = VLIP(4.1, 9.81, thrust_from=thrust_from)
        size = float(np.linalg.norm(free.command(p, v, c, x, v_r, a_r).thrust))
        vlip = VLIP(
            4.1, 9.81, thrust_from=thrust_from, thrust_budget=0.5 * size if binding else np.inf
        )
        cmd = vlip.command(p, v, c, x, v_r, a_r)
        assert (float(np.linalg.norm(cmd.thrust)) < size) == binding
        leg, jac = vlip.leg_force_jacobian(p, v, c, x, v_r, a_r)
        np.testing.assert_array_equal(leg, cmd.leg_force)
        expected = central_differences(vlip, p, v, c, x, v_r, a_r)
        np.testing.assert_allclose(jac, expected, rtol=0.0, atol=1e-6 * np.abs(expected).max())
        if on_the_leg and thrust_from == "demand" and not binding:
            np.testing.assert_array_equal(jac, 0.0)  # the thrusters take the whole demand


def test_split_matrix_is_the_split_map() -> None:
    body = np.array([0.02, 0.0, 0.7])
    feet = np.array([[0.17, 0.04, 0.0], [-0.14, -0.04, 0.01]])
    S = double_support_split_matrix(body, feet)
    split = double_support_split(body, feet)
    measured = (np.array([1.0, 0.0, 40.0]), np.array([15.0, 25.0]))
    anchored = double_support_split(body, feet, measured)
    assert S is not None and split is not None and anchored is not None
    for f in RNG.normal(scale=10.0, size=(5, 3)):
        np.testing.assert_allclose(split(f), S @ f, rtol=1e-14)
        np.testing.assert_allclose(anchored(f), measured[1] + S @ (f - measured[0]), rtol=1e-14)
    together = np.array([[0.0, 0.04, 0.0], [0.0, -0.04, 0.0]])
    assert double_support_split_matrix(body, together) is None


def joint_pd_stiffness(ctrl: WalkingController, k: int, h: float = 1e-7) -> np.ndarray:
    """The stiffness [N/m], world axes, of leg ``k``'s joint PD felt by the body through a
    planted foot, from the leg's forward kinematics alone: moving the body by ``dx`` (torso
    axes, turned to the world's by the torso's measured rotation) moves
    the foot by ``-dx`` relative to it, so the joint references change by ``dq = -J^-1
    dx`` and the foot pushes back with ``J^-T K_p J^-1 dx``, with ``J`` the foot position's
    Jacobian in the joints by central differences of ``LegIK.foot_position`` at the
    controller's last IK solution (not the Jacobian the controller kept)."""
    if ctrl.leg_jacobians[k] is None:  # before the leg's first IK solve: no posture yet
        return np.zeros((3, 3))
    joints = ctrl.ik_joints[k]
    J = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        plus = ctrl.ik.foot_position(k, joints + e)
        minus = ctrl.ik.foot_position(k, joints - e)
        J[:, j] = (plus - minus) / (2.0 * h)
    kp = np.diag(ctrl.kp_vec[ctrl.leg_slices[k]])
    torso = np.linalg.solve(J.T, kp) @ np.linalg.inv(J)  # torso axes
    rot = ctrl.measured_rotation  # the torso's, from the tick's observation (CheckedWalking)
    return rot @ torso @ rot.T  # world axes


def finite_difference_rows(
    ctrl: WalkingController, p_b, v_b, pivot, x_w, v_r, a_r, share, support
) -> tuple[GRFConstraints, bool]:
    """The rows as the controller first built them: :meth:`GRFConstraints.from_feet` on its
    foot-force model, evaluated (and whether the double-support split was applied)."""
    mask = ctrl.vlip.mask
    stiff = [mask[:, None] * joint_pd_stiffness(ctrl, k) * mask[None, :] for k in range(2)]
    share = np.where(support, share, 0.0)
    share = share / share.sum() if share.sum() > 0.0 else support / max(support.sum(), 1)
    vlip0 = ctrl.vlip.command(p_b, v_b, pivot, x_w, v_r, a_r).leg_force
    measured = ctrl.feet_force_now
    split = None
    if support.all():
        split = double_support_split(p_b, ctrl.feet_now, (measured.sum(axis=0), measured[:, 2]))

    def foot_forces(x: np.ndarray) -> np.ndarray:
        d_vlip = ctrl.vlip.command(p_b, v_b, pivot, x, v_r, a_r).leg_force - vlip0
        out = measured.copy()
        for k in range(2):
            out[k] += share[k] * d_vlip + stiff[k] @ (x - x_w)
        if split is not None:
            out[:, 2] = split(out.sum(axis=0))
        return out

    rows = GRFConstraints.from_feet(
        foot_forces, MU, ctrl.params.min_normal_force, support, around=x_w
    )
    return rows, split is not None


class CheckedWalking(WalkingController):
    """The walking controller, checking at each ERG tick that its closed-form rows equal the
    finite-difference ones; in double support also with the feet moved side by side (no
    split)."""

    def reset(self, robot, observation) -> None:
        super().reset(robot, observation)
        self.cases: set[tuple[int, bool]] = set()

    def step(self, observation):
        q = observation.q
        self.measured_rotation = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
        return super().step(observation)

    def _foot_force_model(self, p_b, v_b, pivot, x_w, v_r, a_r, share, support):
        args = (p_b, v_b, pivot, x_w, v_r, a_r, share, support)
        self._check(args)
        if support.all():
            feet = self.feet_now
            self.feet_now = feet.copy()
            self.feet_now[:, 0] = feet[:, 0].mean()
            self._check(args)
            self.feet_now = feet
        return super()._foot_force_model(*args)

    def _check(self, args) -> None:
        x_w, support = args[3], args[7]
        forces, jacobians = super()._foot_force_model(*args)
        closed = GRFConstraints.from_affine_feet(
            forces, jacobians, x_w, MU, self.params.min_normal_force, support
        )
        fd, split = finite_difference_rows(self, *args)
        for a, b in ((closed.J, fd.J), (closed.d, fd.d), (closed.f0, fd.f0), (closed.G, fd.G)):
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-6 * max(np.abs(b).max(), 1.0))
        self.cases.add((int(support.sum()), split))


def test_walking_controller_closed_form_rows_equal_finite_differences(monkeypatch) -> None:
    """Standing (double support, with the split and without it) and walking (single
    support) in the walk scenario with the ERG on; on the Python rows, which
    ``tests/twins/test_erg_kernel.py`` holds the compiled ones to."""
    monkeypatch.setenv(ERG_ENV, "python")
    scenario = load_scenario("walk")
    robot = RobotModel.load()
    walking = CheckedWalking(**dict(scenario.controllers[0].params, erg=True))
    sim = Simulator(robot, [walking], scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, [walking])
    record = sim.run(q0, v0, 1.0, scenario=scenario.raw)
    assert record.status == "ok"
    assert walking.cases == {(2, True), (2, False), (1, False)}
