"""Matplotlib figures of a run: the record's plots and the paper's Fig. 5.

Modules: ``signals`` (what both read from a record), ``plots``, ``fig5``.
"""
