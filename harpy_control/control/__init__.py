"""The controller plug-in contract and the controllers that are no single mode's.

Modules: ``contract`` (:class:`Controller`, :class:`Observation`, :class:`Command`),
``terrain_view`` (what a controller may know of the terrain), ``registry`` (controllers by
name, entry point or path), ``keywords`` (a controller whose parameters are a dataclass, as
keyword arguments), ``tuning`` (a robot's gains, over the controllers' defaults),
``standing`` (joint PD of a standing posture), ``frontal`` (roll and yaw by differential
thrust), ``supervisor`` (walk, stand and jump segments by gait cycle).
"""
