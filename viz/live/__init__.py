"""Live viewing on 127.0.0.1: the meshcat server, its page, and a run shown as it is simulated.

Modules: ``server``, ``page``, ``run``.
"""
