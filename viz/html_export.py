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
import logging
import re
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import umsgpack

from harpy_control.atomic_file import write_atomic
from harpy_control.exceptions import HarpyError
from harpy_control.record import Record
from viz.animation import DEFAULT_FPS, Replay, build_replay
from viz.scene import SceneStyle

__all__ = [
    "DEFAULT_BUDGET_BYTES",
    "HtmlExport",
    "export_html",
    "read_html_commands",
    "static_html",
    "viewer_js",
]

log = logging.getLogger(__name__)

DEFAULT_BUDGET_BYTES = 3_000_000
"""Size budget of a replay file [bytes]; a 12 s replay at 30 fps stays well under it."""

_BEGIN, _END = "/* harpy-commands-begin */", "/* harpy-commands-end */"
_TEMPLATE = """<!DOCTYPE html>
<html>
  <head>
    <meta charset="utf-8">
    <title>{title}</title>
    <style>
      body {{ margin: 0; }}
      #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
      #harpy-info {{ position: absolute; left: 8px; top: 8px; font: 13px sans-serif;
        color: #fff; background: rgba(0, 0, 0, 0.4); padding: 4px 8px; border-radius: 3px; }}
    </style>
  </head>
  <body>
    <div id="meshcat-pane"></div>
    <div id="harpy-info">{info}</div>
    <script>
{viewer_js}
    </script>
    <script>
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
  </body>
</html>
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


def static_html(packed: list[bytes], title: str = "harpy replay", info: str = "") -> str:
    """The page: meshcat's viewer and the packed commands (see the module docstring)."""
    lines = ",\n".join(f'"{base64.b64encode(p).decode("ascii")}"' for p in packed)
    return _TEMPLATE.format(
        title=html.escape(title),
        info=html.escape(info),
        viewer_js=viewer_js(),
        begin=_BEGIN,
        end=_END,
        commands=lines,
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


def export_html(
    record: Record | Replay,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    budget_bytes: int = DEFAULT_BUDGET_BYTES,
    style: SceneStyle | None = None,
) -> HtmlExport:
    """Write a self-contained HTML replay of a run.

    Args:
        record: The run (or a :class:`~viz.animation.Replay` already built from one; then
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
    page = static_html(replay.packed(), title=f"harpy replay: {name}", info=info)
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
