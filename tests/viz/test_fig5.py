"""Fig. 5 as a paper figure: the main job's PDF pages rendered by poppler, the panels'
contents read back from the figure, and an image-level check that no legend covers a line.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_TITLE, run_harpy

from harpy_control.exceptions import HarpyError, ScenarioError
from harpy_control.io.record import Record
from sim.scenario.loader import load_scenario, parse_scenario

PANELS = ("(a) key frames", "(b) time histories", "(c) the ERG")


def _axes(fig) -> list:
    from matplotlib.axes import Axes

    return list(fig.findobj(lambda a: isinstance(a, Axes)))


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def legends_over_lines(fig) -> list[str]:
    """Legends whose box has a pixel of a data line: the figure drawn without legends, with
    and without its lines, compared inside each legend's box (the layout frozen first)."""
    fig.canvas.draw()
    fig.set_layout_engine("none")
    legends = [ax.get_legend() for ax in _axes(fig) if ax.get_legend() is not None]
    assert legends, "no legend to check"
    boxes = [lg.get_window_extent() for lg in legends]
    for lg in legends:
        lg.set_visible(False)
    lines = [ln for ax in _axes(fig) for ln in ax.get_lines() if ln.get_visible()]
    with_lines = _pixels(fig)
    for ln in lines:
        ln.set_visible(False)
    without = _pixels(fig)
    for ln in lines:
        ln.set_visible(True)
    for lg in legends:
        lg.set_visible(True)
    height = with_lines.shape[0]
    bad = []
    for lg, box in zip(legends, boxes, strict=True):
        x0, x1 = int(np.floor(box.x0)), int(np.ceil(box.x1))
        y0, y1 = height - int(np.ceil(box.y1)), height - int(np.floor(box.y0))
        a = with_lines[max(0, y0) : y1, max(0, x0) : x1]
        b = without[max(0, y0) : y1, max(0, x0) : x1]
        if a.size and np.any(a != b):
            bad.append(", ".join(t.get_text() for t in lg.get_texts()))
    return bad


@pytest.fixture(scope="module")
def paper(paper_outputs):
    return Record.load(paper_outputs / "paper.npz")


@pytest.fixture(scope="module")
def fig(paper):
    from viz.figures.fig5 import plot_fig5

    return plot_fig5(paper)


def test_the_main_jobs_pdf_renders_one_page_per_panel(paper_outputs, tmp_path) -> None:
    pdf = paper_outputs / "fig5.pdf"
    assert pdf.read_bytes()[:5] == b"%PDF-"
    if shutil.which("pdftoppm") is None:
        pytest.skip("poppler's pdftoppm is not installed")
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(pdf), str(tmp_path / "p")], check=True)
    pages = sorted(tmp_path.glob("p-*.png"))
    assert len(pages) == 3
    from matplotlib.image import imread

    from viz.figures.fig5 import _HEIGHTS

    for page, height in zip(pages, _HEIGHTS, strict=True):
        img = imread(page)
        h, w = img.shape[:2]
        assert w / h == pytest.approx(12.0 / (height + 0.5), rel=0.03)
        assert img[..., :3].std() > 0.05  # drawn, not blank
    if shutil.which("pdftotext") is None:
        return
    for k, panel in enumerate(PANELS, start=1):
        text = subprocess.run(
            ["pdftotext", "-f", str(k), "-l", str(k), str(pdf), "-"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        assert panel in text, f"page {k} is not panel {panel}: {text[:300]}"
        assert PAPER_TITLE in text  # the title given (--title) on every page


def test_no_legend_covers_a_data_line(fig) -> None:
    assert legends_over_lines(fig) == []


def test_the_legend_check_sees_a_legend_over_a_line() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    bad = Figure(figsize=(4, 3))
    FigureCanvasAgg(bad)
    ax = bad.add_subplot()
    x = np.linspace(0, 1, 50)
    ax.plot(x, 0.5 + 0 * x, label="flat line")
    ax.set_ylim(0, 1)
    ax.legend(loc="center")
    assert legends_over_lines(bad) == ["flat line"]


def test_position_has_x_and_z_on_their_own_axes_with_references(fig) -> None:
    labels = {ax.get_ylabel(): ax for ax in _axes(fig)}
    x_ax, z_ax = labels["body x [m]"], labels["body z [m]"]
    assert x_ax is not z_ax
    for ax, axis in ((x_ax, "x"), (z_ax, "z")):
        names = [ln.get_label() for ln in ax.get_lines()]
        assert f"p_B {axis}" in names and f"x_r, walking reference {axis}" in names
    lo, hi = z_ax.get_ylim()
    assert hi - lo < 1.5  # z is not squeezed onto x's metres of travel


def test_names_come_from_the_urdf_roles_and_forces_name_their_frame(fig) -> None:
    texts = [
        t.get_text() for ax in _axes(fig) if ax.get_legend() for t in ax.get_legend().get_texts()
    ]
    for name in ("left thruster", "right thruster", "left foot", "right foot"):
        assert name in texts
    assert not any(re.match(r"(thruster|foot) \d", t) for t in texts)
    titles = " ".join(ax.get_title() for ax in _axes(fig))
    assert "world frame" in titles
    assert all("[" in ax.get_ylabel() for ax in _axes(fig) if ax.get_ylabel() not in ("", "mode"))


def test_the_schedule_is_marked(fig, paper) -> None:
    strip = next(ax for ax in _axes(fig) if ax.get_ylabel() == "mode")
    shown = {t.get_text() for t in strip.texts}
    assert set(paper.mode_names) <= shown
    segment = np.asarray(paper.signals["segment"], float)
    moves = int(np.sum(np.diff(segment) != 0))
    assert len(strip.get_lines()) == moves  # a line at every segment change


def test_panel_c_has_units_a_symlog_axis_and_the_automatic_window(fig, paper) -> None:
    from viz.figures.fig5 import fig5_window

    ax = next(ax for ax in _axes(fig) if ax.get_title().startswith("(c)"))
    assert ax.get_yscale() == "symlog" and "[N]" in ax.get_ylabel()
    t0, t1 = ax.get_xlim()
    h_r = np.fmin.reduce(np.asarray(paper.signals["h_r"], float), axis=1)
    inside = (paper["t"] >= t0) & (paper["t"] <= t1)
    assert np.nanmin(h_r[inside]) < 0.0  # the window holds a stretch where h_r < 0
    assert (t0, t1) == pytest.approx(fig5_window(paper))


def test_key_frames_are_spaced_and_time_stamped_without_overlap(fig) -> None:
    ax = next(ax for ax in _axes(fig) if ax.get_title().startswith("(a)"))
    stamps = [t for t in ax.texts if re.fullmatch(r"\d+\.\d s", t.get_text())]
    assert len(stamps) >= 5
    renderer = fig.canvas.get_renderer()
    boxes = [t.get_window_extent(renderer) for t in stamps]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (stamps[i].get_text(), stamps[j].get_text())


def test_a_robot_that_never_moves_has_one_key_frame() -> None:
    from viz.figures.fig5 import key_frames

    q = np.zeros((100, 13))
    assert key_frames(q, 0.3) == [0]
    q[:, 0] = np.linspace(0.0, 1.0, 100)
    keys = key_frames(q, 0.3)
    assert keys[0] == 0 and keys[-1] == 99
    assert np.all(np.diff(q[keys, 0])[:-1] >= 0.3 - 0.011)


def test_the_window_from_the_cli_and_from_the_scenario(paper, tmp_path) -> None:
    from viz.figures.fig5 import fig5_window, plot_fig5

    assert fig5_window(paper, (2.0, 3.5)) == (2.0, 3.5)
    raw = dict(paper.scenario, plot={"window": [1.0, 2.5]})
    parse_scenario(raw, "paper")  # the scenario accepts it
    scenario_window = Record(paper.arrays, paper.urdf, raw, paper.mode_names, paper.status)
    assert fig5_window(scenario_window) == (1.0, 2.5)
    assert fig5_window(scenario_window, (4.0, 5.0)) == (4.0, 5.0)  # --window wins
    ax = next(a for a in _axes(plot_fig5(scenario_window)) if a.get_title().startswith("(c)"))
    assert ax.get_xlim() == pytest.approx((1.0, 2.5))
    with pytest.raises(HarpyError, match="after the run ends"):
        fig5_window(paper, (100.0, 101.0))


@pytest.mark.parametrize("window", [[2.0, 1.0], [-1.0, 1.0], [1.0], "1,2"])
def test_a_bad_scenario_window_is_refused(window) -> None:
    raw = dict(load_scenario("paper").raw, plot={"window": window})
    with pytest.raises(ScenarioError, match="plot.window"):
        parse_scenario(raw, "paper")


def test_cli_window_svg_and_bad_input(paper_outputs, tmp_path) -> None:
    log = str(paper_outputs / "paper.npz")
    res = run_harpy("replay", log, "--plot", "f.svg", "--window", "9,10.5", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert b"<svg" in (tmp_path / "f.svg").read_bytes()[:500]
    for args, needle in (
        (["--plot", "f.png", "--window", "3,1"], "time window"),
        (["--plot", "f.png", "--window", "a,b"], "time window"),
        (["--plot", "f.jpg"], "unknown suffix"),
    ):
        res = run_harpy("replay", log, *args, cwd=tmp_path)
        assert res.returncode == 2 and needle in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
    assert not Path(tmp_path / "f.jpg").exists()


def test_the_readme_shows_the_main_jobs_figure() -> None:
    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text(encoding="utf-8")
    docs = (root / "docs" / "figures.md").read_text(encoding="utf-8")
    for text, base in ((readme, root), (docs, root / "docs")):
        for target in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text):
            png = base / target
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", target
            assert png.stat().st_size < 400_000, f"{target} is over 400 kB"
    assert "docs/figures/fig5_paper.png" in readme


def test_no_title_unless_one_is_given(paper) -> None:
    from viz.figures.fig5 import Fig5Options, plot_fig5, run_title

    assert plot_fig5(paper, Fig5Options(width=8.0))._suptitle is None
    long = run_title(paper) + " and a long description a page must not cut at its edges"
    titled = plot_fig5(paper, Fig5Options(width=8.0, title=long))
    text = titled._suptitle.get_text()
    assert text.replace("\n", " ") == long and "\n" in text  # wrapped to the width
    titled.canvas.draw()
    box = titled._suptitle.get_window_extent()
    assert 0 <= box.x0 and box.x1 <= titled.bbox.x1  # not cut at either edge


def test_the_flight_shading_has_one_legend_entry(fig) -> None:
    legends = [ax.get_legend() for ax in _axes(fig) if ax.get_legend() is not None]
    texts = [t.get_text() for legend in legends for t in legend.get_texts()]
    assert sum(t.startswith("flight") for t in texts) == 1


def test_size_and_dpi_of_the_saved_figure(paper, tmp_path: Path) -> None:
    from matplotlib.image import imread

    from viz.figures.plots import save_plot

    path = save_plot(paper, tmp_path / "f.png", dpi=50, size=(8.0, 10.0))
    h, w = imread(path).shape[:2]
    assert (w, h) == (400, 500)


def test_panel_a_includes_a_box_the_robot_reached(paper) -> None:
    """A box beginning just past the farthest point the stick figure reached (where a run
    that hit it would end) is drawn whole; one far beyond the course is not."""
    import dataclasses

    from viz.figures.fig5 import plot_fig5

    reach = float(paper["foot_pos"][:, :, 0].max())  # the figure's farthest point: a foot's
    near_lo, far_lo = reach + 0.05, float(paper["q"][:, 0].max()) + 5.0
    boxes = [
        {"name": "hit", "center": [near_lo + 0.3, 0.0, 0.1], "size": [0.6, 1.0, 0.2]},
        {"name": "far", "center": [far_lo + 0.3, 0.0, 0.1], "size": [0.6, 1.0, 0.2]},
    ]
    scenario = {**paper.scenario, "terrain": {**paper.scenario.get("terrain", {}), "boxes": boxes}}
    fig = plot_fig5(dataclasses.replace(paper, scenario=scenario))
    ax = next(a for a in _axes(fig) if a.get_title().startswith("(a)"))
    lo, hi = ax.get_xlim()
    assert lo <= near_lo and near_lo + 0.6 <= hi
    assert hi < far_lo
