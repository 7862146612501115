"""Scaled robots: a URDF with one link's mass or length multiplied, as new URDF text.

A sweep varies a robot through keys ``urdf.mass.LINK`` and ``urdf.length.LINK``. ``LINK``
is a link's name (``torso``) or the shared suffix of one link per side (``thigh`` names
``left_thigh`` and ``right_thigh``). The result is an ordinary URDF that is validated and
loaded like any other, so every model derived from it (masses, lengths, reduced models)
follows.

- ``mass`` by ``s``: the link's mass and inertia tensor times ``s`` (the same shape, denser).
- ``length`` by ``s``: every length carried by the link times ``s`` (the origins of the
  joints it is the parent of, its inertial, visual and collision origins, the length of a
  cylinder, box or radius of its geometry), and its inertia about its CoM times ``s^2`` at
  the same mass (the mass distribution stretched uniformly).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable

from harpy_control.exceptions import SweepError
from harpy_control.robot.urdf_validation import parse_urdf_tree

__all__ = ["KINDS", "links_named", "scale_urdf"]

KINDS = ("mass", "length")
_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def links_named(root: ET.Element, name: str) -> list[ET.Element]:
    """The links called ``name``, or else those called ``<side>_name``.

    Raises:
        SweepError: None; the message lists the links.
    """
    links = root.findall("link")
    exact = [link for link in links if link.get("name") == name]
    if exact:
        return exact
    suffix = [link for link in links if str(link.get("name", "")).endswith("_" + name)]
    if suffix:
        return suffix
    names = sorted(str(link.get("name")) for link in links)
    raise SweepError(f"urdf: no link '{name}' (nor '*_{name}'); links: {names}")


def _scale_xyz(element: ET.Element | None, s: float) -> None:
    if element is None:
        return
    xyz = element.get("xyz")
    if xyz is not None:
        element.set("xyz", " ".join(repr(float(x) * s) for x in xyz.split()))


def _scale_attr(element: ET.Element, attr: str, s: float) -> None:
    value = element.get(attr)
    if value is not None:
        element.set(attr, " ".join(repr(float(x) * s) for x in value.split()))


def _scale_mass(link: ET.Element, s: float) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        raise SweepError(f"urdf.mass.{link.get('name')}: the link has no <inertial>")
    mass = inertial.find("mass")
    if mass is not None:
        _scale_attr(mass, "value", s)
    inertia = inertial.find("inertia")
    if inertia is not None:
        for attr in _INERTIA:
            _scale_attr(inertia, attr, s)


def _scale_length(root: ET.Element, link: ET.Element, s: float) -> None:
    name = link.get("name")
    for joint in root.findall("joint"):
        parent = joint.find("parent")
        if parent is not None and parent.get("link") == name:
            _scale_xyz(joint.find("origin"), s)
    inertial = link.find("inertial")
    if inertial is not None:
        _scale_xyz(inertial.find("origin"), s)
        inertia = inertial.find("inertia")
        if inertia is not None:
            for attr in _INERTIA:
                _scale_attr(inertia, attr, s * s)
    for tag in ("visual", "collision"):
        for shape in link.findall(tag):
            _scale_xyz(shape.find("origin"), s)
            geometry = shape.find("geometry")
            if geometry is None:
                continue
            for solid in geometry:
                for attr in ("length", "radius", "size"):
                    _scale_attr(solid, attr, s)
                if solid.tag == "mesh":
                    _scale_attr(solid, "scale", s)
                    if solid.get("scale") is None:
                        solid.set("scale", f"{s!r} {s!r} {s!r}")


def scale_urdf(text: str, scalings: Iterable[tuple[str, str, float]]) -> str:
    """The URDF ``text`` with each ``(kind, link, factor)`` applied in order.

    Args:
        text: URDF XML.
        scalings: ``kind`` in :data:`KINDS`, a link name (or side suffix), a factor > 0.

    Returns:
        The new URDF text (validate it by loading it: ``RobotModel.load(text)``).

    Raises:
        SweepError: An unknown kind or link, or a factor that is not finite and positive.
    """
    root = parse_urdf_tree(text)
    for kind, name, factor in scalings:
        if kind not in KINDS:
            raise SweepError(f"urdf.{kind}.{name}: unknown scaling '{kind}'; available: {KINDS}")
        if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
            raise SweepError(f"urdf.{kind}.{name} = {factor!r} must be a positive factor")
        for link in links_named(root, name):
            if kind == "mass":
                _scale_mass(link, float(factor))
            else:
                _scale_length(root, link, float(factor))
    return ET.tostring(root, encoding="unicode")
