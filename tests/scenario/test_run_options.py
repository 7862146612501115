"""What a new user hits first: the README's commands, and ``harpy run``'s options and
failures (each a one-line message, the documented exit code, the outputs still written)."""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
from pathlib import Path

import pytest
from conftest import ROOT, run_harpy

from harpy_control.control.registry import make_controller
from harpy_control.exceptions import ScenarioError
from harpy_control.io.record import Record
from sim.cli import build_parser
from sim.scenario.loader import load_scenario
from sim.scenario.options import parse_param, select_controllers

README = (ROOT / "README.md").read_text()

FAILING = """
from harpy_control.control.contract import Command, Controller


class FailsAtFirstTick(Controller):
    name = "fails_at_first_tick"
    rate_hz = 100.0

    def reset(self, robot, observation):
        pass

    def step(self, observation):
        raise RuntimeError("no command today")


class NoStep(Controller):
    name = "no_step"

    def reset(self, robot, observation):
        pass
"""


def readme_commands() -> list[str]:
    """Every concrete ``harpy``/``python -m`` command in the README (inline or in blocks),
    without the synopsis lines (those hold ``[...]`` and upper-case placeholders)."""
    found = re.findall(r"`((?:harpy|python -m) [^`]+)`", README)
    for block in re.findall(r"```sh\n(.*?)```", README, flags=re.S):
        block = block.replace("\\\n", " ")  # a command continued over lines is one
        found += [ln for ln in block.splitlines() if ln.startswith(("harpy ", "python -m "))]
    found += [
        ln.strip().split("  #")[0]
        for ln in README.splitlines()
        if ln.startswith("    harpy ") or ln.startswith("    python -m ")
    ]
    return [c.strip() for c in found if "[" not in c and not re.search(r"\b[A-Z]{3,}\b", c)]


def test_the_readme_activates_its_environment_before_any_bare_command() -> None:
    """After the two set-up lines, ``harpy`` and ``python`` are the venv's: the README says
    to activate it before the first command that needs it."""
    activate = README.index(". .venv/bin/activate")
    bare = [m.start() for m in re.finditer(r"(?<![/\w.])(harpy|python) ", README)]
    assert bare and activate < min(bare), README[min(bare) - 200 : min(bare) + 50]


def test_every_harpy_command_in_the_readme_parses() -> None:
    commands = readme_commands()
    harpy = [c for c in commands if c.startswith("harpy ")]
    assert len(harpy) >= 8
    parser = build_parser()
    for command in harpy:
        args = shlex.split(command)[1:]
        try:
            parser.parse_args(args)
        except SystemExit as exc:  # argparse's error exit
            pytest.fail(f"README command does not parse: {command} ({exc})")
    for command in (c for c in commands if c.startswith("python -m ")):
        module = shlex.split(command)[2]
        assert importlib.util.find_spec(module) is not None, command


# ------------------------------------------------------------------ --controller, --param
def test_a_controller_the_scenario_names_keeps_its_parameters() -> None:
    walk = load_scenario("walk")
    own = walk.controllers[0]
    frontal = walk.controllers[1]
    assert frontal.spec == "frontal_stabilizer" and frontal.params  # walk.toml tunes its yaw
    chosen = select_controllers(walk, [own.spec, "frontal_stabilizer", "standing_pd"], None)
    assert chosen.controllers[0].params == own.params and own.params
    assert chosen.controllers[1].params == frontal.params
    assert chosen.controllers[2].params == {}  # not in the scenario: its own defaults
    assert chosen.raw["controllers"][0] == {"spec": own.spec, "params": own.params}


def test_param_sets_one_parameter_by_spec_or_registered_name() -> None:
    walk = load_scenario("walk")
    spec = walk.controllers[0].spec
    chosen = select_controllers(walk, None, [f"{spec}.steps=4", f"{spec}.mu=0.5"])
    assert chosen.controllers[0].params["steps"] == 4
    assert chosen.controllers[0].params["mu"] == 0.5
    assert chosen.controllers[0].build().steps == 4
    assert parse_param("walking.finish=together") == ("walking", "finish", "together")
    assert parse_param("a.b.c=[1, 2.5]") == ("a.b", "c", [1, 2.5])
    with pytest.raises(ScenarioError, match="has no controller 'nosuch'"):
        select_controllers(walk, None, ["nosuch.steps=4"])
    for bad in ("steps=4", "walking.=4", "walking.steps"):
        with pytest.raises(Exception, match="NAME.KEY=VALUE"):
            parse_param(bad)


def test_a_mistyped_parameter_is_named_and_the_valid_ones_listed() -> None:
    with pytest.raises(ScenarioError) as info:
        make_controller("walking", {"stpes": 3})
    message = str(info.value)
    assert "unknown parameter(s) ['stpes']" in message and "'steps'" in message.split(";")[1]


@pytest.mark.parametrize("value", [-3, 2.5, True, "4"])
def test_integer_parameters_refuse_non_integers_and_negatives(value) -> None:
    with pytest.raises(ScenarioError, match="steps = .* must be a whole number >= 0"):
        make_controller("walking", {"steps": value})
    assert make_controller("walking", {"steps": 0}).steps == 0


# ------------------------------------------------------------------ through the CLI
def one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr
    assert len(lines) == 1, stderr
    return lines[0]


@pytest.mark.parametrize("when", ["step", "reset"])
def test_a_controller_failing_at_once_is_one_line_exit_1_with_every_output(
    tmp_path: Path, when: str
) -> None:
    source = FAILING
    if when == "reset":
        source = source.replace(
            "        pass\n\n    def step", "        raise KeyError('x')\n\n    def step", 1
        )
    (tmp_path / "failing.py").write_text(source)
    proc = run_harpy(
        "run", "stand", "--duration", "0.5", "--controller", "failing.py:FailsAtFirstTick",
        "--log", "r.npz", "--metrics", "m.json", "--plot", "p.png", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    line = one_error_line(proc.stderr)
    assert "fails_at_first_tick" in line and ("in reset" in line) == (when == "reset")
    assert Record.load(tmp_path / "r.npz").status == "error"
    assert json.loads((tmp_path / "m.json").read_text())["status"] == "error"
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_controller_class_without_step_is_one_line_exit_2(tmp_path: Path) -> None:
    (tmp_path / "failing.py").write_text(FAILING)
    proc = run_harpy("run", "stand", "--controller", "failing.py:NoStep", cwd=tmp_path)
    assert proc.returncode == 2
    line = one_error_line(proc.stderr)
    assert line.startswith("harpy: error:") and "does not implement step" in line


@pytest.mark.parametrize(
    ("flag", "path", "needle"),
    [
        ("--metrics", "missing/m.json", "cannot write metrics 'missing/m.json': no directory"),
        ("--log", "missing/r.npz", "cannot write record"),
        ("--html", ".", "it is a directory"),
        ("--plot", "p.jpg", "unknown suffix '.jpg'"),
    ],
)
def test_output_paths_are_checked_before_simulating(tmp_path, flag, path, needle) -> None:
    """A 10-minute run that would fail at its end fails at once instead (nothing written)."""
    proc = run_harpy("run", "stand", "--duration", "600", flag, path, cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    assert needle in one_error_line(proc.stderr)
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def short_record(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plots")
    proc = run_harpy("run", "stand", "--duration", "0.2", "--log", "r.npz", cwd=out)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize(
    ("suffix", "magic"), [(".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")]
)
def test_plot_writes_the_format_its_suffix_names(short_record: Path, suffix, magic) -> None:
    name = f"fig{suffix.upper() if suffix == '.pdf' else suffix}"  # the suffix's case is free
    proc = run_harpy("replay", "r.npz", "--plot", name, cwd=short_record)
    assert proc.returncode == 0, proc.stderr
    data = (short_record / name).read_bytes()
    assert data.startswith(magic)
    if suffix == ".svg":
        assert b"<svg" in data[:2000]
    again = run_harpy("replay", "r.npz", "--plot", f"again{suffix}", cwd=short_record)
    assert again.returncode == 0
    if suffix != ".png":  # no creation date: the same record, the same bytes
        assert (short_record / f"again{suffix}").read_bytes() == data
