"""What every benchmark task shares: the task registry, the scenario, the timed harness run.

A task is a function ``(args: dict) -> dict`` registered with :func:`task`; the worker
(:mod:`benchmarks.worker`) runs one task per process and prints its result after
:data:`MARKER`. Heavy imports happen inside the tasks, so that each task's ``import`` time
is its own.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

from harness import paths

MARKER = "BENCH-RESULT "
# the folder holding the harness and benchmarks packages (a checkout, or site-packages)
ROOT = paths.import_root()
TASKS: dict[str, Callable[[dict], dict]] = {}

# The shipped scenario every benchmark runs, unless told otherwise.
SCENARIO = "paper"


def task(fn: Callable[[dict], dict]) -> Callable[[dict], dict]:
    """Register ``fn`` as the task of its name."""
    TASKS[fn.__name__] = fn
    return fn


def scenario(stop_time: float, name: str = SCENARIO, record: list[str] | None = None,
             output_interval: float | None = None):
    """The shipped scenario with another stop time (and optionally record list / interval)."""
    from harness.scenario import load_scenario

    sc = load_scenario(name)
    changes: dict[str, Any] = {"stop_time": float(stop_time)}
    if record is not None:
        changes["record"] = tuple(record)
    if output_interval is not None:
        changes["output_interval"] = float(output_interval)
    return dataclasses.replace(sc, **changes)


class PhaseTimer:
    """Observer: wall time of the run phase, from observers.start to observers.finish.

    Put it after the recorder, so the recorder's buffer allocation and its row at t0 are
    setup. ``on_start``/``on_finish`` run at those instants (profilers, memory tracing).
    """

    def __init__(self, on_start: Callable[[], None] | None = None,
                 on_finish: Callable[[], None] | None = None) -> None:
        self.on_start, self.on_finish = on_start, on_finish
        self.started = self.finished = self.cpu_started = self.cpu_finished = math.nan

    def start(self, info) -> None:
        if self.on_start:
            self.on_start()
        self.cpu_started = time.process_time()
        self.started = time.perf_counter()

    def step(self, k: int, t: float) -> None:
        pass

    def finish(self, summary) -> None:
        self.finished = time.perf_counter()
        self.cpu_finished = time.process_time()
        if self.on_finish:
            self.on_finish()

    @property
    def seconds(self) -> float:
        return self.finished - self.started

    @property
    def cpu_seconds(self) -> float:
        """CPU time of the process (all threads) during the run phase."""
        return self.cpu_finished - self.cpu_started


def run_harness(sc, controller: str, record: bool = True, observers: tuple = (), system=None,
                timer: PhaseTimer | None = None) -> dict:
    """One Master run of scenario ``sc``: setup and run-phase times, steps, the recording."""
    from harness.master import Master
    from harness.observers import Recorder
    from harness.run import system_for

    settings = sc.run_settings()
    system = system if system is not None else system_for(sc, controller)
    recorder = Recorder(list(sc.record), settings.interval) if record else None
    timer = timer or PhaseTimer()
    chain = ([recorder] if recorder else []) + list(observers) + [timer]
    t0 = time.perf_counter()
    master = Master(system, settings, events=sc.events, observers=chain)
    t1 = time.perf_counter()
    master.run()
    t2 = time.perf_counter()
    summary = master.summary
    if summary.status != "completed":
        raise RuntimeError(f"run {summary.status}: {summary.error}")
    return {"construct": t1 - t0, "run_total": t2 - t1, "run_phase": timer.seconds,
            "run_phase_cpu": timer.cpu_seconds, "setup": (t2 - t1) - timer.seconds, "steps": summary.steps_taken,
            "stop_time": sc.stop_time, "step": sc.step,
            "data": recorder.result() if recorder else None}


def rms(values) -> float:
    """Root mean square of ``values`` (nan when empty)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def save_array(path: str | None, array) -> None:
    """``np.save`` when a path is given."""
    if path:
        import numpy as np

        np.save(path, array)
