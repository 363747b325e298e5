"""Observers of a co-simulation run: the recorder and the progress bar.

The master tells each observer, in this order:

``start(info)``
    once, after initialization, with a :class:`harness.master.RunInfo`: the time grid
    (``start_time``, ``step``, ``n_steps``, ``output_interval``), ``variable(name)``
    and ``reader(names)``, which prepares the cheapest way to read variables after a step
    (connected outputs from the values the master already read, the rest with one get
    call per component and type). Values at ``t_0`` can be read here.
``step(k, t)``
    after each macro step; ``k`` steps are done and ``t = start_time + k * step``.
``finish(summary)``
    once, at the end, also after a failure; ``summary`` is a :class:`harness.master.RunSummary`.
"""
from __future__ import annotations

import sys
from typing import IO, TYPE_CHECKING, Protocol, Sequence

import numpy as np

from .errors import SystemStructureError

if TYPE_CHECKING:
    from .master import RunInfo, RunSummary, ValueReader

__all__ = ["Observer", "Recorder", "ProgressObserver"]

_COLUMN_DTYPE = {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32, "Boolean": np.bool_}


class Observer(Protocol):
    """What the master calls on an observer (see the module docstring for when)."""

    def start(self, info: "RunInfo") -> None: ...

    def step(self, k: int, t: float) -> None: ...

    def finish(self, summary: "RunSummary") -> None: ...


class Recorder:
    """Samples variables at ``t_0`` and every ``interval`` into a preallocated structured array.

    Parameters
    ----------
    variables : sequence of str
        ``"component.variable"`` names; Real columns are float64, Integer int32, Boolean bool.
    interval : float, optional
        Sampling interval, an integer multiple of the step; defaults to the run's
        ``output_interval``.

    Attributes
    ----------
    complete : bool
        True once a run finished with every row recorded; False before and after a failure.

    Notes
    -----
    The ``time`` column is ``start_time + i * interval`` (``i`` an integer) exactly, computed
    before the run. Rows are sampled at steps ``k = i * m`` with ``m = interval / step``;
    the stop time is sampled when it is on that grid.

    Examples
    --------
    >>> rec = Recorder(["gain.y"], interval=0.1)      # doctest: +SKIP
    >>> Master(system, settings, observers=[rec]).run()  # doctest: +SKIP
    >>> rec.result()["gain.y"]                        # doctest: +SKIP
    """

    def __init__(self, variables: Sequence[str], interval: float | None = None) -> None:
        if isinstance(variables, str):
            raise TypeError("variables must be a sequence of 'component.variable' names, not one string")
        self.variables = list(variables)
        if len(set(self.variables)) != len(self.variables) or "time" in self.variables:
            raise SystemStructureError(f"recorded variables must be unique and not 'time': {self.variables}")
        self.interval = interval
        self.complete = False
        self._data = np.zeros(0, dtype=[("time", np.float64)])
        self._rows = 0
        self._every = 1
        self._reader: "ValueReader | None" = None
        self._matrix: np.ndarray | None = None

    def start(self, info: "RunInfo") -> None:
        """Resolve the variables, allocate every row and record the one at ``t_0``."""
        infos = [info.variable(name) for name in self.variables]
        for var in infos:
            if var.type not in _COLUMN_DTYPE:
                raise SystemStructureError(f"cannot record {var.qualified}: {var.type} variables are not supported")
        interval = info.output_interval if self.interval is None else self.interval
        self._every = info.steps_per(interval, "recorder interval")
        n_rows = info.n_steps // self._every + 1
        dtype = [("time", np.float64)] + [(v.qualified, _COLUMN_DTYPE[v.type]) for v in infos]
        self._data = np.zeros(n_rows, dtype=dtype)
        self._data["time"] = info.start_time + np.arange(n_rows) * interval
        all_real = all(v.type == "Real" for v in infos)
        # Rows of an all-float64 record are float64 vectors: one copy per sample.
        self._matrix = self._data.view(np.float64).reshape(n_rows, len(dtype)) if all_real else None
        self._reader = info.reader(infos)
        self._rows = 0
        self.complete = False
        self._sample()

    def step(self, k: int, t: float) -> None:
        """Record a row when ``k`` is on the sampling grid."""
        if k % self._every == 0:
            self._sample()

    def finish(self, summary: "RunSummary") -> None:
        """Mark the recording complete when the run completed."""
        self.complete = summary.status == "completed" and self._rows == len(self._data)

    def _sample(self) -> None:
        reader = self._reader
        reader.read()
        i = self._rows
        if self._matrix is not None:
            self._matrix[i, 1:] = reader.values["Real"]
        else:
            self._data[i] = (self._data["time"][i],) + reader.row()
        self._rows = i + 1

    def result(self) -> np.ndarray:
        """The rows recorded so far (all of them after a complete run)."""
        return self._data[:self._rows]


class ProgressObserver:
    """A tqdm progress bar on ``stream`` (stderr) when it is a terminal; silent otherwise.

    Parameters
    ----------
    stream : file, optional
        Where the bar goes; defaults to ``sys.stderr`` at ``start``.
    description : str, optional
        Bar label; defaults to the system name.
    """

    def __init__(self, stream: IO[str] | None = None, description: str | None = None) -> None:
        self.stream = stream
        self.description = description
        self.bar = None
        self._chunk = 1
        self._shown = 0

    def start(self, info: "RunInfo") -> None:
        """Open the bar if the stream is a terminal."""
        stream = sys.stderr if self.stream is None else self.stream
        self.bar = None
        self._shown = 0
        isatty = getattr(stream, "isatty", None)
        if isatty is None or not isatty():
            return
        from tqdm import tqdm

        # Updating every ~0.5 % keeps the bar's cost out of the per-step budget.
        self._chunk = max(1, info.n_steps // 200)
        self.bar = tqdm(total=info.n_steps, file=stream, unit="step",
                        desc=self.description or info.system_name, leave=False)

    def step(self, k: int, t: float) -> None:
        """Advance the bar every few steps."""
        if self.bar is not None and k - self._shown >= self._chunk:
            self.bar.update(k - self._shown)
            self._shown = k

    def finish(self, summary: "RunSummary") -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.update(summary.steps_taken - self._shown)
            self.bar.close()
            self.bar = None
