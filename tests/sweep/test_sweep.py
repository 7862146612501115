"""``harpy sweep``: the same table for 1 and 2 local workers and for an external Dask
cluster, resumption after Ctrl-C, the summary against its closed form, failure records,
plots, sweep files, bad input refused before anything runs, and no process left behind.

The sweeps run a 0.8 s walk (``TINY``) with a low box that the feet step on for one of two
box positions, so some samples fail (an obstacle contact) and some succeed.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_harpy
from processes import descendants, sigint_default

from harpy_control import RobotModel
from harpy_control.io.record import Record
from sim.sweep.report import wilson_interval

TINY = """
name = "tiny_walk"
duration = 0.8
cycle_period = 0.75
[initial]
posture = "controller"
[[terrain.boxes]]
name = "step"
center = [5.0, 0.0, 0.005]
size = [0.1, 0.6, 0.01]
[[controllers]]
spec = "walking"
[controllers.params]
steps = 2
stand_time = 0.25
period = 0.75
[[controllers]]
spec = "frontal_stabilizer"
"""
VARY = [
    "--vary", "terrain.boxes.0.center.0=choice(0.15,5.0)",
    "--vary", "urdf.mass.torso=uniform(0.9,1.1)",
    "--vary", "ground.mu_s=uniform(0.5,0.8)",
]  # fmt: skip
SAMPLES = "6"


def _sweep(tmp: Path, out: str, *extra: str, **kwargs) -> subprocess.CompletedProcess:
    args = ["sweep", "tiny.toml", "--samples", SAMPLES, "--seed", "3", *VARY, "--out", out]
    return run_harpy(*args, *extra, cwd=tmp, **kwargs)


def _dask_processes() -> dict[int, str]:
    """This test run's own live Dask and multiprocessing processes."""
    return {
        pid: cmd
        for pid, cmd in descendants().items()
        if "multiprocessing" in cmd or "dask" in cmd or "distributed" in cmd
    }


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweep")
    (path / "tiny.toml").write_text(TINY)
    return path


@pytest.fixture(scope="module")
def local(tmp):
    """The same sweep on two local workers and on one."""
    procs = {w: _sweep(tmp, f"w{w}", "--workers", str(w)) for w in (2, 1)}
    return tmp, procs


def test_one_and_two_workers_give_the_same_table(local) -> None:
    tmp, procs = local
    for proc in procs.values():
        assert proc.returncode == 0, proc.stderr
        assert "\r" not in proc.stderr  # no progress bar off a terminal
    one, two = (tmp / "w1" / "results.csv").read_bytes(), (tmp / "w2" / "results.csv").read_bytes()
    assert one == two
    rows = _rows(tmp / "w1" / "results.csv")
    assert [r["sample"] for r in rows] == [str(i) for i in range(int(SAMPLES))]
    assert {"sample", "seed", "status", "max_abs_roll_deg", "obstacle_contacts"} <= set(rows[0])
    assert not {"wall_s", "rtf"} & set(rows[0])  # wall-clock figures would differ run to run
    assert len({r["seed"] for r in rows}) == len(rows)
    assert not _dask_processes()  # the local clusters are gone


def test_values_reach_the_scenario_and_the_robot(local) -> None:
    tmp, _ = local
    rows = _rows(tmp / "w1" / "results.csv")
    robot = RobotModel.load()
    torso, total, g = robot.params.torso_mass, robot.params.total_mass, robot.params.gravity
    for r in rows:
        s = float(r["urdf.mass.torso"])
        assert 0.9 <= s <= 1.1
        # the weight of the scaled robot: only the torso's mass changed
        assert float(r["weight_n"]) == pytest.approx((total + (s - 1.0) * torso) * g, rel=1e-12)
        # mu_c follows mu_s at the scenario's ratio (0.54 / 0.6), a column of its own
        assert float(r["ground.mu_c"]) == pytest.approx(0.9 * float(r["ground.mu_s"]))
        contact = int(r["obstacle_contacts"]) > 0
        assert (r["cause"] == "obstacle_contact") == contact
        assert contact == (r["terrain.boxes.0.center.0"] == "0.15")


def test_summary_failures_and_plots(local) -> None:
    tmp, _ = local
    out = tmp / "w1"
    rows = _rows(out / "results.csv")
    summary = json.loads((out / "summary.json").read_text())
    failed = [r for r in rows if r["cause"]]
    ok = len(rows) - len(failed)
    assert 0 < ok < len(rows)  # the draws gave both outcomes
    assert summary["samples"] == len(rows) and summary["complete"]
    assert summary["success_rate"] == ok / len(rows)
    assert summary["failures"] == {"obstacle_contact": len(failed)}
    # Wilson's interval: its ends are the roots in p of (k/n - p)^2 = z^2 p (1 - p) / n
    z, n = 1.959963984540054, len(rows)
    for p in summary["ci95"]:
        assert (ok / n - p) ** 2 == pytest.approx(z * z * p * (1 - p) / n, abs=1e-12)
    for r in failed:
        record = Record.load(out / "failures" / f"{r['sample']}.npz")
        assert record.scenario["terrain"]["boxes"][0]["center"][0] == 0.15
        assert record.scenario["seed"] == int(r["seed"])
    assert len(list((out / "failures").iterdir())) == len(failed)
    for key in ("terrain_boxes_0_center_0", "urdf_mass_torso", "ground_mu_s"):
        assert (out / f"success_vs_{key}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_failure_record_replays(local) -> None:
    tmp, _ = local
    failed = sorted((tmp / "w1" / "failures").glob("*.npz"))
    proc = run_harpy("replay", str(failed[0]), "--plot", "f.png", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    assert (tmp / "f.png").exists()


def test_a_sweep_file_gives_the_same_table(local) -> None:
    tmp, _ = local
    (tmp / "s.toml").write_text(
        'scenario = "tiny.toml"\nsamples = 6\nseed = 3\nout = "file_out"\nworkers = 2\n'
        "[vary]\n"
        '"terrain.boxes.0.center.0" = "choice(0.15,5.0)"\n'
        '"urdf.mass.torso" = "uniform(0.9,1.1)"\n'
        '"ground.mu_s" = "uniform(0.5,0.8)"\n'
    )
    proc = run_harpy("sweep", "s.toml", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    assert (tmp / "file_out" / "results.csv").read_bytes() == (
        tmp / "w1" / "results.csv"
    ).read_bytes()
    again = run_harpy("sweep", "s.toml", cwd=tmp)  # all done: nothing runs
    assert again.returncode == 0 and "(0 run now)" in again.stdout


@pytest.mark.parametrize(
    ("vary", "needle"),
    [
        ("ground.mu_x=uniform(0.4,0.8)", "unknown key(s) ['mu_x']"),
        ("ground.mu_s=uniform(0.8,0.4)", "uniform needs a <= b"),
        ("ground.mu_s=gauss(0.4,0.8)", "unknown 'gauss'"),
        ("ground.mu_s", "must be KEY=DIST"),
        ("terrain.boxes.3.center.0=uniform(0,1)", "index 3 out of range"),
        ("urdf.mass.tail=uniform(0.9,1.1)", "no link 'tail'"),
        ("controllers.0.params.stride=choice(1,2)", "stride"),
        ("faults.0.scale=uniform(0,1)", "faults must be an array"),
    ],
)
def test_bad_keys_and_distributions_are_refused_before_anything_runs(tmp, vary, needle) -> None:
    args = ["sweep", "tiny.toml", "--samples", "2", "--vary", vary, "--out", "bad"]
    proc = run_harpy(*args, cwd=tmp)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("harpy: error:"), proc.stderr
    assert needle in lines[0]
    assert not (tmp / "bad").exists()


def test_a_folder_of_another_sweep_is_refused(local) -> None:
    tmp, _ = local
    args = ["sweep", "tiny.toml", "--samples", "2", "--seed", "4", *VARY, "--out", "w1"]
    proc = run_harpy(*args, cwd=tmp)
    assert proc.returncode == 2 and "holds a different sweep" in proc.stderr


def test_ctrl_c_keeps_finished_rows_and_a_rerun_completes_the_same_table(local) -> None:
    tmp, _ = local
    args = ["sweep", "tiny.toml", "--samples", SAMPLES, "--seed", "3", *VARY, "--out", "cut"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cli", *args, "--workers", "1"],
        preexec_fn=sigint_default,
        cwd=tmp,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    journal = tmp / "cut" / "rows.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    kept = _rows(tmp / "cut" / "results.csv")
    assert 2 <= len(kept) < int(SAMPLES)
    summary = json.loads((tmp / "cut" / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
    time.sleep(0.5)
    assert not _dask_processes()  # the cluster it started is stopped
    rerun = run_harpy(*args, "--workers", "2", cwd=tmp)
    assert rerun.returncode == 0, rerun.stderr
    assert f"({int(SAMPLES) - len(kept)} run now)" in rerun.stdout
    reference = (tmp / "w1" / "results.csv").read_bytes()
    assert (tmp / "cut" / "results.csv").read_bytes() == reference


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_external_scheduler_and_two_workers_give_the_same_table(local) -> None:
    tmp, _ = local
    port = _free_port()
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    dask = [sys.executable, "-m", "dask"]
    started = []

    def start(*args: str) -> subprocess.Popen:
        p = subprocess.Popen(
            [*dask, *args],
            cwd=tmp,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        started.append(p)
        return p

    address = f"tcp://127.0.0.1:{port}"
    try:
        start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
        for i in range(2):
            start(
                "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                "--no-dashboard", "--name", f"harpy-test-{i}",
            )  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        proc = _sweep(tmp, "external", "--scheduler", address)
        assert proc.returncode == 0, proc.stderr
        table = (tmp / "external" / "results.csv").read_bytes()
        assert table == (tmp / "w1" / "results.csv").read_bytes()
        assert all(p.poll() is None for p in started)  # the sweep leaves a cluster it did not start
    finally:
        for p in reversed(started):  # exactly the processes started here, by their groups
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in started:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    assert all(p.returncode is not None for p in started)
    time.sleep(0.5)
    assert not _dask_processes()


def test_wilson_interval_closed_forms() -> None:
    z = 1.959963984540054
    assert wilson_interval(0, 10) == pytest.approx((0.0, z * z / (10 + z * z)), abs=1e-15)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z * z), 1.0), abs=1e-15)
    lo, hi = wilson_interval(5, 10)
    assert lo + hi == pytest.approx(1.0) and hi - lo == pytest.approx(
        2 * z / (1 + z * z / 10) * math.sqrt(0.25 / 10 + z * z / 400)
    )
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_harpy_run_never_loads_dask(tmp) -> None:
    code = (
        "import sys, sim.cli; sim.cli.main(['run', 'stand', '--duration', '0.05']); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_a_progress_bar_on_a_terminal(local) -> None:
    import pty

    tmp, _ = local
    main, secondary = pty.openpty()
    args = ["sweep", "tiny.toml", "--samples", SAMPLES, "--seed", "3", *VARY, "--out", "w1"]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "sim.cli", *args],
            cwd=tmp,
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
            stdout=subprocess.PIPE,
            stderr=secondary,
            timeout=120,
        )
        os.close(secondary)
        shown = b""
        while True:
            try:
                chunk = os.read(main, 4096)
            except OSError:
                break
            if not chunk:
                break
            shown += chunk
    finally:
        os.close(main)
    assert proc.returncode == 0
    assert b"\rsweep [" in shown and b"100%" in shown


def test_a_sample_whose_worker_died_runs_again(local) -> None:
    import shutil

    tmp, _ = local
    shutil.copytree(tmp / "w1", tmp / "lost")
    journal = tmp / "lost" / "rows.jsonl"
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    rows[0].update(status="error", cause="worker_lost", message="KilledWorker", metrics={})
    journal.write_text("".join(json.dumps(r) + "\n" for r in rows))
    proc = _sweep(tmp, "lost", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "(1 run now)" in proc.stdout
    assert (tmp / "lost" / "results.csv").read_bytes() == (tmp / "w1" / "results.csv").read_bytes()


def test_plots_of_all_successes_and_all_failures(tmp_path) -> None:
    from sim.sweep.report import plot_success

    rows = [
        {"sample": i, "values": {"x": 0.1 * i, "c": i % 2}, "cause": None if i < 30 else "fell"}
        for i in range(60)
    ]
    paths = plot_success(tmp_path, rows, ["x", "c"])
    assert [p.name for p in paths] == ["success_vs_x.png", "success_vs_c.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
