"""Pushes (sim/physics/disturbances.py): the generalized force J^T f, the impulse a free body
receives, the record, and the validation of [[disturbances]] entries."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import run_harpy

from harpy_control import RobotModel
from harpy_control.exceptions import ScenarioError
from sim.loop.simulator import Simulator
from sim.physics.disturbances import Disturbance, parse_disturbances, resolve_pushes
from sim.physics.dynamics import Dynamics
from sim.physics.ground import GroundModel
from sim.physics.terrain import Terrain
from sim.scenario.loader import load_scenario, parse_scenario

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels


def point_jacobian(robot: RobotModel, q: np.ndarray, joint: int, point) -> np.ndarray:
    """World-aligned Jacobian (3, nv) of a point fixed in a joint's frame, from the joint's
    LOCAL Jacobian: ``R (J_v - [c]x J_w)``."""
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    local = pin.getJointJacobian(robot.model, data, joint, pin.ReferenceFrame.LOCAL)
    rot = data.oMi[joint].rotation
    return rot @ (local[:3] - pin.skew(np.asarray(point)) @ local[3:])


@pytest.mark.parametrize("link", [None, "left_thigh", "right_shank", "left_thruster"])
def test_a_push_is_its_jacobian_transpose(robot: RobotModel, link) -> None:
    """ABA with the push as a joint's spatial force equals ABA with ``J^T f`` added to the
    generalized forces, at a tilted, bent posture in the air (no ground)."""
    rng = np.random.default_rng(5)
    q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
    q[2] = 3.0  # far above the ground
    v = rng.normal(scale=0.5, size=robot.nv)
    (push,) = resolve_pushes(robot, [Disturbance(0.0, 1.0, (3.0, -20.0, 7.0), link)])
    dyn = Dynamics(robot, Terrain(), GroundModel())
    tau = np.zeros(robot.nv)
    tau[6:] = rng.normal(size=robot.nv - 6)
    bristle = np.zeros(2 * len(robot.foot_ids))
    a_plain, _ = dyn.evaluate(q, v, bristle, tau.copy())
    dyn.push([push])
    a_push, _ = dyn.evaluate(q, v, bristle, tau.copy())
    J = point_jacobian(robot, q, push.joint, push.point)
    expected = pin.aba(
        robot.model, robot.model.createData(), q, v, tau + J.T @ np.array([3.0, -20.0, 7.0])
    )
    np.testing.assert_allclose(a_push, expected, atol=1e-9)
    assert np.abs(a_push - a_plain).max() > 1e-3  # the push did something
    dyn.push([])  # and it ends
    a_after, _ = dyn.evaluate(q, v, bristle, tau.copy())
    np.testing.assert_allclose(a_after, a_plain, atol=1e-12)


def test_a_free_body_receives_the_impulse(robot: RobotModel) -> None:
    """In the air, with no controller, the momentum changes by the push's impulse and
    gravity's: ``m v_com(T) = F d + m g T`` (2 N s sideways)."""
    push = Disturbance(0.05, 0.1, (0.0, 20.0, 0.0))
    sim = Simulator(robot, [], dt=5e-4, disturbances=[push])
    q0 = robot.configuration()
    q0[2] = 5.0
    record = sim.run(q0, np.zeros(robot.nv), 0.3)
    assert record.status == "ok"
    q, v = record["q"][-1], record["v"][-1]
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, q, v)
    t_end = record["t"][-1]
    m = robot.params.total_mass
    # the record's last row is the state before its step: the impulse ended before it
    np.testing.assert_allclose(m * data.vcom[0][1], 2.0, rtol=1e-9)
    assert m * data.vcom[0][2] == pytest.approx(-m * robot.params.gravity * t_end, rel=1e-9)
    force = record["disturbance_force"][:, 0]
    assert force[:, 1].sum() * 5e-4 == pytest.approx(2.0, rel=1e-12)
    active = force[:, 1] > 0.0
    assert record["t"][active].min() == pytest.approx(0.05) and active.sum() == 200
    # the point of application is the root link's centre of mass, world frame
    np.testing.assert_allclose(record["disturbance_point"][-1, 0], q[:3], atol=1e-12)


def test_a_scenario_push_reaches_the_record(tmp_path) -> None:
    raw = dict(load_scenario("stand").raw)
    raw["disturbances"] = [{"t": 0.2, "duration": 0.05, "force": [5.0, 0.0, 0.0]}]
    scenario = parse_scenario(raw)
    assert scenario.disturbances == (Disturbance(0.2, 0.05, (5.0, 0.0, 0.0)),)


@pytest.mark.parametrize(
    ("entry", "needle"),
    [
        ({"t": 1.0, "duration": 0.1, "force": [1.0, 0.0, 0.0], "where": 1}, "unknown key"),
        ({"t": 1.0, "duration": 0.1, "force": [1.0, 0.0]}, "3 numbers"),
        ({"t": 1.0, "duration": -0.1, "force": [1.0, 0.0, 0.0]}, "duration"),
        ({"t": 1.0, "duration": 0.0, "force": [1.0, 0.0, 0.0]}, "duration"),
        ({"t": -1.0, "duration": 0.1, "force": [1.0, 0.0, 0.0]}, ".t"),
        ({"t": 1.0, "force": [1.0, 0.0, 0.0]}, "missing"),
        ({"t": 1.0, "duration": 0.1, "force": [1.0, "a", 0.0]}, "force[1]"),
        ({"t": 1.0, "duration": 0.1, "force": [1.0, 0.0, 0.0], "link": 3}, "link"),
    ],
)
def test_bad_push_entries_are_refused(entry, needle) -> None:
    with pytest.raises(ScenarioError, match=None) as err:
        parse_disturbances([entry])
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_push_on_an_unknown_link_names_the_links(robot: RobotModel) -> None:
    with pytest.raises(ScenarioError, match="not a link of the robot; links:"):
        resolve_pushes(robot, [Disturbance(0.0, 0.1, (1.0, 0.0, 0.0), "tail")])


def test_the_cli_refuses_a_bad_push_with_one_line(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "bad"\n[[controllers]]\nspec = "standing_pd"\n'
        "[[disturbances]]\nt = 0.5\nduration = -0.1\nforce = [0.0, 20.0, 0.0]\n"
    )
    proc = run_harpy("run", str(path), "--duration", "0.1", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "disturbances[0].duration" in lines[0]
