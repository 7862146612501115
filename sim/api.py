"""The Python API in two functions, the ones ``harpy run`` and ``harpy sweep`` call.

    from sim.api import run, sweep            # (run is also sim.run)

    result = run("stand", duration=2.0)        # harpy run stand --duration 2
    result.save(record="stand.npz", metrics="stand.json")  # --log, --metrics: the same bytes
    print(result.status, result.metrics["settled_total_grf_z_n"], result.metrics["weight_n"])

    table = sweep("walk", samples=8, seed=0, vary=["ground.mu_s=uniform(0.4,0.9)"],
                  out="walk_sweep")            # harpy sweep walk --samples 8 ...
    print(table.summary["success_rate"], table.files)

:func:`run` builds the run as the command line does (:func:`sim.scenario.run.run_scenario`:
the robot with its tuned gains, the scenario's terrain, pushes, faults, noise and seed), so
its record is ``harpy run``'s, bit for bit (the wall clock's signals aside), and computes
its metrics (:func:`sim.scenario.metrics.compute_metrics`). :func:`sweep` checks its fields
as ``harpy sweep`` does (:func:`sim.sweep.runner.make_spec`) and runs it on Dask
(:func:`sim.sweep.runner.run_sweep`: a local cluster of ``workers`` processes, or the
scheduler at ``scheduler``), resuming a sweep that ``out`` holds in part.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harpy_control.io.record import Record
from harpy_control.robot.model import RobotModel
from sim.loop.observer import StepObserver
from sim.scenario.loader import Scenario
from sim.scenario.metrics import compute_metrics, write_metrics
from sim.scenario.run import PreparedRun, run_scenario
from sim.sweep.runner import SweepResult, make_spec, run_sweep

__all__ = ["RunResult", "SweepResult", "run", "sweep"]


@dataclass(frozen=True)
class RunResult:
    """What one run gives: its record and the metrics computed from it.

    Attributes:
        record: The run's record (:class:`~harpy_control.io.record.Record`): every step's
            arrays, the URDF text and the scenario, enough to replay it and recompute
            every metric.
        metrics: Its metrics (:func:`~sim.scenario.metrics.compute_metrics`), the dict
            ``harpy run --metrics`` writes as JSON.
    """

    record: Record
    metrics: dict[str, Any]

    @property
    def status(self) -> str:
        """How the run ended: ``"ok"``, ``"degraded"``, ``"fell"``, ``"diverged"``,
        ``"refused"``, ``"error"``, ``"interrupted"`` or ``"commands_replaced"``."""
        return self.record.status

    @property
    def message(self) -> str:
        """Why it ended so (the reasons of a degraded run, the error of a controller),
        or ``""``."""
        return self.record.message

    def save(
        self, record: str | Path | None = None, metrics: str | Path | None = None
    ) -> list[Path]:
        """Write the record (``.npz``, as ``--log``) and the metrics (``.json``, as
        ``--metrics``), each atomically; returns the paths written."""
        written = []
        if record is not None:
            written.append(self.record.save(record))
        if metrics is not None:
            written.append(write_metrics(self.metrics, metrics))
        return written


def run(
    scenario: str | Path | Scenario | PreparedRun,
    *,
    robot: str | RobotModel | None = None,
    params: Sequence[str] | None = None,
    duration: float | None = None,
    controllers: Sequence[str] | None = None,
    urdf: str | Path | None = None,
    roles: str | Path | None = None,
    backend: str | None = None,
    progress: Callable[[float], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    observer: StepObserver | None = None,
    observe_every: int = 1,
) -> RunResult:
    """Run a scenario as ``harpy run`` does; return its record and metrics.

    Args:
        scenario: A built-in scenario's name (``"stand"``, ``"walk"``, ``"paper"``, ...:
            ``harpy list scenarios``) or a scenario TOML path; or a loaded
            :class:`~sim.scenario.loader.Scenario`, or a
            :class:`~sim.scenario.run.PreparedRun` (then none of the set-up arguments).
        robot: A robot by name (``--robot``: ``"harpy"``, ``"bolt"``; ``harpy list
            robots``) with its file's tuning, or a loaded
            :class:`~harpy_control.robot.model.RobotModel`; ``None``: ``urdf``, else Harpy.
        params: ``"NAME.KEY=VALUE"`` texts (``--param``, each; the value as in TOML), e.g.
            ``["walking.steps=4"]`` (``harpy params walking`` lists the keys).
        duration: How long to run [s] (``--duration``); ``None``: the scenario's.
        controllers: Controller specs to run instead of the scenario's
            (``--controller``: a registered name, ``module:Class`` or ``file.py:Class``).
        urdf: A URDF path (``--urdf``).
        roles: A roles overlay for a URDF without ``<harpy>`` (``--roles``).
        backend: The step kernel (``"compiled"``, ``"python"``, ``"auto"``; ``None``: the
            environment's default, ``HARPY_KERNEL``).
        progress: Called with the fraction done.
        should_stop: Polled before the first step and during the run; true ends it, with
            status ``"interrupted"``.
        observer: Gets a read-only sample of every ``observe_every``-th step (a live
            viewer, :class:`~sim.loop.observer.StepObserver`); it changes nothing.
        observe_every: Steps between observations.

    Returns:
        The record and its metrics. A run that fails (falls, diverges, a controller
        raises) still returns them: its ``status`` and ``message`` say what happened.

    Raises:
        HarpyError: Bad input, in one line (an unknown scenario, robot, controller or
            parameter, a value out of range, a duration that is not positive).
    """
    record = run_scenario(
        scenario, robot=robot, urdf=urdf, roles=roles, controllers=controllers,
        params=params, duration=duration, backend=backend, progress=progress,
        should_stop=should_stop, observer=observer, observe_every=observe_every,
    )  # fmt: skip
    return RunResult(record, compute_metrics(record))


def sweep(
    scenario: str | Path,
    *,
    samples: int,
    vary: Sequence[str] | Mapping[str, str],
    out: str | Path,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    robot: str | None = None,
    urdf: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run a Monte-Carlo sweep as ``harpy sweep`` does: ``samples`` runs of a scenario,
    each under values drawn from ``vary``, on Dask.

    Sample ``i`` draws from ``SeedSequence([seed, i])`` alone, so the table is the same
    for any number of workers. ``out`` receives ``results.csv`` (a row per sample),
    ``summary.json`` (the success rate and its 95 % interval, the failures by cause), the
    journal a rerun resumes from, and each failed sample's record.

    Args:
        scenario: A built-in scenario's name or a scenario TOML path.
        samples: How many samples (>= 1).
        vary: ``"KEY=DIST"`` texts, or ``{KEY: DIST}``: ``KEY`` such as ``ground.mu_s``,
            ``urdf.mass.torso``, ``walking.period``; ``DIST`` one of ``uniform(a,b)``,
            ``normal(mu,sigma)``, ``choice(a,b,...)``, ``scaled(KEY,factor)``.
        out: The output folder (created; one that holds another sweep is refused).
        seed: The sweep's seed (>= 0).
        workers: Local worker processes (default: the machine's cores).
        scheduler: The address of a running Dask scheduler instead (``tcp://HOST:PORT``).
        robot: A robot by name (not with ``urdf``).
        urdf: A URDF path (not with ``robot``).
        progress: Called with ``(done, total)`` as samples finish.

    Returns:
        What it did (:class:`~sim.sweep.runner.SweepResult`: the summary, the samples run
        now, whether it was interrupted, the files written).

    Raises:
        SweepError: A missing or bad field, named (before anything runs).
        HarpyError: The scenario or the robot cannot be loaded.
    """
    pairs = [f"{k}={v}" for k, v in vary.items()] if isinstance(vary, Mapping) else list(vary)
    spec = make_spec(str(scenario), samples, seed, pairs, out, workers, scheduler,
                     urdf, robot)  # fmt: skip
    return run_sweep(spec, progress=progress)
