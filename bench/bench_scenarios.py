"""Every built-in scenario's speed beside a plain Python loop, the loop's own cost per tick,
and the start-up (issue 33).

    python -m bench.bench_scenarios [--repeats N] [--json out.json] [--quick]

Measured in one run, so that the ratios hold on a machine of any speed:

- **the plain loop**: a Python RK4 loop over Pinocchio's ABA on ``urdf/harpy.urdf`` as a
  user would write it (:func:`plain_loop_rtf`): a joint PD toward the standing posture,
  each foot on a spring-damper ground (``paper``'s stiffness and damping) with regularised
  Coulomb friction, 0.5 ms steps, no record; its real-time factor, median of ``N``;
- **every built-in scenario** (:data:`SCENARIOS`, on its own robot), from its start to its
  end: the real-time factor, median of ``N``, and its ratio to the plain loop's (the
  issue's goal: 4.3 or more);
- **the loop's own cost per controller tick** (:func:`tick_overhead_us`): ``stand``'s
  physics with one Python controller that returns a command it made once, ticking at every
  step and at 100 Hz; the extra wall time per extra tick is what the loop spends on a tick
  (the observation, the command's checks, the servo's new set-points, the record's row) and
  the controller's call (a few attribute reads). MuJoCo's Python-PD loop, where ``mujoco``
  is installed, is not run here: the figure is printed without it;
- **start-up** (:func:`startup_s`): ``python -m sim.cli run stand --duration 0.001`` (two
  steps) from the command to its exit, against ``python -c "import pinocchio, numpy"``,
  medians of 5 (the issue's goal: at most 2.5 times). The first run of the five fills the
  cache of :mod:`harpy_control.io.cache` in a directory of the bench's own, as a user's
  first run does.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from bench.report import emit, parse_args
from harpy_control import RobotModel
from harpy_control.control.contract import Command, Controller, JointTargets, Observation
from harpy_control.control.standing import StandingController
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario
from sim.scenario.run import run_scenario

ROOT = Path(__file__).resolve().parents[1]

SCENARIOS = ("stand", "walk", "steps", "ice", "erg_stress", "jump", "jump_tall", "jump_bolt",
             "paper")  # fmt: skip
"""The built-in scenarios (``sim/scenario/builtin``)."""

GOAL_RATIO = 4.3
"""The issue's goal: each scenario at least this many times the plain loop's speed."""


def plain_loop_rtf(duration: float = 0.5) -> float:
    """The real-time factor of a plain Python RK4 loop over ``pin.aba`` (module docstring):
    Harpy from ``stand``'s initial state under a joint PD toward its posture, the feet on a
    spring-damper ground with regularised Coulomb friction, 0.5 ms steps. On point feet and
    with no thrust the robot tips over after about 0.7 s, so the loop runs for 0.5 s, both
    feet on the ground throughout (checked: the torso still above 0.6 m)."""
    scenario = load_scenario("stand")
    robot = RobotModel.load()
    model, data = robot.model, robot.model.createData()
    q, v = scenario.initial.state(robot, scenario.ground, scenario.build_controllers())
    q_ref = q[7:].copy()
    kp, kd = 60.0, 2.0
    k, d, mu = scenario.ground.k, scenario.ground.d, scenario.ground.mu_s
    feet, frame = robot.foot_ids, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    dt = 5e-4

    def accel(qs: np.ndarray, vs: np.ndarray) -> np.ndarray:
        tau = np.zeros(robot.nv)
        tau[6:] = kp * (q_ref - qs[7:]) - kd * vs[6:]
        pin.computeJointJacobians(model, data, qs)
        pin.forwardKinematics(model, data, qs, vs)
        pin.updateFramePlacements(model, data)
        for foot in feet:
            depth = -float(data.oMf[foot].translation[2])
            if depth <= 0.0:
                continue
            vel = pin.getFrameVelocity(model, data, foot, frame).linear
            normal = max(k * depth - d * float(vel[2]), 0.0)
            slip = vel[:2]
            tangential = -mu * normal * slip / np.sqrt(slip @ slip + 1e-4)  # 1 cm/s
            force = np.array([tangential[0], tangential[1], normal])
            tau += pin.getFrameJacobian(model, data, foot, frame)[:3].T @ force
        return pin.aba(model, data, qs, vs, tau)

    def advance(qs: np.ndarray, vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a1 = accel(qs, vs)
        v2 = vs + 0.5 * dt * a1
        q2 = pin.integrate(model, qs, 0.5 * dt * vs)
        a2 = accel(q2, v2)
        v3 = vs + 0.5 * dt * a2
        q3 = pin.integrate(model, qs, 0.5 * dt * v2)
        a3 = accel(q3, v3)
        v4 = vs + dt * a3
        q4 = pin.integrate(model, qs, dt * v3)
        a4 = accel(q4, v4)
        step = dt / 6.0 * (vs + 2.0 * v2 + 2.0 * v3 + v4)
        return pin.integrate(model, qs, step), vs + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)

    steps = round(duration / dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        q, v = advance(q, v)
    if not np.all(np.isfinite(q)) or q[2] < 0.6:
        raise SystemExit("bench_scenarios: the plain loop's robot fell; its timing means nothing")
    return duration / (time.perf_counter() - t0)


class _Cached(Controller):
    """A Python controller whose tick costs next to nothing: the standing posture's command,
    made once at reset and returned at every tick."""

    name = "bench_cached"

    def __init__(self, rate_hz: float | None) -> None:
        self.rate_hz = rate_hz

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        stand = StandingController()
        stand.reset(robot, observation)
        n = robot.nv - 6
        targets = JointTargets(stand.q_ref, np.zeros(n), stand.kp_vec, stand.kd_vec)
        self.command = Command(stand.tau_ff, None, joint_targets=targets)

    def step(self, observation: Observation) -> Command:
        return self.command


def tick_overhead_us(duration: float = 1.0) -> dict[str, float]:
    """The loop's wall time per controller tick [us] (module docstring), and the two runs'
    real-time factors. The cached command has no thrust balance, so the robot tips over
    after about 1.4 s: the runs are 1 s long, the robot standing throughout."""
    scenario = load_scenario("stand")
    robot = RobotModel.load()
    walls, ticks = [], []
    out: dict[str, float] = {}
    for rate in (None, 100.0):
        controller = _Cached(rate)
        sim = Simulator(robot, [controller], scenario.terrain, scenario.ground, dt=scenario.dt)
        q0, v0 = scenario.initial.state(robot, scenario.ground, [controller])
        record = sim.run(q0, v0, duration, scenario=scenario.raw)
        if record.status != "ok":
            raise SystemExit(f"bench_scenarios: the tick run ended '{record.status}'")
        steps = len(record["t"])
        walls.append(record.meta["wall_s"])
        ticks.append(steps if rate is None else round(duration * rate))
        out["every_step_rtf" if rate is None else "100hz_rtf"] = record.meta["rtf"]
    out["tick_overhead_us"] = (walls[0] - walls[1]) / (ticks[0] - ticks[1]) * 1e6
    return out


def _wall(command: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, cwd=ROOT, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def startup_s(repeats: int = 5) -> dict[str, float]:
    """Start-up [s] (module docstring): the two medians and their ratio."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "HARPY_CACHE_DIR": cache}
        run = [sys.executable, "-m", "sim.cli", "run", "stand", "--duration", "0.001",
               "--no-progress"]  # fmt: skip
        imports = [sys.executable, "-c", "import pinocchio, numpy"]
        stand = statistics.median(_wall(run, env) for _ in range(repeats))
        pinocchio = statistics.median(_wall(imports, env) for _ in range(repeats))
    return {"startup_s": stand, "import_pinocchio_numpy_s": pinocchio,
            "startup_ratio": stand / pinocchio}  # fmt: skip


def run(repeats: int = 3, quick: bool = False) -> dict[str, Any]:
    span = 0.2 if quick else None  # --quick: 0.2 s of each run
    res: dict[str, Any] = {}
    res["plain_loop_rtf"] = statistics.median(
        plain_loop_rtf(0.2 if quick else 0.5) for _ in range(max(1, repeats))
    )
    for name in SCENARIOS:
        records = [run_scenario(name, duration=span) for _ in range(max(1, repeats))]
        rtf = statistics.median(r.meta["rtf"] for r in records)
        res[f"{name}_rtf"] = rtf
        res[f"{name}_ratio"] = rtf / res["plain_loop_rtf"]
        res[f"{name}_status"] = records[0].status
    res.update(tick_overhead_us(0.2 if quick else 1.0))
    res.update(startup_s(2 if quick else 5))
    return res


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=3)
    res = run(args.repeats, args.quick)
    rows = [("plain Python RK4 loop (joint PD, spring-damper ground)",
             f"{res['plain_loop_rtf']:.2f} x")]  # fmt: skip
    for name in SCENARIOS:
        ratio = res[f"{name}_ratio"]
        mark = "meets" if ratio >= GOAL_RATIO else "below"
        figure = f"{res[f'{name}_rtf']:.2f} x, {ratio:.2f} x the loop ({mark} {GOAL_RATIO})"
        rows.append((f"`{name}` ({res[f'{name}_status']})", figure))
    rows += [
        ("the loop's own cost per controller tick", f"{res['tick_overhead_us']:.1f} us"),
        (
            "  `stand` physics, a cached Python controller at every step",
            f"{res['every_step_rtf']:.2f} x",
        ),  # fmt: skip
        ("  the same at 100 Hz", f"{res['100hz_rtf']:.2f} x"),
        ("MuJoCo's Python-PD loop", "not run (mujoco is not a dependency)"),
        ("start-up: `harpy run stand --duration 0.001`, median", f"{res['startup_s']:.3f} s"),
        (
            '  `python -c "import pinocchio, numpy"`, median',
            f"{res['import_pinocchio_numpy_s']:.3f} s",
        ),  # fmt: skip
        ("  ratio (goal: at most 2.5)", f"{res['startup_ratio']:.2f}"),
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
