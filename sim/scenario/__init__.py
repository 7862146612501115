"""Scenarios: the TOML language that says what to run, the run's options, its metrics and
the built-in scenarios (``builtin/``).

Modules: ``loader`` (:func:`load_scenario`, :class:`Scenario`), ``options`` (``--param``,
``--controller``, output paths), ``metrics`` (from a record alone), ``box_clearance``.
"""
