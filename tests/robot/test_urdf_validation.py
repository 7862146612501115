"""Bad robot files: each kind gives its own HarpyError subclass, naming element and problem.

Every bad URDF is the real ``urdf/harpy.urdf`` with exactly one textual edit, so a test fails
if the validator stops catching that one thing (and not because the file is otherwise odd).
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy

import harpy_control.robot.urdf_validation as urdf_validation
from harpy_control.exceptions import (
    HarpyError,
    InertiaError,
    JointAxisError,
    MissingRoleError,
    RobotDescriptionError,
    UnsafeXMLError,
    URDFParseError,
)
from harpy_control.robot.model import DEFAULT_URDF, RobotModel

URDF_PATH = Path(__file__).resolve().parents[2] / "urdf" / "harpy.urdf"


# --------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def urdf_text() -> str:
    return URDF_PATH.read_text(encoding="utf-8")


def replace_once(text: str, old: str, new: str) -> str:
    """Replace the single occurrence of ``old``; fail loudly if it is absent or repeated."""
    assert text.count(old) == 1, f"expected exactly one {old!r} in the URDF"
    return text.replace(old, new)


def edit_element(text: str, tag: str, name: str, old: str, new: str) -> str:
    """Replace ``old`` by ``new`` inside the ``<tag name="name" ...>...</tag>`` block only."""
    start = text.index(f'<{tag} name="{name}"')
    end = text.index(f"</{tag}>", start)
    block = text[start:end]
    assert block.count(old) == 1, f"expected exactly one {old!r} in {tag} '{name}'"
    return text[:start] + block.replace(old, new) + text[end:]


def remove_between(text: str, start_marker: str, end_marker: str, after: int = 0) -> str:
    """Delete from ``start_marker`` up to and including ``end_marker`` (first after ``after``)."""
    start = text.index(start_marker, after)
    end = text.index(end_marker, start) + len(end_marker)
    return text[:start] + text[end:]


def load_error(text: str, kind: type[HarpyError]) -> str:
    """Load ``text`` and return the message of the error, checking its exact class."""
    with pytest.raises(HarpyError) as info:
        RobotModel.load(text)
    assert type(info.value) is kind, f"{type(info.value).__name__}: {info.value}"
    return str(info.value)


# --------------------------------------------------------------------------- the good file
def test_good_file_loads(urdf_text: str) -> None:
    robot = RobotModel.load(urdf_text)
    assert robot.params.total_mass == pytest.approx(4.1, abs=1e-12)
    assert robot.description.feet == ("left_foot", "right_foot")
    assert robot.description.thruster_frames == ("left_thruster", "right_thruster")
    assert robot.nq == 13 and robot.nv == 12


def _assert_same(a: object, b: object, where: str) -> None:
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for field in dataclasses.fields(a):
            _assert_same(getattr(a, field.name), getattr(b, field.name), f"{where}.{field.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, tuple | list):
        assert isinstance(b, tuple | list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def test_string_and_path_give_the_same_robot(urdf_text: str) -> None:
    from_path = RobotModel.load(URDF_PATH)
    from_str_path = RobotModel.load(str(URDF_PATH))
    from_text = RobotModel.load(urdf_text)
    default = RobotModel.load()
    assert from_text.origin == "<string>"
    assert from_path.origin == str(URDF_PATH)
    assert Path(DEFAULT_URDF) == URDF_PATH
    for other in (from_str_path, from_text, default):
        _assert_same(from_path.params, other.params, "params")
        _assert_same(from_path.description, other.description, "description")
        assert other.urdf_text == urdf_text


# --------------------------------------------------------------------------- inertia
def test_negative_mass_names_the_link(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "link", "left_thigh", '<mass value="0.5"/>', '<mass value="-0.5"/>'
    )
    msg = load_error(bad, InertiaError)
    assert "left_thigh" in msg and "mass" in msg and "-0.5" in msg and "not positive" in msg


def test_zero_mass_names_the_link(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "left_shank", '<mass value="0.05"/>', '<mass value="0"/>')
    msg = load_error(bad, InertiaError)
    assert "left_shank" in msg and "not positive" in msg


def test_moving_link_without_inertial_block(urdf_text: str) -> None:
    # left_hip keeps its visual but loses <inertial>: it is moved by a joint yet massless.
    start = urdf_text.index('<link name="left_hip">')
    bad = remove_between(urdf_text, "<inertial>", "</inertial>", after=start)
    assert bad.count("<inertial>") == urdf_text.count("<inertial>") - 1
    msg = load_error(bad, InertiaError)
    assert "left_hip" in msg and "left_hip_frontal" in msg and "no mass" in msg


def test_massless_link_welded_to_a_moving_body_is_fine(urdf_text: str) -> None:
    # The feet and thrusters carry no <inertial> (welded to massive links): accepted.
    foot = urdf_text[urdf_text.index('<link name="left_foot">') :]
    assert "<inertial>" not in foot[: foot.index("</link>")]
    RobotModel.load(urdf_text)
    # Without the shank's mass the knee moves shank + welded foot: no mass at all.
    start = urdf_text.index('<link name="right_shank">')
    bad = remove_between(urdf_text, "<inertial>", "</inertial>", after=start)
    msg = load_error(bad, InertiaError)
    assert "right_shank" in msg and "right_knee" in msg


def test_inertia_not_positive_definite(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "right_hip", 'ixx="1e-4"', 'ixx="-1e-4"')
    msg = load_error(bad, InertiaError)
    assert "right_hip" in msg and "positive definite" in msg


def test_inertia_singular_is_not_positive_definite(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "torso", 'izz="1e-3"', 'izz="0"')
    msg = load_error(bad, InertiaError)
    assert "torso" in msg and "positive definite" in msg


def test_inertia_off_diagonal_breaks_positive_definiteness(urdf_text: str) -> None:
    # Diagonal fine, but ixy = 2e-4 > sqrt(ixx iyy) = 1e-4 gives a negative principal moment.
    bad = edit_element(urdf_text, "link", "left_thigh", 'ixy="0"', 'ixy="2e-4"')
    msg = load_error(bad, InertiaError)
    assert "left_thigh" in msg and "positive definite" in msg


def test_inertia_violates_triangle_inequality(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "left_hip", 'izz="1e-4"', 'izz="1e-3"')
    msg = load_error(bad, InertiaError)
    assert "left_hip" in msg and "triangle inequality" in msg


def test_flat_plate_inertia_on_the_triangle_boundary_is_accepted(urdf_text: str) -> None:
    # I1 + I2 = I3 exactly (a flat plate) is physical and must not be refused.
    plate = edit_element(urdf_text, "link", "left_hip", 'izz="1e-4"', 'izz="2e-4"')
    RobotModel.load(plate)


def test_inertia_value_not_a_number(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "torso", 'ixx="1e-3"', 'ixx="heavy"')
    msg = load_error(bad, URDFParseError)
    assert "torso" in msg and "ixx" in msg and "heavy" in msg


# --------------------------------------------------------------------------- joints and roles
def test_non_unit_joint_axis_names_the_joint(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "left_hip_frontal", '<axis xyz="1 0 0"/>', '<axis xyz="1 1 0"/>'
    )
    msg = load_error(bad, JointAxisError)
    assert "left_hip_frontal" in msg and "unit" in msg and "1.41421" in msg


def test_zero_joint_axis(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "right_hip_sagittal", '<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'
    )
    msg = load_error(bad, JointAxisError)
    assert "right_hip_sagittal" in msg and "unit" in msg


def test_knee_about_x_is_the_wrong_axis(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "left_knee", '<axis xyz="0 1 0"/>', '<axis xyz="1 0 0"/>'
    )
    msg = load_error(bad, JointAxisError)
    assert "left_knee" in msg and "knee" in msg and "expected y" in msg


def test_hip_frontal_about_y_is_the_wrong_axis(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "right_hip_frontal", '<axis xyz="1 0 0"/>', '<axis xyz="0 1 0"/>'
    )
    msg = load_error(bad, JointAxisError)
    assert "right_hip_frontal" in msg and "expected x" in msg


def test_reversed_leg_axis_is_accepted(urdf_text: str) -> None:
    # -y is still "about y": the role accepts either sign.
    ok = edit_element(
        urdf_text, "joint", "left_knee", '<axis xyz="0 1 0"/>', '<axis xyz="0 -1 0"/>'
    )
    RobotModel.load(ok)


def test_leg_joint_of_the_wrong_type(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text,
        '<joint name="right_knee" type="revolute">',
        '<joint name="right_knee" type="continuous">',
    )
    msg = load_error(bad, JointAxisError)
    assert "right_knee" in msg and "continuous" in msg and "revolute" in msg


def test_missing_foot_frame_names_it(urdf_text: str) -> None:
    # The link (and the joint holding it) is renamed, the <harpy> role still says left_foot.
    bad = replace_once(urdf_text, '<link name="left_foot">', '<link name="left_toe">')
    bad = replace_once(bad, '<child link="left_foot"/>', '<child link="left_toe"/>')
    msg = load_error(bad, MissingRoleError)
    assert "'left_foot'" in msg and "foot" in msg and "not a link" in msg


def test_missing_thruster_frame_names_it(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text,
        '<thruster side="right" frame="right_thruster"',
        '<thruster side="right" frame="right_jet"',
    )
    msg = load_error(bad, MissingRoleError)
    assert "'right_jet'" in msg and "thruster" in msg


def test_missing_leg_joint_names_it(urdf_text: str) -> None:
    bad = replace_once(urdf_text, 'knee="left_knee"', 'knee="left_elbow"')
    msg = load_error(bad, MissingRoleError)
    assert "'left_elbow'" in msg and "knee" in msg


def test_missing_harpy_element(urdf_text: str) -> None:
    # (the header comment mentions "<harpy>" too: cut the element inside <robot>)
    bad = remove_between(urdf_text, "<harpy>", "</harpy>", after=urdf_text.index("<robot "))
    assert "<foot " not in bad and "</harpy>" not in bad
    msg = load_error(bad, MissingRoleError)
    assert "<harpy>" in msg


def test_missing_foot_role_for_one_side(urdf_text: str) -> None:
    bad = replace_once(urdf_text, '<foot side="right" frame="right_foot"/>', "")
    msg = load_error(bad, MissingRoleError)
    assert "foot" in msg and "right" in msg


@pytest.mark.parametrize("value", ["0", "-40.0", "nan", "inf"])
def test_thruster_max_force_not_positive(urdf_text: str, value: str) -> None:
    bad = replace_once(
        urdf_text,
        '<thruster side="left" frame="left_thruster" max_force="40.0"',
        f'<thruster side="left" frame="left_thruster" max_force="{value}"',
    )
    msg = load_error(bad, URDFParseError)
    assert "left thruster" in msg and "max_force" in msg and value in msg


def test_thruster_max_force_not_a_number(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text,
        '<thruster side="right" frame="right_thruster" max_force="40.0"',
        '<thruster side="right" frame="right_thruster" max_force="lots"',
    )
    msg = load_error(bad, URDFParseError)
    assert "right thruster" in msg and "'lots'" in msg


def test_joint_limit_lower_above_upper(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "left_knee", 'lower="0.35" upper="2.6"', 'lower="2.6" upper="0.35"'
    )
    msg = load_error(bad, URDFParseError)
    assert "left_knee" in msg and "lower" in msg


# --------------------------------------------------------------------------- unsafe XML
_LOL_LEVELS = 10


def _billion_laughs(urdf_text: str) -> str:
    lines = ["<!DOCTYPE robot [", '  <!ENTITY lol0 "lol">']
    for i in range(1, _LOL_LEVELS):
        lines.append(f'  <!ENTITY lol{i} "' + f"&lol{i - 1};" * 10 + '">')
    lines.append("]>")
    dtd = "\n".join(lines)
    text = replace_once(urdf_text, '<?xml version="1.0"?>', '<?xml version="1.0"?>\n' + dtd)
    return replace_once(text, '<robot name="harpy">', f'<robot name="&lol{_LOL_LEVELS - 1};">')


def _external_entity(urdf_text: str) -> str:
    dtd = '<!DOCTYPE robot [\n  <!ENTITY xxe SYSTEM "file:///etc/passwd">\n]>'
    text = replace_once(urdf_text, '<?xml version="1.0"?>', '<?xml version="1.0"?>\n' + dtd)
    return replace_once(text, '<robot name="harpy">', '<robot name="&xxe;">')


def _bare_entity(urdf_text: str) -> str:
    # An ENTITY declaration without a DOCTYPE around it.
    return replace_once(
        urdf_text, '<?xml version="1.0"?>', '<?xml version="1.0"?>\n<!ENTITY evil "x">'
    )


@pytest.fixture
def no_parsing(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Make every parser fail the test if it is reached: the refusal must come first."""
    calls: list[str] = []

    def refuse(name: str):
        def _called(*args: object, **kwargs: object) -> None:
            calls.append(name)
            raise AssertionError(f"{name} was called on unsafe XML")

        return _called

    import pinocchio as pin

    monkeypatch.setattr(urdf_validation.ET, "fromstring", refuse("ElementTree.fromstring"))
    monkeypatch.setattr(urdf_validation.ET, "XMLParser", refuse("ElementTree.XMLParser"))
    monkeypatch.setattr(urdf_validation, "_check_with_yourdfpy", refuse("yourdfpy"))
    monkeypatch.setattr(pin, "buildModelFromXML", refuse("pinocchio"))
    return calls


@pytest.mark.parametrize(
    ("make", "declaration"),
    [(_billion_laughs, "DOCTYPE"), (_external_entity, "DOCTYPE"), (_bare_entity, "ENTITY")],
    ids=["billion-laughs", "external-system-entity", "bare-entity"],
)
def test_dtd_and_entities_are_refused_before_parsing(
    urdf_text: str, no_parsing: list[str], make, declaration: str
) -> None:
    bad = make(urdf_text)
    with pytest.raises(UnsafeXMLError) as info:
        RobotModel.load(bad)
    msg = str(info.value)
    assert no_parsing == []
    assert f"<!{declaration}>" in msg and "line 2" in msg
    # Nothing was expanded or fetched: no laughs, no password file in the message.
    assert "lollol" not in msg and "root:" not in msg and len(msg) < 300


def test_dtd_refused_from_a_file_too(tmp_path: Path, urdf_text: str, no_parsing: list[str]) -> None:
    path = tmp_path / "xxe.urdf"
    path.write_text(_external_entity(urdf_text), encoding="utf-8")
    with pytest.raises(UnsafeXMLError, match="DOCTYPE"):
        RobotModel.load(path)
    assert no_parsing == []


def test_dtd_check_is_case_insensitive(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text, '<?xml version="1.0"?>', '<?xml version="1.0"?>\n<!doctype robot>'
    )
    load_error(bad, UnsafeXMLError)


def test_check_xml_safety_directly() -> None:
    urdf_validation.check_xml_safety("<robot name='r'><link name='a'/></robot>")
    with pytest.raises(UnsafeXMLError, match="line 3"):
        urdf_validation.check_xml_safety('<?xml version="1.0"?>\n\n<!ENTITY a "b">\n<robot/>')


# --------------------------------------------------------------------------- XML and tree shape
def test_malformed_xml_reports_the_line(urdf_text: str) -> None:
    bad = replace_once(urdf_text, '<link name="torso">', '<link name="torso" <>')
    line = bad[: bad.index('<link name="torso"')].count("\n") + 1
    msg = load_error(bad, URDFParseError)
    assert "not well-formed" in msg
    assert re.search(rf"\bline {line}\b", msg), msg


def test_unclosed_tag_reports_a_line(urdf_text: str) -> None:
    bad = edit_element(urdf_text, "link", "torso", '<mass value="2.0"/>', '<mass value="2.0">')
    # expat reports the mismatch at the </inertial> that closes the open <mass>.
    mass_at = bad.index('<mass value="2.0">')
    line = bad[: bad.index("</inertial>", mass_at)].count("\n") + 1
    msg = load_error(bad, URDFParseError)
    assert f"line {line}" in msg


def test_root_element_not_robot(urdf_text: str) -> None:
    bad = replace_once(urdf_text, '<robot name="harpy">', '<model name="harpy">')
    bad = replace_once(bad, "</robot>", "</model>")
    msg = load_error(bad, URDFParseError)
    assert "<model>" in msg and "<robot>" in msg


def test_joint_references_undefined_link(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "left_hip_sagittal", '<child link="left_thigh"/>', '<child link="thy"/>'
    )
    msg = load_error(bad, URDFParseError)
    assert "left_hip_sagittal" in msg and "'thy'" in msg and "not defined" in msg


def test_joint_parent_undefined(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text, "joint", "right_knee", '<parent link="right_thigh"/>', '<parent link="ghost"/>'
    )
    msg = load_error(bad, URDFParseError)
    assert "right_knee" in msg and "parent" in msg and "'ghost'" in msg


def test_duplicate_link_names(urdf_text: str) -> None:
    bad = replace_once(urdf_text, '<link name="right_foot">', '<link name="left_foot">')
    msg = load_error(bad, URDFParseError)
    assert "left_foot" in msg and "more than once" in msg


def test_duplicate_joint_names(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text,
        '<joint name="right_ankle" type="fixed">',
        '<joint name="left_ankle" type="fixed">',
    )
    msg = load_error(bad, URDFParseError)
    assert "left_ankle" in msg and "more than once" in msg


def test_two_root_links(urdf_text: str) -> None:
    bad = replace_once(urdf_text, "</robot>", '  <link name="stray"/>\n</robot>')
    msg = load_error(bad, URDFParseError)
    assert "one root link" in msg and "stray" in msg and "torso" in msg


def test_link_with_two_parents(urdf_text: str) -> None:
    bad = edit_element(
        urdf_text,
        "joint",
        "right_ankle",
        '<child link="right_foot"/>',
        '<child link="left_foot"/>',
    )
    msg = load_error(bad, URDFParseError)
    assert "left_foot" in msg and "more than one joint" in msg


def test_unknown_joint_type(urdf_text: str) -> None:
    bad = replace_once(
        urdf_text,
        '<joint name="left_ankle" type="fixed">',
        '<joint name="left_ankle" type="welded">',
    )
    msg = load_error(bad, URDFParseError)
    assert "left_ankle" in msg and "welded" in msg


def test_path_that_does_not_exist(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere" / "robot.urdf"
    with pytest.raises(RobotDescriptionError) as info:
        RobotModel.load(missing)
    assert type(info.value) is RobotDescriptionError
    assert str(missing) in str(info.value) and "cannot read" in str(info.value)
    with pytest.raises(RobotDescriptionError, match="cannot read"):
        RobotModel.load(str(missing))


def test_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.urdf"
    path.write_bytes(b'<robot name="\xe9"/>')
    with pytest.raises(URDFParseError, match="UTF-8"):
        RobotModel.load(path)


def test_all_errors_are_robot_description_errors() -> None:
    for kind in (UnsafeXMLError, URDFParseError, InertiaError, JointAxisError, MissingRoleError):
        assert issubclass(kind, RobotDescriptionError) and issubclass(kind, HarpyError)


# --------------------------------------------------------------------------- CLI
def _harpy(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return run_harpy(*args, cwd=cwd, timeout=120)


def _assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("harpy: error:"), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_cli_check_good_file(tmp_path: Path) -> None:
    proc = _harpy(["check", str(URDF_PATH)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    mass_lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("total mass [kg]")]
    assert len(mass_lines) == 1 and mass_lines[0].split()[-1] == "4.1000"
    assert proc.stdout.rstrip().splitlines()[-1] == "roles: all found"


def _bad_negative_mass(text: str) -> str:
    return edit_element(text, "link", "left_thigh", '<mass value="0.5"/>', '<mass value="-0.5"/>')


def _bad_missing_foot(text: str) -> str:
    bad = replace_once(text, '<link name="left_foot">', '<link name="left_toe">')
    return replace_once(bad, '<child link="left_foot"/>', '<child link="left_toe"/>')


@pytest.mark.parametrize(
    ("make", "needles"),
    [
        (_bad_negative_mass, ("left_thigh", "mass")),
        (_bad_missing_foot, ("left_foot",)),
        (_bare_entity, ("ENTITY",)),
        (_external_entity, ("DOCTYPE",)),
    ],
    ids=["negative-mass", "missing-foot", "entity", "external-entity"],
)
def test_cli_check_bad_file(tmp_path: Path, urdf_text: str, make, needles) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(make(urdf_text), encoding="utf-8")
    proc = _harpy(["check", str(path)], tmp_path)
    _assert_one_line_error(proc, *needles)
    assert proc.stdout == ""


def test_cli_check_relative_missing_path(tmp_path: Path) -> None:
    proc = _harpy(["check", "nope.urdf"], tmp_path)
    _assert_one_line_error(proc, "nope.urdf")


def test_cli_run_unknown_scenario(tmp_path: Path) -> None:
    proc = _harpy(["run", "nosuchscenario"], tmp_path)
    _assert_one_line_error(proc, "nosuchscenario")


def test_cli_run_with_bad_urdf(tmp_path: Path, urdf_text: str) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(_bad_negative_mass(urdf_text), encoding="utf-8")
    proc = _harpy(["run", "stand", "--urdf", str(path), "--no-progress"], tmp_path)
    _assert_one_line_error(proc, "left_thigh")


def test_yourdfpys_verdict_is_kept_for_the_same_bytes_only(
    urdf_text: str, tmp_path: Path, monkeypatch
) -> None:
    """yourdfpy's acceptance is kept on disk (``HARPY_CACHE_DIR``) by the text's digest: the
    same text is not read by yourdfpy again, an edited one is; a text yourdfpy refuses is
    refused every time and nothing is kept for it; with the cache off (``""``) or in a
    directory that cannot be written, every text is read."""
    reads: list[str] = []
    original = urdf_validation._read_with_yourdfpy
    monkeypatch.setattr(urdf_validation, "_read_with_yourdfpy",
                        lambda text: reads.append(text) or original(text))  # fmt: skip
    monkeypatch.setenv("HARPY_CACHE_DIR", str(tmp_path / "cache"))
    urdf_validation.validate_urdf(urdf_text)
    urdf_validation.validate_urdf(urdf_text)
    assert len(reads) == 1
    edited = urdf_text.replace("<robot ", "<robot  ", 1)
    urdf_validation.validate_urdf(edited)
    assert len(reads) == 2
    kept = list((tmp_path / "cache").rglob("*"))
    monkeypatch.setattr(urdf_validation, "_read_with_yourdfpy",
                        lambda text: reads.append(text) or (_ for _ in ()).throw(
                            URDFParseError("yourdfpy rejects the URDF: planted")))  # fmt: skip
    bad = urdf_text.replace("<robot ", "<robot   ", 1)
    for _ in range(2):
        with pytest.raises(URDFParseError, match="planted"):
            urdf_validation.validate_urdf(bad)
    assert len(reads) == 4 and list((tmp_path / "cache").rglob("*")) == kept
    monkeypatch.setattr(urdf_validation, "_read_with_yourdfpy", lambda text: reads.append(text))
    monkeypatch.setenv("HARPY_CACHE_DIR", "")
    urdf_validation.validate_urdf(urdf_text)
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    monkeypatch.setenv("HARPY_CACHE_DIR", str(blocked))  # a file: no directory under it
    urdf_validation.validate_urdf(urdf_text)
    urdf_validation.validate_urdf(urdf_text)
    assert len(reads) == 7
