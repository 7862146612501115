"""Walking (section III-A): the Bezier gait, the step clock, the VLIP and the walking
controller that ties them to the leg IK and the ERG.

Modules: ``bezier_gait``, ``step_clock`` (a step ends on touchdown), ``vlip`` (eq:model_vlip),
``params`` (:class:`WalkingParams`), ``controller`` (:class:`WalkingController`).
"""
