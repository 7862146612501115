"""The suite signals only processes it started (issue 18).

A stranger's process whose command line looks like a viewer (``viz.live.server``) runs while an
inner pytest runs a test that starts and stops a real viewer; the stranger must survive, and
the inner run must pass. The stranger is started here, so the outer run stops it itself.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from processes import descendants

ROOT = Path(__file__).resolve().parents[2]


def test_descendants_holds_children_and_grandchildren() -> None:
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import subprocess, sys, time; "
            "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)']); "
            "print(p.pid, flush=True); time.sleep(30)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        grandchild = int(child.stdout.readline())
        mine = descendants()
        assert child.pid in mine and grandchild in mine
        assert os.getppid() not in mine and os.getpid() not in mine
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
        try:
            os.kill(grandchild, 9)  # ours: started by our child
        except ProcessLookupError:
            pass


HANDSHAKE = "HARPY_TEST_STRANGER_HANDSHAKE"


def test_inner_run_waits_for_the_stranger() -> None:
    """In the inner run only: say the session has started, wait for the stranger to exist."""
    folder = os.environ.get(HANDSHAKE)
    if folder is None:
        return  # the outer run: nothing to wait for
    (Path(folder) / "session-started").write_text("1")
    deadline = time.monotonic() + 60
    while not (Path(folder) / "stranger-started").exists():
        assert time.monotonic() < deadline, "the outer test never started the stranger"
        time.sleep(0.05)


def test_a_strangers_viewer_process_outlives_the_suite(tmp_path) -> None:
    # The inner pytest starts and stops a real viewer, then the "stranger" appears: a process
    # whose command line contains viz.live.server, started during that session but not by it (what
    # a user's own viewer is to the suite), and the inner session ends.
    inner = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(ROOT / "tests" / "viz" / "test_viz.py")
            + "::test_live_viewer_holds_the_replay_and_stops",
            str(ROOT / "tests" / "cli" / "test_processes.py")
            + "::test_inner_run_waits_for_the_stranger",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, HANDSHAKE: str(tmp_path)},
    )
    stranger = None
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "session-started").exists():
            assert inner.poll() is None, inner.stdout.read()[-3000:]
            assert time.monotonic() < deadline, "the inner run never started"
            time.sleep(0.05)
        stranger = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import time; time.sleep(300)",
                "viz.live.server",
                "meshcat.servers",
            ],
            start_new_session=True,
        )
        (tmp_path / "stranger-started").write_text(str(stranger.pid))
        out, _ = inner.communicate(timeout=300)
        time.sleep(0.2)
        assert stranger.poll() is None, "the suite killed a process it did not start"
        assert inner.returncode == 0, out[-3000:]
        assert "2 passed" in out
    finally:
        if inner.poll() is None:
            inner.kill()
        inner.wait()
        inner.stdout.close()
        if stranger is not None:
            stranger.kill()
            stranger.wait()
