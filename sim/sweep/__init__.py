"""Monte-Carlo sweeps on Dask: many runs of one scenario under drawn conditions.

Modules: ``runner`` (:func:`run_sweep`), ``sample`` (one sample's scenario, URDF and run),
``distributions`` (``--vary`` values), ``urdf_scaling`` (scaled robots), ``report``
(``results.csv``, ``summary.json``, plots).
"""
