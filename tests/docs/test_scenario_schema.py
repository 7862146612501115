"""The scenario TOML's JSON schema (``docs/scenario.schema.json``) says what the loader
accepts: its keys are the loader's, table by table (read from the loader's own refusal of an
unknown key, which lists the allowed ones), every built-in scenario validates against it,
and it refuses what the loader refuses for a key's type or bounds."""

from __future__ import annotations

import ast
import copy
import json
import re
import tomllib
from typing import Any

import jsonschema
import pytest
from conftest import ROOT

from harpy_control.exceptions import ScenarioError
from sim.scenario.loader import SCENARIO_DIR, parse_scenario

SCHEMA = json.loads((ROOT / "docs" / "scenario.schema.json").read_text(encoding="utf-8"))
MINIMAL = {"controllers": [{"spec": "standing_pd"}]}

#: Where each table sits: a scenario with an unknown key there, and the schema's table.
TABLES: dict[str, tuple[dict[str, Any], list[str]]] = {
    "top level": ({}, []),
    "initial": ({"initial": {}}, ["initial"]),
    "ground": ({"ground": {}}, ["ground"]),
    "terrain": ({"terrain": {}}, ["terrain"]),
    "box": ({"terrain": {"boxes": [{"center": [1, 0, 0.1], "size": [1, 1, 0.2]}]}},
            ["terrain", "boxes", "items"]),
    "patch": ({"terrain": {"patches": [{"x": [0, 1], "y": [0, 1], "mu_s": 0.5, "mu_c": 0.4}]}},
              ["terrain", "patches", "items"]),
    "plot": ({"plot": {}}, ["plot"]),
    "controller": ({}, ["controllers", "items"]),
    "disturbance": ({"disturbances": [{"t": 1.0, "duration": 0.1, "force": [1, 0, 0]}]},
                    ["disturbances", "items"]),
    "fault": ({"faults": [{"thruster": "left", "t": 1.0, "scale": 0.0}]}, ["faults", "items"]),
    "noise": ({"noise": {}}, ["noise"]),
}  # fmt: skip


def _schema_at(path: list[str]) -> dict[str, Any]:
    node = SCHEMA
    for key in path:
        node = node[key] if key == "items" else node["properties"][key]
    return node


def _with_unknown_key(extra: dict[str, Any], path: list[str]) -> dict[str, Any]:
    raw = {**copy.deepcopy(MINIMAL), **copy.deepcopy(extra)}
    node: Any = raw
    for key in path:
        node = node[0] if key == "items" else node[key]
    node["zz_unknown"] = 1
    return raw


def test_the_schema_is_a_valid_json_schema() -> None:
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


@pytest.mark.parametrize("table", TABLES)
def test_the_schema_allows_exactly_the_loaders_keys(table: str) -> None:
    extra, path = TABLES[table]
    raw = _with_unknown_key(extra, path)
    with pytest.raises(ScenarioError, match="zz_unknown") as info:
        parse_scenario(raw)
    allowed = set(ast.literal_eval(re.search(r"allowed: (\[.*?\])", str(info.value)).group(1)))
    node = _schema_at(path)
    assert node.get("additionalProperties") is False
    keys = set(node["properties"])
    if table == "top level":
        keys.discard("base")  # read (and merged) before the loader sees the tables
    assert keys == allowed
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(raw, SCHEMA)


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_builtin_scenario_validates(path) -> None:
    jsonschema.validate(tomllib.loads(path.read_text(encoding="utf-8")), SCHEMA)


@pytest.mark.parametrize(
    "change",
    [
        {"duration": -1.0},
        {"dt": 0.02},
        {"seed": -1},
        {"seed": True},
        {"initial": {"posture": "sitting"}},
        {"initial": {"base_xy": [0.0]}},
        {"ground": {"mu_s": "high"}},
        {"terrain": {"boxes": [{"center": [0, 0, 0]}]}},
        {"plot": {"window": [1.0]}},
        {"controllers": []},
        {"controllers": [{"spec": ""}]},
        {"disturbances": [{"t": 0.0, "duration": 0.0, "force": [1, 0, 0]}]},
        {"faults": [{"thruster": True, "t": 0.0, "scale": 0.0}]},
        {"noise": {"joint_rate": -0.1}},
    ],
    ids=lambda c: json.dumps(c),
)
def test_what_the_loader_refuses_the_schema_refuses(change: dict[str, Any]) -> None:
    raw = {**copy.deepcopy(MINIMAL), **change}
    with pytest.raises(ScenarioError):
        parse_scenario(raw)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(raw, SCHEMA)
