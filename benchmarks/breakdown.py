"""Benchmark tasks of section 3, where the time goes: an instrumented run and a profile.

The raw ctypes functions the master calls are wrapped with timers (``outer``), and so are
the methods of each FMU's Python slave object that pythonfmu's C++ code calls (``inner``);
``outer - inner`` is pythonfmu's glue plus ctypes.
"""
from __future__ import annotations

import gc
import time
from typing import Callable

from .common import PhaseTimer, run_harness, scenario, task


class _Ledger:
    """Call counts and nanoseconds per (component, kind, where) while the run phase lasts."""

    def __init__(self) -> None:
        self.outer: dict[tuple, list[int]] = {}  # ctypes call from the master, per (component, kind, caller)
        self.inner: dict[tuple, list[int]] = {}  # Python slave method inside the FMU, per (component, kind)
        self.active = False
        self.caller = "loop"
        self.recorder_ns = 0
        self.recorder_calls = 0


def _wrap_ctypes(ledger: _Ledger, fn, component: str, kind: str):
    clock = time.perf_counter_ns

    def wrapper(*args):
        if not ledger.active:
            return fn(*args)
        t = clock()
        status = fn(*args)
        dt = clock() - t
        cell = ledger.outer.setdefault((component, kind, ledger.caller), [0, 0])
        cell[0] += 1
        cell[1] += dt
        return status
    return wrapper


def _wrap_python(ledger: _Ledger, fn, component: str, kind: str):
    clock = time.perf_counter_ns

    def wrapper(*args):
        if not ledger.active:
            return fn(*args)
        t = clock()
        try:
            return fn(*args)
        finally:
            cell = ledger.inner.setdefault((component, kind), [0, 0])
            cell[0] += 1
            cell[1] += clock() - t
    return wrapper


def _live_slaves() -> list:
    from pythonfmu import Fmi2Slave

    return [obj for obj in gc.get_objects() if isinstance(obj, Fmi2Slave)]


def _find_slave(instance_name: str, known: list):
    """The pythonfmu slave object the FMU's C++ side just created for ``instance_name``.

    ``known`` holds (strongly, so their ids stay unique) every slave seen before.
    """
    for obj in _live_slaves():
        if obj.instance_name == instance_name and not any(obj is k for k in known):
            known.append(obj)
            return obj
    return None


def _instrument(ledger: _Ledger) -> Callable[[], None]:
    """Wrap every FMU's raw ctypes functions and its slave's Python methods; returns an undo."""
    from harness import master as master_module

    original_load = master_module._Instance.load
    gc.collect()
    known = _live_slaves()  # slaves of earlier runs that are still alive

    def load(self, logging_on):
        original_load(self, logging_on)
        self.do_step = _wrap_ctypes(ledger, self.do_step, self.name, "doStep")
        self.raw = {g: (_wrap_ctypes(ledger, get, self.name, "get"), _wrap_ctypes(ledger, set_, self.name, "set"))
                    for g, (get, set_) in self.raw.items()}
        slave = _find_slave(self.name, known)
        if slave is None:
            return
        for attr, kind in (("do_step", "doStep"), ("get_real", "get"), ("get_integer", "get"),
                           ("get_boolean", "get"), ("set_real", "set"), ("set_integer", "set"),
                           ("set_boolean", "set")):
            setattr(slave, attr, _wrap_python(ledger, getattr(slave, attr), self.name, kind))

    master_module._Instance.load = load
    return lambda: setattr(master_module._Instance, "load", original_load)


def _calibrate(n: int = 200_000) -> dict:
    """Seconds one outer (ctypes) and one inner (Python) timing wrapper add per call."""
    ledger = _Ledger()
    ledger.active = True

    def noop(*args):
        return 0

    def best(fn) -> float:
        times = []
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(n):
                fn(1, 2, 3, 4)
            times.append(time.perf_counter() - t)
        return min(times) / n

    bare = best(noop)
    return {"outer": best(_wrap_ctypes(ledger, noop, "x", "y")) - bare,
            "inner": best(_wrap_python(ledger, noop, "x", "y")) - bare}


class _TimedRecorder:
    """Wraps a Recorder: its step time and the FMU calls it makes are booked as recording."""

    def __init__(self, recorder, ledger: _Ledger) -> None:
        self.recorder, self.ledger = recorder, ledger

    def start(self, info) -> None:
        self.recorder.start(info)

    def step(self, k: int, t: float) -> None:
        ledger = self.ledger
        clock = time.perf_counter_ns
        t0 = clock()
        ledger.caller = "recorder"
        try:
            self.recorder.step(k, t)
        finally:
            ledger.caller = "loop"
            ledger.recorder_ns += clock() - t0
            ledger.recorder_calls += 1

    def finish(self, summary) -> None:
        self.recorder.finish(summary)

    def result(self):
        return self.recorder.result()


@task
def breakdown(args: dict) -> dict:
    """Instrumented runs: time in each FMU's Python code, in pythonfmu's glue + ctypes, in the master.

    The raw ctypes functions the master calls are wrapped with timers (``outer``), and so are
    the methods of each FMU's Python slave object that pythonfmu's C++ code calls (``inner``);
    ``outer - inner`` is pythonfmu's glue plus ctypes. The recorder's step is timed too.
    Of ``repeats`` instrumented runs the fastest is reported, with the fastest plain run.
    """
    from harness.master import Master
    from harness.observers import Recorder
    from harness.run import system_for

    calibration = _calibrate()
    sc = scenario(args["stop_time"])
    settings = sc.run_settings()
    controller = args.get("controller", "lqg")
    repeats = int(args.get("repeats", 1))
    plain = min(run_harness(sc, controller)["run_phase"] for _ in range(repeats))
    best = None
    undo = None
    try:
        for _ in range(repeats):
            ledger = _Ledger()
            undo = _instrument(ledger)
            recorder = _TimedRecorder(Recorder(list(sc.record), settings.interval), ledger)

            def on_start(ledger=ledger):
                ledger.active = True

            def on_finish(ledger=ledger):
                ledger.active = False

            timer = PhaseTimer(on_start, on_finish)
            master = Master(system_for(sc, controller), settings, events=sc.events, observers=[recorder, timer])
            master.run()
            undo()
            undo = None
            if best is None or timer.seconds < best[1].seconds:
                best = (ledger, timer, master)
    finally:
        if undo:
            undo()
    ledger, timer, master = best
    return {"steps": settings.n_steps, "run_phase_plain": plain, "run_phase": timer.seconds,
            "outer": {"|".join(k): v for k, v in ledger.outer.items()},
            "inner": {"|".join(k): v for k, v in ledger.inner.items()},
            "recorder_ns": ledger.recorder_ns, "recorder_calls": ledger.recorder_calls,
            "calibration": calibration, "components": list(master.order)}


@task
def profile(args: dict) -> dict:
    """pyinstrument over the run phase (the FMUs' Python code runs in this interpreter too)."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        return {"unavailable": "pyinstrument is not installed (pip install pyinstrument)"}

    sc = scenario(args["stop_time"])
    run_harness(scenario(min(0.05, sc.stop_time)), args.get("controller", "lqg"))  # warm up
    profiler = Profiler(interval=float(args.get("interval", 0.0005)))
    timer = PhaseTimer(profiler.start, profiler.stop)
    out = run_harness(sc, args.get("controller", "lqg"), timer=timer)
    tree = profiler.output_text(unicode=False, color=False, time="percent_of_total",
                                processor_options={"filter_threshold": 0.02})
    # own time per function, summed over the raw call tree (pyinstrument's flat view
    # misattributes time when the profiler starts inside a call)
    own: dict[tuple[str, str, int], float] = {}

    def walk(frame) -> None:
        if frame.function != "[self]":
            key = (frame.function, frame.file_path_short or "", frame.line_no or 0)
            own[key] = own.get(key, 0.0) + frame.total_self_time
        for child in frame.children:
            walk(child)

    walk(profiler.last_session.root_frame())
    total = sum(own.values())
    flat = [{"function": f, "file": path, "line": line, "seconds": sec, "share": sec / total}
            for (f, path, line), sec in sorted(own.items(), key=lambda kv: -kv[1])]
    return {"run_phase": out["run_phase"], "steps": out["steps"], "flat": flat[:40], "tree": tree,
            "sampled": total, "interval": profiler.interval}
