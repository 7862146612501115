"""Live viewing on 127.0.0.1: the meshcat server, its page, and a run shown as it is simulated.

Modules: ``server``, ``page``, ``run``.
"""

from harpy_control.compat import forward_names

__all__: list[str] = []
# the old module of this path: its names, forwarded
__getattr__ = forward_names("viz.live", "viz.live.server")
