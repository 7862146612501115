"""Plans the robot can fly, or none (issue 30): where no jump within the thrust limits clears
a box from where the robot lifts off, it stops there and the run ends ``refused`` (exit 4),
naming the box and what it would need; it never flies a plan it knows it cannot fly, nor
falls back to fixed values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control.io.record import Record

PAPER_BOX_AT = """
base = "paper"
name = "paper_box_{x}"
[[terrain.boxes]]
name = "box_1"
center = [{x}, 0.0, 0.125]
size = [0.3, 0.6, 0.25]
[[terrain.boxes]]
name = "box_2"
center = [3.85, 0.0, 0.05]
size = [0.3, 0.6, 0.10]
"""


def _run(tmp_path: Path, text: str) -> tuple[int, str, dict, Record]:
    (tmp_path / "s.toml").write_text(text)
    proc = run_harpy(
        "run", "s.toml", "--metrics", "m.json", "--log", "r.npz", "--no-progress", cwd=tmp_path
    )  # fmt: skip
    m = json.loads((tmp_path / "m.json").read_text())
    return proc.returncode, proc.stderr, m, Record.load(tmp_path / "r.npz")


def _flights(record: Record) -> int:
    if "flight" not in record.mode_names:
        return 0
    flight = record["mode"] == record.mode_names.index("flight")
    return int(np.count_nonzero(flight[1:] & ~flight[:-1]) + flight[0])


def _cleared_or_refused(code: int, stderr: str, m: dict, record: Record) -> None:
    """The done-when of each of the issue's rows: every box cleared with no contact, or
    the run ends ``refused`` before the box it cannot clear; never a fall, never a
    contact, and a refusal is one line naming the box and what it would need."""
    assert code in (0, 3, 4), stderr
    assert not m["fell"] and m["obstacle_contacts"] == 0, m["issues"]
    assert all(gap > 0.0 for gap in m["box_clearance_m"].values()), m["box_clearance_m"]
    if code == 4:
        lines = stderr.strip().splitlines()
        assert m["status"] == "refused" and len(lines) == 1 and "refused" in lines[0]
        assert "the robot stops at x =" in lines[0] and "N of thrust" in lines[0]
        # it refused before the box: no flight planned and refused
        assert _flights(record) < 2
    else:
        assert _flights(record) == 2 and m["jumps"] == 2


@pytest.mark.parametrize("x", [1.0, 0.9])
def test_box_1_moved_nearer_is_cleared_or_refused(tmp_path: Path, x: float) -> None:
    """box_1 moved to x = 1.0 (it used to fly a plan it could not: fell, tilt 75 deg) and
    to x = 0.9 (it used to fall back to the paper's a, b and land on the box): the walk
    before the jump is shaped to end where a plan clears the box from, or the run is
    refused there."""
    _cleared_or_refused(*_run(tmp_path, PAPER_BOX_AT.format(x=x)))


TOO_TALL = PAPER_BOX_AT.format(x=1.3).replace(
    "center = [1.3, 0.0, 0.125]\nsize = [0.3, 0.6, 0.25]",
    "center = [1.3, 0.0, 0.40]\nsize = [0.3, 0.6, 0.80]",
)


def test_a_box_no_plan_clears_is_refused_before_it(tmp_path: Path) -> None:
    """box_1 0.8 m tall: no plan within the thrust limits clears it. Refused before the
    run where no lift-off in front of it clears it (exit 2: the scenario asks for what
    the robot cannot do), else where the walk ends (exit 4): one line naming box_1 and the
    thrust it would need; no fall, no contact, no flight."""
    assert "size = [0.3, 0.6, 0.80]" in TOO_TALL
    (tmp_path / "s.toml").write_text(TOO_TALL)
    proc = run_harpy(
        "run", "s.toml", "--metrics", "m.json", "--log", "r.npz", "--no-progress", cwd=tmp_path
    )  # fmt: skip
    # refused before the run (no lift-off in front of it clears it: bad input, exit 2), or
    # at the lift-off the walk reached (exit 4)
    assert proc.returncode in (2, 4), proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "'box_1'" in lines[0] and "N of thrust" in lines[0]
    if proc.returncode == 4:
        m = json.loads((tmp_path / "m.json").read_text())
        record = Record.load(tmp_path / "r.npz")
        _cleared_or_refused(proc.returncode, proc.stderr, m, record)
        assert _flights(record) == 0


FIRST_WALK_OF_FIVE = """
base = "paper"
name = "paper_walk5"
[[controllers]]
spec = "supervisor"
[controllers.params]
cycle_period = 0.75
schedule = [
    { mode = "walk", steps = 5 },
    { mode = "stand", cycles = 1 },
    { mode = "jump", over = "box_1", cycles = 2 },
    { mode = "walk", steps = 3 },
]
walking = { finish = "together", erg = true, mu = 0.45, min_load_fraction = 0.25 }
jump = { t_recover = 0.35 }
[[controllers]]
spec = "frontal_stabilizer"
"""

TALL_BOX_2_IN_THE_WALK = PAPER_BOX_AT.format(x=1.3).replace(
    "center = [3.85, 0.0, 0.05]\nsize = [0.3, 0.6, 0.10]",
    "center = [2.9, 0.0, 0.10]\nsize = [0.3, 0.6, 0.20]",
)


def test_a_first_walk_of_five_steps_toward_box_1_clears_it_or_is_refused(tmp_path: Path) -> None:
    """The issue's first walk of 5 steps toward box_1 (it used to walk into the box and
    fall, 14 box contacts): the walk is shaped (or stops short) so that it never reaches
    the box; then the jump clears it, or the run is refused before it."""
    code, stderr, m, record = _run(tmp_path, FIRST_WALK_OF_FIVE)
    assert code in (0, 3, 4), stderr
    assert not m["fell"] and m["obstacle_contacts"] == 0
    if code != 4:
        assert _flights(record) == 1 and m["box_clearance_m"]["box_1"] > 0.0


def test_a_tall_box_in_the_second_walk_is_cleared_or_refused(tmp_path: Path) -> None:
    """box_2 0.20 m tall at x = 2.9, in the second walk's path (the walk used to run into
    it: 2 contacts, status ok): the second walk ends where the jump over it lifts off, or
    stops short of it and the run is refused there."""
    assert "center = [2.9, 0.0, 0.10]" in TALL_BOX_2_IN_THE_WALK
    _cleared_or_refused(*_run(tmp_path, TALL_BOX_2_IN_THE_WALK))
