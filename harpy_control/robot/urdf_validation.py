"""Read and validate a robot file before Pinocchio sees it.

Order of checks: the XML must be safe (no DOCTYPE, no entities: nothing is expanded or
fetched), well-formed, a URDF tree that yourdfpy accepts, and physical (positive masses,
positive-definite inertias that satisfy the triangle inequality, unit joint axes, consistent
limits). Each failure raises one :class:`~harpy_control.exceptions.RobotDescriptionError`
subclass whose message names the element and the problem.
"""

from __future__ import annotations

import io
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harpy_control.exceptions import (
    InertiaError,
    JointAxisError,
    RobotDescriptionError,
    UnsafeXMLError,
    URDFParseError,
)

__all__ = ["UrdfSource", "read_urdf", "check_xml_safety", "parse_urdf_tree", "validate_urdf"]

_DTD_PATTERN = re.compile(r"<!\s*(DOCTYPE|ENTITY|ELEMENT|ATTLIST)", re.IGNORECASE)
_MAX_URDF_BYTES = 8 * 1024 * 1024
_JOINT_TYPES = {"revolute", "continuous", "prismatic", "fixed", "floating", "planar"}


@dataclass(frozen=True)
class UrdfSource:
    """The text of a robot file and where it came from.

    Attributes:
        text: The URDF XML text.
        origin: A path, or ``"<string>"`` when the XML was given directly.
    """

    text: str
    origin: str


def read_urdf(source: str | Path) -> UrdfSource:
    """Read a URDF from a path or take it as XML text.

    Args:
        source: A filesystem path, or the XML itself (anything whose first non-blank
            character is ``<``).

    Raises:
        RobotDescriptionError: The file cannot be read or is too large.
    """
    if isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<"):
        text, origin = source.lstrip("\ufeff"), "<string>"
    else:
        path = Path(source)
        try:
            if path.stat().st_size > _MAX_URDF_BYTES:
                raise RobotDescriptionError(
                    f"URDF '{path}' is larger than {_MAX_URDF_BYTES} bytes; refusing to parse it"
                )
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise RobotDescriptionError(f"cannot read URDF '{path}': {exc.strerror}") from exc
        except UnicodeDecodeError as exc:
            raise URDFParseError(f"URDF '{path}' is not UTF-8 text: {exc.reason}") from exc
        origin = str(path)
    if len(text) > _MAX_URDF_BYTES:
        raise RobotDescriptionError(f"URDF text is larger than {_MAX_URDF_BYTES} bytes")
    return UrdfSource(text=text, origin=origin)


def check_xml_safety(text: str) -> None:
    """Refuse any document type declaration (and so any entity definition).

    A URDF never needs a DTD; refusing it removes entity expansion ("billion laughs") and
    external fetches whatever parser runs later.

    Raises:
        UnsafeXMLError: The text contains ``<!DOCTYPE``, ``<!ENTITY`` or another DTD markup.
    """
    match = _DTD_PATTERN.search(text)
    if match:
        line = text.count("\n", 0, match.start()) + 1
        raise UnsafeXMLError(
            f"URDF line {line}: <!{match.group(1).upper()}> declarations are refused "
            "(no DTDs or entities: nothing is expanded or fetched)"
        )


def parse_urdf_tree(text: str) -> ET.Element:
    """Parse safe XML text into its ``<robot>`` element.

    Raises:
        UnsafeXMLError: See :func:`check_xml_safety`.
        URDFParseError: The text is not well-formed, or its root is not ``<robot>``.
    """
    check_xml_safety(text)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(f"URDF is not well-formed XML at line {line}, column {col}") from exc
    if root.tag != "robot":
        raise URDFParseError(f"URDF root element is <{root.tag}>, expected <robot>")
    return root


def _floats(text: str | None, count: int, where: str, default: str | None = None) -> np.ndarray:
    raw = text if text is not None else default
    if raw is None:
        raise URDFParseError(f"{where}: missing value")
    try:
        values = np.array([float(tok) for tok in raw.split()], dtype=float)
    except ValueError as exc:
        raise URDFParseError(f"{where}: '{raw}' is not {count} numbers") from exc
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise URDFParseError(f"{where}: '{raw}' is not {count} finite numbers")
    return values


def _check_link_inertial(link: ET.Element) -> float:
    """Check one link's inertial block; return its mass (0 when it has none)."""
    name = link.get("name", "?")
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise InertiaError(f"link '{name}': <inertial> has no <mass>")
    mass = _floats(mass_el.get("value"), 1, f"link '{name}' mass")[0]
    if mass <= 0.0:
        raise InertiaError(f"link '{name}': mass {mass:g} kg is not positive")
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise InertiaError(f"link '{name}': <inertial> has no <inertia>")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = {}
    for key in keys:
        vals[key] = _floats(inertia_el.get(key), 1, f"link '{name}' inertia {key}", "0")[0]
    inertia = np.array(
        [
            [vals["ixx"], vals["ixy"], vals["ixz"]],
            [vals["ixy"], vals["iyy"], vals["iyz"]],
            [vals["ixz"], vals["iyz"], vals["izz"]],
        ]
    )
    principal = np.linalg.eigvalsh(inertia)
    if principal[0] <= 0.0:
        raise InertiaError(
            f"link '{name}': inertia is not positive definite "
            f"(principal moments {np.array2string(principal, precision=3)} kg m^2)"
        )
    a, b, c = principal
    tol = 1e-9 * (a + b + c)
    if a + b < c - tol:
        raise InertiaError(
            f"link '{name}': principal moments {a:.3g}, {b:.3g}, {c:.3g} kg m^2 violate the "
            "triangle inequality (I1 + I2 >= I3)"
        )
    return float(mass)


def _check_joint(joint: ET.Element, links: set[str]) -> None:
    name = joint.get("name", "?")
    jtype = joint.get("type")
    if jtype not in _JOINT_TYPES:
        raise URDFParseError(f"joint '{name}': type '{jtype}' is not a URDF joint type")
    for tag in ("parent", "child"):
        el = joint.find(tag)
        link = None if el is None else el.get("link")
        if link is None:
            raise URDFParseError(f"joint '{name}': no <{tag} link=...>")
        if link not in links:
            raise URDFParseError(f"joint '{name}': {tag} link '{link}' is not defined")
    if jtype in ("revolute", "continuous", "prismatic", "planar"):
        axis_el = joint.find("axis")
        axis = _floats(
            None if axis_el is None else axis_el.get("xyz"), 3, f"joint '{name}' axis", "1 0 0"
        )
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > 1e-6:
            raise JointAxisError(
                f"joint '{name}': axis {axis.tolist()} has norm {norm:.6g}, expected a unit vector"
            )
    if jtype in ("revolute", "prismatic"):
        limit = joint.find("limit")
        if limit is None:
            raise URDFParseError(f"joint '{name}': {jtype} joint has no <limit>")
        lower = _floats(limit.get("lower"), 1, f"joint '{name}' limit lower", "0")[0]
        upper = _floats(limit.get("upper"), 1, f"joint '{name}' limit upper", "0")[0]
        effort = _floats(limit.get("effort"), 1, f"joint '{name}' limit effort")[0]
        velocity = _floats(limit.get("velocity"), 1, f"joint '{name}' limit velocity")[0]
        if not lower < upper:
            raise URDFParseError(
                f"joint '{name}': limit lower {lower:g} is not below upper {upper:g}"
            )
        if effort <= 0.0 or velocity <= 0.0:
            raise URDFParseError(
                f"joint '{name}': effort ({effort:g}) and velocity ({velocity:g}) limits "
                "must be positive"
            )


def _link_of(joint: ET.Element, tag: str) -> str:
    """The parent or child link name of a joint already checked by :func:`_check_joint`."""
    el = joint.find(tag)
    return str(el.get("link")) if el is not None else ""


def _check_moving_bodies_have_mass(root: ET.Element, masses: dict[str, float]) -> None:
    """Each body moved by a joint (with the links welded to it) must carry mass."""
    children: dict[str, list[tuple[str, str]]] = {}
    for joint in root.findall("joint"):
        children.setdefault(_link_of(joint, "parent"), []).append(
            (str(joint.get("type")), _link_of(joint, "child"))
        )

    def welded_mass(link: str) -> float:
        total = masses.get(link, 0.0)
        for jtype, child in children.get(link, []):
            if jtype == "fixed":
                total += welded_mass(child)
        return total

    for joint in root.findall("joint"):
        if joint.get("type") == "fixed":
            continue
        child = _link_of(joint, "child")
        if welded_mass(child) <= 0.0:
            raise InertiaError(
                f"link '{child}' is moved by joint '{joint.get('name')}' but carries no mass "
                "(forward dynamics would be singular)"
            )


def _check_with_yourdfpy(text: str) -> None:
    """yourdfpy's verdict on the text; a text it accepted before (the same bytes, the same
    yourdfpy, this module's same source) is not read again
    (:mod:`harpy_control.io.cache`): importing yourdfpy (trimesh) is most of a run's
    start-up."""
    from importlib.metadata import version

    from harpy_control.io import cache

    key = cache.digest(text, version("yourdfpy"), Path(__file__).read_bytes())
    if cache.remembered("urdf-accepted", key):
        return
    _read_with_yourdfpy(text)
    cache.remember("urdf-accepted", key)


def _read_with_yourdfpy(text: str) -> None:
    import yourdfpy

    try:
        robot = yourdfpy.URDF.load(
            io.BytesIO(text.encode("utf-8")),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises many types; all mean "not a URDF"
        raise URDFParseError(f"yourdfpy cannot read the URDF: {exc}") from exc
    if not robot.validate():
        raise URDFParseError("yourdfpy rejects the URDF: " + "; ".join(map(str, robot.errors)))


def validate_urdf(text: str) -> ET.Element:
    """Run every check on a URDF text and return its parsed ``<robot>`` element.

    Raises:
        UnsafeXMLError, URDFParseError, InertiaError, JointAxisError: Named after the check
            that failed; the message names the element.
    """
    root = parse_urdf_tree(text)
    links = root.findall("link")
    names = [link.get("name") for link in links]
    if not names:
        raise URDFParseError("URDF defines no <link>")
    dupes = sorted({n for n in names if names.count(n) > 1 and n is not None})
    if dupes:
        raise URDFParseError(f"URDF defines link(s) {dupes} more than once")
    joint_names = [j.get("name") for j in root.findall("joint")]
    jdupes = sorted({n for n in joint_names if joint_names.count(n) > 1 and n is not None})
    if jdupes:
        raise URDFParseError(f"URDF defines joint(s) {jdupes} more than once")
    masses = {str(link.get("name")): _check_link_inertial(link) for link in links}
    link_set = set(masses)
    for joint in root.findall("joint"):
        _check_joint(joint, link_set)
    child_links = [_link_of(j, "child") for j in root.findall("joint")]
    twice = sorted({c for c in child_links if child_links.count(c) > 1 and c is not None})
    if twice:
        raise URDFParseError(f"link(s) {twice} are the child of more than one joint")
    roots = sorted(link_set - set(child_links))
    if len(roots) != 1:
        raise URDFParseError(f"URDF must have exactly one root link, found {roots}")
    _check_moving_bodies_have_mass(root, masses)
    _check_with_yourdfpy(text)
    if not math.isfinite(sum(masses.values())) or sum(masses.values()) <= 0.0:
        raise InertiaError("URDF has no mass at all")
    return root
