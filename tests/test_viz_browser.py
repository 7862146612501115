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
    from viz.html_export import export_html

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
