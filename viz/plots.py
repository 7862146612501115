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

from harpy_control.atomic_file import write_atomic
from harpy_control.exceptions import HarpyError, RecordError, RobotDescriptionError
from harpy_control.record import Record
from harpy_control.robot_description import parse_description
from harpy_control.urdf_validation import validate_urdf

__all__ = [
    "CONSTRAINT_PREFIX",
    "constraint_signals",
    "plot_record",
    "plot_fig5",
    "save_plot",
]

CONSTRAINT_PREFIX = "h_"
"""Signals whose names start with this are constraint values (feasible where >= 0)."""

_AXES = ("x", "y", "z")


def _rpy_deg(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = (quat_xyzw[:, i] for i in range(4))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return np.degrees(np.stack((roll, pitch, yaw), axis=1))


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
    rpy = _rpy_deg(q[:, 3:7])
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


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray, label: str | None = None) -> None:
    """Shade the spans of ``t`` where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    for i, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t[a], t[b - 1], color="0.85", zorder=0, label=label if i == 0 else None)


def _stick_points(robot: Any, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Torso outline and each leg's chain (torso origin, hips, knee, foot), world x-z."""
    import pinocchio as pin

    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    base = data.oMi[1]
    half = np.array([0.06, 0.0, 0.08])
    corners = [
        base.act(half * np.array([sx, 0.0, sz]))
        for sx, sz in ((1, 1), (1, -1), (-1, -1), (-1, 1), (1, 1))
    ]
    legs = []
    for leg, fid in zip(robot.description.legs, robot.foot_ids, strict=True):
        chain = [base.translation] + [
            data.oMi[model.getJointId(name)].translation for name in leg.names
        ]
        chain.append(data.oMf[fid].translation)
        legs.append(np.array(chain)[:, [0, 2]])
    return np.array(corners)[:, [0, 2]], legs


def plot_fig5(record: Record, key_period: float = 0.3) -> Any:
    """The paper's Fig. 5 for a run: (a) a stick diagram of key frames over the terrain,
    (b) body states, thruster forces and ground normal forces against time with the flight
    phases shaded, (c) a close-up of ``h_w`` against ``h_r`` where ``h_r < 0``.

    Raises:
        RecordError: The record lacks a required array.
        HarpyError: matplotlib is not installed, or the record's URDF does not load.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle
    except ImportError as exc:
        raise HarpyError(
            "plots need matplotlib, which is not installed: pip install 'harpy-control[plot]'"
        ) from exc
    from harpy_control.robot_model import HarpyModel

    t, q = record["t"], record["q"]
    if len(t) == 0:
        raise RecordError("record has no rows to plot")
    dt = float(record.meta.get("dt", t[1] - t[0] if len(t) > 1 else 1.0))
    robot = HarpyModel(record.urdf, "<record>")
    modes = record["mode"]
    flight = (
        modes == record.mode_names.index("flight")
        if "flight" in record.mode_names
        else np.zeros(len(t), dtype=bool)
    )
    fig = Figure(figsize=(12.0, 16.0), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(7, 1, height_ratios=(2.2, 1, 1, 1, 1, 1, 1.3))
    name = record.scenario.get("name", "run")
    fig.suptitle(f"{name}: {record.status}" + (f" ({record.message})" if record.message else ""))

    # (a) stick diagram
    ax = fig.add_subplot(grid[0])
    x_lo, x_hi = float(q[:, 0].min()) - 0.4, float(q[:, 0].max()) + 0.4
    ax.axhline(0.0, color="0.3", linewidth=1.0)
    for box in record.scenario.get("terrain", {}).get("boxes", []):
        (cx, _, cz), (sx, _, sz) = box["center"], box["size"]
        ax.add_patch(Rectangle((cx - sx / 2, cz - sz / 2), sx, sz, color="0.55", zorder=1))
    every = max(1, int(round(key_period / dt)))
    keys = sorted(set(range(0, len(t), every)) | {len(t) - 1})
    for i in keys:
        torso, legs = _stick_points(robot, q[i])
        color = "C3" if flight[i] else "C0"
        ax.plot(torso[:, 0], torso[:, 1], color=color, linewidth=0.8)
        for k, chain in enumerate(legs):
            ax.plot(chain[:, 0], chain[:, 1], color=color, linewidth=0.8, alpha=1.0 - 0.4 * k)
    ax.set_xlim(x_lo, x_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"(a) key frames every {key_period:g} s (red: flight)", fontsize="medium")

    # (b) time histories, flight shaded
    rpy = _rpy_deg(q[:, 3:7])
    thrust, grf = record["thrust"], record["grf"]
    net = thrust.sum(axis=1)
    panels = [
        ("body position [m]", [(q[:, 0], "p_B x"), (q[:, 2], "p_B z")]),
        (
            "body orientation [deg]",
            [(rpy[:, i], n) for i, n in enumerate(("roll", "pitch", "yaw"))],
        ),
        ("net thrust [N]", [(net[:, 0], "u_x"), (net[:, 2], "u_z")]),
        (
            "thruster z [N]",
            [(thrust[:, k, 2], f"thruster {k} z") for k in range(thrust.shape[1])],
        ),
        ("ground normal force [N]", [(grf[:, k, 2], f"foot {k}") for k in range(grf.shape[1])]),
    ]
    first = None
    for row, (label, lines) in enumerate(panels, start=1):
        ax = fig.add_subplot(grid[row], sharex=first)
        first = first or ax
        _shade(ax, t, flight, "flight")
        for values, line_label in lines:
            ax.plot(t, values, label=line_label, linewidth=0.9)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", ncol=4, fontsize="small")
    ax.set_xlabel("time [s]")
    fig.axes[1].set_title("(b) states, thrust and ground forces; flight shaded", fontsize="medium")

    # (c) h_w against h_r where h_r < 0
    ax = fig.add_subplot(grid[6])
    signals = record.signals
    if "h_r" in signals and "h_w" in signals:
        with np.errstate(all="ignore"):
            h_r = np.fmin.reduce(np.asarray(signals["h_r"], float).reshape(len(t), -1), axis=1)
            h_w = np.fmin.reduce(np.asarray(signals["h_w"], float).reshape(len(t), -1), axis=1)
        neg = np.flatnonzero(h_r < 0.0)
        if neg.size:
            # the longest stretch with h_r < 0, padded by 0.3 s
            gaps = np.flatnonzero(np.diff(neg) > 1)
            starts, ends = np.r_[neg[0], neg[gaps + 1]], np.r_[neg[gaps], neg[-1]]
            j = int(np.argmax(ends - starts))
            pad = int(round(0.3 / dt))
            window = slice(max(0, starts[j] - pad), min(len(t), ends[j] + pad))
        else:
            window = slice(0, len(t))
        ax.plot(t[window], h_r[window], label="min h_r (target reference)")
        ax.plot(t[window], h_w[window], label="min h_w (applied reference)")
        ax.axhline(0.0, color="k", linewidth=0.8)
        ax.set_ylabel("constraints h (>= 0)")
        ax.legend(loc="lower right", fontsize="small")
    else:
        ax.text(0.5, 0.5, "no ERG signals in this record", ha="center", transform=ax.transAxes)
    ax.set_xlabel("time [s]")
    ax.set_title(
        "(c) close-up where the target reference violates the constraints", fontsize="medium"
    )
    return fig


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


def save_plot(record: Record, path: str | Path, dpi: int = 100) -> Path:
    """Write the figure of a run as PNG, PDF or SVG (by the suffix, :func:`plot_format`),
    atomically (a temporary file, then rename): the Fig. 5 layout (:func:`plot_fig5`) for a
    run with flight phases, :func:`plot_record`'s panels otherwise.

    Raises:
        HarpyError: The suffix is not a known format, or the file cannot be written.
    """
    path = Path(path)
    fmt = plot_format(path)
    fig = plot_fig5(record) if "flight" in record.mode_names else plot_record(record)
    buffer = io.BytesIO()
    # no creation date in PDF and SVG, SVG ids from a fixed salt: same record, same bytes
    import matplotlib

    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    with matplotlib.rc_context({"svg.hashsalt": "harpy"}):
        fig.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
    return write_atomic(path, lambda fh: fh.write(buffer.getvalue()), "plot")
