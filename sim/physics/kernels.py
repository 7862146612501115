"""Which step kernel a run takes: the compiled twin or the Python reference.

:func:`kernel_class` chooses by the simulator's ``backend`` (``"compiled"``, ``"python"``,
``"auto"``; ``None``: ``$HARPY_KERNEL``, else ``auto``), through the one loader of every
twin (:mod:`harpy_control.backend`, which says once, in one line, when a twin falls back);
:func:`make_kernel` builds it, on the Python kernel where the compiled one cannot stand for
the robot's model.
"""

from __future__ import annotations

import logging
from typing import Any

from harpy_control.robot.model import HarpyModel
from sim.physics.compiled_kernel import KERNEL_ENV, STEP_KERNEL, CompiledStepKernel
from sim.physics.step_kernel import ModelMismatch, PythonStepKernel

__all__ = ["KERNEL_ENV", "STEP_KERNEL", "kernel_class", "make_kernel"]

logger = logging.getLogger(__name__)


def kernel_class(backend: str | None = None) -> type:
    """The step kernel to use for ``backend`` (see the module's text).

    Raises:
        ScenarioError: An unknown choice, or ``"compiled"`` where the twin does not load.
    """
    return PythonStepKernel if STEP_KERNEL.load(backend) is None else CompiledStepKernel


def make_kernel(kernel_type: type, robot: HarpyModel, *args: Any) -> Any:
    """``kernel_type(robot, *args)``; where the compiled kernel refuses the robot's model
    (:class:`ModelMismatch`), the Python kernel on that model instead, with a logged
    warning."""
    try:
        return kernel_type(robot, *args)
    except ModelMismatch as exc:
        logger.warning("%s: this run takes the Python step kernel", exc)
        return PythonStepKernel(robot, *args)
