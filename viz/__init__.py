"""Viewing a run: meshcat scenes, static HTML replays and plots, read from a run's record.

The viewer reads :class:`harpy_control.io.record.Record` and never imports the simulator loop.
Names are imported on first use (``viz.export_html`` loads meshcat, ``viz.save_plot``
loads matplotlib, neither loads the other), so ``import viz`` alone loads neither.

The subpackages: ``replay`` (the scene, animation, camera and static HTML export), ``live``
(the viewer's server and page, a run shown live) and ``figures`` (plots, the paper's Fig. 5).
The modules' paths from before the subpackages still import (:mod:`harpy_control.compat`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from harpy_control.compat import install_aliases

if TYPE_CHECKING:
    from viz.figures.fig5 import Fig5Options, fig5_pages
    from viz.figures.plots import plot_fig5, plot_record, save_plot
    from viz.live.run import LiveRun
    from viz.live.server import LiveViewer, serve_replay
    from viz.replay.animation import DEFAULT_FPS, Replay, ReplayFrames, build_replay
    from viz.replay.camera import CameraPlan, CameraStyle
    from viz.replay.html_export import HtmlExport, export_html, read_html_commands
    from viz.replay.scene import ReplayScene, SceneStyle

__all__ = [
    "DEFAULT_FPS",
    "CameraPlan",
    "CameraStyle",
    "Fig5Options",
    "HtmlExport",
    "LiveRun",
    "LiveViewer",
    "Replay",
    "ReplayFrames",
    "ReplayScene",
    "SceneStyle",
    "build_replay",
    "export_html",
    "fig5_pages",
    "plot_fig5",
    "plot_record",
    "read_html_commands",
    "save_plot",
    "serve_replay",
]

_WHERE = {
    "DEFAULT_FPS": "viz.replay.animation",
    "Replay": "viz.replay.animation",
    "ReplayFrames": "viz.replay.animation",
    "build_replay": "viz.replay.animation",
    "CameraPlan": "viz.replay.camera",
    "CameraStyle": "viz.replay.camera",
    "Fig5Options": "viz.figures.fig5",
    "fig5_pages": "viz.figures.fig5",
    "HtmlExport": "viz.replay.html_export",
    "export_html": "viz.replay.html_export",
    "read_html_commands": "viz.replay.html_export",
    "LiveViewer": "viz.live.server",
    "serve_replay": "viz.live.server",
    "LiveRun": "viz.live.run",
    "plot_fig5": "viz.figures.plots",
    "plot_record": "viz.figures.plots",
    "save_plot": "viz.figures.plots",
    "ReplayScene": "viz.replay.scene",
    "SceneStyle": "viz.replay.scene",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'viz' has no attribute '{name}'")
    return getattr(importlib.import_module(module), name)


_MOVED = {
    "viz.scene": "viz.replay.scene",
    "viz.visuals": "viz.replay.visuals",
    "viz.animation": "viz.replay.animation",
    "viz.camera": "viz.replay.camera",
    "viz.html_export": "viz.replay.html_export",
    "viz.live_page": "viz.live.page",
    "viz.live_run": "viz.live.run",
    "viz.plots": "viz.figures.plots",
    "viz.fig5": "viz.figures.fig5",
}
install_aliases(_MOVED)
