"""Matplotlib figures of a run, read from its record.

One figure, one panel per quantity against time: the base position and orientation, the
thruster forces, the ground reaction forces, and every constraint signal the record holds
(controller signals named ``h_*``, e.g. the ERG's ``h_w`` and ``h_r``; feasible where
``h >= 0``). matplotlib is imported when a figure is made, never before, and through its
Agg canvas only: no pyplot, no GUI backend, no change to the caller's backend.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.exceptions import HarpyError, RecordError, RobotDescriptionError
from harpy_control.io.atomic_file import write_atomic
from harpy_control.io.record import Record
from harpy_control.robot.description import parse_description
from harpy_control.robot.urdf_validation import validate_urdf
from viz.figures.fig5 import Fig5Options, fig5_pages
from viz.figures.fig5 import plot_fig5 as draw_fig5
from viz.figures.signals import rpy_deg

__all__ = [
    "CONSTRAINT_PREFIX",
    "PLOT_FORMATS",
    "plot_format",
    "constraint_signals",
    "plot_record",
    "plot_fig5",
    "save_plot",
]

CONSTRAINT_PREFIX = "h_"
"""Signals whose names start with this are constraint values (feasible where >= 0)."""

_AXES = ("x", "y", "z")


def _frame_names(record: Record, n_thrusters: int, n_feet: int) -> tuple[list[str], list[str]]:
    """Thruster and foot frame names from the record's URDF (indices if it has none)."""
    try:
        description = parse_description(validate_urdf(record.urdf))
        thrusters, feet = list(description.thruster_frames), list(description.feet)
    except RobotDescriptionError:
        thrusters, feet = [], []
    if len(thrusters) != n_thrusters:
        thrusters = [f"thruster {k}" for k in range(n_thrusters)]
    if len(feet) != n_feet:
        feet = [f"foot {k}" for k in range(n_feet)]
    return thrusters, feet


def constraint_signals(record: Record) -> dict[str, np.ndarray]:
    """The record's constraint signals (``h_*``), each as (N, k) columns."""
    out = {}
    for name, values in sorted(record.signals.items()):
        if name.startswith(CONSTRAINT_PREFIX):
            arr = np.asarray(values, dtype=float)
            out[name] = arr.reshape(len(arr), -1)
    return out


def plot_record(record: Record) -> Any:
    """A ``matplotlib.figure.Figure`` of the run (see the module docstring).

    Raises:
        RecordError: The record lacks a required array.
        HarpyError: matplotlib is not installed.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise HarpyError(
            "plots need matplotlib, which is not installed: pip install 'harpy-control[plot]'"
        ) from exc

    t = record["t"]
    q = record["q"]
    if len(t) == 0:
        raise RecordError("record has no rows to plot")
    thrust, grf = record["thrust"], record["grf"]
    constraints = constraint_signals(record)
    panels = 4 + (1 if constraints else 0)
    fig = Figure(figsize=(10.0, 2.3 * panels), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, sharex=True)
    name = record.scenario.get("name", "run")
    fig.suptitle(f"{name}: {record.status}" + (f" ({record.message})" if record.message else ""))

    ax = axes[0]
    for i, label in enumerate(_AXES):
        ax.plot(t, q[:, i], label=label)
    ax.set_ylabel("base position [m]")
    ax.legend(loc="upper right", ncol=3, fontsize="small")

    ax = axes[1]
    rpy = rpy_deg(q[:, 3:7])
    for i, label in enumerate(("roll", "pitch", "yaw")):
        ax.plot(t, rpy[:, i], label=label)
    ax.set_ylabel("base orientation [deg]")
    ax.legend(loc="upper right", ncol=3, fontsize="small")

    thrusters, feet = _frame_names(record, thrust.shape[1], grf.shape[1])
    for ax, forces, names, unit in (
        (axes[2], thrust, thrusters, "thrust"),
        (axes[3], grf, feet, "GRF"),
    ):
        for k in range(forces.shape[1]):
            for i, label in enumerate(_AXES):
                style = ("-", "--", ":")[k % 3]
                ax.plot(t, forces[:, k, i], style, color=f"C{i}", label=f"{names[k]} {label}")
        ax.set_ylabel(f"{unit} [N] (world)")
        ax.legend(loc="upper right", ncol=3, fontsize="small")

    if constraints:
        ax = axes[4]
        for name_, values in constraints.items():
            # the tightest row, as in the paper's Fig. 5c (NaN rows: not in force)
            with np.errstate(all="ignore"):
                tightest = np.fmin.reduce(values, axis=1)
            label = f"min {name_}" if values.shape[1] > 1 else name_
            ax.plot(t, tightest, label=label)
        ax.axhline(0.0, color="k", linewidth=0.8)
        ax.set_ylabel("constraints h (>= 0)")
        ax.legend(loc="upper right", ncol=3, fontsize="small")
    axes[-1].set_xlabel("time [s]")
    return fig


def plot_fig5(record: Record, window: tuple[float, float] | None = None) -> Any:
    """The paper's Fig. 5 for a run as one figure (:func:`viz.figures.fig5.plot_fig5`); ``window``
    is panel (c)'s time window [s] (the scenario's ``[plot] window`` or automatic when
    ``None``).

    Raises:
        RecordError: The record lacks a required array.
        HarpyError: matplotlib is not installed, the record's URDF does not load, or the
            window is malformed.
    """
    return draw_fig5(record, Fig5Options(window=window))


PLOT_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}
"""The figure's file format by the path's suffix (case-insensitive)."""


def plot_format(path: str | Path) -> str:
    """The format :func:`save_plot` writes ``path`` in, by its suffix.

    Raises:
        HarpyError: The suffix is none of :data:`PLOT_FORMATS`.
    """
    fmt = PLOT_FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise HarpyError(
            f"cannot write plot '{path}': unknown suffix '{Path(path).suffix}'; "
            f"use one of {', '.join(PLOT_FORMATS)}"
        )
    return fmt


def save_plot(
    record: Record,
    path: str | Path,
    dpi: float = 150,
    window: tuple[float, float] | None = None,
    title: str | None = None,
    size: tuple[float, float] | None = None,
) -> Path:
    """Write the figure of a run, in the format its suffix names (:func:`plot_format`),
    atomically (a temporary file, then rename): the Fig. 5 layout for a run with flight
    phases (a PDF gets one page per panel, :func:`viz.figures.fig5.fig5_pages`),
    :func:`plot_record`'s panels otherwise. ``window`` is Fig. 5's panel (c) window [s];
    ``title`` a title over the figure (none by default: a paper's caption names it);
    ``size`` its ``(width, height)`` [in] (Fig. 5's default 12 x ~16); ``dpi`` the
    resolution of a PNG [dots per inch].
    PDF and SVG carry no creation date and SVG ids come from a fixed salt: the same record
    gives the same bytes.

    Raises:
        HarpyError: The suffix is not a known format, the window is malformed, or the file
            cannot be written.
    """
    import matplotlib

    path = Path(path)
    fmt = plot_format(path)
    buffer = io.BytesIO()
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    with matplotlib.rc_context({"svg.hashsalt": "harpy"}):
        if "flight" in record.mode_names:
            shape = {} if size is None else {"width": size[0], "height": size[1]}
            options = Fig5Options(window=window, title=title, **shape)
            if fmt == "pdf":
                from matplotlib.backends.backend_pdf import PdfPages

                name = title or f"Fig. 5: {record.scenario.get('name')}"
                with PdfPages(buffer, metadata={"Title": name, "CreationDate": None}) as pdf:
                    for page in fig5_pages(record, options):
                        pdf.savefig(page)
            else:
                draw_fig5(record, options).savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
        else:
            fig = plot_record(record)
            if size is not None:
                fig.set_size_inches(*size)
            if title:
                fig.suptitle(title)
            fig.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
    return write_atomic(path, lambda fh: fh.write(buffer.getvalue()), "plot")
