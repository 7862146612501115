"""``walk`` with a dead thruster at t = 2 s, and with sensor noise at the documented levels
(sim/loop/noise.py): both show in the record and the metrics, and the frontal stabiliser feels
them (its roll error grows; with noise its differential thrust chatters)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control import RobotModel
from sim.loop.noise import NOISE_SIGNAL
from sim.scenario.loader import load_scenario, parse_scenario
from sim.scenario.metrics import compute_metrics, quaternion_to_rpy
from sim.sweep.sample import simulate

DURATION = 4.0  # [s]: two seconds of walking before the fault, two after
LEVELS = {"joint_angle": 0.002, "joint_rate": 0.05, "base_attitude": 0.01, "base_rate": 0.05}
EXTRA = {
    "nominal": {},
    "dead": {"faults": [{"thruster": "left", "t": 2.0, "scale": 0.0}]},
    "noise": {"noise": LEVELS, "seed": 4},
}


@pytest.fixture(scope="module")
def runs():
    robot = RobotModel.load()
    base = {**load_scenario("walk").raw, "duration": DURATION}
    out = {}
    for name, extra in EXTRA.items():
        record = simulate(parse_scenario({**base, **extra}, "walk"), robot)
        out[name] = (record, compute_metrics(record))
    return out


def _max_roll_deg(record) -> float:
    return float(np.degrees(np.abs(quaternion_to_rpy(record["q"][:, 3:7])[:, 0]).max()))


def test_a_dead_thruster_is_in_the_record_and_the_metrics(runs) -> None:
    nominal, dead = runs["nominal"][0], runs["dead"][0]
    t = dead["t"]
    after = t >= 2.0
    assert np.all(dead["thrust"][after, 0] == 0.0)  # the left thruster delivers nothing
    assert np.abs(dead["thrust"][after, 1]).max() > 1.0  # the right one still works
    np.testing.assert_array_equal(dead["q"][~after], nominal["q"][: (~after).sum()])
    assert dead.scenario["faults"][0]["scale"] == 0.0  # the record says what was done
    impulse = runs["dead"][1]["thrust_impulse_ns"]
    dt = dead.meta["dt"]
    assert impulse[0] == pytest.approx(np.linalg.norm(dead["thrust"][~after, 0], axis=1).sum() * dt)
    # with one thruster, no differential thrust: the roll it held runs away (or the run falls)
    assert _max_roll_deg(dead) > 5.0 * _max_roll_deg(nominal)
    assert runs["dead"][1]["max_abs_roll_deg"] == pytest.approx(_max_roll_deg(dead))


def test_noise_is_in_the_record_and_the_metrics(runs) -> None:
    record, metrics = runs["noise"]
    assert record.status == "ok"
    for key, level in LEVELS.items():
        draws = record.signals[NOISE_SIGNAL + key][::20]  # a draw every 10 ms (at least)
        spread = 6.0 * math.sqrt(2.0 / draws.size)
        band = (math.sqrt(1 - spread) * level, math.sqrt(1 + spread) * level)
        assert band[0] < float(np.sqrt(np.mean(draws**2))) < band[1]
        unit = "rad" if key.endswith(("angle", "attitude")) else "radps"
        assert band[0] < metrics[f"noise_{key}_std_{unit}"] < band[1]
    assert runs["nominal"][1]["noise_base_rate_std_radps"] is None


def test_noise_makes_the_frontal_stabiliser_work_harder(runs) -> None:
    nominal, noisy = runs["nominal"][0], runs["noise"][0]
    assert _max_roll_deg(noisy) > _max_roll_deg(nominal)

    def chatter(record) -> float:  # tick-to-tick change of the left-right thrust difference [N]
        diff = record["thrust"][::20, 0, 2] - record["thrust"][::20, 1, 2]
        return float(np.sqrt(np.mean(np.diff(diff) ** 2)))

    assert chatter(noisy) > 5.0 * chatter(nominal)
