"""The paper's Fig. 5 for a run, drawn as a figure for a paper.

Three panels, read from the record alone:

- **(a) key frames**: stick figures of the robot (torso outline, each leg's hips, knee and
  foot, from Pinocchio's kinematics of the record's URDF) over the terrain, in the x-z plane
  of the world frame. Frames are kept where the torso has moved at least
  :attr:`Fig5Options.key_spacing` from the last kept one (a robot standing still gives one
  frame, not a pile), plus the first and last; each carries its time, the labels on two
  alternating rows. The CoM's path is drawn thin.
- **(b) time histories**, world frame: the body position ``p_B`` in x and in z on their own
  axes with the body reference ``x_r`` (the record's ``signal/x_r``), the body orientation,
  the net thrust, each thruster's vertical force and each foot's normal force, named by the
  URDF's roles (left, right). A strip above them marks the schedule: each mode of the
  record (walk, stand, crouch, flight, recover) as a coloured span with its name, and the
  supervisor's segments (``signal/segment``) by vertical lines through every panel; the
  flights are shaded in every panel.
- **(c) the ERG's constraints beside the plant's friction**, over a window. Above, what the
  governor computed: the tightest row of ``h_r`` (the target reference) and of ``h_w`` (the
  applied one) [N] at each of its updates, on a symmetric-log axis (linear within
  ``+-``:attr:`Fig5Options.linthresh`), so ``h_w`` near zero is readable beside ``h_r`` of
  hundreds of newtons; updates with ``h_w < 0`` are marked. Below, what the plant did: the
  friction use ``|f_t| / f_n`` of the loaded feet (the largest of them at each step), from
  the simulator's contact force (the record's ``friction_use``), with the friction the
  governor assumed (``signal/erg_mu``) and the surface's ``mu_s`` (``foot_mu_s``) as lines
  (the lowest under the feet). The caption under the panel is written from the record
  (:func:`fig5c_caption` of :func:`viz.figures.signals.fig5c_facts`, over the whole run):
  the least ``h_w`` and when it is negative, the largest friction use, and how many loaded
  samples exceed the assumed friction and ``mu_s``; a record without the contact truth
  says so. The window is, in order: the ``window`` argument (``--window T0,T1``), the
  scenario's ``[plot] window = [t0, t1]``, or the longest stretch where ``h_r < 0`` padded
  by 0.3 s (the whole run when there is none).

Legends sit outside the axes, right of them, so none covers a data line; the flights'
shading has one entry, on the schedule's strip. The figure has no title unless one is given
(:attr:`Fig5Options.title`, ``--title``; :func:`run_title` names the run); its size is
:attr:`Fig5Options.width` by :attr:`Fig5Options.height`, its resolution ``save_plot``'s
``dpi``. Panel (a) spans the course and every box within the robot's reach of it, so a box
that stopped a failed run is drawn. :func:`fig5_pages`
gives the panels as separate figures (a PDF's pages); :func:`plot_fig5` one figure.
matplotlib is imported through its Agg canvas only (no pyplot).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from harpy_control.exceptions import HarpyError, RecordError
from harpy_control.io.record import Record
from viz.figures.signals import (
    Fig5cFacts,
    contact_truth,
    fig5c_facts,
    governor_ticks,
    rpy_deg,
    tightest_row,
)

__all__ = [
    "Fig5Options",
    "fig5_pages",
    "fig5_window",
    "fig5c_caption",
    "key_frames",
    "plot_fig5",
    "run_title",
]

_MODE_COLORS = {
    "walk": "#c6dbef",
    "stand": "#e5e5e5",
    "crouch": "#fdd0a2",
    "flight": "#fcbba1",
    "recover": "#c7e9c0",
}
_OTHER_COLORS = ("#dadaeb", "#fee391", "#d9f0d3", "#f2f2f2")
_FLIGHT = "flight"
MAX_KEY_FRAMES = 45
"""Panel (a) keeps its key frames at least ``course length / MAX_KEY_FRAMES`` apart."""
_REFERENCES = {  # signal: (legend name, the modes in which it is the reference)
    "x_r": ("x_r, walking reference", ("walk", "stand")),
    "flight_com_ref": ("CoM reference, flight", ("flight",)),
}
_PAD_S = 0.3
_LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "borderaxespad": 0.0}


@dataclass(frozen=True)
class Fig5Options:
    """How Fig. 5 is drawn.

    Attributes:
        window: Panel (c)'s time window ``(t0, t1)`` [s]; ``None``: the scenario's, else
            automatic (see the module docstring).
        key_spacing: Least distance of the torso between two key frames [m] (longer on
            a long course: :data:`MAX_KEY_FRAMES`).
        linthresh: Panel (c)'s symmetric-log axis is linear within this [N].
        width: Figure width [in].
        height: Figure height [in] (of the whole figure; a PDF's pages share it in the
            panels' proportions); ``None``: the panels' own (about 16 in).
        title: A title over the figure (a PDF's every page), wrapped to its width;
            ``None``: none (a paper's caption says what it shows). :func:`run_title`
            gives the one the figure had before, naming the scenario and how it ended.
    """

    window: tuple[float, float] | None = None
    key_spacing: float = 0.3
    linthresh: float = 1.0
    width: float = 12.0
    height: float | None = None
    title: str | None = None

    def __post_init__(self) -> None:
        if self.window is not None:
            check_window(self.window, "Fig5Options.window")
        for name in ("key_spacing", "linthresh", "width", "height"):
            value = getattr(self, name)
            if name == "height" and value is None:
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise HarpyError(f"Fig5Options.{name} = {value!r} must be positive")


def check_window(window: Any, where: str) -> tuple[float, float]:
    """``(t0, t1)`` as floats with ``0 <= t0 < t1``, finite.

    Raises:
        HarpyError: Naming ``where`` and the value.
    """
    try:
        t0, t1 = (float(x) for x in window)
    except (TypeError, ValueError) as exc:
        raise HarpyError(f"{where} = {window!r} must be two times [s], t0 < t1") from exc
    if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
        raise HarpyError(f"{where} = {window!r} must be two times [s] with 0 <= t0 < t1")
    return t0, t1


def _matplotlib() -> tuple[Any, Any]:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise HarpyError(
            "plots need matplotlib, which is not installed: pip install 'harpy-control[plot]'"
        ) from exc
    return Figure, FigureCanvasAgg


def fig5_window(record: Record, window: tuple[float, float] | None = None) -> tuple[float, float]:
    """Panel (c)'s window [s] (see the module docstring), within the run.

    Raises:
        HarpyError: The window, or the scenario's ``[plot] window``, is malformed or does
            not overlap the run.
    """
    t = record["t"]
    end = float(t[-1]) if len(t) else 0.0
    if window is None:
        plot = record.scenario.get("plot")
        if isinstance(plot, dict) and "window" in plot:
            window = check_window(plot["window"], "scenario plot.window")
    if window is not None:
        t0, t1 = check_window(window, "--window")
        if t0 > end:
            raise HarpyError(f"window [{t0:g}, {t1:g}] s starts after the run ends ({end:g} s)")
        return t0, min(t1, end) if min(t1, end) > t0 else t1
    h_r = tightest_row(record, "h_r")
    neg = np.flatnonzero(h_r < 0.0) if h_r is not None else np.array([], dtype=int)
    if neg.size == 0:
        return 0.0, max(end, 1e-9)
    gaps = np.flatnonzero(np.diff(neg) > 1)
    starts, ends = np.r_[neg[0], neg[gaps + 1]], np.r_[neg[gaps], neg[-1]]
    j = int(np.argmax(ends - starts))
    return max(0.0, float(t[starts[j]]) - _PAD_S), min(end, float(t[ends[j]]) + _PAD_S)


def _stick_points(robot: Any, data: Any, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Torso outline and each leg's chain (torso origin, hips, knee, foot), world x-z [m]."""
    import pinocchio as pin

    model = robot.model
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


def key_frames(q: np.ndarray, spacing: float) -> list[int]:
    """Rows kept as key frames: the first, each where the torso (x, z) has moved at least
    ``spacing`` [m] from the last kept one, and the last (which replaces a kept one within
    half a spacing of it; a run that never moved has one key frame)."""
    xz = q[:, [0, 2]]
    keep = [0]
    for i in range(1, len(q)):
        if np.hypot(*(xz[i] - xz[keep[-1]])) >= spacing:
            keep.append(i)
    last = len(q) - 1
    if keep[-1] != last:
        near = np.hypot(*(xz[last] - xz[keep[-1]])) < 0.5 * spacing
        if not near:
            keep.append(last)
        elif len(keep) > 1:  # the last frame replaces one close by (a run never moved: the first)
            keep[-1] = last
    return keep


def _mode_spans(record: Record) -> list[tuple[int, int, str]]:
    """``(first row, last row + 1, mode name)`` of each stretch of one mode."""
    modes = np.asarray(record["mode"])
    if modes.size == 0:
        return []
    edges = np.r_[0, np.flatnonzero(np.diff(modes)) + 1, len(modes)]
    names = record.mode_names
    return [
        (int(a), int(b), names[int(modes[a])] if 0 <= modes[a] < len(names) else str(modes[a]))
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]


def _segment_starts(record: Record) -> np.ndarray:
    """Times [s] at which the supervisor's schedule moves to its next segment."""
    seg = record.signals.get("segment")
    if seg is None:
        return np.zeros(0)
    seg = np.asarray(seg, dtype=float).reshape(-1)
    with np.errstate(invalid="ignore"):
        moved = np.flatnonzero(np.diff(seg) != 0) + 1
    kept = [i for i in moved if np.isfinite(seg[i]) and np.isfinite(seg[i - 1])]
    return record["t"][kept] if kept else np.zeros(0)


def _mode_color(name: str, names: tuple[str, ...]) -> str:
    if name in _MODE_COLORS:
        return _MODE_COLORS[name]
    others = [n for n in names if n not in _MODE_COLORS]
    k = others.index(name) if name in others else 0
    return _OTHER_COLORS[k % len(_OTHER_COLORS)]


def run_title(record: Record) -> str:
    """A title naming the run: its scenario, what it shows, how it ended."""
    name = str(record.scenario.get("name", "run"))
    what = str(record.scenario.get("description", "")).strip()
    facts = [record.status + (f" ({record.message})" if record.message else "")]
    facts.append(f"{record.duration:.2f} s simulated")
    head = f"{name}: {what}" if what else name
    return f"Fig. 5 — {head} ({', '.join(facts)})"


class _Drawing:
    """What every panel reads, computed once."""

    def __init__(self, record: Record, options: Fig5Options) -> None:
        from harpy_control.robot.model import RobotModel

        t = record["t"]
        if len(t) == 0:
            raise RecordError("record has no rows to plot")
        self.record, self.options = record, options
        self.t, self.q = t, record["q"]
        self.robot = RobotModel(record.urdf, "the record's URDF")
        description = self.robot.description
        self.thrusters = [f"{r.side} thruster" for r in description.thrusters]
        self.feet = [f"{leg.side} foot" for leg in description.legs]
        self.spans = _mode_spans(record)
        self.flight = np.zeros(len(t), dtype=bool)
        for a, b, name in self.spans:
            if name == _FLIGHT:
                self.flight[a:b] = True
        self.segments = _segment_starts(record)
        self.references = {
            name: ref for name in _REFERENCES if (ref := self._reference(name)) is not None
        }

    def _reference(self, name: str) -> np.ndarray | None:
        """A reference signal as world (x, z) [m], NaN outside the modes it drives (a
        signal is held between its controller's ticks, so it would go on showing a stale
        value); in every row when the record has none of those modes."""
        values = self.record.signals.get(name)
        n = len(self.t)
        if values is None or values.ndim != 2 or values.shape[0] != n:
            return None
        values = np.asarray(values, dtype=float)
        xz = values[:, [0, 2]] if values.shape[1] == 3 else values[:, :2]
        modes = [m for m in _REFERENCES[name][1] if m in self.record.mode_names]
        if modes:
            codes = [self.record.mode_names.index(m) for m in modes]
            xz = np.where(np.isin(self.record["mode"], codes)[:, None], xz, np.nan)
        return xz

    # ------------------------------------------------------------------ (a)
    def key_frames(self, fig: Any) -> None:
        import pinocchio as pin
        from matplotlib.lines import Line2D
        from matplotlib.patches import Rectangle

        q, t = self.q, self.t
        ax = fig.add_subplot(1, 1, 1)
        ax.axhline(0.0, color="0.3", linewidth=1.0)
        for box in self.record.scenario.get("terrain", {}).get("boxes", []):
            (cx, _, cz), (sx, _, sz) = box["center"], box["size"]
            ax.add_patch(Rectangle((cx - sx / 2, cz - sz / 2), sx, sz, color="0.6", zorder=1))
        data = self.robot.model.createData()
        com = np.array(
            [
                pin.centerOfMass(self.robot.model, data, qi, False)
                for qi in q[:: max(1, len(q) // 2000)]
            ]
        )
        ax.plot(com[:, 0], com[:, 2], color="0.5", linewidth=0.6, linestyle=":")
        # at most about MAX_KEY_FRAMES over the course, so the time stamps never collide
        spacing = max(self.options.key_spacing, float(np.ptp(q[:, 0])) / MAX_KEY_FRAMES)
        keys = key_frames(q, spacing)
        reach = self._reach(data)
        top = 0.0
        for n, i in enumerate(keys):
            torso, legs = _stick_points(self.robot, data, q[i])
            color = "C3" if self.flight[i] else "C0"
            ax.plot(torso[:, 0], torso[:, 1], color=color, linewidth=0.9)
            for k, chain in enumerate(legs):
                ax.plot(chain[:, 0], chain[:, 1], color=color, linewidth=0.9, alpha=1.0 - 0.45 * k)
            head = float(torso[:, 1].max())
            top = max(top, head)
            ax.annotate(
                f"{t[i]:.1f} s",
                (float(q[i, 0]), head),
                xytext=(0, 4 + 10 * (n % 2)),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color=color,
            )
        x_lo, x_hi = float(q[:, 0].min()) - 0.4, float(q[:, 0].max()) + 0.4
        for lo, hi, height in self._boxes_in_reach(reach):  # every box it may have touched
            x_lo, x_hi = min(x_lo, lo - 0.1), max(x_hi, hi + 0.1)
            top = max(top, height)
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(-0.05, top + 0.25)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m] (world)")
        ax.set_ylabel("z [m] (world)")
        handles = [
            Line2D([], [], color="C0", label="on the ground"),
            Line2D([], [], color="C3", label="in flight"),
            Line2D([], [], color="0.5", linestyle=":", label="CoM path"),
        ]
        ax.legend(handles=handles, fontsize="small", frameon=False, **_LEGEND)
        ax.set_title(
            f"(a) key frames, at least {spacing:.2g} m apart, with their "
            "times (left leg dark, right leg light)",
            fontsize="medium",
        )

    def _reach(self, data: Any) -> tuple[float, float]:
        """The x-range [m] that any point of the stick figure swept in the run (every
        50th row and the last: a box the robot touched lies within it)."""
        rows = [*range(0, len(self.q), 50), len(self.q) - 1]
        xs = []
        for i in rows:
            torso, legs = _stick_points(self.robot, data, self.q[i])
            xs.extend([torso[:, 0].min(), torso[:, 0].max()])
            xs.extend(x for chain in legs for x in (chain[:, 0].min(), chain[:, 0].max()))
        return float(min(xs)), float(max(xs))

    def _boxes_in_reach(self, reach: tuple[float, float]) -> list[tuple[float, float, float]]:
        """``(x_lo, x_hi, top)`` [m] of every box whose x-extent meets ``reach`` widened by
        the robot's reach between two sampled rows (0.1 m): all the boxes it can have
        touched, the one that stopped a failed run included."""
        out = []
        for box in self.record.scenario.get("terrain", {}).get("boxes", []):
            (cx, _, cz), (sx, _, sz) = box["center"], box["size"]
            lo, hi = cx - sx / 2, cx + sx / 2
            if hi >= reach[0] - 0.1 and lo <= reach[1] + 0.1:
                out.append((lo, hi, cz + sz / 2))
        return out

    # ------------------------------------------------------------------ (b)
    def histories(self, fig: Any) -> None:
        from matplotlib.patches import Patch

        t, q, record = self.t, self.q, self.record
        rpy = rpy_deg(q[:, 3:7])
        thrust, grf = record["thrust"], record["grf"]
        net = thrust.sum(axis=1)
        refs = [
            (xz, _REFERENCES[name][0], style)
            for (name, xz), style in zip(
                self.references.items(), ({"linestyle": "--"}, {"linestyle": ":"}), strict=False
            )
        ]
        panels: list[tuple[str, list[tuple[np.ndarray, str, dict[str, Any]]]]] = [
            (
                "body x [m]",
                [(q[:, 0], "p_B x", {})] + [(xz[:, 0], f"{lab} x", st) for xz, lab, st in refs],
            ),
            (
                "body z [m]",
                [(q[:, 2], "p_B z", {})] + [(xz[:, 1], f"{lab} z", st) for xz, lab, st in refs],
            ),
            (
                "orientation [deg]",
                [(rpy[:, i], n, {}) for i, n in enumerate(("roll", "pitch", "yaw"))],
            ),
            ("net thrust [N]", [(net[:, 0], "u_x", {}), (net[:, 2], "u_z", {})]),
            (
                "thruster f_z [N]",
                [(thrust[:, k, 2], n, {}) for k, n in enumerate(self.thrusters)],
            ),
            (
                "normal force [N]",
                [(grf[:, k, 2], n, {}) for k, n in enumerate(self.feet)],
            ),
        ]
        grid = fig.add_gridspec(len(panels) + 1, 1, height_ratios=(0.35,) + (1.0,) * len(panels))
        strip = fig.add_subplot(grid[0])
        self._schedule_strip(strip)
        if self.flight.any():  # the shading's one entry, for every panel below
            shade = Patch(color=_MODE_COLORS[_FLIGHT], alpha=0.6, label="flight (shaded below)")
            strip.legend(handles=[shade], fontsize="small", frameon=False, **_LEGEND)
        axes = []
        for row, (label, lines) in enumerate(panels, start=1):
            ax = fig.add_subplot(grid[row], sharex=strip)
            axes.append(ax)
            self._shade_flight(ax)
            for values, name, style in lines:
                ax.plot(t, values, label=name, linewidth=0.9, **style)
            for ts in self.segments:
                ax.axvline(ts, color="0.35", linewidth=0.6, linestyle=(0, (4, 3)))
            ax.set_ylabel(label)
            ax.legend(fontsize="small", frameon=False, **_LEGEND)
            if row < len(panels):
                ax.tick_params(labelbottom=False)
        axes[-1].set_xlabel("time [s]")
        axes[-1].set_xlim(float(t[0]), float(t[-1]))
        strip.set_title(
            "(b) time histories (world frame): the schedule's modes on top, its segments "
            "dashed, flights shaded",
            fontsize="medium",
        )

    def _schedule_strip(self, ax: Any) -> None:
        t = self.t
        end = float(t[-1]) + float(self.record.meta.get("dt", 0.0))
        names = self.record.mode_names
        width = end - float(t[0])
        for a, b, name in self.spans:
            t0, t1 = float(t[a]), (float(t[b]) if b < len(t) else end)
            ax.axvspan(t0, t1, color=_mode_color(name, names), linewidth=0)
            short = (t1 - t0) < 0.045 * width
            ax.text(
                0.5 * (t0 + t1),
                0.5,
                name,
                ha="center",
                va="center",
                fontsize=6 if short else 7,
                rotation=90 if short else 0,
                clip_on=True,
            )
        for ts in self.segments:
            ax.axvline(ts, color="0.2", linewidth=1.0)
        ax.set_ylim(0.0, 1.0)
        ax.set_yticks([])
        ax.set_ylabel("mode", rotation=0, ha="right", va="center")
        ax.tick_params(labelbottom=False)

    def _shade_flight(self, ax: Any) -> None:
        edges = np.flatnonzero(np.diff(np.r_[0, self.flight.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            ax.axvspan(self.t[a], self.t[b - 1], color=_MODE_COLORS[_FLIGHT], alpha=0.6, zorder=0)

    # ------------------------------------------------------------------ (c)
    def constraints(self, fig: Any) -> None:
        t0, t1 = fig5_window(self.record, self.options.window)
        top, bottom = fig.subplots(2, 1, sharex=True)
        self._governor_axis(top, t0, t1)
        self._friction_axis(bottom, t0, t1)
        top.tick_params(labelbottom=False)
        bottom.set_xlim(t0, t1)
        bottom.set_xlabel("time [s]")
        width = max(40, int(15 * self.options.width))  # characters of a caption line
        sentences = fig5c_caption(fig5c_facts(self.record), self.feet)
        caption = "\n".join(textwrap.fill(s, width) for s in sentences)
        fig.supxlabel(caption, fontsize="small", x=0.01, ha="left", multialignment="left")

    def _inside(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0) & (self.t <= t1)

    def _governor_axis(self, ax: Any, t0: float, t1: float) -> None:
        """What the governor computed: its tightest rows, held between its updates."""
        t = self.t
        h_r, h_w = tightest_row(self.record, "h_r"), tightest_row(self.record, "h_w")
        ax.set_title(
            f"(c) the ERG's constraints from {t0:.2f} to {t1:.2f} s, as the governor "
            "computed them (h >= 0 is feasible)",
            fontsize="medium",
        )
        ax.set_ylabel("h [N] (symlog)")
        if h_r is None or h_w is None:
            ax.text(0.5, 0.5, "no ERG signals (h_r, h_w) in this record", ha="center",
                    va="center", transform=ax.transAxes)  # fmt: skip
            ax.set_yticks([])
            return
        inside = self._inside(t0, t1)
        ax.plot(t[inside], h_r[inside], label="min h_r (target reference), governor",
                linewidth=1.0)  # fmt: skip
        ax.plot(t[inside], h_w[inside], label="min h_w (applied reference), governor",
                linewidth=1.0)  # fmt: skip
        rows, per_tick = governor_ticks(self.record)
        low = rows[inside[rows] & (h_w[rows] < 0.0)]
        if low.size:
            what = "an update" if per_tick else "a sample"
            ax.plot(t[low], h_w[low], "v", color="C3", markersize=4, label=f"h_w < 0 at {what}")
        ax.axhline(0.0, color="k", linewidth=0.7)
        ax.set_yscale("symlog", linthresh=self.options.linthresh)
        ax.axhspan(-self.options.linthresh, self.options.linthresh, color="0.93", zorder=0,
                   label=f"linear within ±{self.options.linthresh:g} N")  # fmt: skip
        ax.legend(fontsize="small", frameon=False, **_LEGEND)

    def _friction_axis(self, ax: Any, t0: float, t1: float) -> None:
        """What the plant did: the loaded feet's friction use, with the frictions."""
        ax.set_ylabel("|f_t| / f_n [-]")
        ax.set_title(
            "what the plant did: the loaded feet's friction use, from the simulator's "
            "contact forces",
            fontsize="medium",
        )
        truth = contact_truth(self.record)
        if truth is None:
            ax.text(0.5, 0.5, "the record has no contact truth (friction_use, foot_mu_s)",
                    ha="center", va="center", transform=ax.transAxes)  # fmt: skip
            ax.set_yticks([])
            return
        t, inside = self.t, self._inside(t0, t1)
        use = truth.use_max()
        ax.plot(t[inside], use[inside], color="C2", linewidth=0.7,
                label="friction use, measured (most-used loaded foot)")  # fmt: skip
        with np.errstate(invalid="ignore"):
            over = inside & np.any(truth.use > truth.mu_s, axis=1)
        if over.any():
            ax.plot(t[over], use[over], "x", color="C3", markersize=4, label="above μ_s")
        assumed = truth.lowest(truth.assumed)
        if assumed is not None:
            ax.plot(t[inside], assumed[inside], color="C1", linestyle="--", linewidth=1.0,
                    label="μ the governor assumed (erg_mu, lowest foot)")  # fmt: skip
        mu_s = truth.lowest(truth.mu_s)
        assert mu_s is not None
        ax.plot(t[inside], mu_s[inside], color="k", linestyle=":", linewidth=1.0,
                label="surface μ_s (lowest under a foot)")  # fmt: skip
        ax.set_ylim(bottom=0.0)
        ax.legend(fontsize="small", frameon=False, **_LEGEND)


def _times(times: tuple[float, ...], most: int = 4) -> str:
    shown = ", ".join(f"{x:.2f}" for x in times[:most])
    return shown + (", ..." if len(times) > most else "") + " s"


def _mu(low_high: tuple[float, float]) -> str:
    low, high = low_high
    return f"{low:.3g}" if low == high else f"{low:.3g} to {high:.3g}"


def _share(part: int, whole: int, what: str) -> str:
    """``part of whole what (p %)``; a share short of all never reads as 100 %."""
    percent = 100.0 * part / whole
    text = f"{percent:.2g}" if percent < 10.0 else f"{percent:.1f}"
    if part < whole and float(text) >= 100.0:
        text = ">99.9"
    return f"{part} of {whole} {what} ({text} %)"


def _constraint_sentence(facts: Fig5cFacts) -> str:
    if not facts.has_constraints:
        return "Governor: the record has no constraint signals (h_r, h_w)."
    if facts.ticks == 0:
        return "Governor: no constraint row was in force in the run (h_w is NaN throughout)."
    unit = "updates" if facts.per_tick else "samples (the record has no erg_tick)"
    text = (
        f"Governor (computed, over the run): least h_w {facts.h_w_min:.3g} N over "
        f"{facts.ticks} {unit}"
    )
    negative = facts.h_w_negative_t
    if negative:
        text += (
            f", below 0 at {len(negative)} of them ({_times(negative)}; the least at "
            f"{facts.h_w_min_t:.2f} s)"
        )
    else:
        text += ", never below 0"
    if math.isfinite(facts.h_r_min):
        below = "never below 0"
        if facts.h_r_negative:
            below = f"below 0 at {facts.h_r_negative} {unit.split()[0]}"
        text += f"; h_r {below} (least {facts.h_r_min:.3g} N)"
    return text + "."


def _friction_sentence(facts: Fig5cFacts, feet: Sequence[str]) -> str:
    if not facts.has_contact_truth:
        return (
            "Plant: the record has no contact truth (friction_use, foot_mu_s), so the "
            "friction the feet used is not shown."
        )
    if facts.loaded == 0:
        return "Plant: no foot was loaded in the run (friction_use is NaN throughout)."
    k = facts.use_max_foot
    foot = feet[k] if 0 <= k < len(feet) else f"foot {k}"
    parts = [
        f"Plant (measured, over the run): largest friction use |f_t|/f_n {facts.use_max:.3g} "
        f"({foot}, {facts.use_max_t:.2f} s)"
    ]
    if not facts.has_assumed:
        parts.append("the record has no assumed friction (erg_mu)")
    elif facts.governed == 0:
        parts.append("no foot was loaded while the governor ran")
    elif facts.above_assumed:
        what = "loaded foot-samples while the governor ran"
        parts.append(
            f"above the governor's assumed μ ({_mu(facts.assumed_range)}) in "
            + _share(facts.above_assumed, facts.governed, what)
        )
    else:
        parts.append(
            f"never above the governor's assumed μ ({_mu(facts.assumed_range)}) in the "
            f"{facts.governed} loaded foot-samples while it ran"
        )
    if facts.with_mu_s == 0:
        parts.append("no loaded foot was on a surface of known μ_s")
    elif facts.above_mu_s:
        parts.append(
            f"above the surface's μ_s ({_mu(facts.mu_s_range)}) in "
            + _share(facts.above_mu_s, facts.with_mu_s, "loaded foot-samples")
        )
    else:
        parts.append(
            f"never above the surface's μ_s ({_mu(facts.mu_s_range)}) in the "
            f"{facts.with_mu_s} loaded foot-samples"
        )
    return "; ".join(parts) + "."


def fig5c_caption(facts: Fig5cFacts, feet: Sequence[str] = ()) -> list[str]:
    """Fig. 5c's caption: a sentence on what the governor computed, one on what the plant
    did, each stating only what ``facts`` measured (``feet``: the feet's names, by index).
    """
    return [_constraint_sentence(facts), _friction_sentence(facts, feet)]


_HEIGHTS = (3.4, 10.5, 5.6)  # of the panels (a), (b), (c) [in]


def _panels(drawing: _Drawing) -> list[Callable[[Any], None]]:
    return [drawing.key_frames, drawing.histories, drawing.constraints]


def plot_fig5(record: Record, options: Fig5Options | None = None) -> Any:
    """Fig. 5 of a run as one ``matplotlib.figure.Figure`` (see the module docstring).

    Raises:
        RecordError: The record lacks a required array.
        HarpyError: matplotlib is not installed, the record's URDF does not load, or the
            window is malformed.
    """
    options = options or Fig5Options()
    Figure, FigureCanvasAgg = _matplotlib()
    drawing = _Drawing(record, options)
    height = options.height if options.height is not None else sum(_HEIGHTS) + 0.6
    fig = Figure(figsize=(options.width, height), layout="constrained")
    FigureCanvasAgg(fig)
    subs = fig.subfigures(3, 1, height_ratios=_HEIGHTS)
    for sub, draw in zip(subs, _panels(drawing), strict=True):
        draw(sub)
    _add_title(fig, options, "large")
    return fig


def _add_title(fig: Any, options: Fig5Options, size: str) -> None:
    """``options.title`` over the figure, wrapped to its width (about 9 characters an inch
    at the title's size), never cut at the edges."""
    if not options.title:
        return
    columns = max(20, int(options.width * 9))
    fig.suptitle("\n".join(textwrap.wrap(options.title, columns)), fontsize=size)


def fig5_pages(record: Record, options: Fig5Options | None = None) -> list[Any]:
    """Fig. 5's panels (a), (b), (c) as three figures (a PDF's pages), each with
    ``options.title`` if one is given.

    Raises:
        RecordError, HarpyError: As :func:`plot_fig5`.
    """
    options = options or Fig5Options()
    Figure, FigureCanvasAgg = _matplotlib()
    drawing = _Drawing(record, options)
    pages = []
    scale = 1.0 if options.height is None else options.height / (sum(_HEIGHTS) + 0.6)
    for height, draw in zip(_HEIGHTS, _panels(drawing), strict=True):
        fig = Figure(figsize=(options.width, scale * (height + 0.5)), layout="constrained")
        FigureCanvasAgg(fig)
        draw(fig)
        _add_title(fig, options, "medium")
        pages.append(fig)
    return pages
