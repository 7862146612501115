"""The controllers' optional compiled modules, and the choice between them and Python.

Two parts of the controllers have a compiled twin, built at install beside the step kernel
(``kernel/``, nanobind) and held to the Python by their tests: the flight MPC's tick
(``harpy_control/_harpy_mpc``, :mod:`harpy_control.compiled_mpc`) and the legs' IK
(``harpy_control/_harpy_ik``, :class:`harpy_control.inverse_kinematics.LegIK`). The Python is
the readable reference and the fallback. Each has an environment variable (``HARPY_MPC``,
``HARPY_IK``; or the class's ``implementation`` argument): ``python`` forces the Python,
``compiled`` requires the compiled one, unset or ``auto`` takes it where it is built and
loads and otherwise runs on Python without a word (the step kernel's notice already says
when the compiled build is missing). ``HARPY_KERNEL`` (the simulation's step kernel) is
independent of both.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

from harpy_control.exceptions import ScenarioError

__all__ = ["CompiledModule"]


class CompiledModule:
    """One optional compiled module: loaded once, on first use.

    Args:
        module: Its name in the package (``_harpy_mpc``).
        env: Its environment variable (``HARPY_MPC``).
        what: What it is, for the error (``the compiled MPC``).
    """

    def __init__(self, module: str, env: str, what: str) -> None:
        self.module, self.env, self.what = module, env, what
        self._module: ModuleType | None = None
        self._error: str | None = None
        self._tried = False

    def _load(self) -> ModuleType | None:
        if not self._tried:
            self._tried = True
            try:
                module = importlib.import_module(f"harpy_control.{self.module}")
            except ImportError as exc:  # not built here
                self._error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                return None
            built = getattr(module, "pinocchio_version", None)
            if built is not None:  # on libpinocchio: it must be the one imported here
                import pinocchio as pin

                if built != pin.__version__:
                    self._error = f"built against Pinocchio {built}, this is {pin.__version__}"
                    return None
            self._module = module
        return self._module

    def error(self) -> str | None:
        """Why the module does not load here (``None``: it does)."""
        self._load()
        return self._error

    def load(self, choice: str | None = None) -> ModuleType | None:
        """The module to use, or ``None`` for the Python: ``choice`` (or the environment
        variable) ``python``, ``compiled`` or ``auto``.

        Raises:
            ScenarioError: An unknown choice, or ``compiled`` where the module does not load.
        """
        raw = os.environ.get(self.env, "auto") if choice is None else choice
        choice = raw.strip().lower()
        if choice == "python":
            return None
        if choice not in ("", "auto", "compiled"):
            raise ScenarioError(f"{self.env} = {raw!r}: expected 'python', 'compiled' or 'auto'")
        module = self._load()
        if module is None and choice == "compiled":
            raise ScenarioError(
                f"{self.env}=compiled, but {self.what} does not load: {self._error}"
            )
        return module
