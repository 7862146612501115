"""Thruster faults: the scale and the first-order lag against their closed forms, the
limits after the fault, and every malformed table refused with one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control.control.contract import Command, Controller
from harpy_control.exceptions import ScenarioError
from sim.loop.faults import FaultedThrust, ThrusterFault, parse_faults
from sim.loop.simulator import Simulator
from sim.scenario.loader import parse_scenario

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels

DT = 5e-4


class ConstantThrust(Controller):
    """Holds one world-frame force on every thruster, at 100 Hz."""

    name = "constant_thrust"
    rate_hz = 100.0

    def __init__(self, force: tuple[float, float, float]) -> None:
        self.force = np.array(force, dtype=float)

    def reset(self, robot, observation) -> None:
        self.n = len(robot.thruster_ids)

    def step(self, observation) -> Command:
        return Command(thrust=np.tile(self.force, (self.n, 1)))


@pytest.fixture
def standing_state(robot, stand_scenario):
    return stand_scenario.initial.state(robot, stand_scenario.ground)


def _thrust(robot, standing_state, faults, force=(0.0, 0.0, 6.0), duration=0.2):
    q0, v0 = standing_state
    sim = Simulator(robot, [ConstantThrust(force)], faults=faults, dt=DT)
    return sim.run(q0, v0, duration)["thrust"]


def test_a_lagged_fault_follows_the_first_order_closed_form(robot, standing_state) -> None:
    # from t0: tau y' = 0.5 u - y, y(t0) = u, so y = u (0.5 + 0.5 exp(-(t - t0) / tau))
    t0, tau = 0.0503, 0.02
    fault = ThrusterFault("left", t0, 0.5, tau)
    thrust = _thrust(robot, standing_state, [fault])
    i0 = math.ceil(t0 / DT)
    n = np.arange(len(thrust) - i0)
    expected = 6.0 * (0.5 + 0.5 * np.exp(-n * DT / tau))
    np.testing.assert_allclose(thrust[i0:, 0, 2], expected, rtol=1e-12)
    assert np.all(thrust[:i0, 0, 2] == 6.0)
    assert np.all(thrust[:, 1, 2] == 6.0)  # the other thruster is untouched
    assert thrust[-1, 0, 2] == pytest.approx(3.0, rel=1e-3)


def test_a_dead_thruster_delivers_nothing_from_its_onset_step(robot, standing_state) -> None:
    t0 = 0.0123  # between two controller ticks: the fault acts at its own step
    thrust = _thrust(robot, standing_state, [ThrusterFault(1, t0, 0.0)])
    i0 = math.ceil(t0 / DT)
    assert np.all(thrust[i0:, 1] == 0.0)
    assert np.all(thrust[:i0, 1, 2] == 6.0)


def test_the_limits_apply_to_what_a_fault_delivers(robot, standing_state) -> None:
    limit = robot.params.thrust_limits[0]
    thrust = _thrust(robot, standing_state, [ThrusterFault("left", 0.0, 3.0)], (0, 0, 0.6 * limit))
    np.testing.assert_allclose(np.linalg.norm(thrust[:, 0], axis=1), limit, rtol=1e-12)


def test_later_faults_replace_earlier_ones(robot) -> None:
    faults = FaultedThrust(
        [ThrusterFault("left", 0.01, 0.0), ThrusterFault("left", 0.005, 0.5)], robot, DT
    )
    command = np.ones((2, 3))
    assert faults.deliver(0, command)[0, 0] == 1.0
    assert faults.deliver(10, command)[0, 0] == 0.5
    assert faults.deliver(20, command)[0, 0] == 0.0


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"thruster": "left", "t": 1.0}, "missing ['scale']"),
        ({"thruster": "left", "t": 1.0, "scale": -0.1}, "faults[0].scale"),
        ({"thruster": "left", "t": -1.0, "scale": 0.0}, "faults[0].t"),
        ({"thruster": "left", "t": 1.0, "scale": 0.0, "lag_s": "fast"}, "faults[0].lag_s"),
        ({"thruster": "left", "t": 1.0, "scale": 0.0, "gain": 1}, "unknown key(s) ['gain']"),
        ({"thruster": True, "t": 1.0, "scale": 0.0}, "faults[0].thruster"),
    ],
)
def test_malformed_faults_are_refused(table, needle) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_faults([table])
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_fault_on_a_missing_thruster_names_the_robots(robot) -> None:
    with pytest.raises(ScenarioError, match=r"thruster 'middle'.*left \(left_thruster\)"):
        Simulator(robot, [], faults=[ThrusterFault("middle", 1.0, 0.0)])


def test_a_scenario_carries_its_faults() -> None:
    raw = {
        "controllers": [{"spec": "standing_pd"}],
        "faults": [{"thruster": "right", "t": 2.0, "scale": 0.0, "lag_s": 0.1}],
    }
    assert parse_scenario(raw).faults == (ThrusterFault("right", 2.0, 0.0, 0.1),)
    with pytest.raises(ScenarioError, match="faults must be an array"):
        parse_scenario({**raw, "faults": {"thruster": "right"}})
