"""The benches run (a smoke test: ``--quick``, one repeat) and refuse to time failed runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import ROOT

from bench import __main__ as bench_all
from bench import bench_paper
from bench.report import require_ok
from harpy_control.io.record import Record


def test_every_bench_runs_quickly_and_writes_its_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    bench_all.main(["--quick", "--repeats", "1", "--json", str(out)])
    figures = json.loads(out.read_text())
    assert set(figures) == {"machine"} | {m.__name__.split(".")[-1] for _, m in bench_all.BLOCKS}
    assert figures["bench_paper"]["paper_status"] == "ok"
    assert figures["bench_paper"]["loop_alone_status"] == "ok"
    assert figures["bench_dynamics"]["dynamics_eval_us"] > 0.0
    assert figures["bench_mpc"]["mpc_tick_us_p50"] > 0.0
    assert figures["bench_viz"]["frames"] > 0
    scenarios = figures["bench_scenarios"]
    assert all(scenarios[f"{n}_status"] == "ok" for n in bench_all.bench_scenarios.SCENARIOS)
    assert scenarios["tick_overhead_us"] > 0.0
    assert scenarios["startup_ratio"] > 1.0  # the run imports Pinocchio too
    assert "figures:" in capsys.readouterr().out


def test_a_bench_stops_on_a_run_that_did_not_end_ok(tmp_path: Path) -> None:
    """A ground far too stiff for the step: the run diverges, and the bench says so
    instead of quoting its real-time factor."""
    stand = (ROOT / "sim" / "scenario" / "builtin" / "stand.toml").read_text()
    (tmp_path / "stiff.toml").write_text(stand + "\n[ground]\nk = 1e12\nd = 1e9\n")
    with pytest.raises(SystemExit, match="ended 'diverged'"):
        bench_paper._run(str(tmp_path / "stiff.toml"), duration=1.0)
    require_ok(Record(arrays={}, urdf="", scenario={}, mode_names=("none",)), "ok run")
