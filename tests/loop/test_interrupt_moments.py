"""Ctrl-C heard at any moment of ``harpy run``, from start-up to the last byte written.

One run, uninterrupted, gives the moments: when its record appeared (the writing began) and
how long its loop took (the metrics' ``wall_s``), hence when its loop began. Ten runs of the
same command are then each sent one SIGINT, by PID, at a moment from 0.1 s after the start to
the writing: four while setting up, five while the loop runs, and the last as soon as the
record appears (the replay and the metrics are still being written). The timing only chooses
the moments; what is asserted is what must hold at any moment: exit 130 and no traceback;
either nothing written (stopped before the first step, and it says so) or the record and the
metrics both, with the same status (``interrupted`` and shorter than asked, or the whole run
when the signal came while writing), and never a file half written.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT

from harpy_control.io.record import Record

DURATION = 10.0
ARGS = ("run", "stand", "--duration", str(DURATION), "--log", "r.npz", "--metrics", "m.json",
        "--html", "r.html", "--no-progress")  # fmt: skip
OUTPUTS = ("r.npz", "m.json", "r.html")


def handlers_installed(pid: int) -> bool:
    """Whether ``harpy``'s own handler is in place: the process catches SIGTERM, which the
    interpreter alone never does (``/proc/PID/status``, ``SigCgt``). Before it, a signal
    is the interpreter's (it ends the process; nothing of harpy's has run)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def start(cwd: Path) -> tuple[subprocess.Popen, float]:
    """``harpy run`` in ``cwd`` (SIGINT as the test's shell left it: harpy installs its own),
    and when it started."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    if "HARPY_KERNEL" in os.environ:
        env["HARPY_KERNEL"] = os.environ["HARPY_KERNEL"]
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cli", *ARGS], cwd=cwd, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    return proc, t0


def interrupt_at(cwd: Path, moment: float | None) -> tuple[subprocess.Popen, str, str]:
    """Start a run and send it SIGINT ``moment`` seconds after its start (once its handler
    is in place), or as soon as its record appears (``None``, or a moment not reached
    before it appears)."""
    proc, t0 = start(cwd)
    while True:
        assert proc.poll() is None, f"the run ended before its moment: {proc.communicate()}"
        writing = (cwd / "r.npz").exists()
        due = moment is not None and time.monotonic() - t0 >= moment
        if writing or (due and handlers_installed(proc.pid)):
            proc.send_signal(signal.SIGINT)  # to the child we started, by its PID
            break
        time.sleep(0.002)
    out, err = proc.communicate(timeout=300)
    return proc, out, err


def test_an_interrupt_at_any_of_ten_moments_is_heard(tmp_path: Path) -> None:
    ref = tmp_path / "reference"
    ref.mkdir()
    proc, t0 = start(ref)
    while not (ref / "r.npz").exists() and proc.poll() is None:
        time.sleep(0.002)
    t_write = time.monotonic() - t0
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    t_loop = t_write - json.loads((ref / "m.json").read_text())["wall_s"]
    assert 0.1 < t_loop < t_write
    moments: list[float | None] = [
        0.1 + k * (t_loop - 0.1) / 4 for k in range(4)  # setting up
    ] + [t_loop + (k + 0.5) * (t_write - t_loop) / 5 for k in range(5)] + [None]  # run, write
    outcomes = []
    for k, moment in enumerate(moments):
        cwd = tmp_path / f"moment{k}"
        cwd.mkdir()
        proc, out, err = interrupt_at(cwd, moment)
        where = f"moment {k} ({moment} s): {err}"
        assert proc.returncode == 130, where
        assert "Traceback" not in err, where
        assert not [p for p in cwd.iterdir() if p.name.endswith(".tmp")], where
        written = [name for name in OUTPUTS if (cwd / name).exists()]
        if not written:
            assert "nothing written" in err, where
            outcomes.append("nothing")
            continue
        assert written[:2] == ["r.npz", "m.json"], where  # the record never without metrics
        record = Record.load(cwd / "r.npz")
        metrics = json.loads((cwd / "m.json").read_text())
        assert record.status == metrics["status"], where
        assert metrics["duration_s"] == pytest.approx(record.duration, abs=1e-3), where
        if record.status == "interrupted":
            assert 0.0 < record.duration < DURATION, where
            assert "the run so far was written" in err, where
            outcomes.append("interrupted")
        else:  # the signal came once the run was over: its outputs were finished
            assert record.status == "ok" and record.duration == pytest.approx(DURATION), where
            assert "outputs were completed" in err, where
            assert (cwd / "r.html").stat().st_size > 100_000, where
            outcomes.append("completed")
    assert len(outcomes) == 10
