"""What a run leaves and how it ends: the run's record and its ``.npz`` I/O, files written
atomically, and SIGINT/SIGTERM turned into a clean stop. Below both ``sim`` (which writes a
record) and ``viz`` (which reads one).

Modules: ``record`` (:class:`Record`), ``atomic_file`` (``write_atomic``), ``signals``
(``stop_on_signals``, ``sigterm_as_interrupt``).
"""
