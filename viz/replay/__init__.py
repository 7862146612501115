"""Replays: the meshcat scene of a run, its animation and camera, and the static HTML export.

Modules: ``visuals``, ``scene``, ``animation``, ``camera``, ``html_export``.
"""
