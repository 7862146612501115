"""The robot: its URDF read and validated, the roles of its frames, the robots by name,
its Pinocchio model with everything derived from it, and the legs' kinematics.

Modules: ``urdf_validation`` (a robot file checked before Pinocchio sees it), ``description``
(the ``<harpy>`` roles), ``overlay`` (the roles of a URDF we did not draw, as TOML),
``library`` (robots by name: Harpy and example-robot-data's), ``model`` (:class:`RobotModel`:
derived parameters, kinematics, Jacobians, ABA), ``link_geometry`` (the links' shapes),
``leg_kinematics`` (closed-form sagittal leg), ``leg_ik`` (damped least-squares IK, with a
compiled twin), ``robots/`` (each robot's file of roles and gains).
"""
