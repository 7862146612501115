"""``sim.api``: ``run`` gives the record ``run_scenario`` (hence ``harpy run``) gives, with
its metrics; ``sweep`` runs what ``harpy sweep`` runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from conftest import run_harpy
from records import record_differences

from harpy_control.io.record import Record
from sim import run, run_scenario
from sim.scenario.metrics import compute_metrics

CLOCK = {"wall_s", "rtf"}


def test_run_gives_the_command_lines_record_and_metrics(tmp_path: Path) -> None:
    result = run("stand", duration=0.3, params=["standing_pd.balance_kp=40"])
    assert result.status == result.record.status == "ok" and result.message == ""
    same = run_scenario("stand", duration=0.3, params=["standing_pd.balance_kp=40"])
    assert record_differences(result.record, same) == []
    expected = compute_metrics(same)
    assert {k: v for k, v in result.metrics.items() if k not in CLOCK} == {
        k: v for k, v in expected.items() if k not in CLOCK
    }
    written = result.save(record=tmp_path / "api.npz", metrics=tmp_path / "api.json")
    assert [p.name for p in written] == ["api.npz", "api.json"]
    cli = run_harpy(
        "run", "stand", "--duration", "0.3", "--param", "standing_pd.balance_kp=40",
        "--log", "cli.npz", "--metrics", "cli.json", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    ours, theirs = Record.load(tmp_path / "api.npz"), Record.load(tmp_path / "cli.npz")
    assert record_differences(ours, theirs) == []
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("api.json", "cli.json"))
    assert {k: v for k, v in a.items() if k not in CLOCK} == {
        k: v for k, v in b.items() if k not in CLOCK
    }


SWEEP = """
from sim.api import sweep
result = sweep("stand", samples=2, seed=3, vary=["ground.mu_s=uniform(0.6,0.9)"],
               out="api", workers=1)
print(result.summary["samples"], result.ran, result.interrupted)
"""


def test_sweep_runs_what_harpy_sweep_runs(tmp_path: Path) -> None:
    """In a process of its own: a local cluster leaves multiprocessing's resource tracker
    behind in the process that started it (tests/sweep checks that none is left)."""
    vary = ["ground.mu_s=uniform(0.6,0.9)"]
    api = run_harpy(cwd=tmp_path, entry=("-c", SWEEP))
    assert api.returncode == 0, api.stderr
    assert api.stdout.split()[-3:] == ["2", "2", "False"]
    cli = run_harpy(
        "sweep", "stand", "--samples", "2", "--seed", "3", "--vary", vary[0],
        "--out", "cli", "--workers", "1", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    rows = [list(csv.DictReader((tmp_path / d / "results.csv").open())) for d in ("api", "cli")]
    keys = [k for k in rows[0][0] if k not in CLOCK and "wall" not in k]
    assert [[r[k] for k in keys] for r in rows[0]] == [[r[k] for k in keys] for r in rows[1]]
