"""The loop's observer hook: samples of the recorded rows, read-only, changing nothing."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control import RobotModel
from harpy_control.exceptions import ScenarioError
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels

EVERY = 7


def _run(observer=None, every=1):
    robot = RobotModel.load()
    scenario = load_scenario("stand")
    sim = Simulator(
        robot, scenario.build_controllers(), scenario.terrain, scenario.ground, dt=scenario.dt
    )
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    kwargs = {"observer": observer, "observe_every": every} if observer else {}
    return sim.run(q0, v0, 0.2, scenario=scenario.raw, **kwargs)


def test_samples_are_the_recorded_rows_and_change_nothing() -> None:
    samples = []
    observed = _run(samples.append, EVERY)
    plain = _run()
    rows = np.arange(0, len(observed["t"]), EVERY)
    assert [s.t for s in samples] == pytest.approx(observed["t"][rows].tolist(), abs=0)
    for s, row in zip(samples, rows, strict=True):
        assert np.array_equal(s.q, observed["q"][row]) and np.array_equal(s.v, observed["v"][row])
        assert np.array_equal(s.grf, observed["grf"][row])
        assert np.array_equal(s.foot_pos, observed["foot_pos"][row])
        assert np.array_equal(s.thrust, observed["thrust"][row])
        assert not s.q.flags.writeable and not s.grf.flags.writeable
    for key in plain.arrays:
        assert np.array_equal(observed.arrays[key], plain.arrays[key], equal_nan=True), key


@pytest.mark.parametrize("every", [0, -2, 1.5])
def test_a_bad_observation_period_is_refused(every) -> None:
    with pytest.raises(ScenarioError, match="observe_every"):
        _run(lambda s: None, every)
