"""Viewing a run: meshcat scenes, static HTML replays and plots, read from a run's record.

The viewer reads :class:`harpy_control.record.Record` and never imports the simulator loop.
Names are imported on first use (``viz.export_html`` loads meshcat, ``viz.save_plot``
loads matplotlib, neither loads the other), so ``import viz`` alone loads neither.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from viz.animation import DEFAULT_FPS, Replay, ReplayFrames, build_replay
    from viz.camera import CameraPlan, CameraStyle
    from viz.fig5 import Fig5Options, fig5_pages
    from viz.html_export import HtmlExport, export_html, read_html_commands
    from viz.live import LiveViewer, serve_replay
    from viz.live_run import LiveRun
    from viz.plots import plot_fig5, plot_record, save_plot
    from viz.scene import ReplayScene, SceneStyle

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
    "DEFAULT_FPS": "viz.animation",
    "Replay": "viz.animation",
    "ReplayFrames": "viz.animation",
    "build_replay": "viz.animation",
    "CameraPlan": "viz.camera",
    "CameraStyle": "viz.camera",
    "Fig5Options": "viz.fig5",
    "fig5_pages": "viz.fig5",
    "HtmlExport": "viz.html_export",
    "export_html": "viz.html_export",
    "read_html_commands": "viz.html_export",
    "LiveViewer": "viz.live",
    "serve_replay": "viz.live",
    "LiveRun": "viz.live_run",
    "plot_fig5": "viz.plots",
    "plot_record": "viz.plots",
    "save_plot": "viz.plots",
    "ReplayScene": "viz.scene",
    "SceneStyle": "viz.scene",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'viz' has no attribute '{name}'")
    return getattr(importlib.import_module(module), name)
