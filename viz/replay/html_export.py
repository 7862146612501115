"""Self-contained static HTML replays, as meshcat's own static export builds them.

The file holds meshcat's viewer (``meshcat/viewer/dist/main.min.js``, inlined) and the
replay's commands: each command is lowered by meshcat (``SetObject(...).lower()``, ...),
packed with msgpack (``umsgpack``, as meshcat's ``ViewerWindow.send``) and stored base64;
the page decodes them in order and feeds them to ``viewer.handle_command_bytearray``, which
is what the ``fetch(data:...)`` lines of meshcat's ``static_html`` do (decoding them
synchronously keeps their order). No server is started and nothing is fetched at view time;
the animation has meshcat's time slider (Open Controls -> Animations).

The file is written atomically (a temporary file, then ``os.replace``). A size budget warns
(``logging.warning``, and :attr:`HtmlExport.over_budget`) when a replay would exceed it;
the file is still written.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import re
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import umsgpack

from harpy_control.exceptions import HarpyError
from harpy_control.io.atomic_file import write_atomic
from harpy_control.io.record import Record
from viz.replay.animation import DEFAULT_FPS, Replay, build_replay
from viz.replay.scene import SceneStyle

__all__ = [
    "DEFAULT_BUDGET_BYTES",
    "HtmlExport",
    "export_html",
    "read_html_commands",
    "replay_modes",
    "static_html",
    "viewer_js",
]

log = logging.getLogger(__name__)

DEFAULT_BUDGET_BYTES = 3_000_000
"""Size budget of a replay file [bytes]; a 12 s replay at 30 fps stays well under it."""

_BEGIN, _END = "/* harpy-commands-begin */", "/* harpy-commands-end */"
PAGE_TOP = """<!DOCTYPE html>
<html>
  <head>
    <meta charset="utf-8">
    <title>{title}</title>
    <style>
      body {{ margin: 0; }}
      #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
      #harpy-bar {{ position: absolute; left: 8px; top: 8px; font: 13px sans-serif; }}
      #harpy-info, #harpy-view {{ color: #fff; background: rgba(0, 0, 0, 0.45);
        padding: 4px 8px; border-radius: 3px; border: 0; font: inherit; }}
      #harpy-info {{ font-variant-numeric: tabular-nums; }}
      #harpy-view {{ margin-top: 4px; cursor: pointer; display: block; }}
    </style>
  </head>
  <body>
    <div id="meshcat-pane"></div>
    <div id="harpy-bar">
      <div id="harpy-info">{info}</div>
      <button id="harpy-view" type="button" title="key: c">view: following the robot</button>
    </div>
    <script>
{viewer_js}
    </script>
"""
"""The top of a replay page and of the live page: the title, the viewer's pane, the
information bar and the view button, meshcat's viewer inlined (``title``, ``info``,
``viewer_js``)."""

_TEMPLATE = (
    PAGE_TOP
    + """    <script>
      var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
      (function () {{
        function bytes(b64) {{
          var s = atob(b64), a = new Uint8Array(s.length);
          for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
          return a;
        }}
        var commands = {begin}[
{commands}
        ]{end};
        for (var i = 0; i < commands.length; i++) {{
          viewer.handle_command_bytearray(bytes(commands[i]));
        }}
      }})();
    </script>
    <script>
{camera_js}
    </script>
  </body>
</html>
"""
)


_CAMERA_JS = """
      // The camera (viz.replay.camera). /Cameras/default stays at the origin, so the camera's
      // position and the orbit controls' target are both in three.js's world frame, which
      // is meshcat's "rotated" frame: world (x, y, z) is (x, z, -y) there. The target
      // follows the robot at the animation's time (or sits on the whole course) and the
      // camera moves with it: a user's orbit and zoom (camera minus target) are kept, per
      // view. The time is shown as it plays.
      var harpy = (function (plan, info) {
        var label = document.getElementById("harpy-info");
        var button = document.getElementById("harpy-view");
        var state = {follow: true, time: -1,
                     offsets: {follow: plan.follow_offset, course: plan.course_offset}};
        function rot(p) { return [p[0], p[2], -p[1]]; }
        function targetAt(t) {
          var ts = plan.times, n = ts.length, lo = 0, hi = n - 1;
          if (n === 0) return plan.course_target;
          if (t <= ts[0]) return plan.targets[0];
          if (t >= ts[hi]) return plan.targets[hi];
          while (hi - lo > 1) {
            var mid = (lo + hi) >> 1;
            if (ts[mid] <= t) lo = mid; else hi = mid;
          }
          var w = (t - ts[lo]) / (ts[hi] - ts[lo]), a = plan.targets[lo], b = plan.targets[hi];
          return [0, 1, 2].map(function (i) { return a[i] + w * (b[i] - a[i]); });
        }
        function modeAt(t) {
          var name = "";
          for (var i = 0; i < plan.modes.length && plan.modes[i][0] <= t + 1e-9; i++) {
            name = plan.modes[i][1];
          }
          return name;
        }
        function place(world) {  // move the target there, the camera with it
          var p = rot(world), c = viewer.controls.target, cam = viewer.camera.position;
          var d = [p[0] - c.x, p[1] - c.y, p[2] - c.z];
          if (d[0] === 0 && d[1] === 0 && d[2] === 0) return;
          c.set(p[0], p[1], p[2]);
          cam.set(cam.x + d[0], cam.y + d[1], cam.z + d[2]);
          viewer.set_dirty();
        }
        function update() {
          var t = viewer.animator.time || 0;
          place(state.follow ? targetAt(t) : plan.course_target);
          if (t !== state.time) {
            state.time = t;
            var mode = modeAt(t);
            label.textContent = info + " | t = " + t.toFixed(2) + " s of " +
              plan.duration.toFixed(2) + " s" + (mode ? " | " + mode : "");
          }
        }
        function setView(follow) {
          var c = viewer.controls.target, cam = viewer.camera.position;
          var key = state.follow ? "follow" : "course";
          state.offsets[key] = [cam.x - c.x, cam.y - c.y, cam.z - c.z];
          state.follow = !!follow;
          update();
          var o = state.offsets[state.follow ? "follow" : "course"];
          cam.set(c.x + o[0], c.y + o[1], c.z + o[2]);
          button.textContent = state.follow ? "view: following the robot" : "view: whole course";
          viewer.set_dirty();
        }
        viewer.controls.target.set(0, 0, 0);
        var o = plan.follow_offset, p0 = rot(targetAt(0));
        viewer.camera.position.set(p0[0] + o[0], p0[1] + o[1], p0[2] + o[2]);
        viewer.controls.target.set(p0[0], p0[1], p0[2]);
        var base = viewer.animator.update.bind(viewer.animator);
        viewer.animator.update = function () { base(); update(); };
        button.onclick = function () { setView(!state.follow); };
        document.addEventListener("keydown", function (e) {
          if (e.key === "c" && e.target === document.body) setView(!state.follow);
        });
        update();
        return {update: update, setView: setView, targetAt: targetAt, plan: plan, state: state};
      })(%(plan)s, %(info)s);
"""


@dataclass(frozen=True)
class HtmlExport:
    """What :func:`export_html` wrote.

    Attributes:
        path: The file.
        size_bytes: Its size [bytes].
        budget_bytes: The size budget [bytes].
        over_budget: ``size_bytes > budget_bytes`` (a warning was logged).
        frames: Animation frames.
        fps: Frames per second.
        duration: Clip duration = simulated duration [s].
        seconds: Wall time of the export [s].
    """

    path: Path
    size_bytes: int
    budget_bytes: int
    over_budget: bool
    frames: int
    fps: float
    duration: float
    seconds: float


@lru_cache(maxsize=1)
def viewer_js() -> str:
    """meshcat's viewer, ``meshcat/viewer/dist/main.min.js`` of the installed package."""
    import meshcat

    path = Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise HarpyError(f"cannot read meshcat's viewer '{path}': {exc.strerror}") from exc


def static_html(
    packed: list[bytes],
    title: str = "harpy replay",
    info: str = "",
    camera: dict[str, Any] | None = None,
) -> str:
    """The page: meshcat's viewer and the packed commands (see the module docstring), and
    with ``camera`` (:meth:`viz.replay.camera.CameraPlan.page_data` and ``duration``) the script
    that follows the robot, switches to the whole course and shows the time."""
    lines = ",\n".join(f'"{base64.b64encode(p).decode("ascii")}"' for p in packed)
    camera_js = ""
    if camera is not None:
        data = json.dumps(camera, separators=(",", ":")).replace("</", "<\\/")
        camera_js = _CAMERA_JS % {"plan": data, "info": json.dumps(info).replace("</", "<\\/")}
    return _TEMPLATE.format(
        title=html.escape(title),
        info=html.escape(info),
        viewer_js=viewer_js(),
        begin=_BEGIN,
        end=_END,
        commands=lines,
        camera_js=camera_js,
    )


def read_html_commands(path: str | Path) -> list[dict[str, Any]]:
    """Decode the commands of a replay written by :func:`export_html` (for checks).

    Raises:
        HarpyError: The file cannot be read or holds no harpy replay commands.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise HarpyError(f"cannot read '{path}': {exc.strerror}") from exc
    start, stop = text.find(_BEGIN), text.find(_END)
    if start < 0 or stop < start:
        raise HarpyError(f"'{path}' is not a harpy replay")
    blobs = re.findall(r'"([A-Za-z0-9+/=]+)"', text[start:stop])
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def replay_modes(record: Record) -> list[tuple[float, str]]:
    """The record's mode changes: ``(start time [s], mode name)``, the first at 0."""
    modes = np.asarray(record["mode"])
    if modes.size == 0:
        return []
    starts = np.r_[0, np.flatnonzero(np.diff(modes)) + 1]
    names = record.mode_names
    t = record["t"]
    return [
        (float(t[i]), names[int(modes[i])] if 0 <= modes[i] < len(names) else str(modes[i]))
        for i in starts
    ]


def export_html(
    record: Record | Replay,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    budget_bytes: int = DEFAULT_BUDGET_BYTES,
    style: SceneStyle | None = None,
) -> HtmlExport:
    """Write a self-contained HTML replay of a run.

    Args:
        record: The run (or a :class:`~viz.replay.animation.Replay` already built from one; then
            ``fps`` and ``style`` are its own).
        path: The ``.html`` file to write.
        fps: Frames per second of the animation.
        budget_bytes: Warn when the file is larger than this [bytes].
        style: How forces and trails are drawn.

    Raises:
        HarpyError: The record cannot be replayed, or the file cannot be written.
    """
    t0 = time.perf_counter()
    replay = record if isinstance(record, Replay) else build_replay(record, fps, style)
    rec = replay.record
    name = str(rec.scenario.get("name", "run"))
    info = f"{name}: {rec.status}, {replay.frames.duration:.2f} s"
    camera = None
    if replay.camera is not None:
        camera = replay.camera.page_data(replay_modes(rec))
        camera["duration"] = replay.frames.duration
    page = static_html(replay.packed(), title=f"harpy replay: {name}", info=info, camera=camera)
    data = page.encode("utf-8")
    path = Path(path)
    over = len(data) > budget_bytes
    if over:
        log.warning(
            "replay '%s' is %.2f MB, over its %.2f MB budget (%d frames at %g fps); "
            "a lower --fps makes it smaller",
            path,
            len(data) / 1e6,
            budget_bytes / 1e6,
            len(replay.frames.keys),
            replay.frames.fps,
        )
    write_atomic(path, lambda fh: fh.write(data), "replay")
    return HtmlExport(
        path=path,
        size_bytes=len(data),
        budget_bytes=int(budget_bytes),
        over_budget=over,
        frames=len(replay.frames.keys),
        fps=replay.frames.fps,
        duration=replay.frames.duration,
        seconds=time.perf_counter() - t0,
    )
