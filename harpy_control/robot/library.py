"""Robots by name: Harpy (this repository's URDF) and robots from example-robot-data.

``example-robot-data`` is installed as a data package (its URDFs and meshes under
``cmeel.prefix/share/example-robot-data``); where its Python loader module is installed too,
its model path is used. A robot from elsewhere has no ``<harpy>`` roles element: it comes with
a roles overlay (``harpy_control/robot/robots/NAME.toml``, see :mod:`harpy_control.robot.overlay`)
that names its feet, legs and thrusters.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from harpy_control.exceptions import RobotDescriptionError
from harpy_control.robot.overlay import apply_overlay, load_overlay
from harpy_control.robot.urdf_validation import UrdfSource, read_urdf

__all__ = [
    "DEFAULT_ROBOT",
    "ROBOTS",
    "RobotEntry",
    "available_robots",
    "robot_source",
    "resolve_package_uri",
    "package_dirs",
]

_HERE = Path(__file__).resolve().parent
_ERD = "example-robot-data"


@dataclass(frozen=True)
class RobotEntry:
    """Where a named robot's files are.

    Attributes:
        urdf: Path of the URDF, relative to example-robot-data's share folder when ``erd``.
        overlay: Roles overlay shipped with this package, or ``None`` when the URDF has its
            own ``<harpy>`` element.
        erd: Whether the URDF comes from example-robot-data.
        params: The robot's file of tuned parameters (:mod:`harpy_control.control.tuning`),
            relative to this package; ``None``: the overlay, if any.
    """

    urdf: str
    overlay: str | None = None
    erd: bool = False
    params: str | None = None

    @property
    def params_file(self) -> str | None:
        """The file of the robot's tuning (:func:`harpy_control.control.tuning.robot_params`),
        relative to this package."""
        return self.params if self.params is not None else self.overlay

    @property
    def params_path(self) -> Path | None:
        """:attr:`params_file` as a path, or ``None`` for a robot without one."""
        return None if self.params_file is None else _HERE / self.params_file


ROBOTS: dict[str, RobotEntry] = {
    "harpy": RobotEntry(str(_HERE.parents[1] / "urdf" / "harpy.urdf"), params="robots/harpy.toml"),
    # Harpy with thrusters as they are built: its tuning over harpy.toml (its base)
    "harpy_hw": RobotEntry(
        str(_HERE.parents[1] / "urdf" / "harpy.urdf"), params="robots/harpy_hw.toml"
    ),
    "bolt": RobotEntry("robots/bolt_description/robots/bolt.urdf", "robots/bolt.toml", erd=True),
}


def available_robots() -> list[str]:
    """The names :func:`robot_source` knows."""
    return sorted(ROBOTS)


def erd_share() -> Path:
    """example-robot-data's share folder (``.../share/example-robot-data``).

    Raises:
        RobotDescriptionError: example-robot-data is not installed.
    """
    try:
        import example_robot_data  # type: ignore[import-not-found]  # its loader, if present

        return Path(example_robot_data.getModelPath("robots/bolt_description/robots/bolt.urdf"))
    except (ImportError, AttributeError, OSError, ValueError):
        pass
    try:
        dist = importlib.metadata.distribution(_ERD)
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotDescriptionError(
            f"the robot needs '{_ERD}', which is not installed: pip install {_ERD}"
        ) from exc
    share = Path(str(dist.locate_file(f"cmeel.prefix/share/{_ERD}")))
    if not share.is_dir():
        raise RobotDescriptionError(f"'{_ERD}' is installed but has no data folder at {share}")
    return share


def robot_source(name: str) -> UrdfSource:
    """The URDF text of a named robot, with its roles (overlay applied).

    Raises:
        RobotDescriptionError: The name is unknown (the message lists the known ones), or
            its files are missing.
    """
    entry = ROBOTS.get(name)
    if entry is None:
        raise RobotDescriptionError(f"unknown robot '{name}' (available: {available_robots()})")
    path = erd_share() / entry.urdf if entry.erd else Path(entry.urdf)
    urdf = read_urdf(path)
    if entry.overlay is None:
        return urdf
    overlay_path = _HERE / entry.overlay
    text = apply_overlay(urdf.text, load_overlay(overlay_path), str(overlay_path))
    return UrdfSource(text=text, origin=f"{urdf.origin} + {overlay_path.name}")


DEFAULT_ROBOT = "harpy"
"""The robot of a run that names none (``urdf/harpy.urdf``, or a ``--urdf`` with its own
``<harpy>`` element and no ``--roles``): its file tunes the run."""


def package_dirs() -> list[str]:
    """Folders in which Pinocchio finds ``package://`` meshes: the one holding
    example-robot-data's share folder (none when it is not installed)."""
    try:
        return [str(erd_share().parent)]
    except RobotDescriptionError:
        return []


def resolve_package_uri(uri: str) -> Path | None:
    """A mesh file for a ``package://`` or ``file://`` URI or a plain path, or ``None``.

    ``package://example-robot-data/...`` resolves in example-robot-data's share folder.
    """
    if uri.startswith("file://"):
        path = Path(uri[len("file://") :])
    elif uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        if package != _ERD:
            return None
        try:
            path = erd_share() / rest
        except RobotDescriptionError:
            return None
    else:
        path = Path(uri)
    return path if path.is_file() else None
