"""``harpy list`` and ``harpy params`` print what the code defines: the registry's
controllers, the built-in scenarios, the named robots, and a controller's parameters with
the defaults of its dataclass and the units of its docstring."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from conftest import run_harpy

from harpy_control.control.parameter_docs import docstring_entries, units_in
from harpy_control.control.registry import available_controllers
from harpy_control.robot.library import available_robots
from harpy_control.walking.params import WalkingParams
from sim.catalog import parameter_rows
from sim.scenario.loader import builtin_scenario_names


def _first_column(text: str) -> list[str]:
    return [line.split()[0] for line in text.splitlines() if line.strip()]


@pytest.mark.parametrize(
    ("what", "names"),
    [
        ("controllers", lambda: sorted(available_controllers())),
        ("scenarios", builtin_scenario_names),
        ("robots", available_robots),
    ],
)
def test_harpy_list_prints_what_the_code_defines(tmp_path: Path, what, names) -> None:
    res = run_harpy("list", what, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert _first_column(res.stdout) == list(names())


def test_harpy_list_controllers_names_each_class(tmp_path: Path) -> None:
    res = run_harpy("list", "controllers", cwd=tmp_path)
    for name, cls in available_controllers().items():
        line = next(ln for ln in res.stdout.splitlines() if ln.split()[0] == name)
        assert f"{cls.__module__}:{cls.__qualname__}" in line


def test_harpy_params_walking_prints_every_field_with_its_default(tmp_path: Path) -> None:
    res = run_harpy("params", "walking", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()[1:]  # under the header
    fields = dataclasses.fields(WalkingParams)
    assert [ln.split()[0] for ln in lines] == [f.name for f in fields]
    for f, line in zip(fields, lines, strict=True):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        shown = f'"{default}"' if isinstance(default, str) else repr(default)
        assert line.split(None, 1)[1].startswith(shown), (f.name, line)
    rows = {r[0]: r for r in parameter_rows("walking")}
    assert rows["period"][2] == "s" and rows["kp"][2] == "N m/rad"
    assert rows["vlip_kp"][2] == "1/s^2" and rows["descent_rate"][2] == "m/s"
    assert rows["min_load_fraction"][2] == "-"  # "[0, 0.5]" is a range, not a unit


def test_harpy_params_with_a_robot_marks_its_tuned_values(tmp_path: Path) -> None:
    from harpy_control.control.tuning import robot_params

    tuned = robot_params("harpy").params["walking"]
    rows = {r[0]: r for r in parameter_rows("walking", robot="harpy")}
    assert tuned and all(rows[k][1].endswith(" *") for k in tuned)
    assert all(not r[1].endswith(" *") for k, r in rows.items() if k not in tuned)


@pytest.mark.parametrize(
    ("args", "needle"),
    [(("params", "nope"), "no controller named 'nope'"), (("list", "nope"), "invalid choice")],
)
def test_a_bad_name_exits_2_with_one_line(tmp_path: Path, args, needle) -> None:
    res = run_harpy(*args, cwd=tmp_path)
    assert res.returncode == 2
    assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.stderr


def test_the_docstring_reader() -> None:
    doc = """Something.

    Args:
        gain: A gain [N m/rad], given
            over two lines.
        rate_hz (float): Its rate [Hz].
        fraction: In [0, 1].

    Raises:
        ValueError: never [s].
    """
    entries = docstring_entries(doc)
    assert entries == {
        "gain": "A gain [N m/rad], given over two lines.",
        "rate_hz": "Its rate [Hz].",
        "fraction": "In [0, 1].",
    }
    assert units_in(entries["gain"]) == "N m/rad" and units_in(entries["fraction"]) == ""
    assert units_in("from ``t`` [s] on, by [m] and [s]") == "s, m"
