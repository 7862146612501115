"""Sensor noise: its draws have the documented statistics, it reaches the controllers and
never the physics, it is seeded by the run's seed, and a malformed table is refused."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from harpy_control.control.contract import Command, Controller
from harpy_control.exceptions import ScenarioError
from sim.loop.noise import NOISE_SIGNAL, NoisySensors, SensorNoise, parse_noise
from sim.loop.simulator import Simulator
from sim.scenario.loader import parse_scenario

LEVELS = SensorNoise(joint_angle=0.002, joint_rate=0.05, base_attitude=0.01, base_rate=0.05)


class Recorder(Controller):
    """Commands nothing; keeps what it observed."""

    name = "observer"
    rate_hz = 100.0

    def reset(self, robot, observation) -> None:
        self.seen = [(observation.q.copy(), observation.v.copy())]

    def step(self, observation) -> Command:
        self.seen.append((observation.q.copy(), observation.v.copy()))
        return Command()


def _chi2_bounds(n: int) -> tuple[float, float]:
    """A 6-sigma band of the sample RMS of n standard normal draws: RMS^2 ~ chi2_n / n."""
    spread = 6.0 * math.sqrt(2.0 / n)
    return math.sqrt(1.0 - spread), math.sqrt(1.0 + spread)


def test_draws_have_the_asked_standard_deviations(robot, stand_scenario) -> None:
    q, v = stand_scenario.initial.state(robot, stand_scenario.ground)
    sensors = NoisySensors(LEVELS, seed=3)
    angle, rate, att, omega = [], [], [], []
    for _ in range(3000):
        qo, vo = sensors.observe(q, v)
        angle.append(qo[7:] - q[7:])
        rate.append(vo[6:] - v[6:])
        omega.append(vo[3:6] - v[3:6])
        r_true = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        r_obs = pin.Quaternion(qo[6], qo[3], qo[4], qo[5]).toRotationMatrix()
        att.append(pin.log3(r_true.T @ r_obs))  # the base-frame rotation error, independently
        assert np.all(qo[:3] == q[:3]) and np.all(vo[:3] == v[:3])  # exact
        assert abs(np.linalg.norm(qo[3:7]) - 1.0) < 1e-12
    for draws, level in ((angle, 0.002), (rate, 0.05), (att, 0.01), (omega, 0.05)):
        d = np.array(draws)
        lo, hi = _chi2_bounds(d.size)
        assert lo * level < np.sqrt(np.mean(d**2)) < hi * level
        assert abs(d.mean()) < 6.0 * level / math.sqrt(d.size)
        assert abs(np.corrcoef(d[:, 0], d[:, 1])[0, 1]) < 6.0 / math.sqrt(len(d))


def test_noise_reaches_the_controllers_not_the_physics(robot, stand_scenario) -> None:
    q0, v0 = stand_scenario.initial.state(robot, stand_scenario.ground)
    runs = {}
    for name, noise in (("clean", None), ("noisy", LEVELS)):
        ctrl = Recorder()
        record = Simulator(robot, [ctrl], noise=noise, seed=5).run(q0, v0, 0.1)
        runs[name] = (record, ctrl.seen)
    (clean, seen_clean), (noisy, seen_noisy) = runs["clean"], runs["noisy"]
    np.testing.assert_array_equal(clean["q"], noisy["q"])  # the same physics, bit for bit
    true_q = clean["q"][::20]
    observed = np.array([s[0] for s in seen_noisy[1:]])
    assert np.all(np.array([s[0] for s in seen_clean[1:]]) == true_q)
    err = observed[:, 7:] - true_q[:, 7:]
    recorded = noisy.signals[NOISE_SIGNAL + "joint_angle"][::20]
    np.testing.assert_allclose(err, recorded, atol=1e-15)  # the record holds what was shown
    assert np.all(np.isfinite(recorded))


def test_the_runs_seed_fixes_the_draws(robot, stand_scenario) -> None:
    q, v = stand_scenario.initial.state(robot, stand_scenario.ground)
    a = [NoisySensors(LEVELS, 11).observe(q, v)[0] for _ in range(2)]
    b = NoisySensors(LEVELS, 12).observe(q, v)[0]
    np.testing.assert_array_equal(a[0], a[1])
    assert not np.array_equal(a[0], b)


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"joint_angle": -0.1}, "noise.joint_angle"),
        ({"base_rate": "high"}, "noise.base_rate"),
        ({"base_rate": float("nan")}, "noise.base_rate"),
        ({"imu": 0.1}, "unknown key(s) ['imu']"),
    ],
)
def test_malformed_noise_is_refused(table, needle) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_noise(table)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_scenario_carries_its_noise_and_seed() -> None:
    raw = {"controllers": [{"spec": "standing_pd"}], "seed": 9, "noise": {"joint_rate": 0.05}}
    scenario = parse_scenario(raw)
    assert scenario.noise == SensorNoise(joint_rate=0.05) and scenario.seed == 9
    with pytest.raises(ScenarioError, match="seed"):
        parse_scenario({**raw, "seed": -1})
    with pytest.raises(ScenarioError, match=r"\[noise\] must be a table"):
        parse_scenario({**raw, "noise": 0.1})
