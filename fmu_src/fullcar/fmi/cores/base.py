"""What every core shares: values by name, validation on set, a model rebuilt only when
parameters change, and the slice stores of the fast input path.

A core knows nothing of FMI call order or pythonfmu (``fullcar.fmi.slave`` does); it holds the
variable values, validates each one as it is set, builds its model from the parameters and
steps it.
"""
from __future__ import annotations

import math
from typing import Any, Callable


class Core:
    """Values by name, validation on set, and a model rebuilt only when parameters change.

    A core may also define ``output_values()``: every output's current value, in the order
    of its output variables (floats for Real, ints for Integer). The slave then answers
    a get of outputs with one call instead of one ``output(name)`` per variable.
    """

    variables: list = []

    def __init__(self) -> None:
        self.values: dict[str, Any] = {v.name: v.start for v in self.variables if v.causality != "output"}
        self.start_time = 0.0
        self._built_from: dict[str, Any] | None = None
        self._stale = True  # a parameter may have changed since the last setup()

    def start(self, start_time: float) -> None:
        """The experiment starts at ``start_time``."""
        self.start_time = start_time

    def parameters(self) -> dict[str, Any]:
        """Current parameter values by name."""
        return {v.name: self.values[v.name] for v in self.variables if v.causality == "parameter"}

    def set_value(self, name: str, value: Any) -> None:
        """Validate and store one value (the subclass checks parameters as a whole)."""
        self._stale = True
        old = self.values[name]
        self.values[name] = value
        try:
            self.check()
        except Exception:
            self.values[name] = old
            raise

    def check(self) -> None:
        """Raise if the current parameter values are invalid (overridden)."""

    def input_setter(self, names) -> Callable[[list], None]:
        """``store(values)`` for the inputs ``names`` in that order, values already checked by
        the slave (finite, variables without a range). Here one ``set_value`` per input;
        cores that keep their inputs in lists or arrays store them by slices."""
        def store(values) -> None:
            for name, value in zip(names, values):
                self.set_value(name, value)
        return store

    def setup(self) -> None:
        """(Re)build the model if the parameters changed since the last build."""
        params = self.parameters()
        if params != self._built_from:
            self.build()
            self._built_from = params
        self._stale = False

    def ensure_built(self) -> None:
        """:meth:`setup`, skipped when no parameter was set since the last one (the hot path)."""
        if self._stale or self._built_from is None:
            self.setup()

    def build(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass

    def check_state(self, state: dict, time: float) -> None:
        """Raise StateRefused if ``state`` (shaped like ``get_state()``'s, numbers finite) is not one
        this core can be in at ``time``, with the parameters and start time already in place."""

    def max_step(self) -> float:
        """Longest communication step this core accepts [s] (work grows with the step)."""
        return math.inf


def slice_store(slots: list[tuple[Any, int]], names, stored: dict[str, Any]) -> Callable[[list], None]:
    """``store(values)``: ``values[k]`` into ``slots[k] = (list or array, index)`` and into ``stored``
    by name; consecutive slots of one target are written as one slice."""
    runs: list[list] = []  # [target, start, stop, first value]
    for k, (target, i) in enumerate(slots):
        if runs and runs[-1][0] is target and runs[-1][2] == i:
            runs[-1][2] += 1
        else:
            runs.append([target, i, i + 1, k])
    runs_t = [(target, a, b, first, first + b - a) for target, a, b, first in runs]
    names = tuple(names)

    def store(values) -> None:
        for target, a, b, first, last in runs_t:
            target[a:b] = values[first:last]
        stored.update(zip(names, values))
    return store
