"""One run of a scenario, as ``harpy run`` does it: the one way the command line and Python
build a run.

    from sim import run_scenario

    record = run_scenario("walk", robot="bolt", duration=2.0, params=["walking.steps=2"])

:func:`run_scenario` loads the scenario over the robot's tuning
(:mod:`harpy_control.control.tuning`), applies ``controllers`` and ``params`` as
``--controller`` and ``--param`` do (:func:`~sim.scenario.options.select_controllers`), loads
the robot, builds the scenario's loop (its terrain, ground, step, pushes, faults, noise and
seed: :meth:`~sim.scenario.loader.Scenario.simulator`) and runs it from the scenario's
initial state. ``sim/cli.py`` calls the same function and adds around it what a terminal
needs (output checks, the progress bar, the live viewer, signals, the outputs), so that a
run from Python gives the record ``harpy run`` writes, bit for bit (the wall clock's signals
aside). :func:`prepare_run` gives the set-up first (a :class:`PreparedRun`: the robot, the
initial state, the record's scenario), for a caller that needs it before the run starts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.control.tuning import robot_params
from harpy_control.exceptions import HarpyError, ScenarioError
from harpy_control.io.record import Record
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel
from sim.loop.observer import StepObserver
from sim.scenario.loader import Scenario, load_scenario
from sim.scenario.metrics import judged
from sim.scenario.options import select_controllers

__all__ = ["PreparedRun", "prepare_run", "run_scenario"]


@dataclass(frozen=True)
class PreparedRun:
    """A run set up and not started.

    Attributes:
        scenario: The scenario as it runs: the robot's tuning under its parameters,
            ``controllers`` and ``params`` applied.
        robot: The robot it runs on.
        duration: How long it runs [s].
        backend: The step kernel's backend (``"compiled"``, ``"python"``, ``"auto"``;
            ``None``: the environment's default, :mod:`harpy_control.backend`).
    """

    scenario: Scenario
    robot: RobotModel
    duration: float
    backend: str | None = None

    @property
    def record_scenario(self) -> dict[str, Any]:
        """The scenario the record holds: the scenario's dict, with its name and this
        run's duration."""
        raw = dict(self.scenario.raw)
        raw.setdefault("name", self.scenario.name)
        raw["duration"] = self.duration
        return raw

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q0, v0)``, the state the run starts from
        (:meth:`~sim.scenario.loader.InitialState.state`, with the posture of the first
        of a fresh set of the scenario's controllers that has one)."""
        controllers = self.scenario.build_controllers()
        return self.scenario.initial.state(self.robot, self.scenario.ground, controllers)


def prepare_run(
    scenario: str | Path | Scenario,
    *,
    robot: str | RobotModel | None = None,
    urdf: str | Path | None = None,
    roles: str | Path | None = None,
    controllers: Sequence[str] | None = None,
    params: Sequence[str] | None = None,
    duration: float | None = None,
    backend: str | None = None,
) -> PreparedRun:
    """A run set up as ``harpy run`` sets it up (see :func:`run_scenario` for the
    arguments).

    Raises:
        HarpyError: Any bad input, in one line (a scenario, robot, controller or ``--param``
            that is unknown or invalid, a duration that is not positive and finite).
    """
    if isinstance(robot, RobotModel) and urdf is not None:
        raise HarpyError("give the robot as a RobotModel or by URDF, not both")
    if isinstance(scenario, Scenario):
        loaded = scenario
    else:  # the tuning of the robot's name, or of its roles overlay, or else Harpy's
        name = robot if isinstance(robot, str) else None
        loaded = load_scenario(scenario, robot_params(name, roles))
    loaded = select_controllers(loaded, controllers, params)
    length = loaded.duration if duration is None else float(duration)
    if not (math.isfinite(length) and length > 0):
        raise ScenarioError(f"duration = {duration!r} s must be positive and finite")
    if isinstance(robot, RobotModel):
        model = robot
    else:
        model = RobotModel.load(urdf, robot=robot, roles=roles)
    # how its thrusters respond in this run: the robot file's [thrusters] under the
    # scenario's (both in loaded.thrusters), over the ideal thruster of its limits
    limits = tuple(float(f) for f in model.params.thrust_limits)
    model.thruster_model = ThrusterModel.ideal(limits).with_table(loaded.thrusters)
    return PreparedRun(loaded, model, length, backend)


def run_scenario(
    scenario: str | Path | Scenario | PreparedRun,
    *,
    robot: str | RobotModel | None = None,
    urdf: str | Path | None = None,
    roles: str | Path | None = None,
    controllers: Sequence[str] | None = None,
    params: Sequence[str] | None = None,
    duration: float | None = None,
    backend: str | None = None,
    progress: Callable[[float], None] | None = None,
    observer: StepObserver | None = None,
    observe_every: int = 1,
    should_stop: Callable[[], bool] | None = None,
) -> Record:
    """Run a scenario as ``harpy run`` does, and return its record.

    Args:
        scenario: A built-in scenario's name or a TOML path (``harpy run SCENARIO``),
            loaded over the robot's tuning; or a :class:`~sim.scenario.loader.Scenario`,
            which runs as it was loaded (load it with the robot's tuning:
            ``load_scenario(name, robot_params("bolt"))``); or a :class:`PreparedRun`
            (:func:`prepare_run`), which then takes none of the set-up arguments below.
        robot: A robot by name (``--robot``: ``"harpy"``, ``"bolt"``), with its file's
            tuning; or a loaded :class:`~harpy_control.robot.model.RobotModel`, which
            takes the tuning a ``--urdf`` takes (``roles``'s, else Harpy's). ``None``:
            ``urdf``, else Harpy.
        urdf: A URDF path (``--urdf``; not with a ``RobotModel``).
        roles: A roles overlay for a URDF without ``<harpy>`` (``--roles``), and its
            tuning.
        controllers: Controller specs to run instead of the scenario's
            (``--controller``, each); one the scenario names keeps its parameters.
        params: ``"NAME.KEY=VALUE"`` texts (``--param``, each; the value as in TOML).
        duration: How long to run [s] (``--duration``); ``None``: the scenario's.
        backend: The step kernel (:meth:`~sim.scenario.loader.Scenario.simulator`).
        progress: Called with the fraction done (a progress bar).
        observer: Gets every ``observe_every``-th step (a live viewer;
            :meth:`~sim.loop.simulator.Simulator.run`).
        observe_every: Steps between observations.
        should_stop: Polled during the run; true ends it, status ``"interrupted"``.

    Returns:
        The run's record. Its ``status`` says how it ended
        (:meth:`~sim.loop.simulator.Simulator.run`), and an ``ok`` run with slips,
        obstacle contacts or governor rows that did not hold is ``degraded``, its
        ``message`` the reasons (:func:`~sim.scenario.metrics.judged`).

    Raises:
        HarpyError: Bad input (:func:`prepare_run`), or set-up arguments with a
            :class:`PreparedRun`.
    """
    setup = {"robot": robot, "urdf": urdf, "roles": roles, "controllers": controllers,
             "params": params, "duration": duration, "backend": backend}  # fmt: skip
    if isinstance(scenario, PreparedRun):
        given = sorted(k for k, v in setup.items() if v is not None)
        if given:
            raise HarpyError(f"run_scenario: a prepared run takes no set-up arguments {given}")
        prepared = scenario
    else:
        prepared = prepare_run(scenario, **setup)  # type: ignore[arg-type]
    record = _simulate(prepared, progress, observer, observe_every, should_stop)
    return judged(record)  # an ok run with slips, contacts or violated rows: degraded


def _simulate(
    prepared: PreparedRun,
    progress: Callable[[float], None] | None,
    observer: StepObserver | None,
    observe_every: int,
    should_stop: Callable[[], bool] | None,
) -> Record:
    """The loop of a prepared run, with a fresh set of its controllers, from its initial
    state."""
    scenario, robot = prepared.scenario, prepared.robot
    built = scenario.build_controllers()
    sim = scenario.simulator(robot, built, prepared.backend)
    q0, v0 = scenario.initial.state(robot, scenario.ground, built)
    return sim.run(
        q0, v0, prepared.duration, scenario=prepared.record_scenario, progress=progress,
        observer=observer, observe_every=observe_every, should_stop=should_stop,
    )  # fmt: skip
