"""A replay opened in headless Chromium, offline, from a file:// URL.

A script injected before ``</body>`` walks the viewer's scene tree and animator (after the
page's own scripts have run) and writes a JSON summary into the DOM, which
``--dump-dom`` prints. Skips, saying why, only when no Chromium binary is installed
(``.ci/run`` installs Debian's ``chromium``).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import BROWSER_MARKER
from test_viz import (
    ARROWS,
    LINKS,
    METRES_PER_NEWTON,
    OBSTACLE,
    row_of,
    run_record,
    with_signals,
)

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
SEEK_S = 0.3  # the summary seeks the animation here and reads the arrows

SUMMARY_SCRIPT = """
<script>
(function () {
  var out = {};
  try {
    function fullPath(obj) {
      var parts = [];
      for (var o = obj; o && o !== viewer.scene; o = o.parent) parts.unshift(o.name);
      return "/" + parts.join("/");
    }
    function walk(node, prefix, acc) {
      for (var name in node.children) {
        var child = node.children[name];
        acc.push({path: prefix + "/" + name, mesh: !!child.object.isMesh,
                  line: !!child.object.isLine});
        walk(child, prefix + "/" + name, acc);
      }
    }
    var nodes = [];
    walk(viewer.scene_tree, "", nodes);
    out.nodes = nodes;
    var a = viewer.animator;
    out.duration = a.duration;
    out.clips = a.actions.map(function (x) {
      return {root: fullPath(x.getRoot()), duration: x._clip.duration};
    });
    a.seek(%(seek)s);
    out.arrows = {};
    %(arrows)s.forEach(function (p) {
      var o = viewer.scene_tree.find(p.split("/").filter(function (s) { return s; })).object;
      out.arrows[p] = {scale: o.scale.toArray(), position: o.position.toArray(),
                       visible: o.visible};
    });
    out.resources = performance.getEntriesByType("resource").map(function (r) {
      return r.name;
    });
  } catch (e) {
    out.error = String(e) + "\\n" + e.stack;
  }
  var pre = document.createElement("pre");
  pre.id = "harpy-summary";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
</script>
"""


def find_browser() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def inject(page_text: str, script: str) -> str:
    """The page with ``script`` before ``</body>`` (after the page's own scripts)."""
    i = page_text.rindex("</body>")
    return page_text[:i] + script + page_text[i:]


def read_summary(dom: str) -> dict:
    m = re.search(r'<pre id="harpy-summary">(.*?)</pre>', dom, re.S)
    assert m, "the injected script wrote no summary: " + dom[-2000:]
    data = json.loads(html.unescape(m.group(1)))
    assert "error" not in data, data["error"]
    return data


def dump_dom(browser: str, page: Path, profile: Path) -> str:
    """``--dump-dom`` of a file:// page, networking off; every process is stopped after."""
    args = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # software WebGL for the viewer
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--host-resolver-rules=MAP * ~NOTFOUND",  # no name resolves: no network at all
        "--proxy-server=127.0.0.1:9",
        f"--user-data-dir={profile}",
        "--window-size=1280,800",
        "--virtual-time-budget=15000",
        "--dump-dom",
        page.as_uri(),
    ]
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: killed as one
    )
    try:
        out, err = proc.communicate(timeout=90)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 0, err[-2000:]
    return out


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    browser = find_browser()
    if browser is None:
        pytest.skip(
            f"no Chromium binary on PATH (looked for {', '.join(BROWSERS)}); "
            "install Debian's 'chromium' package to run the browser test"
        )
    from viz.replay.html_export import export_html

    record = with_signals(run_record(0.5, [OBSTACLE]))
    out = tmp_path_factory.mktemp("browser")
    result = export_html(record, out / "replay.html")
    text = result.path.read_text(encoding="utf-8")
    script = SUMMARY_SCRIPT % {"seek": SEEK_S, "arrows": json.dumps(list(ARROWS))}
    i = text.rindex("</body>")
    page = out / "probe.html"
    page.write_text(text[:i] + script + text[i:], encoding="utf-8")
    dom = dump_dom(browser, page, out / f"{BROWSER_MARKER}-profile")
    m = re.search(r'<pre id="harpy-summary">(.*?)</pre>', dom, re.S)
    assert m, "the injected script wrote no summary: " + dom[-2000:]
    data = json.loads(html.unescape(m.group(1)))
    assert "error" not in data, data["error"]
    return record, result, data


def test_the_scene_tree_holds_links_obstacles_and_arrows(summary) -> None:
    _, _, data = summary
    nodes = {n["path"]: n for n in data["nodes"]}
    for link in LINKS:
        meshes = [
            p for p, n in nodes.items() if p.startswith(f"/meshcat/robot/{link}/") and n["mesh"]
        ]
        assert meshes, f"no mesh of link {link} in the browser's scene"
    assert nodes["/meshcat/terrain/obstacles/step/<object>"]["mesh"]
    assert nodes["/meshcat/terrain/ground/<object>"]["mesh"]
    for arrow in ARROWS:
        assert nodes[f"{arrow}/shaft/<object>"]["mesh"] and nodes[f"{arrow}/head/<object>"]["mesh"]
    assert nodes["/meshcat/com/trail/000/<object>"]["line"]
    assert nodes["/meshcat/reference/path/<object>"]["line"]


def test_the_animation_lasts_the_run_and_moves_the_arrows(summary) -> None:
    record, result, data = summary
    assert data["duration"] == pytest.approx(record.duration, abs=1.0 / result.fps)
    roots = [c["root"] for c in data["clips"]]
    assert len(roots) == len(set(roots))  # one clip (action) per animated node
    assert {f"/meshcat/robot/{link}" for link in LINKS} | set(ARROWS) <= set(roots)
    for clip in data["clips"]:
        assert clip["duration"] == pytest.approx(record.duration, abs=1.0 / result.fps)
    row = row_of(record, SEEK_S)
    for k, side in enumerate(("left", "right")):
        arrow = data["arrows"][f"/meshcat/forces/grf/{side}_foot"]
        f = record["grf"][row, k]
        assert arrow["visible"] is True
        assert arrow["scale"][2] == pytest.approx(np.linalg.norm(f) * METRES_PER_NEWTON, rel=1e-4)
        assert np.allclose(arrow["position"], record["foot_pos"][row, k], atol=1e-5)


def test_the_page_loaded_nothing_from_the_network(summary) -> None:
    _, _, data = summary
    assert [r for r in data["resources"] if not r.startswith(("data:", "blob:"))] == []


# ---------------------------------------------------------------- the camera of `paper`
CAMERA_SAMPLES = 61  # camera read at this many times, evenly over the run, ends included

CAMERA_SCRIPT = """
<script>
(function () {
  var out = {};
  try {
    // meshcat sizes its pane (and the camera's aspect) on the page's load event and at its
    // first animation frame; this probe runs before either when the parser does not yield
    // to the event loop in between (on a busy machine), so it asks for that sizing first
    viewer.set_3d_pane_size();
    var THREE = MeshCat.THREE;
    var robot = viewer.scene_tree.find(["meshcat", "robot"]).object;
    var a = viewer.animator, cam = viewer.camera;
    function frame(obj) {  // the box of obj in normalised device coordinates
      viewer.controls.update();
      viewer.scene.updateMatrixWorld(true);
      cam.updateMatrixWorld(true);
      cam.updateProjectionMatrix();
      var box = new THREE.Box3().setFromObject(obj), lo = box.min, hi = box.max;
      var x = [], y = [], z = [];
      [lo.x, hi.x].forEach(function (bx) { [lo.y, hi.y].forEach(function (by) {
        [lo.z, hi.z].forEach(function (bz) {
          var v = new THREE.Vector3(bx, by, bz).project(cam);
          x.push(v.x); y.push(v.y); z.push(v.z);
        });
      }); });
      return {x: [Math.min.apply(null, x), Math.max.apply(null, x)],
              y: [Math.min.apply(null, y), Math.max.apply(null, y)],
              z: [Math.min.apply(null, z), Math.max.apply(null, z)]};
    }
    function at(t) { a.seek(t); a.display_progress(t); harpy.update(); }
    out.duration = a.duration;
    out.aspect = cam.aspect;
    out.follow = [];
    for (var k = 0; k < %(n)d; k++) {
      var t = a.duration * k / (%(n)d - 1);
      at(t);
      var f = frame(robot);
      f.t = t;
      f.label = document.getElementById("harpy-info").textContent;
      out.follow.push(f);
    }
    // a user's zoom is kept while following: double the distance, play on
    at(0);
    var c = viewer.controls.target;
    cam.position.set(c.x + 2 * (cam.position.x - c.x), c.y + 2 * (cam.position.y - c.y),
                     c.z + 2 * (cam.position.z - c.z));
    var before = frame(robot);
    at(a.duration / 2);
    var d = cam.position.clone().sub(viewer.controls.target);
    out.zoomed = {before: before, distance_after: d.length()};
    at(0);
    harpy.setView(false);  // the whole course
    out.course = {button: document.getElementById("harpy-view").textContent,
                  start: frame(robot)};
    at(a.duration);
    out.course.end = frame(robot);
    out.course.obstacles = frame(viewer.scene_tree.find(["meshcat", "terrain",
                                                         "obstacles"]).object);
    harpy.setView(true);
    at(0);
    out.back = frame(robot);
    out.back_button = document.getElementById("harpy-view").textContent;
  } catch (e) {
    out.error = String(e) + "\\n" + e.stack;
  }
  var pre = document.createElement("pre");
  pre.id = "harpy-summary";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
</script>
"""


@pytest.fixture(scope="module")
def paper_camera(paper_outputs, tmp_path_factory):
    """The main job's replay (``harpy run paper --html``), its camera read in the browser."""
    browser = find_browser()
    if browser is None:
        pytest.skip(f"no Chromium binary on PATH (looked for {', '.join(BROWSERS)})")
    from harpy_control.io.record import Record

    record = Record.load(paper_outputs / "paper.npz")
    out = tmp_path_factory.mktemp("camera")
    page = out / "probe.html"
    script = CAMERA_SCRIPT % {"n": CAMERA_SAMPLES}
    text = (paper_outputs / "paper.html").read_text(encoding="utf-8")
    page.write_text(inject(text, script), encoding="utf-8")
    dom = dump_dom(browser, page, out / f"{BROWSER_MARKER}-profile")
    return record, read_summary(dom)


def _inside(f: dict, margin: float = 0.0) -> bool:
    """The box is in front of the camera and inside the view (NDC within +-1)."""
    return (
        -1.0 + margin <= f["x"][0]
        and f["x"][1] <= 1.0 - margin
        and -1.0 + margin <= f["y"][0]
        and f["y"][1] <= 1.0 - margin
        and -1.0 < f["z"][0]
        and f["z"][1] < 1.0
    )


def _height_fraction(f: dict) -> float:
    return (f["y"][1] - f["y"][0]) / 2.0


def test_the_camera_starts_on_the_robot_and_follows_it_through_paper(paper_camera) -> None:
    """At t = 0, at the end and at every sample between, the robot (three.js's own box of
    its meshes, projected by the page's camera) is inside the view and spans at least a
    quarter of its height."""
    record, data = paper_camera
    assert data["duration"] == pytest.approx(record.duration, abs=0.05)
    assert data["aspect"] > 1.2  # a landscape window (1280 x 800 less the browser bars)
    samples = data["follow"]
    assert samples[0]["t"] == 0.0 and samples[-1]["t"] == pytest.approx(record.duration)
    for f in samples:
        assert _inside(f), f"robot outside the view at t = {f['t']:.2f} s: {f}"
        assert _height_fraction(f) >= 0.25, f"robot too small at t = {f['t']:.2f} s: {f}"
        assert _height_fraction(f) <= 0.9, f"robot too close at t = {f['t']:.2f} s: {f}"


def test_the_time_and_mode_are_shown_as_it_plays(paper_camera) -> None:
    record, data = paper_camera
    modes = record["mode"]
    for f in data["follow"]:
        m = re.search(r"t = (\d+\.\d\d) s of (\d+\.\d\d) s", f["label"])
        assert m, f["label"]
        assert float(m.group(1)) == pytest.approx(f["t"], abs=0.0051)
        assert float(m.group(2)) == pytest.approx(record.duration, abs=0.0051)
        row = min(len(modes) - 1, int(f["t"] / record.meta["dt"] + 1e-6))
        assert record.mode_names[modes[row]] in f["label"]


def test_a_users_zoom_is_kept_while_following(paper_camera) -> None:
    _, data = paper_camera
    zoomed = data["zoomed"]
    assert _height_fraction(zoomed["before"]) < _height_fraction(data["follow"][0]) * 0.6
    follow0 = data["follow"][0]
    assert zoomed["distance_after"] > 0  # moved with the target, the offset kept
    # after switching to the course and back, the zoomed offset is restored
    assert _height_fraction(data["back"]) == pytest.approx(
        _height_fraction(zoomed["before"]), rel=0.05
    )
    assert data["back_button"] == "view: following the robot"
    assert follow0["label"]


def test_the_course_view_shows_the_start_the_end_and_every_obstacle(paper_camera) -> None:
    _, data = paper_camera
    course = data["course"]
    assert course["button"] == "view: whole course"
    for key in ("start", "end", "obstacles"):
        assert _inside(course[key]), f"{key} outside the course view: {course[key]}"
    assert _height_fraction(course["start"]) < _height_fraction(data["follow"][0])


# ---------------------------------------------------------------- the live page
LIVE_SCRIPT = """
<script>
(function () {
  var out = {};
  try {
    var THREE = MeshCat.THREE;
    function bytes(b64) {
      var s = atob(b64), a = new Uint8Array(s.length);
      for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
      return a;
    }
    %(commands)s.forEach(function (c) { viewer.handle_command_bytearray(bytes(c)); });
    harpy.update();
    viewer.controls.update();
    viewer.scene.updateMatrixWorld(true);
    var cam = viewer.camera;
    cam.updateMatrixWorld(true);
    cam.updateProjectionMatrix();
    var box = new THREE.Box3().setFromObject(viewer.scene_tree.find(["meshcat", "robot"]).object);
    var ys = [], xs = [];
    [box.min.x, box.max.x].forEach(function (bx) { [box.min.y, box.max.y].forEach(function (by) {
      [box.min.z, box.max.z].forEach(function (bz) {
        var v = new THREE.Vector3(bx, by, bz).project(cam);
        xs.push(v.x); ys.push(v.y);
      });
    }); });
    out.x = [Math.min.apply(null, xs), Math.max.apply(null, xs)];
    out.y = [Math.min.apply(null, ys), Math.max.apply(null, ys)];
    out.label = document.getElementById("harpy-info").textContent;
    out.torso_x = viewer.scene_tree.find(["meshcat", "robot", "torso"]).object.position.x;
  } catch (e) {
    out.error = String(e) + "\\n" + e.stack;
  }
  var pre = document.createElement("pre");
  pre.id = "harpy-summary";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
</script>
"""


class _Capture:
    """A stand-in for the live viewer: keeps what a LiveRun sends."""

    url = "http://127.0.0.1:0/harpy/"

    def __init__(self) -> None:
        self.commands: list[dict] = []

    def send(self, commands, precision="single") -> None:
        self.commands.extend(commands)

    send_batch = send

    def close(self) -> None:
        pass


def test_the_live_page_follows_the_robot_and_shows_the_time(tmp_path) -> None:
    """The live viewer's page, fed what a LiveRun sends for a walk 1.5 s in (offline, no
    server), has the robot in view, large, and the simulated time in its label."""
    browser = find_browser()
    if browser is None:
        pytest.skip(f"no Chromium binary on PATH (looked for {', '.join(BROWSERS)})")
    import base64

    from harpy_control import RobotModel
    from sim.loop.observer import StepSample
    from viz.live.page import live_page_html
    from viz.live.run import LiveRun
    from viz.replay.animation import pack_command
    from viz.replay.html_export import viewer_js

    record = run_record(1.5)
    robot = RobotModel(record.urdf, "<record>")
    capture = _Capture()
    q = record["q"]
    q_moved = q[-1].copy()
    q_moved[0] += 2.0  # far from where the camera started: following must move it
    live = LiveRun(robot, record.scenario, q[0], 1.5, record.meta["dt"], realtime=0.0,
                   viewer=capture, announce=lambda line: None)  # fmt: skip
    row = len(q) - 1
    live(StepSample.of(1.5, q_moved, record["v"][row], record["foot_pos"][row],
                       record["grf"][row], record["thrust"][row]))  # fmt: skip
    blobs = [base64.b64encode(pack_command(c)).decode("ascii") for c in capture.commands]
    page = tmp_path / "live.html"
    script = LIVE_SCRIPT % {"commands": json.dumps(blobs)}
    page.write_text(inject(live_page_html(viewer_js()), script), encoding="utf-8")
    data = read_summary(dump_dom(browser, page, tmp_path / f"{BROWSER_MARKER}-profile"))
    assert data["torso_x"] == pytest.approx(q_moved[0], abs=1e-4)
    assert -1.0 <= data["x"][0] and data["x"][1] <= 1.0
    assert -1.0 <= data["y"][0] and data["y"][1] <= 1.0
    assert (data["y"][1] - data["y"][0]) / 2.0 >= 0.25
    assert "t = 1.50 s" in data["label"]
