"""The energy model (harpy_control.robot.energy) against momentum theory worked out by hand,
a synthetic record whose energy is known, and the additivity of a real run's modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control.exceptions import HarpyError
from harpy_control.io.record import Record
from harpy_control.robot.energy import (
    AIR_DENSITY,
    energy_by_mode,
    thrust_impulse_per_jump,
    thruster_power,
)
from harpy_control.robot.model import RobotModel
from sim.scenario.run import run_scenario

FAN = (6.36e-3, 0.6)


def test_a_hovering_fan_draws_its_thrust_times_its_induced_velocity_over_its_merit() -> None:
    """Momentum theory: a disk of area A holding thrust T accelerates the air through it
    to the induced velocity v_i = sqrt(T / (2 rho A)); the ideal power is T v_i, and the
    figure of merit is the ideal over the actual."""
    for thrust in (1.0, 10.0, 40.0):
        v_i = math.sqrt(thrust / (2.0 * AIR_DENSITY * FAN[0]))
        p = thruster_power(np.array([0.0, 0.0, thrust]), *FAN)
        assert p == pytest.approx(thrust * v_i / FAN[1], rel=1e-12)
    # the direction does not matter, the size does
    assert thruster_power(np.array([3.0, 0.0, 4.0]), *FAN) == pytest.approx(
        thruster_power(np.array([0.0, 5.0, 0.0]), *FAN), rel=1e-12
    )


def _synthetic(urdf: str) -> Record:
    """2 s: 1 s of "walk" at 0.5 m/s with each of two thrusters at 10 N and one joint
    doing 3 W (and another -2 W, not recovered), then 1 s of "flight" at 20 N each."""
    dt, n = 1e-3, 2000
    t = np.arange(n) * dt
    q = np.zeros((n, 8))
    q[:, 0] = np.where(t < 1.0, 0.5 * t, 0.5)
    v = np.zeros((n, 8))
    v[:, 6], v[:, 7] = 1.0, 1.0
    tau = np.zeros((n, 2))
    tau[:, 0], tau[:, 1] = 3.0, -2.0
    thrust = np.zeros((n, 2, 3))
    thrust[:, :, 2] = np.where(t < 1.0, 10.0, 20.0)[:, None]
    mode = (t >= 1.0).astype(np.int64)
    arrays = {"t": t, "q": q, "v": v, "tau": tau, "thrust": thrust, "mode": mode}
    meta = {"dt": dt, "total_mass": 4.0, "gravity": 9.81}
    return Record(arrays, urdf, {}, mode_names=("walk", "flight"), meta=meta)


HARPY_TAG = (
    '<robot name="r"><harpy>'
    '<thruster side="left" frame="a" max_force="40" disk_area="6.36e-3" figure_of_merit="0.6"/>'
    '<thruster side="right" frame="b" max_force="40" disk_area="6.36e-3" figure_of_merit="0.6"/>'
    "</harpy></robot>"
)


def test_a_records_energy_is_its_power_integrated_mode_by_mode() -> None:
    rec = _synthetic(HARPY_TAG)
    e = energy_by_mode(rec)
    p10 = 2.0 * thruster_power(np.array([0.0, 0.0, 10.0]), *FAN)
    p20 = 2.0 * thruster_power(np.array([0.0, 0.0, 20.0]), *FAN)
    assert e["walk"]["thrust_energy_j"] == pytest.approx(p10 * 1.0, rel=1e-9)
    assert e["flight"]["thrust_energy_j"] == pytest.approx(p20 * 1.0, rel=1e-9)
    assert e["walk"]["joint_energy_j"] == pytest.approx(3.0, rel=1e-9)  # -2 W not recovered
    assert e["walk"]["distance_m"] == pytest.approx(0.5, rel=1e-9)
    assert e["walk"]["cost_of_transport"] == pytest.approx(
        (p10 + 3.0) / (4.0 * 9.81 * 0.5), rel=1e-9
    )
    assert e["flight"]["cost_of_transport"] is None  # it covered no distance
    assert e["all"]["energy_j"] == pytest.approx(
        e["walk"]["energy_j"] + e["flight"]["energy_j"], rel=1e-12
    )
    assert "jump" in e and e["jump"]["energy_j"] == e["flight"]["energy_j"]
    assert thrust_impulse_per_jump(rec) == [pytest.approx(40.0, rel=1e-9)]


def test_without_fan_data_the_thrust_energy_is_not_known() -> None:
    no_fans = HARPY_TAG.replace(' disk_area="6.36e-3"', "")
    e = energy_by_mode(_synthetic(no_fans))
    assert e["walk"]["thrust_energy_j"] is None and e["walk"]["cost_of_transport"] is None
    assert e["walk"]["joint_energy_j"] == pytest.approx(3.0, rel=1e-9)


def test_a_motor_constant_adds_the_copper_loss() -> None:
    """Harpy with a motor on its left knee of K_m = 0.5 N m / sqrt(W): that joint's energy
    gains (tau / K_m)^2 at every step."""
    robot = RobotModel.load()
    text = robot.urdf_text.replace("</harpy>", '<motor joint="left_knee" km="0.5"/></harpy>', 1)
    with_motor = RobotModel(text, "<test>")
    assert dict(with_motor.description.motor_constants) == {"left_knee": 0.5}
    record = run_scenario("stand", duration=0.3)
    import dataclasses

    other = dataclasses.replace(record, urdf=text)
    knee = list(robot.params.joint_names).index("left_knee")
    extra = float(np.sum((record["tau"][:, knee] / 0.5) ** 2) * record.meta["dt"])
    gained = (
        energy_by_mode(other)["all"]["joint_energy_j"]
        - energy_by_mode(record)["all"]["joint_energy_j"]
    )
    assert extra > 0.0 and gained == pytest.approx(extra, rel=1e-9)


@pytest.mark.parametrize(
    ("attrs", "needle"),
    [
        ('disk_area="-1"', "disk_area -1 must be positive"),
        ('figure_of_merit="1.5"', "figure_of_merit 1.5 must be in (0, 1]"),
        ('disk_area="big"', "disk_area 'big' is not a number"),
    ],
)
def test_bad_fan_data_is_refused_in_one_line(attrs: str, needle: str) -> None:
    text = RobotModel.load().urdf_text
    bad = text.replace('disk_area="6.36e-3" figure_of_merit="0.6"', attrs, 1)
    with pytest.raises(HarpyError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        RobotModel(bad, "<test>")


def test_a_runs_modes_add_up_to_the_whole() -> None:
    """``jump``'s modes and every mode's energy and distance sum to the run's."""
    record = run_scenario("jump", duration=4.0)
    e = energy_by_mode(record)
    modes = [m for m in record.mode_names if m in e]
    for key in ("energy_j", "thrust_energy_j", "joint_energy_j", "distance_m", "time_s"):
        assert sum(e[m][key] for m in modes) == pytest.approx(e["all"][key], rel=1e-9)
    assert e["flight"]["thrust_energy_j"] > 10.0 * e["flight"]["joint_energy_j"] > 0.0
