"""One exception type per failure kind. All derive from HarnessError, and from the
built-in type a caller would expect, so either can be caught."""
from __future__ import annotations


class HarnessError(Exception):
    """Base class of every error the harness raises on purpose."""


class SystemStructureError(HarnessError, ValueError):
    """The system is malformed: missing FMU, unknown component or variable, wrong causality or type."""


class AlgebraicLoopError(HarnessError, ValueError):
    """The connections form a loop of direct feedthrough; the message lists its variables."""


class FmuError(HarnessError, RuntimeError):
    """An FMU call returned an error status (component, call and time in the message)."""


class InitializationError(HarnessError, RuntimeError):
    """Initialization failed, e.g. the exchange of connected values did not converge."""


class ScenarioError(HarnessError, ValueError):
    """A scenario or sweep file is invalid (the key and the file in the message)."""
