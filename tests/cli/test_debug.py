"""A user's controller that fails is told in one line a user can act on: its exception and
``FILE:LINE``; ``--debug`` adds the whole traceback; a ``step`` that returns no ``Command``
breaks the contract in one line naming the controller. The record is still written."""

from __future__ import annotations

from pathlib import Path

from conftest import run_harpy

from harpy_control.io.record import Record

USER = """
from harpy_control.control.contract import Command, Controller


class Boom(Controller):
    name = "boom"
    rate_hz = 100.0

    def reset(self, robot, observation):
        pass

    def step(self, observation):
        if observation.t > 0.05:
            raise ValueError("my bug")
        return Command()


class Nothing(Controller):
    name = "nothing"
    rate_hz = 100.0

    def reset(self, robot, observation):
        pass

    def step(self, observation):
        return None
"""


def _line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), start=1) if needle in ln)


def _run(tmp_path: Path, cls: str, *extra: str):
    (tmp_path / "mine.py").write_text(USER)
    return run_harpy(
        "run", "stand", "--duration", "0.2", "--controller", f"mine.py:{cls}",
        "--log", "r.npz", "--no-progress", *extra, cwd=tmp_path,
    )  # fmt: skip


def test_a_controller_raising_names_its_file_and_line(tmp_path: Path) -> None:
    res = _run(tmp_path, "Boom")
    line = _line_of(USER, 'raise ValueError("my bug")')
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    said = [ln for ln in res.stderr.splitlines() if "controller 'boom' failed" in ln]
    assert len(said) == 1 and f"ValueError: my bug (mine.py:{line})" in said[0], res.stderr
    record = Record.load(tmp_path / "r.npz")  # a run that fails still writes its record
    assert record.status == "error" and f"mine.py:{line}" in record.message


def test_debug_prints_the_whole_traceback(tmp_path: Path) -> None:
    res = _run(tmp_path, "Boom", "--debug")
    line = _line_of(USER, 'raise ValueError("my bug")')
    assert res.returncode == 1
    assert "Traceback (most recent call last)" in res.stderr
    assert f'mine.py", line {line}, in step' in res.stderr
    assert res.stderr.rstrip().endswith("ValueError: my bug")


def test_a_step_returning_none_breaks_the_contract_in_one_line(tmp_path: Path) -> None:
    res = _run(tmp_path, "Nothing")
    assert res.returncode == 1
    said = [ln for ln in res.stderr.splitlines() if "controller 'nothing'" in ln]
    assert len(said) == 1, res.stderr
    assert "must return a Command, it returned None" in said[0]
    assert f"Nothing.step at mine.py:{_line_of(USER, 'return None') - 1}" in said[0]
    assert "NoneType" not in res.stderr and "Traceback" not in res.stderr
    assert Record.load(tmp_path / "r.npz").status == "error"
