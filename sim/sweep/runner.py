"""Monte-Carlo sweeps on Dask: many runs of one scenario under drawn conditions.

    harpy sweep SCENARIO --samples N --seed S --vary KEY=DIST [--vary ...] --out DIR
                         [--workers N | --scheduler ADDRESS] [--urdf PATH] [--no-progress]
    harpy sweep FILE.toml      # the same fields in a file (see :func:`load_sweep_file`)

Sample ``i`` draws its values and its run's seed from ``SeedSequence([S, i])`` alone
(:func:`sim.sweep.sample.sample_seed`), so the table is the same for any number of workers
and any order of completion. Each finished sample is appended to ``DIR/rows.jsonl`` (the
journal) as soon as it arrives; ``results.csv``, ``summary.json`` and the plots are written
from the journal. A rerun with the same sweep skips the samples the journal holds, so an
interrupted sweep resumes (``DIR/sweep.json`` holds what must match); a sample whose worker
died under it (cause ``worker_lost``) is run again. Ctrl-C (or SIGTERM)
cancels what is pending, keeps every finished row, writes the outputs and closes the local
cluster the sweep started.

Dask (``dask``, ``distributed``) is imported only here, only when a sweep runs. By default
a :class:`distributed.LocalCluster` of ``--workers`` processes (one thread each) on
127.0.0.1; with ``--scheduler tcp://HOST:PORT`` the workers of an existing cluster (each
with ``harpy-control`` installed), which is also how a Slurm or PBS allocation runs one
(``dask-jobqueue``'s ``SLURMCluster(...).scheduler_address``).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tomllib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.control.tuning import robot_params
from harpy_control.exceptions import HarpyError, SweepError
from harpy_control.io.atomic_file import write_atomic
from harpy_control.io.signals import sigterm_as_interrupt
from harpy_control.robot.library import robot_source
from harpy_control.robot.model import DEFAULT_URDF
from harpy_control.robot.urdf_validation import UrdfSource, read_urdf
from sim.sweep.distributions import Distribution, Scaled, parse_distribution
from sim.sweep.report import plot_success, summarize, write_results_csv, write_summary
from sim.sweep.sample import apply_values, run_seed, sample_seed

__all__ = ["SweepResult", "SweepSpec", "load_sweep_file", "plan_samples", "run_sweep"]

log = logging.getLogger(__name__)

_FILE_KEYS = {"scenario", "samples", "seed", "vary", "out", "workers", "scheduler", "urdf", "robot"}
JOURNAL, SPEC_FILE = "rows.jsonl", "sweep.json"
LOST = "worker_lost"
"""The cause of a sample whose worker died under it (or whose task never ran)."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Attributes:
        scenario: A built-in scenario name or a scenario TOML path.
        samples: Number of samples (>= 1).
        seed: The sweep's seed (>= 0).
        vary: ``(key, distribution)`` pairs, in the order the values are drawn.
        out: The output folder.
        workers: Local worker processes (default: the machine's cores).
        scheduler: Address of an existing Dask scheduler (instead of a local cluster).
        urdf: The robot file (default ``urdf/harpy.urdf``).
        robot: A robot by name instead (:mod:`harpy_control.robot.library`): its URDF with
            its roles, and its tuned parameters under the scenario's
            (:mod:`harpy_control.control.tuning`; Harpy's when no robot is named).
    """

    scenario: str
    samples: int
    seed: int
    vary: tuple[tuple[str, Distribution], ...]
    out: Path
    workers: int | None = None
    scheduler: str | None = None
    urdf: str | None = None
    robot: str | None = None

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.vary]


@dataclass
class SweepResult:
    """What a sweep did.

    Attributes:
        summary: The content of ``summary.json``.
        ran: Samples run by this call (the others were in the journal already).
        interrupted: Whether Ctrl-C (or SIGTERM) stopped it.
        files: The files written.
    """

    summary: dict[str, Any]
    ran: int
    interrupted: bool
    files: list[Path] = field(default_factory=list)


def parse_vary(items: Sequence[str]) -> tuple[tuple[str, Distribution], ...]:
    """``KEY=DIST`` strings as ``(key, distribution)`` pairs.

    Raises:
        SweepError: No ``=``, an empty or repeated key, or a bad distribution.
    """
    out: list[tuple[str, Distribution]] = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SweepError(f"--vary '{item}' must be KEY=DIST, e.g. ground.mu_s=uniform(0.4,0.8)")
        if any(k == key for k, _ in out):
            raise SweepError(f"--vary: key '{key}' is given twice")
        out.append((key, parse_distribution(text)))
    return tuple(out)


def load_sweep_file(path: Path) -> dict[str, Any]:
    """Read a sweep file: the command line's fields as TOML. Paths in it are relative to
    the file's folder::

        scenario = "walk"            # a built-in name or a scenario TOML
        samples = 8
        seed = 1
        out = "walk_sweep"
        workers = 2                  # or: scheduler = "tcp://127.0.0.1:8786"
        # urdf = "my_robot.urdf"      # or: robot = "bolt"
        [vary]
        "ground.mu_s" = "uniform(0.4,0.8)"

    Returns:
        The fields, as keyword arguments of the command line's names.

    Raises:
        SweepError: Not readable, not TOML, an unknown field or a wrong type.
    """
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SweepError(f"cannot read sweep file '{path}': {exc.strerror}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SweepError(f"sweep file '{path}' is not valid TOML: {exc}") from exc
    unknown = sorted(set(raw) - _FILE_KEYS)
    if unknown:
        raise SweepError(
            f"sweep file '{path}': unknown key(s) {unknown}; allowed: {sorted(_FILE_KEYS)}"
        )
    base = path.parent
    fields: dict[str, Any] = {}
    for key in ("scenario", "out", "scheduler", "urdf", "robot"):
        if key in raw:
            if not isinstance(raw[key], str) or not raw[key]:
                raise SweepError(f"sweep file '{path}': {key} must be a non-empty string")
            fields[key] = raw[key]
    for key in ("samples", "seed", "workers"):
        if key in raw:
            if isinstance(raw[key], bool) or not isinstance(raw[key], int):
                raise SweepError(f"sweep file '{path}': {key} must be an integer")
            fields[key] = raw[key]
    for key in ("out", "urdf"):
        if key in fields and not Path(fields[key]).is_absolute():
            fields[key] = str(base / fields[key])
    scenario = fields.get("scenario")
    if scenario is not None and Path(scenario).suffix and not Path(scenario).is_absolute():
        fields["scenario"] = str(base / scenario)
    vary = raw.get("vary", {})
    if not isinstance(vary, dict) or not all(isinstance(v, str) for v in vary.values()):
        raise SweepError(f"sweep file '{path}': [vary] must map keys to distributions (text)")
    fields["vary"] = [f"{k}={v}" for k, v in vary.items()]
    return fields


def is_sweep_file(path: str) -> bool:
    """Whether ``path`` is a sweep file (a TOML with a top-level ``scenario``) rather than
    a scenario."""
    p = Path(path)
    if p.suffix != ".toml" or not p.is_file():
        return False
    try:
        return "scenario" in tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return False


def make_spec(
    scenario: str | None,
    samples: int | None,
    seed: int | None,
    vary: Sequence[str],
    out: str | Path | None,
    workers: int | None = None,
    scheduler: str | None = None,
    urdf: str | Path | None = None,
    robot: str | None = None,
) -> SweepSpec:
    """Check the fields of a sweep and make its spec.

    Raises:
        SweepError: A missing or bad field, named.
    """
    if not scenario:
        raise SweepError("sweep: no scenario given")
    if samples is None:
        raise SweepError("sweep: how many samples? (--samples N)")
    if isinstance(samples, bool) or samples < 1:
        raise SweepError(f"sweep: --samples {samples} must be a positive integer")
    seed = 0 if seed is None else seed
    if seed < 0:
        raise SweepError(f"sweep: --seed {seed} must be >= 0")
    if out is None:
        raise SweepError("sweep: no output folder given (--out DIR)")
    if workers is not None and scheduler is not None:
        raise SweepError("sweep: give --workers or --scheduler, not both")
    if urdf is not None and robot is not None:
        raise SweepError("sweep: give --urdf or --robot, not both")
    if workers is not None and workers < 1:
        raise SweepError(f"sweep: --workers {workers} must be >= 1")
    pairs = parse_vary(vary)
    if not pairs:
        raise SweepError("sweep: nothing to vary (--vary KEY=DIST)")
    return SweepSpec(
        scenario=str(scenario),
        samples=int(samples),
        seed=int(seed),
        vary=pairs,
        out=Path(out),
        workers=workers,
        scheduler=scheduler,
        urdf=None if urdf is None else str(urdf),
        robot=robot,
    )


def plan_samples(spec: SweepSpec, indices: Sequence[int]) -> list[tuple[int, int, dict[str, Any]]]:
    """``(sample, run seed, values)`` of each index: the values in the order of
    ``spec.vary``, each drawn from the sample's own generator; a ``scaled`` key takes its
    source's value times its factor."""
    out = []
    for i in indices:
        sequence = sample_seed(spec.seed, i)
        rng = np.random.default_rng(sequence)
        values: dict[str, Any] = {}
        for key, dist in spec.vary:
            if isinstance(dist, Scaled):
                values[key] = values[dist.source] * dist.factor
            else:
                values[key] = dist.draw(rng)
        out.append((i, run_seed(sequence), values))
    return out


def _check(spec: SweepSpec, raw: dict[str, Any], origin: str, urdf: str) -> None:
    """Refuse an unknown key or a distribution the scenario or URDF cannot take, before
    anything runs: each key at each of its distribution's representative values (bounds,
    mean, options), with the others at their first."""
    from harpy_control.robot.model import RobotModel
    from sim.loop.faults import FaultedThrust
    from sim.scenario.loader import parse_scenario

    keys = spec.keys
    for key, dist in spec.vary:
        if isinstance(dist, Scaled):
            if dist.source not in keys[: keys.index(key)]:
                raise SweepError(
                    f"--vary {key}={dist.text}: '{dist.source}' must be varied before it"
                )
            src = dict(spec.vary)[dist.source]
            if isinstance(src, Scaled) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in src.values()
            ):
                raise SweepError(f"--vary {key}={dist.text}: '{dist.source}' is not numeric")
    first: dict[str, Any] = {}
    for key, dist in spec.vary:
        first[key] = (
            first[dist.source] * dist.factor if isinstance(dist, Scaled) else dist.values()[0]
        )
    probes = [dict(first)]
    for key, dist in spec.vary:
        for value in dist.values()[1:]:
            probe = dict(first, **{key: value})
            for k2, d2 in spec.vary:  # a tied key follows its source
                if isinstance(d2, Scaled):
                    probe[k2] = probe[d2.source] * d2.factor
            probes.append(probe)
    models: dict[str, Any] = {}
    for probe in probes:
        try:
            sample_raw, sample_urdf = apply_values(raw, urdf, probe)
            scenario = parse_scenario(sample_raw, origin)
            scenario.build_controllers()
            if sample_urdf not in models:
                models[sample_urdf] = RobotModel(sample_urdf, "<sweep>")
            FaultedThrust(scenario.faults, models[sample_urdf], scenario.dt)
        except HarpyError as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in probe.items())
            message = str(exc).replace("\n", " ")
            raise SweepError(f"sweep: the scenario refuses {shown}: {message}") from exc


def _tie_coulomb_friction(spec: SweepSpec, ratio: float) -> SweepSpec:
    """A sweep that varies ``ground.mu_s`` but not ``ground.mu_c`` keeps the scenario's
    Stribeck shape: ``ground.mu_c`` follows as ``scaled(ground.mu_s, mu_c / mu_s)`` (a
    column of its own in the table), so the Coulomb friction never exceeds the static."""
    keys = spec.keys
    if "ground.mu_s" not in keys or "ground.mu_c" in keys:
        return spec
    text = f"scaled(ground.mu_s,{ratio!r})"
    return replace(spec, vary=(*spec.vary, ("ground.mu_c", Scaled("ground.mu_s", ratio, text))))


def _identity(spec: SweepSpec, raw: dict[str, Any], urdf: str) -> dict[str, Any]:
    """What a rerun must match to resume: the scenario and robot used, the seed and the
    keys with their distributions (the number of samples may grow)."""
    return {
        "scenario": raw,
        "urdf": urdf,
        "seed": spec.seed,
        "vary": [[k, d.text] for k, d in spec.vary],
    }


def _read_journal(path: Path) -> dict[int, dict[str, Any]]:
    rows: dict[int, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line cut short by a crash: that sample reruns
            continue
        rows[int(row["sample"])] = row
    return rows


@contextlib.contextmanager
def _dask_client(spec: SweepSpec) -> Iterator[Any]:
    """A client on the scheduler asked for, or on a local cluster started (and closed)
    here."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise SweepError(
            f"harpy sweep needs Dask, a dependency of harpy-control that does not import "
            f"({exc}): pip install 'dask>=2024.1' 'distributed>=2024.1'"
        ) from exc
    for name in list(logging.root.manager.loggerDict):  # Dask's INFO lines are not ours
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.ERROR)
    if spec.scheduler is not None:
        try:
            client = Client(spec.scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"sweep: no Dask scheduler at '{spec.scheduler}': {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    workers = spec.workers if spec.workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_sweep(
    spec: SweepSpec,
    progress: Callable[[int, int], None] | None = None,
    client: Any = None,
) -> SweepResult:
    """Run the samples of ``spec`` that ``spec.out`` does not hold yet, and write the
    outputs.

    Args:
        spec: The sweep.
        progress: Called with ``(done, total)`` as samples finish.
        client: A ``distributed.Client`` to use instead of the one ``spec`` asks for.

    Raises:
        SweepError: A bad key or distribution (before anything runs), an output folder
            that holds another sweep, or no scheduler at the address.
        HarpyError: The scenario or the URDF cannot be loaded.
    """
    spec, raw, origin, source = _load_sweep(spec)
    urdf = source.text
    out = spec.out
    _claim_out(out, spec, raw, urdf)

    journal = out / JOURNAL
    held_rows = _read_journal(journal).items()
    rows = {i: r for i, r in held_rows if i < spec.samples and r.get("cause") != LOST}
    todo = [i for i in range(spec.samples) if i not in rows]
    tasks = [
        {
            "sample": i,
            "seed": s,
            "values": values,
            "scenario": raw,
            "origin": origin,
            "urdf": urdf,
            "urdf_origin": source.origin,
        }
        for i, s, values in plan_samples(spec, todo)
    ]
    ran, interrupted = _run_pending(spec, tasks, rows, journal, progress, client)
    files = _write_outputs(spec, rows, interrupted)
    return SweepResult(
        summary=json.loads(files[1].read_text()), ran=ran, interrupted=interrupted, files=files
    )


def _load_sweep(spec: SweepSpec) -> tuple[SweepSpec, dict[str, Any], str, UrdfSource]:
    """Load the sweep's scenario and robot, and check its keys and distributions.

    Args:
        spec: The sweep.

    Returns:
        The sweep (``ground.mu_c`` tied to ``ground.mu_s`` where only that is varied), the
        scenario's raw table (with its name), the scenario's origin (its file) and the
        robot's URDF source.

    Raises:
        SweepError: A bad key or distribution.
        HarpyError: The scenario or the URDF cannot be loaded.
    """
    from sim.scenario.loader import SCENARIO_DIR, load_scenario

    scenario = load_scenario(spec.scenario, robot_params(spec.robot))  # Harpy's by default
    if spec.robot is not None:  # its URDF with its roles
        source = robot_source(spec.robot)
    else:
        source = read_urdf(spec.urdf if spec.urdf is not None else DEFAULT_URDF)
    raw = dict(scenario.raw)
    raw.setdefault("name", scenario.name)
    urdf = source.text
    origin = (
        str(SCENARIO_DIR / f"{spec.scenario}.toml")
        if not Path(spec.scenario).suffix
        else spec.scenario
    )
    spec = _tie_coulomb_friction(spec, scenario.ground.mu_c / scenario.ground.mu_s)
    _check(spec, raw, origin, urdf)
    return spec, raw, origin, source


def _claim_out(out: Path, spec: SweepSpec, raw: dict[str, Any], urdf: str) -> None:
    """Create the output folder, and write the sweep's identity (:func:`_identity`) there or
    check it against the one it holds.

    Args:
        out: The output folder.
        spec: The sweep.
        raw: The scenario's raw table.
        urdf: The robot's URDF text.

    Raises:
        SweepError: The folder cannot be created or holds another sweep.
    """
    try:
        (out / "failures").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"sweep: cannot create '{out}': {exc.strerror}") from exc
    identity = _identity(spec, raw, urdf)
    spec_path = out / SPEC_FILE
    if spec_path.exists():
        try:
            held = json.loads(spec_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            held = None
        if held != json.loads(json.dumps(identity)):
            raise SweepError(
                f"sweep: '{out}' holds a different sweep (scenario, robot, seed or --vary "
                "differ); give another --out or remove it"
            )
    else:
        text = json.dumps(identity, indent=1, sort_keys=True).encode("utf-8")
        write_atomic(spec_path, lambda fh: fh.write(text), "sweep spec", SweepError)


def _run_pending(
    spec: SweepSpec,
    tasks: list[dict[str, Any]],
    rows: dict[int, dict[str, Any]],
    journal: Path,
    progress: Callable[[int, int], None] | None,
    client: Any,
) -> tuple[int, bool]:
    """Run the tasks on Dask (Ctrl-C or SIGTERM stops them), each result into ``rows``.

    Args:
        spec: The sweep.
        tasks: The samples to run.
        rows: The rows held so far, by sample; the new ones are added.
        journal: The journal file.
        progress: Called with ``(done, total)`` as samples finish.
        client: A ``distributed.Client``, or ``None`` for the one ``spec`` asks for.

    Returns:
        How many samples ran, and whether the sweep was interrupted.
    """
    ran = 0
    interrupted = False
    if progress is not None:
        progress(len(rows), spec.samples)
    try:
        if tasks:
            with sigterm_as_interrupt():
                with contextlib.ExitStack() as stack:
                    if client is None:
                        client = stack.enter_context(_dask_client(spec))
                    ran = _run_tasks(client, tasks, rows, journal, spec.out, spec.samples, progress)
    except KeyboardInterrupt:
        interrupted = True
        ran = sum(1 for t in tasks if t["sample"] in rows)
    return ran, interrupted


def _run_tasks(
    client: Any,
    tasks: list[dict[str, Any]],
    rows: dict[int, dict[str, Any]],
    journal: Path,
    out: Path,
    total: int,
    progress: Callable[[int, int], None] | None,
) -> int:
    """Submit every task, and journal each result as it arrives."""
    from distributed import as_completed

    from sim.sweep.sample import run_sample

    futures = [
        client.submit(
            run_sample, task, pure=False, key=f"harpy-sample-{task['sample']}-{os.getpid()}"
        )
        for task in tasks
    ]
    by_future = {f.key: t for f, t in zip(futures, tasks, strict=True)}
    ran = 0
    try:
        with journal.open("a", encoding="utf-8") as fh:
            for future in as_completed(futures):
                task = by_future[future.key]
                try:
                    result = future.result()
                except Exception as exc:  # the worker died or the task could not run
                    result = {
                        "sample": task["sample"],
                        "seed": task["seed"],
                        "values": task["values"],
                        "status": "error",
                        "cause": LOST,  # not the sample's fault: a rerun runs it again
                        "message": f"{type(exc).__name__}: {exc}".replace("\n", " "),
                        "metrics": {},
                        "timing": {},
                    }
                record = result.pop("record", None)
                if record is not None:
                    path = out / "failures" / f"{result['sample']}.npz"
                    write_atomic(path, lambda f, b=record: f.write(b), "record", SweepError)
                line = json.dumps(result)  # in its own order: the table's columns follow it
                fh.write(line + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                rows[result["sample"]] = json.loads(line)  # as a resumed sweep reads it back
                ran += 1
                if progress is not None:
                    progress(len(rows), total)
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
    return ran


def _write_outputs(
    spec: SweepSpec, rows: dict[int, dict[str, Any]], interrupted: bool
) -> list[Path]:
    out = spec.out
    ordered = [rows[i] for i in sorted(rows)]
    header = {
        "scenario": spec.scenario,
        "seed": spec.seed,
        "vary": {k: d.text for k, d in spec.vary},
        "interrupted": interrupted,
    }
    summary = summarize(ordered, spec.samples, header)
    files = [
        write_results_csv(out / "results.csv", ordered, spec.keys),
        write_summary(out / "summary.json", summary),
    ]
    if ordered:
        try:
            files += plot_success(out, ordered, spec.keys)
        except ImportError:
            log.warning("matplotlib is not installed: no plots (pip install -e '.[plot]')")
    return files
