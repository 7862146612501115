"""The physics: ground and terrain, the right-hand side, RK4 on the manifold, the step
kernels.

Modules: ``ground`` (eq:ground_model, eq:ground_forces), ``terrain`` (ground plus boxes),
``friction_patches``, ``disturbances`` (pushes), ``dynamics`` (the readable right-hand side),
``integrator`` (RK4), ``stiff_step`` (a step bounded through an impact), ``step_kernel``
(the steps between two events, in Python), ``compiled_kernel`` (its compiled twin).
"""
