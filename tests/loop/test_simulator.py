"""The loop: standing, multi-rate zero-order hold, central limits, failures that keep a record."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ConstantController

from harpy_control import RobotModel, ScenarioError
from harpy_control.control.contract import Command, Controller, JointTargets
from harpy_control.io.record import Record
from sim.loop.simulator import Simulator
from sim.physics.ground import GroundParams
from sim.scenario.metrics import compute_metrics

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels


def run_stand(robot: RobotModel, scenario, duration: float, extra=()):
    controllers = scenario.build_controllers() + list(extra)
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    return sim.run(q0, v0, duration, scenario=scenario.raw)


@pytest.fixture(scope="module")
def stand_record(stand_scenario, kernel_path) -> Record:
    return run_stand(RobotModel.load(), stand_scenario, 2.0)


def test_standing_settles_with_total_grf_equal_to_weight(stand_record: Record) -> None:
    m = compute_metrics(stand_record)
    assert stand_record.status == "ok"
    weight = 4.1 * 9.81
    assert m["weight_n"] == pytest.approx(weight)
    assert m["settled_total_grf_z_n"] == pytest.approx(weight, rel=0.01)
    # the drop of 5 mm settles: the base stays within 2 cm of its settled height
    assert m["max_base_height_deviation_m"] < 0.02
    assert m["slip_events"] == 0
    assert m["max_stance_slip_m"] < 1e-3
    assert m["max_abs_roll_deg"] < 1.0 and m["max_abs_pitch_deg"] < 1.0
    # the legs carry the weight; the thrusters only balance
    assert m["max_thrust_to_weight"] < 0.05


def test_heavier_torso_in_the_urdf_changes_the_settled_grf(urdf_text, stand_scenario) -> None:
    heavier = RobotModel.load(urdf_text.replace('<mass value="2.0"/>', '<mass value="2.4"/>', 1))
    record = run_stand(heavier, stand_scenario, 1.0)
    m = compute_metrics(record)
    assert record.status == "ok"
    assert m["weight_n"] == pytest.approx(4.5 * 9.81)
    assert m["settled_total_grf_z_n"] == pytest.approx(4.5 * 9.81, rel=0.01)


def test_runs_are_deterministic_bit_for_bit(robot, stand_scenario) -> None:
    a = run_stand(robot, stand_scenario, 0.1)
    b = run_stand(RobotModel.load(), stand_scenario, 0.1)
    assert a.arrays.keys() == b.arrays.keys()
    for key in a.arrays:
        assert np.array_equal(a.arrays[key], b.arrays[key], equal_nan=True), key


class RampedPush(Controller):
    """A sideways push on the torso through both thrusters, ramped in over 0.5 s."""

    name = "test_ramped_push"

    def __init__(self, force: float) -> None:
        self.force = force

    def reset(self, robot, observation) -> None:
        pass

    def step(self, observation) -> Command:
        ramp = min(1.0, max(0.0, (observation.t - 0.3) / 0.5))
        thrust = np.zeros((2, 3))
        thrust[:, 1] = 0.5 * self.force * ramp
        return Command(thrust=thrust)


def test_stance_feet_hold_a_sub_breakaway_load_without_creeping(robot, stand_scenario) -> None:
    """A 2 N sideways push loads the feet well below mu_s f_n. Stiction (the bristle model)
    holds them: they move only by the elastic presliding deflection (tens of micrometres)
    as the robot sways, and do not creep. A sgn() regularised over 1 cm/s would creep at
    ~0.8 mm/s under this load."""
    record = run_stand(robot, stand_scenario, 3.0, extra=[RampedPush(2.0)])
    m = compute_metrics(record)
    assert record.status == "ok"
    assert record["grf"][-1, :, 1].sum() == pytest.approx(-2.0, rel=0.05)  # feet carry it
    assert m["slip_events"] == 0
    feet = record["foot_pos"][:, :, :2]
    early = feet[3000:4000].mean(axis=0)  # t = 1.5-2.0 s, load fully on since 0.8 s
    late = feet[5000:6000].mean(axis=0)  # t = 2.5-3.0 s
    assert np.linalg.norm(late - early, axis=1).max() < 1e-4
    assert m["max_stance_slip_m"] < 5e-4


def test_controllers_run_at_their_rate_with_zero_order_hold(robot, stand_scenario) -> None:
    slow = ConstantController(thrust=np.zeros((2, 3)), rate_hz=100.0)
    record = run_stand(robot, stand_scenario, 0.5, extra=[slow])
    assert slow.reset_calls == 1
    assert slow.ticks == 50  # 0.5 s at 100 Hz
    ticks = record.signals["ticks"]
    assert len(ticks) == 1000
    np.testing.assert_array_equal(ticks[:20], 1.0)  # held for 20 steps of 0.5 ms
    np.testing.assert_array_equal(ticks[20:40], 2.0)
    assert ticks[-1] == 50.0


def test_rate_that_does_not_divide_the_step_is_refused(robot) -> None:
    with pytest.raises(ScenarioError, match="300 Hz"):
        Simulator(robot, [ConstantController(rate_hz=300.0)], dt=5e-4)


def test_limits_are_enforced_centrally_and_recorded(robot, stand_scenario) -> None:
    greedy = ConstantController(
        torques=np.full(robot.nv - 6, 1000.0), thrust=[[500.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    )
    sim = Simulator(robot, [greedy], dt=5e-4)
    q0, v0 = stand_scenario.initial.state(robot, stand_scenario.ground)
    record = sim.run(q0, v0, 0.01)
    effort = robot.params.effort_limits
    assert np.all(np.abs(record["tau"]) <= effort + 1e-12)
    np.testing.assert_allclose(record["tau"][0], effort)
    assert record["tau_saturated"].all()
    np.testing.assert_allclose(np.linalg.norm(record["thrust"][0], axis=1), [40.0, 0.0])
    assert record["thrust_saturated"][:, 0].all() and not record["thrust_saturated"][:, 1].any()


class Exploding(Controller):
    name = "test_exploding"

    def reset(self, robot, observation) -> None:
        self.n = 0

    def step(self, observation) -> Command:
        self.n += 1
        if self.n > 10:
            raise RuntimeError("boom")
        return Command()


def test_a_failing_controller_ends_the_run_but_keeps_the_record(robot, stand_scenario) -> None:
    record = run_stand(robot, stand_scenario, 0.1, extra=[Exploding()])
    assert record.status == "error"
    assert "test_exploding" in record.message and "boom" in record.message
    assert len(record["t"]) == 10


def test_divergence_stops_the_run_with_a_message_and_keeps_the_record(robot, stand_scenario):
    stiff = GroundParams(k=1e12, d=1e9)  # unstable even in the bounded step's substeps
    sim = Simulator(robot, stand_scenario.build_controllers(), ground=stiff, dt=5e-4)
    q0, v0 = stand_scenario.initial.state(robot, GroundParams())
    record = sim.run(q0, v0, 1.0)
    assert record.status == "diverged"
    assert "t = " in record.message
    n = len(record["t"])
    assert 0 < n < 2000
    assert np.all(np.isfinite(record["q"]))  # rows up to the failure are kept, all finite


class FailsAtOnce(Controller):
    name = "test_fails_at_once"

    def reset(self, robot, observation) -> None:
        pass

    def step(self, observation) -> Command:
        raise RuntimeError("no")


class FailsInReset(FailsAtOnce):
    name = "test_fails_in_reset"

    def reset(self, robot, observation) -> None:
        raise KeyError("no posture")


@pytest.mark.parametrize("failing", [FailsAtOnce, FailsInReset])
def test_a_run_that_fails_at_its_first_step_still_has_metrics(
    robot, stand_scenario, failing
) -> None:
    """The record then holds the initial state (one row), so that every metric, the plot
    and the replay have something to show."""
    q0, v0 = stand_scenario.initial.state(robot, stand_scenario.ground)
    record = run_stand(robot, stand_scenario, 0.1, extra=[failing()])
    m = compute_metrics(record)
    assert record.status == "error" and len(record["t"]) == 1
    np.testing.assert_array_equal(record["q"][0], q0)
    feet = robot.frame_positions(q0, robot.foot_ids)
    np.testing.assert_allclose(record["foot_pos"][0], feet, atol=1e-12)  # where they started
    assert m["status"] == "error" and "no" in m["message"] and failing.name in m["message"]
    assert np.isfinite(m["max_abs_roll_deg"]) and m["cycles_completed"] == 0
    assert ("in reset" in m["message"]) == (failing is FailsInReset)


def test_signals_are_copied_when_a_controller_reuses_its_array(robot) -> None:
    """A controller that returns the same array every tick and changes it in place: the
    record keeps each tick's value, held until the next tick."""
    from harpy_control.control.contract import Command, Controller
    from sim.loop.simulator import Simulator

    class Reuser(Controller):
        name = "test_reuser"
        rate_hz = 1000.0

        def reset(self, robot, observation):
            self.buf = np.zeros(2)
            self.n = 0

        def step(self, observation):
            self.n += 1
            self.buf[:] = (self.n, -self.n)
            return Command(signals={"buf": self.buf})

    q0 = robot.configuration((0.0, 0.0, 1.5))
    rec = Simulator(robot, [Reuser()]).run(q0, np.zeros(robot.nv), 0.005)
    values = rec.signals["buf"][:, 0]
    np.testing.assert_array_equal(values, [1, 1, 2, 2, 3, 3, 4, 4, 5, 5])


class Servoing(Controller):
    """Holds joint set-points moving at a rate, with two servo gains sets (a test double)."""

    name = "test_servo"
    rate_hz = 100.0

    def __init__(self, targets: JointTargets, torques=None) -> None:
        self.targets, self.torques = targets, torques

    def reset(self, robot, observation) -> None:
        pass

    def step(self, observation) -> Command:
        return Command(joint_torques=self.torques, joint_targets=self.targets)


def test_the_servo_runs_the_pd_of_every_held_set_point_at_every_step(robot, stand_scenario):
    """At every step the torque is the held torque plus, per controller,
    ``kp (p + r (t - t_tick) - q) + kd (r - q')`` on the state at the step's start, as
    written in the JointTargets contract (the loop regroups it)."""
    n = robot.nv - 6
    rng = np.random.default_rng(2)
    a = JointTargets(
        rng.normal(scale=0.3, size=n), rng.normal(size=n), np.full(n, 2.0), np.full(n, 0.1)
    )
    b = JointTargets(
        rng.normal(scale=0.3, size=n), rng.normal(size=n), np.full(n, 1.0), np.zeros(n)
    )
    torques = rng.normal(size=n)
    sim = Simulator(robot, [Servoing(a, torques), Servoing(b)], dt=5e-4)  # in the air
    q0, v0 = stand_scenario.initial.state(robot, stand_scenario.ground)
    record = sim.run(q0 + np.eye(robot.nq)[2], v0, 0.05)
    t, q, v, tau = record["t"], record["q"][:, 7:], record["v"][:, 6:], record["tau"]
    assert not record["tau_saturated"].any()
    for i in range(len(t)):
        s = t[i] - t[20 * (i // 20)]  # since the tick that set the targets (100 Hz)
        pd = sum(
            x.kp * (x.position + x.velocity * s - q[i]) + x.kd * (x.velocity - v[i]) for x in (a, b)
        )
        np.testing.assert_allclose(tau[i], torques + pd, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("position", np.zeros(3), "shape"),
        ("velocity", np.full(6, np.nan), "non-finite"),
        ("kd", -np.ones(6), "negative gains"),
    ],
)
def test_bad_joint_targets_end_the_run_with_a_message(robot, stand_scenario, field, value, match):
    n = robot.nv - 6
    fields = {"position": np.zeros(n), "velocity": np.zeros(n), "kp": np.ones(n), "kd": np.ones(n)}
    fields[field] = value
    record = run_stand(robot, stand_scenario, 0.05, extra=[Servoing(JointTargets(**fields))])
    assert record.status == "error"
    assert "test_servo" in record.message and match in record.message


def test_a_run_without_controllers_is_a_passive_drop(robot, stand_scenario) -> None:
    """No controller: nothing is commanded, the robot falls freely until the ground."""
    sim = Simulator(robot, [], dt=5e-4)
    q0, v0 = stand_scenario.initial.state(robot, stand_scenario.ground)
    record = sim.run(q0 + 2.0 * np.eye(robot.nq)[2], v0, 0.2)
    assert record.status == "ok" and len(record["t"]) == 400
    assert not record["tau"].any() and not record["thrust"].any()
    t = record["t"]
    g = robot.params.gravity
    np.testing.assert_allclose(record["q"][:, 2], q0[2] + 2.0 - 0.5 * g * t**2, atol=1e-9)


class NaNEveryOtherTick(Controller):
    """Thrust that is NaN at every other tick (a test double)."""

    name = "test_nan_thrust"
    rate_hz = 100.0

    def reset(self, robot, observation) -> None:
        self.ticks = 0

    def step(self, observation) -> Command:
        self.ticks += 1
        value = np.nan if self.ticks % 2 == 0 else 0.0
        return Command(thrust=np.full((2, 3), value))


def test_replaced_commands_are_counted_once_and_the_status_says_so(
    robot, stand_scenario, caplog
) -> None:
    """0.3 s at 100 Hz: 30 ticks, 15 of them NaN. One warning (not 15), and the run that
    reached its end reports ``commands_replaced`` with the count, not ``ok``."""
    with caplog.at_level("WARNING", logger="sim.loop.simulator"):
        record = run_stand(robot, stand_scenario, 0.3, extra=[NaNEveryOtherTick()])
    assert len(caplog.records) == 1 and "non-finite" in caplog.records[0].getMessage()
    assert record.status == "commands_replaced"
    assert "'test_nan_thrust' returned non-finite ['thrust'] at 15 ticks" in record.message
    assert "t = 0.0100 s" in record.message  # the first NaN: the second tick
    assert len(record["t"]) == 600 and np.isfinite(record["thrust"]).all()
    assert compute_metrics(record)["status"] == "commands_replaced"
