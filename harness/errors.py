"""The harness's exceptions: those of the engine (:mod:`harness.cosim.errors`), which the vehicle
layer raises too. All derive from HarnessError, and from the built-in type a caller would
expect, so either can be caught."""
from __future__ import annotations

from .cosim.errors import (AlgebraicLoopError, ArchiveError, CacheError, FmuError, HarnessError, InitializationError,
                           RunInterrupted, ScenarioError, SystemStructureError)

__all__ = ["AlgebraicLoopError", "ArchiveError", "CacheError", "FmuError", "HarnessError", "InitializationError",
           "RunInterrupted", "ScenarioError", "SystemStructureError"]
