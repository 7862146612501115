"""Small numerical helpers shared by the models and the controllers.

Modules: ``linalg3`` (3x3 solves on Python floats), ``profiles`` (smooth time profiles).
"""
