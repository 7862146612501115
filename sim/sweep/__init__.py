"""Monte-Carlo sweeps on Dask: many runs of one scenario under drawn conditions.

Modules: ``runner`` (:func:`run_sweep`), ``sample`` (one sample's scenario, URDF and run),
``distributions`` (``--vary`` values), ``urdf_scaling`` (scaled robots), ``report``
(``results.csv``, ``summary.json``, plots).
"""

from harpy_control.compat import forward_names

__all__: list[str] = []
# the old module of this path: its names, forwarded
__getattr__ = forward_names("sim.sweep", "sim.sweep.runner")
