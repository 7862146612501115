"""Robots by name and roles overlays (issue 16): Bolt from example-robot-data."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control import RobotModel
from harpy_control.exceptions import MissingRoleError, RobotDescriptionError
from harpy_control.robot.library import erd_share, resolve_package_uri, robot_source
from harpy_control.robot.overlay import apply_overlay, load_overlay

ROOT = Path(__file__).resolve().parents[2]
BOLT_OVERLAY = ROOT / "harpy_control" / "robot" / "robots" / "bolt.toml"


@pytest.fixture(scope="module")
def bolt_urdf_text() -> str:
    return (erd_share() / "robots/bolt_description/robots/bolt.urdf").read_text()


@pytest.fixture(scope="module")
def bolt() -> RobotModel:
    return RobotModel.load(robot="bolt")


def test_bolt_mass_and_roles_match_its_urdf(bolt, bolt_urdf_text) -> None:
    # Independent of Pinocchio: the sum of the URDF's <mass> values, read as XML.
    root = ET.fromstring(bolt_urdf_text)
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert bolt.params.total_mass == pytest.approx(sum(masses), abs=1e-12)
    assert bolt.description.feet == ("FL_FOOT", "FR_FOOT")
    assert [leg.names for leg in bolt.description.legs] == [
        ("FL_HAA", "FL_HFE", "FL_KFE"),
        ("FR_HAA", "FR_HFE", "FR_KFE"),
    ]
    overlay = load_overlay(BOLT_OVERLAY)
    expected = np.array([t["position"] for t in overlay["thrusters"]])  # base CoM at its origin
    np.testing.assert_allclose(bolt.params.thruster_offsets, expected, atol=1e-12)
    np.testing.assert_allclose(bolt.params.thrust_limits, [13.0, 13.0])
    # Leg length from the joint origins: hip frontal -> hip sagittal -> knee -> foot.
    hfe = np.array([0, 0.0145, -0.0386])
    kfe = np.array([0, 0.0374, -0.2])
    ankle = np.array([0, 0.008, -0.2])
    reach = np.linalg.norm(kfe) + np.linalg.norm(ankle)
    assert bolt.params.legs[0].max_reach == pytest.approx(reach, abs=1e-12)
    np.testing.assert_allclose(bolt.params.legs[0].l2, hfe)


def test_the_overlay_is_kept_in_the_urdf_text(bolt) -> None:
    # The record holds robot.urdf_text: it must load again on its own, the same robot.
    again = RobotModel(bolt.urdf_text)
    assert again.params.total_mass == bolt.params.total_mass
    assert again.description == bolt.description


def test_bolt_meshes_resolve(bolt) -> None:
    uris = re.findall(r'filename="([^"]+\.stl)"', bolt.urdf_text)
    assert uris and all(resolve_package_uri(u) is not None for u in uris)
    assert resolve_package_uri("package://unknown-pkg/x.stl") is None


def _overlay(**changes) -> dict:
    data = load_overlay(BOLT_OVERLAY)
    for key, value in changes.items():
        data[key] = value
    return data


def _thrusters(**entry_changes) -> list[dict]:
    th = [dict(t) for t in load_overlay(BOLT_OVERLAY)["thrusters"]]
    for key, value in entry_changes.items():
        if value is None:
            del th[0][key]
        else:
            th[0][key] = value
    return th


@pytest.mark.parametrize(
    ("overlay", "words"),
    [
        (_overlay(thrusters=_thrusters(parent="no_such_link")), ("no_such_link", "not a link")),
        (_overlay(thrusters=_thrusters(max_force=None)), ("left thruster", "max_force")),
        (_overlay(thrusters=_thrusters(max_force=-3.0)), ("max_force", "not a positive")),
        (_overlay(thrusters=_thrusters(position=[0.0, 1.0])), ("position", "3 finite")),
        (
            _overlay(
                feet=[
                    {"side": "left", "frame": "FL_LOWER_LEG"},
                    {"side": "right", "frame": "FR_FOOT"},
                ]
            ),
            ("FL_LOWER_LEG", "not a leaf"),
        ),
        (
            _overlay(
                feet=[{"side": "left", "frame": "FL_TOE"}, {"side": "right", "frame": "FR_FOOT"}]
            ),
            ("FL_TOE", "not a link"),
        ),
        (_overlay(wheels=[]), ("unknown key", "wheels")),
        (
            _overlay(
                legs=[
                    {
                        "side": "left",
                        "hip_frontal": "FL_HAA",
                        "hip_sagittal": "FL_HFE",
                        "knee": "FL_KNEE",
                    },
                    load_overlay(BOLT_OVERLAY)["legs"][1],
                ]
            ),
            ("FL_KNEE", "not a joint"),
        ),
    ],
)
def test_a_wrong_overlay_is_one_line_naming_the_problem(bolt_urdf_text, overlay, words) -> None:
    with pytest.raises(MissingRoleError) as info:
        apply_overlay(bolt_urdf_text, overlay, "bad.toml")
    msg = str(info.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_an_overlay_on_a_urdf_with_roles_is_refused(urdf_text) -> None:
    with pytest.raises(RobotDescriptionError, match="already has a <harpy>"):
        apply_overlay(urdf_text, load_overlay(BOLT_OVERLAY))


def test_cli_check_robot_bolt_prints_its_parameters(tmp_path) -> None:
    proc = run_harpy("check", "--robot", "bolt", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert re.search(r"left foot frame\s+FL_FOOT", out)
    assert re.search(r"total mass \[kg\]\s+1\.2539", out)
    assert re.search(r"left thruster\s+left_thruster at .* max 13 N", out)
    assert "roles: all found" in out


def test_cli_wrong_overlay_and_unknown_robot_exit_2(tmp_path, bolt_urdf_text) -> None:
    urdf = tmp_path / "bolt.urdf"
    urdf.write_text(bolt_urdf_text)
    bad = tmp_path / "bad.toml"
    bad.write_text(BOLT_OVERLAY.read_text().replace('parent = "base_link"', 'parent = "torso"', 1))
    proc = run_harpy("check", str(urdf), "--roles", str(bad), cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "'torso' is not a link" in proc.stderr
    proc = run_harpy("check", "--robot", "atlas", cwd=tmp_path)
    assert proc.returncode == 2 and "unknown robot 'atlas'" in proc.stderr
    assert "bolt" in proc.stderr


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ('parent = "base_link"', 'parent = "torso"', ("'torso' is not a link",)),
        ("max_force = 13.0", "", ("left thruster has no max_force",)),
        ('frame = "FL_FOOT"', 'frame = "FL_LOWER_LEG"', ("'FL_LOWER_LEG' is not a leaf link",)),
    ],
)
def test_cli_run_with_a_wrong_overlay_exits_2_in_one_line(tmp_path, bolt_urdf_text, old, new,
                                                          words) -> None:  # fmt: skip
    urdf = tmp_path / "bolt.urdf"
    urdf.write_text(bolt_urdf_text)
    bad = tmp_path / "bad.toml"
    bad.write_text(BOLT_OVERLAY.read_text().replace(old, new, 1))
    for argv in (("check", str(urdf)), ("run", "stand", "--urdf", str(urdf), "--no-progress")):
        proc = run_harpy(*argv, "--roles", str(bad), cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert all(w in proc.stderr for w in words), proc.stderr


def test_robot_source_of_harpy_is_the_repository_urdf() -> None:
    assert robot_source("harpy").text == (ROOT / "urdf" / "harpy.urdf").read_text()


def test_bolt_replay_inlines_its_stl_meshes(bolt, tmp_path) -> None:
    from test_viz import decode_html

    from harpy_control.control.standing import StandingController
    from sim.loop.simulator import Simulator
    from viz.replay.html_export import export_html

    ctrl = StandingController()  # the paper's foot height, scaled to Bolt's legs
    sim = Simulator(bolt, [ctrl])
    q0 = bolt.configuration(base_position=(0, 0, 0.4), joints=ctrl.initial_posture(bolt))
    record = sim.run(q0, np.zeros(bolt.nv), 0.05)
    export_html(record, tmp_path / "b.html", fps=30)
    commands = decode_html(tmp_path / "b.html")
    meshes = {}
    for c in commands:
        if c["type"] == "set_object":
            for g in c["object"].get("geometries", []):
                if g.get("type") in ("_meshfile", "_meshfile_geometry"):
                    meshes[c["path"]] = g
    stl_files = set(re.findall(r'filename="[^"]*/([^/"]+\.stl)"', bolt.urdf_text))
    assert len(meshes) == 9  # body, 2 x (shoulder, upper leg, lower leg, foot), and none else
    assert all(g["format"] == "stl" for g in meshes.values())
    links = {p.split("/")[3] for p in meshes}
    assert links == {
        "base_link",
        "FL_SHOULDER",
        "FL_UPPER_LEG",
        "FL_LOWER_LEG",
        "FL_FOOT",
        "FR_SHOULDER",
        "FR_UPPER_LEG",
        "FR_LOWER_LEG",
        "FR_FOOT",
    }
    # The inlined bytes are the files' own.
    share = erd_share() / "robots/bolt_description/meshes/stl"
    body = next(g for p, g in meshes.items() if "/base_link/" in p)
    data = body["data"]
    data = getattr(data, "data", data)  # msgpack's ext type 0x12: raw bytes
    assert bytes(data) == (share / "bolt_body.stl").read_bytes()
    assert "bolt_body.stl" in stl_files
