"""Bolt's replay in headless Chromium (issue 16): ``harpy run stand --robot bolt --html``.

The page is opened offline from a file:// URL as in ``tests/viz/test_viz_browser.py``; a script
walks the viewer's scene tree and reports, per node, whether it holds a three.js mesh and
how many vertices its geometry has. Bolt's nine STL meshes (body, and per leg shoulder,
upper leg, lower leg, foot) must be there as meshes with the vertices of their STL files,
which are counted here from the files themselves (binary STL: 3 vertices per triangle).
"""

from __future__ import annotations

import re
import struct

import pytest
from conftest import BROWSER_MARKER, run_harpy
from test_viz_browser import dump_dom, find_browser, inject, read_summary

from harpy_control.robot.library import erd_share, robot_source

MESH_SCRIPT = """
<script>
(function () {
  var out = {};
  try {
    var nodes = [];
    (function walk(node, prefix) {
      for (var name in node.children) {
        var child = node.children[name], o = child.object, g = o.geometry;
        var count = 0;
        o.traverse(function (m) {
          if (m.isMesh && m.geometry && m.geometry.attributes.position) {
            count += m.geometry.attributes.position.count;
          }
        });
        nodes.push({path: prefix + "/" + name, mesh: !!o.isMesh, vertices: count});
        walk(child, prefix + "/" + name);
      }
    })(viewer.scene_tree, "");
    out.nodes = nodes;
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


def _stl_vertices(data: bytes) -> int:
    """Vertices three.js's STL loader makes of a file: 3 per triangle (binary STL)."""
    (triangles,) = struct.unpack_from("<I", data, 80)
    assert len(data) == 84 + 50 * triangles, "not a binary STL"
    return 3 * triangles


def test_bolt_stand_replay_shows_its_meshes_in_chromium(tmp_path) -> None:
    browser = find_browser()
    if browser is None:
        pytest.skip("no Chromium binary on PATH; install Debian's 'chromium' package")
    page = tmp_path / "b.html"
    proc = run_harpy(
        "run", "stand", "--robot", "bolt", "--duration", "0.3", "--html", str(page),
        "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    probe = tmp_path / "probe.html"
    probe.write_text(inject(page.read_text(encoding="utf-8"), MESH_SCRIPT), encoding="utf-8")
    data = read_summary(dump_dom(browser, probe, tmp_path / f"{BROWSER_MARKER}-profile"))

    # every <visual> mesh of Bolt's URDF, by link, with its file's vertex count
    text = robot_source("bolt").text
    share = erd_share()
    expected: dict[str, int] = {}
    for link, body in re.findall(r'<link name="([^"]+)">(.*?)</link>', text, re.S):
        for visual in re.findall(r"<visual>(.*?)</visual>", body, re.S):
            m = re.search(r'filename="package://example-robot-data/([^"]+\.stl)"', visual)
            if m:
                expected[link] = _stl_vertices((share / m.group(1)).read_bytes())
    assert len(expected) == 9

    found: dict[str, int] = {}
    for node in data["nodes"]:
        parts = node["path"].strip("/").split("/")
        if "forces" in parts:  # the force arrows at the feet are not the robot's links
            continue
        if node["mesh"] and node["vertices"] > 0:
            link = next((p for p in parts if p in expected), None)
            if link is not None:
                found[link] = found.get(link, 0) + node["vertices"]
    assert found == expected, (found, expected)
