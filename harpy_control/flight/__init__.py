"""Flight (section III-C): the two-body model, its references, the condensed MPC and its QP
solvers, the flight stack on the full robot, the jump planner and the jump controller.

Modules: ``two_body_model`` (eq:eom_accel_dp), ``references``, ``condensing``, ``qp_solvers``,
``mpc`` (:class:`FlightMPC`, with a compiled twin of its tick), ``stack`` (:class:`FlightStack`),
``jump_planner``, ``jump_params`` (:class:`JumpParams`), ``jump`` (:class:`JumpController`).
"""
