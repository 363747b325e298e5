"""The co-simulation master, under its former name: the engine is :mod:`harness.cosim`.

Every name scripts and modules imported from here still works: ``from harness.master import
Master, RunSettings``. New code imports from :mod:`harness.cosim`.
"""
from __future__ import annotations

from .cosim.exchange import ValueReader
from .cosim.execution import Execution as _Run  # noqa: F401
from .cosim.execution import RunInfo
from .cosim.files import _extracted, _model_descriptions, load_model_description  # noqa: F401
from .cosim.files import extract as _extract  # noqa: F401
from .cosim.fmi import Fmi2Instance as _Instance  # noqa: F401
from .cosim.fmi.log import _log_sinks  # noqa: F401
from .cosim.graph import find_algebraic_loop, gauss_seidel_order
from .cosim.master import Master, simulate
from .cosim.settings import GAUSS_SEIDEL, JACOBI, Event, EventValue, RunResult, RunSettings, RunSummary
from .cosim.validate import validate_system
from .cosim.variables import VariableInfo

__all__ = [
    "Event",
    "EventValue",
    "GAUSS_SEIDEL",
    "JACOBI",
    "Master",
    "RunInfo",
    "RunResult",
    "RunSettings",
    "RunSummary",
    "ValueReader",
    "VariableInfo",
    "gauss_seidel_order",
    "find_algebraic_loop",
    "load_model_description",
    "simulate",
    "validate_system",
]
# also kept for code that reached into the former module: _Run, _Instance, _extract,
# _extracted, _model_descriptions, _log_sinks (the same objects as in harness.cosim)
