"""SIGINT/SIGTERM end a run cleanly: the loop stops, the record and metrics so far are
written (status ``interrupted``), the exit code is the shell's 128 + signal, and the record
replays."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, ConstantController, run_harpy
from processes import sigint_default

from harpy_control import RobotModel
from harpy_control.io.record import Record
from harpy_control.io.signals import stop_on_signals
from sim.loop.simulator import Simulator
from sim.physics.terrain import Terrain

MARKER = """
from pathlib import Path
from harpy_control.control.contract import Command, Controller


class Marker(Controller):
    name = "marker"
    rate_hz = 100.0

    def reset(self, robot, observation):
        Path("started").write_text("the loop is about to run")

    def step(self, observation):
        return Command()
"""


def test_the_first_signal_sets_the_flag_and_the_second_stops_at_once() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop and not stop.requested() and stop.exit_code == 0
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested() and stop.name == "SIGTERM" and stop.exit_code == 143
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGTERM) is before  # the handlers are given back


def test_the_loop_stops_where_asked_and_keeps_what_it_did() -> None:
    robot = RobotModel.load()
    ctrl = ConstantController(rate_hz=100.0)
    sim = Simulator(robot, [ctrl], Terrain(), dt=5e-4)
    q0 = robot.configuration((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), np.zeros(6))
    polls = []

    def should_stop() -> bool:  # polled after each stretch of held inputs: here, each tick's
        polls.append(1)
        return len(polls) >= 16  # once before the first step, then after each tick

    record = sim.run(q0, np.zeros(robot.nv), duration=1.0, should_stop=should_stop)
    assert record.status == "interrupted" and "t = 0.1500 s" in record.message
    assert len(record["t"]) == 300 and ctrl.ticks == 15  # 300 steps, a tick every 20


def run_until_started(tmp_path: Path, *args: str) -> subprocess.Popen:
    (tmp_path / "marker.py").write_text(MARKER)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cli", "run", *args],
        preexec_fn=sigint_default,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    deadline = time.monotonic() + 120
    while not (tmp_path / "started").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started"
        time.sleep(0.05)
    time.sleep(0.5)  # well into the loop
    return proc


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signalled_run_writes_its_record_and_metrics(tmp_path: Path, signum, code) -> None:
    proc = run_until_started(
        tmp_path,
        "stand", "--duration", "600", "--log", "r.npz", "--metrics", "m.json",
        "--controller", "standing_pd", "--controller", "marker.py:Marker",
    )  # fmt: skip
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    record = Record.load(tmp_path / "r.npz")
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert record.status == "interrupted" and metrics["status"] == "interrupted"
    assert 0.0 < metrics["duration_s"] < 600.0
    assert metrics["duration_s"] == pytest.approx(record.duration, abs=1e-3)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]  # atomic: no debris
    if signum == signal.SIGINT:  # the interrupted record replays
        replay = run_harpy("replay", "r.npz", "--html", "r.html", cwd=tmp_path)
        assert replay.returncode == 0, replay.stderr
        assert (tmp_path / "r.html").stat().st_size > 100_000


def test_a_signal_wrapped_by_what_it_hit_still_ends_the_command_130(monkeypatch, capsys) -> None:
    """A signal whose KeyboardInterrupt Python wraps (a ``RuntimeError`` from
    ``__set_name__``, when it lands while a module's class is being made: a clean clone's
    moment 2) ends the command as any signal while setting up does: exit 130 and the one
    line; the same error with no signal heard is the error it is."""
    import sim.cli as cli

    def hit(argv, interrupts):
        interrupts.signum = signal.SIGINT
        raise RuntimeError("Error calling __set_name__") from KeyboardInterrupt()

    monkeypatch.setattr(cli, "_main", hit)
    assert cli.main(["run", "stand"]) == 130
    assert "stopped while setting up" in capsys.readouterr().err

    def plain(argv, interrupts):
        raise RuntimeError("a bug") from KeyboardInterrupt()

    monkeypatch.setattr(cli, "_main", plain)
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["run", "stand"])
