"""A scenario file may start from another (``base``): the variant names what it changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from harpy_control.exceptions import ScenarioError
from sim.scenario.loader import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_a_variant_is_its_base_with_its_own_tables(tmp_path) -> None:
    (tmp_path / "v.toml").write_text(
        'base = "paper"\nname = "v"\nduration = 5.0\n[ground]\nmu_s = 0.8\n'
        "[[disturbances]]\nt = 1.0\nduration = 0.1\nforce = [0.0, 5.0, 0.0]\n"
    )
    paper, v = load_scenario("paper"), load_scenario(tmp_path / "v.toml")
    assert v.name == "v" and v.duration == 5.0
    assert v.ground.mu_s == 0.8 and v.ground.mu_c == paper.ground.mu_c  # merged, not replaced
    assert v.raw["controllers"] == paper.raw["controllers"]
    assert [b.name for b in v.terrain.boxes] == [b.name for b in paper.terrain.boxes]
    assert len(v.disturbances) == 1 and "base" not in v.raw


def test_the_campaign_scenario_loads() -> None:
    sc = load_scenario(ROOT / "bench" / "campaigns" / "paper_push.toml")
    assert sc.name == "paper_push" and len(sc.disturbances) == 1


def test_a_cycle_of_bases_and_a_bad_base_are_one_line(tmp_path) -> None:
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ScenarioError, match="cycle"):
        load_scenario(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('base = "nowhere"\n')
    with pytest.raises(ScenarioError, match="no scenario 'nowhere'"):
        load_scenario(tmp_path / "c.toml")
