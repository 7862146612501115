"""The Explicit Reference Governor (section III-B) and the ground-force constraints it
keeps.

Modules: ``governor`` (the ERG, with a compiled twin of its update), ``grf_constraints``
(the friction pyramid as rows affine in the applied reference), ``lean_constraints`` (single
support), ``support_phase_in`` (a new support set phased in).
"""
