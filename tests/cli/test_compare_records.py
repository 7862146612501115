"""tools/compare_records.py, the refactor's evidence: it finds a record that differs in one
bit of one array, or in its header, and only there; a moved module's class path and the
wall clock's figures are not differences."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("compare_records", ROOT / "tools/compare_records.py")
compare_records = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_records)


def _record(path: Path, q: np.ndarray, cls: str, wall_s: float, us: float) -> Path:
    header = {"status": "ok", "meta": {"wall_s": wall_s, "controllers": [{"class": cls}]}}
    np.savez(path, q=q, **{"signal/mpc_tick_us": np.array([us])}, __header__=json.dumps(header))
    return path


@pytest.fixture
def q() -> np.ndarray:
    return np.linspace(0.0, 1.0, 13)


def test_the_same_record_but_for_the_clock_and_a_moved_class_is_the_same(tmp_path, q) -> None:
    a = _record(tmp_path / "a.npz", q, "harpy_control.walking_controller:WalkingController", 1, 3)
    b = _record(tmp_path / "b.npz", q, "harpy_control.walking.controller:WalkingController", 2, 4)
    assert compare_records.differences(a, b) == []


def test_one_bit_of_one_array_is_a_difference(tmp_path, q) -> None:
    a = _record(tmp_path / "a.npz", q, "m:C", 1.0, 3.0)
    flipped = q.copy()
    flipped[5] = np.nextafter(flipped[5], 2.0)  # the next float: one bit
    b = _record(tmp_path / "b.npz", flipped, "m:C", 1.0, 3.0)
    assert compare_records.differences(a, b) == ["q"]
    c = _record(tmp_path / "c.npz", q, "other:C", 1.0, 3.0)
    assert compare_records.differences(a, c) == ["__header__"]
    d = _record(tmp_path / "d.npz", q.astype(np.float32), "m:C", 1.0, 3.0)
    assert compare_records.differences(a, d) == ["q (dtype or shape)"]


def test_compare_exits_1_naming_the_scenario_that_differs(tmp_path, q, capsys) -> None:
    for tree, last in (("x", 1.0), ("y", 1.5)):
        out = tmp_path / tree
        out.mkdir()
        _record(out / "walk.npz", q, "m:C", 1.0, 3.0)
        _record(out / "stand.npz", np.append(q[:-1], last), "m:C", 1.0, 3.0)
        (out / "exit_codes.json").write_text(json.dumps({"walk": 0, "stand": 0}))
    assert compare_records.compare(tmp_path / "x", tmp_path / "y") == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["stand: DIFFERS in q", "walk: the same record", "1 same, 1 differ"]
