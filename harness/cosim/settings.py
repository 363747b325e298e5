"""Settings, scenario events and results of a co-simulation run.

Time is ``t_k = start_time + k * step`` from an integer step counter ``k``; every length on
that grid (the run, an output interval, an event's time) must be an integer multiple of the
step, checked to a relative 1e-9 by :func:`grid_count`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from .errors import ScenarioError

__all__ = ["Event", "EventValue", "GAUSS_SEIDEL", "JACOBI", "RunResult", "RunSettings", "RunSummary",
           "grid_count"]

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
_GRID_RTOL = 1e-9

EventValue = Union[float, int, bool, str]


def grid_count(length: float, step: float, what: str) -> int:
    """``length / step`` as an integer, or ScenarioError when it is not one (1e-9 relative).

    Examples
    --------
    >>> grid_count(1.0, 0.25, "stop_time")
    4
    """
    n = round(length / step)
    if n < 0 or abs(n * step - length) > _GRID_RTOL * max(abs(length), step):
        raise ScenarioError(f"{what} = {length!r} is not an integer multiple of step = {step!r}")
    return int(n)


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """Settings of one co-simulation run.

    Parameters
    ----------
    start_time, stop_time : float
        Simulated interval; ``stop_time - start_time`` must be an integer multiple of ``step``.
    step : float
        Base communication step ``h`` (> 0).
    algorithm : {"gauss-seidel", "jacobi"}
        Coupling scheme (see :mod:`harness.cosim.algorithms`).
    output_interval : float, optional
        Default recorder interval, an integer multiple of ``step``; defaults to ``step``.
    order : sequence of str, optional
        Explicit Gauss-Seidel order of all components; overrides the derived order.
    init_tolerance : float
        Initialization exchange stops when no connected value changes by more than
        ``init_tolerance * (1 + |value|)`` in one sweep.
    init_max_iterations : int
        Sweeps allowed before :class:`~harness.cosim.errors.InitializationError`.
    logging_on : bool
        ``loggingOn`` passed to ``fmi2Instantiate`` / ``fmi3InstantiateCoSimulation``.

    Raises
    ------
    ScenarioError
        A value is out of range; the message names it.

    Examples
    --------
    >>> RunSettings(stop_time=1.0, step=0.25).n_steps
    4
    """

    start_time: float = 0.0
    stop_time: float
    step: float
    algorithm: str = GAUSS_SEIDEL
    output_interval: float | None = None
    order: Sequence[str] | None = None
    init_tolerance: float = 1e-10
    init_max_iterations: int = 50
    logging_on: bool = True

    def __post_init__(self) -> None:
        for name in ("start_time", "stop_time", "step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ScenarioError(f"{name} must be a finite number, got {value!r}")
        if self.step <= 0:
            raise ScenarioError(f"step must be > 0, got {self.step!r}")
        if self.stop_time <= self.start_time:
            raise ScenarioError(
                f"stop_time = {self.stop_time!r} must be greater than start_time = {self.start_time!r}"
            )
        if self.algorithm not in (GAUSS_SEIDEL, JACOBI):
            raise ScenarioError(f"algorithm must be {GAUSS_SEIDEL!r} or {JACOBI!r}, got {self.algorithm!r}")
        grid_count(self.stop_time - self.start_time, self.step, "stop_time - start_time")
        if self.output_interval is not None:
            if not self.output_interval > 0:
                raise ScenarioError(f"output_interval must be > 0, got {self.output_interval!r}")
            if grid_count(self.output_interval, self.step, "output_interval") < 1:
                raise ScenarioError(f"output_interval = {self.output_interval!r} is shorter than step")
        if not self.init_tolerance > 0:
            raise ScenarioError(f"init_tolerance must be > 0, got {self.init_tolerance!r}")
        if isinstance(self.init_max_iterations, bool) or not isinstance(self.init_max_iterations, int) \
                or self.init_max_iterations < 1:
            raise ScenarioError(f"init_max_iterations must be an integer >= 1, got {self.init_max_iterations!r}")
        if self.order is not None:
            object.__setattr__(self, "order", tuple(self.order))

    @property
    def n_steps(self) -> int:
        """Number of base steps from start to stop time."""
        return grid_count(self.stop_time - self.start_time, self.step, "stop_time - start_time")

    @property
    def interval(self) -> float:
        """The output interval, ``step`` when not given."""
        return self.step if self.output_interval is None else self.output_interval


@dataclass(frozen=True)
class Event:
    """Set ``component.variable`` to ``value`` before the step that starts at ``time``.

    Allowed on tunable parameters and on inputs that no connection drives; ``time`` must
    be on the step grid inside ``[start_time, stop_time)``.
    """

    time: float
    component: str
    variable: str
    value: EventValue


@dataclass(frozen=True)
class RunSummary:
    """What a run did.

    Attributes
    ----------
    status : {"completed", "failed", "interrupted"}
    steps_taken : int
        Macro steps completed.
    n_steps : int
        Macro steps planned.
    end_time : float
        Simulation time reached, ``start_time + steps_taken * step``.
    wall_time : float
        Seconds from instantiation to the end of cleanup.
    error : str or None
        The message of the exception that ended the run.
    """

    status: str
    steps_taken: int
    n_steps: int
    end_time: float
    wall_time: float
    error: str | None = None


@dataclass(frozen=True)
class RunResult:
    """Summary and the results of every :class:`~harness.cosim.observers.Recorder` observer, in order."""

    summary: RunSummary
    recordings: tuple[np.ndarray, ...] = ()

    @property
    def data(self) -> np.ndarray:
        """The only recording (``ValueError`` if there is not exactly one)."""
        if len(self.recordings) != 1:
            raise ValueError(f"the run has {len(self.recordings)} recordings, not one")
        return self.recordings[0]
