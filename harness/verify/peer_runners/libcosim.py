"""OSP libcosim's fixed-step algorithm (libcosimpy) on an ``.ssp``, every step observed.

Request: ``ssp`` (path), ``step_ns`` (a whole number of nanoseconds), ``n_steps``,
``variables`` (``component.variable`` names to observe; may be empty) and optionally
``buffer_size`` (a bounded time-series observer; default unbounded).

The first step, which initializes, is taken alone so that its time is known apart from the
others. The recording has ``time`` (``time_ns / 1e9``), ``step``, ``time_ns`` and one column
per Real or Integer variable, from step 0 (the values after initialization) to step n.
"""
from __future__ import annotations

import time
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

import numpy as np
from libcosimpy._internal import libcosimc, wrap_function
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

from .protocol import RunnerResult, main

# libcosim's variable type codes (cosim_variable_type): real, integer, string, boolean
_TYPES = {0: CosimVariableType.REAL, 1: CosimVariableType.INTEGER, 3: CosimVariableType.BOOLEAN}
# the C sample getters read back, and the column type they give
_GETTERS = {0: ("cosim_observer_slave_get_real_samples", c_double, "f8"),
            1: ("cosim_observer_slave_get_integer_samples", c_int, "i8")}


class LibcosimRunError(RuntimeError):
    """libcosim did not run the system or did not give the samples asked for."""


def _samples(series: CosimObserver, index: int, reference: int, kind: int, capacity: int):
    """(values, steps, times) of one observed variable.

    libcosimpy 0.0.6's ``time_series_real_samples`` trims its result by counting step numbers
    equal to 0, which also counts the genuine sample of step 0, so it loses the LAST sample.
    The C function is called directly and the count it returns is used.
    """
    name, ctype, _ = _GETTERS[kind]
    get = wrap_function(lib=libcosimc(), funcname=name,
                        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                  ctype * capacity, c_int64 * capacity, c_int64 * capacity], restype=c_int64)
    values, steps, times = (ctype * capacity)(), (c_int64 * capacity)(), (c_int64 * capacity)()
    count = get(series.ptr(), index, reference, 0, capacity, values, steps, times)
    if count < 0:
        return None
    return values[:count], list(steps[:count]), list(times[:count])


def run(request: dict) -> RunnerResult:
    """Run the request (see the module docstring); timings ``load``, ``first_step``, ``run_rest``."""
    started = time.perf_counter()
    log_output_level(CosimLogLevel.ERROR)
    names, step, n = list(request.get("variables") or ()), int(request["step_ns"]), int(request["n_steps"])
    execution = CosimExecution.from_ssp_file(request["ssp"], step_size=step)
    series, watched = None, []
    if names:
        index = {s.name.decode(): s.index for s in execution.slave_infos()}
        variables = {c: {v.name.decode(): v for v in execution.slave_variables(i)} for c, i in index.items()}
        buffer = request.get("buffer_size")
        series = CosimObserver.create_time_series(**({"buffer_size": int(buffer)} if buffer else {}))
        execution.add_observer(series)
        for q in names:
            comp, var = q.split(".", 1)
            v = variables[comp][var]
            series.start_time_series(index[comp], v.reference, _TYPES[int(v.type)])
            watched.append((q, index[comp], v.reference, int(v.type)))
    loaded = time.perf_counter()
    if not execution.step(1):  # libcosim initializes on the first step
        raise LibcosimRunError("libcosim: the first step failed")
    first, first_cpu = time.perf_counter(), time.process_time()
    if n > 1 and not execution.simulate_until(n * step):
        raise LibcosimRunError("libcosim: simulate_until returned false")
    done, done_cpu = time.perf_counter(), time.process_time()
    timings = {"load": loaded - started, "first_step": first - loaded, "run_rest": done - first,
               "run_rest_cpu": done_cpu - first_cpu, "steps": n}
    return RunnerResult(_recording(series, watched, n), timings)


def _recording(series: CosimObserver | None, watched: list, n: int) -> np.ndarray | None:
    readable = [w for w in watched if w[3] in _GETTERS]
    if not readable:
        return None
    capacity = n + 8
    columns, grid = {}, None
    for q, index, reference, kind in readable:
        got = _samples(series, index, reference, kind, capacity)
        if got is None:
            raise LibcosimRunError(f"libcosim: no samples of {q}")
        values, steps, times = got
        if grid is None:
            grid = (times, steps)
        elif (times, steps) != grid:
            raise LibcosimRunError(f"libcosim: {q} is sampled on a different grid")
        columns[q] = values
    dtype = [("time", "f8"), ("step", "i8"), ("time_ns", "i8")] + [(q, _GETTERS[k][2]) for q, _, _, k in readable]
    arr = np.zeros(len(grid[0]), dtype=dtype)
    arr["time_ns"], arr["step"] = grid
    arr["time"] = arr["time_ns"] / 1e9
    for q in columns:
        arr[q] = columns[q]
    return arr


if __name__ == "__main__":
    raise SystemExit(main(run))
