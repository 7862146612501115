"""Viewing a run: meshcat scenes, static HTML replays and plots, read from a run's record.

The viewer reads :class:`harpy_control.record.Record` and never imports the simulator loop.
Nothing here is imported by ``harpy run`` unless a viewing flag asks for it.
"""

__all__: list[str] = []
