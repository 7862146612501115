"""The README's tables say what the tree holds: every built-in scenario with its own
description, every robot by name; the README stays a page a user reads (at most 200 lines),
and each page it links to exists."""

from __future__ import annotations

import re
import tomllib

from conftest import ROOT

from harpy_control.robot.library import available_robots
from sim.scenario.loader import SCENARIO_DIR, builtin_scenario_names

README = (ROOT / "README.md").read_text(encoding="utf-8")


def _table_after(marker: str) -> list[list[str]]:
    """The rows of the Markdown table that follows ``marker``, header and rule left out."""
    lines = README.split(marker, 1)[1].strip().splitlines()
    rows = []
    for line in lines[2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def test_the_readme_is_at_most_200_lines() -> None:
    assert len(README.splitlines()) <= 200


def test_the_scenario_table_lists_every_builtin_scenario_with_its_description() -> None:
    rows = _table_after("<!-- table:scenarios -->")
    assert [r[0] for r in rows] == [f"`{n}`" for n in builtin_scenario_names()]
    for name, text in ((r[0].strip("`"), r[1]) for r in rows):
        raw = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8"))
        assert text == raw["description"], name


def test_the_robot_table_lists_every_robot_by_name_and_its_files_exist() -> None:
    rows = _table_after("<!-- table:robots -->")
    assert sorted(r[0].strip("`") for r in rows) == available_robots()
    for row in rows:
        for path in re.findall(r"`([\w/]+\.(?:toml|urdf))`", " ".join(row[1:])):
            assert (ROOT / path).is_file(), path


def test_every_local_link_of_the_readme_exists() -> None:
    targets = re.findall(r"\]\((?!https?:)([^)#]+)", README)
    assert targets
    assert [t for t in targets if not (ROOT / t).exists()] == []
