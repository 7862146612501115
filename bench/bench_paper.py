"""Real-time factor of the paper scenario, and how wall time grows with simulated time and dt.

    python -m bench.bench_paper [--repeats N] [--json out.json]

``paper`` with every controller on (RK4 at 0.5 ms; supervisor, walking stack with the ERG,
flight MPC and frontal stabiliser at 100 Hz; the joint servo every step), from its start to
its end, N times (default 5) on the step kernel the package loads (the compiled one where
it is built): the median real-time factor and its spread. For scale, in the same run:

- the loop alone: the same run with one trivial 100 Hz controller instead (standing, its
  PD in the servo), on that kernel and on the Python path (``HARPY_KERNEL=python``, with
  the MPC's tick, the IK and the ERG in Python too,
  :class:`sim.physics.step_kernel.PythonStepKernel`);
- two plain Python RK4 loops over Pinocchio on the same URDF, with no controllers and no
  record, from ``paper``'s initial state for as long as ``paper``, each
  :func:`sim.physics.integrator.rk4_step` over a derivative written as a user would: *with the
  ground*, the feet's contact by Pinocchio's frame kinematics and Jacobians and the
  ground's law (``sim.physics.ground.GroundModel.force`` on ``sim.physics.terrain``'s
  contacts), then
  ``pin.aba`` (the physics ``paper`` simulates, the loop the issue measured at ``paper``'s
  speed before the kernel); and ``pin.aba`` *alone* (no ground: the least a step costs in
  Python). The *plain-Python-loop ratio* is ``paper``'s median real-time factor over each
  loop's;
- the Python path's figure: ``paper`` with every controller on the Python path
  (``HARPY_KERNEL``, ``HARPY_MPC``, ``HARPY_IK`` and ``HARPY_ERG`` all ``python``)
  (one run).

Then wall time against simulated time (the first 2, 4 and 8 s of ``paper``) and against the
step (its first 3 s at dt = 0.25, 0.5 and 1 ms), one run each.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pinocchio as pin

from bench.report import emit, machine_speed_ms, parse_args, require_ok
from harpy_control import RobotModel
from harpy_control.control.contract import Command, Controller, JointTargets, Observation
from harpy_control.control.standing import StandingController
from harpy_control.erg.governor import ERG_ENV
from harpy_control.flight.mpc import MPC_ENV
from harpy_control.robot.leg_ik import IK_ENV
from sim.loop.simulator import Simulator
from sim.physics.ground import GroundModel
from sim.physics.integrator import rk4_step
from sim.physics.kernels import KERNEL_ENV, kernel_class
from sim.scenario.loader import load_scenario


class _Hold(Controller):
    """A trivial 100 Hz controller: the standing controller's posture, gains and static
    feed-forward through the loop's servo, and its fore-aft thrust balance."""

    name = "bench_hold"
    rate_hz = 100.0

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.stand = StandingController()
        self.stand.reset(robot, observation)
        n = robot.nv - 6
        self.targets = JointTargets(
            self.stand.q_ref, np.zeros(n), self.stand.kp_vec, self.stand.kd_vec
        )

    def step(self, observation: Observation) -> Command:
        balance = self.stand.step(observation).thrust  # its joint PD is the servo's here
        return Command(self.stand.tau_ff, balance, joint_targets=self.targets)


_PYTHON_PATH = (KERNEL_ENV, MPC_ENV, IK_ENV, ERG_ENV)


@contextmanager
def _python_path() -> Iterator[None]:
    """Runs inside take the Python path throughout: the step kernel, the MPC's tick, the
    legs' IK and the ERG (``HARPY_KERNEL``, ``HARPY_MPC``, ``HARPY_IK``, ``HARPY_ERG`` =
    ``python``)."""
    before = {name: os.environ.get(name) for name in _PYTHON_PATH}
    os.environ.update({name: "python" for name in _PYTHON_PATH})
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _run(
    name: str, duration: float | None = None, dt: float | None = None, trivial: bool = False
) -> dict[str, Any]:
    scenario = load_scenario(name)
    robot = RobotModel.load()
    controllers = [_Hold()] if trivial else scenario.build_controllers()
    step = scenario.dt if dt is None else dt
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=step)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    record = sim.run(q0, v0, duration or scenario.duration, scenario=scenario.raw)
    require_ok(record, f"'{name}'" + (" with the trivial controller" if trivial else ""))
    return {
        "wall_s": record.meta["wall_s"],
        "rtf": record.meta["rtf"],
        "status": record.status,
        "sim_s": len(record["t"]) * step,
    }


def _plain_python_loop(duration: float | None = None, ground: bool = True) -> float:
    """Real-time factor of a plain Python RK4 loop over Pinocchio, with the feet's ground
    contact or ``pin.aba`` alone (module docstring)."""
    scenario = load_scenario("paper")
    robot = RobotModel.load()
    model, data = robot.model, robot.model.createData()
    q, v = scenario.initial.state(robot, scenario.ground, scenario.build_controllers())
    feet, terrain, law = robot.foot_ids, scenario.terrain, GroundModel(scenario.ground)
    z, zdot, tau = np.zeros(2 * len(feet)), np.zeros(2 * len(feet)), np.zeros(robot.nv)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def rhs(qs: np.ndarray, vs: np.ndarray, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not ground:
            return pin.aba(model, data, qs, vs, tau), zdot
        pin.computeJointJacobians(model, data, qs)
        pin.forwardKinematics(model, data, qs, vs)
        pin.updateFramePlacements(model, data)
        generalized = np.zeros(robot.nv)
        rates = np.empty_like(zs)
        for k, foot in enumerate(feet):
            point = data.oMf[foot].translation
            velocity = pin.getFrameVelocity(model, data, foot, frame).linear
            force, rate, _ = law.force(
                terrain.contact(point), tuple(velocity), (zs[2 * k], zs[2 * k + 1])
            )
            rates[2 * k : 2 * k + 2] = rate
            generalized += pin.getFrameJacobian(model, data, foot, frame)[:3].T @ force
        return pin.aba(model, data, qs, vs, generalized), rates

    sim_s = duration or scenario.duration
    steps = int(round(sim_s / scenario.dt))
    t0 = time.perf_counter()
    for _ in range(steps):
        q, v, z = rk4_step(model, rhs, q, v, z, scenario.dt)
    return sim_s / (time.perf_counter() - t0)


def run(repeats: int = 5, quick: bool = False) -> dict[str, Any]:
    full = 0.2 if quick else None  # --quick: 0.2 s of each run instead of all of it
    speed = machine_speed_ms()
    paper = [_run("paper", duration=full) for _ in range(max(1, repeats))]
    rtfs = [r["rtf"] for r in paper]
    res: dict[str, Any] = {
        "paper_rtf": statistics.median(rtfs),
        "paper_rtf_min": min(rtfs),
        "paper_rtf_max": max(rtfs),
        "paper_runs": len(rtfs),
        "paper_wall_s": statistics.median(r["wall_s"] for r in paper),
        "paper_status": paper[0]["status"],
        "paper_sim_s": paper[0]["sim_s"],
        "machine_speed_ms_start": speed,
    }
    res["kernel"] = kernel_class().name
    alone = [_run("paper", duration=full, trivial=True) for _ in range(max(1, repeats // 2))]
    res["loop_alone_rtf"] = statistics.median(r["rtf"] for r in alone)
    res["loop_alone_status"] = alone[0]["status"]
    with _python_path():
        plain = [_run("paper", duration=full, trivial=True) for _ in range(max(1, repeats // 2))]
        res["python_loop_alone_rtf"] = statistics.median(r["rtf"] for r in plain)
        res["python_paper_rtf"] = _run("paper", duration=full)["rtf"]
    for key, ground in (("plain_python_loop", True), ("plain_aba_loop", False)):
        res[f"{key}_rtf"] = statistics.median(
            _plain_python_loop(full, ground) for _ in range(max(1, repeats // 2))
        )
        res[f"{key}_ratio"] = res["paper_rtf"] / res[f"{key}_rtf"]
    spans = (0.05, 0.1, 0.2) if quick else (2.0, 4.0, 8.0)
    res["wall_vs_sim_time"] = {s: _run("paper", duration=s)["wall_s"] for s in spans}
    res["wall_vs_dt"] = {
        dt: _run("paper", duration=0.1 if quick else 3.0, dt=dt)["wall_s"]
        for dt in (2.5e-4, 5e-4, 1e-3)
    }
    return res


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=5)
    res = run(args.repeats, args.quick)
    rows = [
        ("`paper` real-time factor (all controllers), median", f"{res['paper_rtf']:.2f} x"),
        (
            f"  lowest / highest of {res['paper_runs']} runs",
            f"{res['paper_rtf_min']:.2f} / {res['paper_rtf_max']:.2f} x",
        ),
        (
            "  machine before them: sum(range(10**6)), best of 5",
            f"{res['machine_speed_ms_start']:.1f} ms",
        ),
        ("step kernel", res["kernel"]),
        ("the loop alone (one trivial 100 Hz controller)", f"{res['loop_alone_rtf']:.2f} x"),
        ("  the same on the Python path", f"{res['python_loop_alone_rtf']:.2f} x"),
        (
            "plain Python RK4 loop over Pinocchio with the ground",
            f"{res['plain_python_loop_rtf']:.2f} x",
        ),
        ("`paper` over that loop", f"{res['plain_python_loop_ratio']:.2f}"),
        ("plain Python RK4 loop over pin.aba alone", f"{res['plain_aba_loop_rtf']:.2f} x"),
        ("`paper` over that loop", f"{res['plain_aba_loop_ratio']:.2f}"),
        ("`paper` on the Python path (one run)", f"{res['python_paper_rtf']:.2f} x"),
        (f"`paper` wall time ({res['paper_sim_s']:g} s simulated)", f"{res['paper_wall_s']:.2f} s"),
    ]
    rows += [
        (f"  wall time for the first {s:g} s", f"{w:.2f} s")
        for s, w in res["wall_vs_sim_time"].items()
    ]
    rows += [
        (f"`paper`, first 3 s at dt = {dt * 1e3:g} ms", f"{w:.2f} s")
        for dt, w in res["wall_vs_dt"].items()
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
