"""The simulation loop: controllers at their rates with zero-order hold over the physics.

Modules: ``simulator`` (:class:`Simulator`), ``observer`` (what a live observer is handed),
``perception`` (the terrain as controllers see it), ``faults`` (thruster faults),
``noise`` (sensor noise).
"""
