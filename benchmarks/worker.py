"""One measurement in a fresh process: ``python -m benchmarks.worker TASK '<json arguments>'``.

Each task prints one line ``BENCH-RESULT <json>`` on stdout (FMUs and peer tools may print
their own lines around it) and the process then leaves with ``os._exit(0)``: pythonfmu FMUs
leave Python objects owned by C++ code behind, and a normal interpreter shutdown after
several tools ran them has been seen to abort ("corrupted double-linked list"). For the same
reason FMPy is never allowed to unload an FMU library (``_FMU.freeLibrary`` is a no-op).

Times are ``time.perf_counter`` seconds. ``process_to_task`` is the time from the first line
of this module to the task's start (interpreter start-up is what the parent adds on top).
"""
from __future__ import annotations

import time

_T_MODULE = time.perf_counter()

import dataclasses  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Callable  # noqa: E402

MARKER = "BENCH-RESULT "
ROOT = Path(__file__).resolve().parent.parent
TASKS: dict[str, Callable[[dict], dict]] = {}

# The shipped scenario every benchmark runs, unless told otherwise.
SCENARIO = "paper"


def task(fn: Callable[[dict], dict]) -> Callable[[dict], dict]:
    TASKS[fn.__name__] = fn
    return fn


def _keep_libraries_loaded() -> None:
    from fmpy.fmi1 import _FMU

    _FMU.freeLibrary = lambda self: None


# --------------------------------------------------------------------------------------
# Shared pieces
# --------------------------------------------------------------------------------------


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


def _rms(values) -> float:
    import numpy as np

    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def _save(path: str | None, array) -> None:
    if path:
        import numpy as np

        np.save(path, array)


# --------------------------------------------------------------------------------------
# 1. Our harness and the peer tools on the same system
# --------------------------------------------------------------------------------------


@task
def harness(args: dict) -> dict:
    """Our master on the system read back from the exported .ssp (or built from the scenario)."""
    t_task = time.perf_counter()
    from harness.ssp import load_system

    t_import = time.perf_counter()
    sc = scenario(args["stop_time"], record=args.get("record"), output_interval=args.get("output_interval"))
    system = load_system(args["ssp"]) if args.get("ssp") else None
    out = run_harness(sc, args.get("controller", "lqg"), record=args.get("recording", True), system=system)
    data = out.pop("data")
    if data is not None:
        out["rms_z5"] = _rms(data["plant.z5"])
        _save(args.get("save"), data)
    out["import"] = t_import - t_task
    return out


@task
def libcosim(args: dict) -> dict:
    """OSP libcosim (libcosimpy) on the exported .ssp: load, first step (initialization), the rest."""
    t_task = time.perf_counter()
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    t_import = time.perf_counter()
    step_ns, stop_ns = int(args["step_ns"]), int(args["stop_ns"])
    n = stop_ns // step_ns
    execution = CosimExecution.from_ssp_file(args["ssp"], step_size=step_ns)
    series = None
    watched = []
    if args.get("record"):
        index = {s.name.decode(): s.index for s in execution.slave_infos()}
        types = {0: CosimVariableType.REAL, 1: CosimVariableType.INTEGER, 3: CosimVariableType.BOOLEAN}
        variables = {c: {v.name.decode(): v for v in execution.slave_variables(i)} for c, i in index.items()}
        series = CosimObserver.create_time_series(buffer_size=n + 10)
        execution.add_observer(series)
        for name in args["record"]:
            comp, var = name.split(".", 1)
            v = variables[comp][var]
            series.start_time_series(index[comp], v.reference, types[int(v.type)])
            watched.append((name, index[comp], v.reference))
    t_load = time.perf_counter()
    execution.step(1)  # libcosim initializes on the first step
    t_first = time.perf_counter()
    c_first = time.process_time()
    if not execution.simulate_until(stop_ns):
        raise RuntimeError("libcosim simulate_until returned false")
    t_run = time.perf_counter()
    c_run = time.process_time()
    out = {"import": t_import - t_task, "load": t_load - t_import, "first_step": t_first - t_load,
           "run_rest": t_run - t_first, "steps": n,
           "run_phase": (t_run - t_first) * n / max(n - 1, 1),  # the n-1 later steps, scaled to n
           "run_phase_cpu": (c_run - c_first) * n / max(n - 1, 1),
           "setup": (t_load - t_import) + (t_first - t_load) - (t_run - t_first) / max(n - 1, 1)}
    for name, i, ref in watched:
        if name == "plant.z5":
            _, _, values = series.time_series_real_samples(i, ref, from_step=0, sample_count=n + 2)
            out["rms_z5"] = _rms(values)
            out["samples"] = len(values)
    return out


def _phase_hooks() -> dict:
    """Timestamps of FMPy's last exitInitializationMode and first terminate (the run phase)."""
    from fmpy.fmi2 import FMU2Slave

    marks: dict[str, float] = {}
    exit_init, terminate = FMU2Slave.exitInitializationMode, FMU2Slave.terminate

    def timed_exit(self, *a, **k):
        r = exit_init(self, *a, **k)
        marks["initialized"] = time.perf_counter()
        marks["initialized_cpu"] = time.process_time()
        return r

    def timed_terminate(self, *a, **k):
        marks.setdefault("terminate", time.perf_counter())
        marks.setdefault("terminate_cpu", time.process_time())
        return terminate(self, *a, **k)

    FMU2Slave.exitInitializationMode = timed_exit
    FMU2Slave.terminate = timed_terminate
    return marks


@task
def fmpy_ssp(args: dict) -> dict:
    """FMPy's fmpy.ssp.simulation.simulate_ssp on the exported .ssp.

    simulate_ssp ignores the SSD's parameter bindings (it applies only a ``parameter_set``
    argument) and cannot set String variables; the bindings are passed as that argument
    and its ``set_value`` learns String, so it runs the same system as the others.
    """
    t_task = time.perf_counter()
    from types import SimpleNamespace

    import fmpy.ssp.simulation as sim

    from harness.ssp import read_ssp

    t_import = time.perf_counter()
    system = read_ssp(args["ssp"], cache_dir=tempfile.mkdtemp(prefix="bench_ssp_"))
    parameters = [SimpleNamespace(name=f"{c.name}.{k}", value=v)
                  for c in system.components for k, v in c.parameters.items()]
    original_set_value = sim.set_value

    def set_value(component, name, value):
        variable = component.variables[name]
        if variable.type == "String":
            component.fmu.setString([variable.valueReference], [str(value)])
        elif variable.type == "Boolean":
            component.fmu.setBoolean([variable.valueReference], [bool(value)])
        else:
            original_set_value(component, name, value)

    sim.set_value = set_value
    marks = _phase_hooks()
    t0 = time.perf_counter()
    result = sim.simulate_ssp(args["ssp"], stop_time=float(args["stop_time"]), step_size=float(args["step"]),
                              parameter_set=SimpleNamespace(parameters=parameters))
    t1 = time.perf_counter()
    phase = marks["terminate"] - marks["initialized"]
    return {"import": t_import - t_task, "run_total": t1 - t0, "run_phase": phase, "setup": (t1 - t0) - phase,
            "run_phase_cpu": marks["terminate_cpu"] - marks["initialized_cpu"],
            "steps": int(len(result)), "rms_z5": _rms(result["plant.z5"]) if "plant.z5" in result.dtype.names
            else math.nan}


@task
def container(args: dict) -> dict:
    """An fmu-manipulation-toolbox container FMU of the three FMUs, run by fmpy.simulate_fmu."""
    t_task = time.perf_counter()
    import fmpy

    t_import = time.perf_counter()
    marks = _phase_hooks()
    t0 = time.perf_counter()
    result = fmpy.simulate_fmu(args["fmu"], stop_time=float(args["stop_time"]), step_size=float(args["step"]),
                               output_interval=float(args["step"]), fmi_type="CoSimulation")
    t1 = time.perf_counter()
    phase = marks["terminate"] - marks["initialized"]
    return {"import": t_import - t_task, "run_total": t1 - t0, "run_phase": phase, "setup": (t1 - t0) - phase,
            "run_phase_cpu": marks["terminate_cpu"] - marks["initialized_cpu"],
            "steps": int(len(result)) - 1, "rms_z5": _rms(result["plant_z5"])}


# --------------------------------------------------------------------------------------
# 2. The monolithic loop: the same model code, no FMI
# --------------------------------------------------------------------------------------


def monolithic_loop(sc, controller: str):
    """Run ``sc`` with the physics called directly, in the master's Gauss-Seidel data flow.

    Order per step (as the harness runs the shipped system): the road steps (z0 at the end of
    its step by its own clock, ``(t_k-1 + h) + h``, which can differ from t0 + (k+1) h in the last bit),
    the controller samples the plant's sensor outputs of t_k, the plant integrates over the
    step with z0(t_k+1) and u_k held, then its outputs at t_k+1 are recorded. Returns the
    recording (same columns as the harness) and the run-phase seconds.
    """
    import numpy as np

    from fullcar.design import SENSOR_NAMES, LqgRuntime, LqgSettings, design_lqg
    from fullcar.linear import OUTPUT_NAMES
    from fullcar.params import VehicleParams
    from fullcar.plant import Plant, PlantSettings
    from fullcar.road import RoadProfile, RoadSettings

    params = sc.component_parameters()
    road = RoadProfile(RoadSettings(**{k: v for k, v in params["road"].items()
                                       if k in {f.name for f in dataclasses.fields(RoadSettings)}}))
    plant_values = params["plant"]
    plant = Plant(VehicleParams.from_mapping({k: v for k, v in plant_values.items()
                                              if k not in ("linear", "max_substep")}),
                  PlantSettings(**{k: plant_values[k] for k in ("linear", "max_substep") if k in plant_values}))
    ctrl = params["controller"]
    lqg_fields = {f.name for f in dataclasses.fields(LqgSettings)}
    active = controller == "lqg" and bool(ctrl.get("active", True))
    runtime = None
    if controller == "lqg":
        design_vehicle = VehicleParams.from_mapping({k: v for k, v in ctrl.items()
                                                     if k not in lqg_fields and k != "active"})
        runtime = LqgRuntime(design_lqg(design_vehicle, LqgSettings(**{k: v for k, v in ctrl.items()
                                                                       if k in lqg_fields})))
    settings = sc.run_settings()
    h, n, t0 = settings.step, settings.n_steps, settings.start_time
    if runtime is not None and abs(runtime.design.settings.sample_period - h) > 1e-12 * h:
        raise ValueError("the monolithic loop samples the controller once per step")
    every = round(settings.interval / h)
    out_index = {name: i for i, name in enumerate(OUTPUT_NAMES)}
    sensors = np.array([out_index[s] for s in SENSOR_NAMES])
    plant_cols = [out_index[r.split(".", 1)[1]] for r in sc.record if r.startswith("plant.")]
    ctrl_cols = [r.split(".", 1)[1] for r in sc.record if r.startswith("controller.")]
    u_cols = [int(c[1:]) - 1 for c in ctrl_cols if c != "saturated_samples"]
    record = np.zeros((n // every + 1, len(plant_cols) + len(ctrl_cols)))
    rec_plant, rec_u = np.array(plant_cols, dtype=np.intp), np.array(u_cols, dtype=np.intp)
    n_plant, n_u = len(plant_cols), len(u_cols)
    has_sat = "saturated_samples" in ctrl_cols

    started = time.perf_counter()
    u = np.zeros(4)
    z0 = road.elevations(t0)
    out = plant.outputs(z0, u)
    y = np.zeros(len(sensors))  # one buffer, as the controller FMU holds its inputs
    y[:] = out[sensors]

    def sample(row: int) -> None:
        record[row, :n_plant] = out[rec_plant]
        record[row, n_plant:n_plant + n_u] = u[rec_u]
        if has_sat:
            record[row, -1] = runtime.saturated_samples if runtime is not None else 0

    sample(0)
    clock = t0  # the road FMU's clock: where its previous step ended, t_k-1 + h (not exactly t_k)
    for k in range(n):
        z0 = road.elevations(clock + h)
        clock = (t0 + k * h) + h
        if runtime is not None:
            u = runtime.sample(y, enabled=active)
        plant.step(h, z0, u)
        out = plant.outputs(z0, u)
        y[:] = out[sensors]
        if (k + 1) % every == 0:
            sample((k + 1) // every)
    seconds = time.perf_counter() - started
    columns = [r for r in sc.record if r.startswith("plant.")] + [r for r in sc.record if r.startswith("controller.")]
    return record, columns, seconds


@task
def monolithic(args: dict) -> dict:
    """The monolithic loop; saves its recording for the comparison with the harness."""
    import numpy as np

    sc = scenario(args["stop_time"])
    best = math.inf
    for _ in range(int(args.get("repeats", 1))):
        record, columns, seconds = monolithic_loop(sc, args.get("controller", "lqg"))
        best = min(best, seconds)
    if args.get("save"):
        np.save(args["save"], record)
    return {"run_phase": best, "steps": sc.run_settings().n_steps, "columns": columns,
            "rms_z5": _rms(record[:, columns.index("plant.z5")])}


@task
def harness_inprocess(args: dict) -> dict:
    """Repeated harness runs in one process (best of N), the counterpart of ``monolithic``."""
    sc = scenario(args["stop_time"])
    best, data = math.inf, None
    for _ in range(int(args.get("repeats", 1))):
        out = run_harness(sc, args.get("controller", "lqg"), record=args.get("recording", True))
        if out["run_phase"] < best:
            best, data = out["run_phase"], out["data"]
    if args.get("save") and data is not None:
        _save(args["save"], data)
    return {"run_phase": best, "steps": sc.run_settings().n_steps}


# --------------------------------------------------------------------------------------
# 3. Where the time goes
# --------------------------------------------------------------------------------------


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
            "sampled": total}


# --------------------------------------------------------------------------------------
# The pythonfmu floor: the same calls on an FMU that does nothing
# --------------------------------------------------------------------------------------

_NOOP_SLAVE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class BenchNoop(Fmi2Slave):
        """Does nothing: what pythonfmu's C++ glue costs per call."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            for i in range(40):
                setattr(self, f"u{i}", 0.0)
                self.register_variable(Real(f"u{i}", causality=Fmi2Causality.input))
            for i in range(40):
                setattr(self, f"y{i}", 0.0)
                self.register_variable(Real(f"y{i}", causality=Fmi2Causality.output))
            zeros = [0.0] * 80
            self.get_real = lambda vrs: zeros[:len(vrs)]
            self.set_real = lambda vrs, values: None

        def do_step(self, current_time, step_size):
            return True
''')


def _open(path: str, name: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tempfile.mkdtemp(prefix="bench_fmu_")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(loggingOn=False)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def _per_call(fn, n: int, repeats: int = 5) -> float:
    """CPU seconds per call of ``fn`` (best of ``repeats`` loops of ``n`` calls).

    Process CPU time, not wall time: on a shared machine a short loop is easily descheduled.
    """
    best = math.inf
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - t) / n)
    return best


@task
def floor(args: dict) -> dict:
    """Seconds per raw ctypes call: a no-op pythonfmu FMU, and ours with the master's variable lists."""
    from ctypes import c_double, c_uint

    from pythonfmu.builder import FmuBuilder

    n = int(args.get("calls", 20000))
    build_dir = tempfile.mkdtemp(prefix="bench_noop_")
    script = Path(build_dir) / "bench_noop.py"
    script.write_text(_NOOP_SLAVE)
    noop_path = FmuBuilder.build_FMU(script, dest=build_dir)
    rows = []
    fmu, vr = _open(str(noop_path), "noop")
    f, handle = fmu._functions, fmu.component
    buf = (c_double * 80)()
    for count in (1, 8, 32):
        vrs = (c_uint * count)(*[vr[f"y{i}"] for i in range(count)])
        rows.append({"fmu": "no-op pythonfmu FMU", "call": f"fmi2GetReal, {count} variables",
                     "seconds": _per_call(lambda: f["fmi2GetReal"](handle, vrs, count, buf), n)})
    for count in (1, 8):
        vrs_in = (c_uint * count)(*[vr[f"u{i}"] for i in range(count)])
        rows.append({"fmu": "no-op pythonfmu FMU", "call": f"fmi2SetReal, {count} variables",
                     "seconds": _per_call(lambda: f["fmi2SetReal"](handle, vrs_in, count, buf), n)})
    clock = [0.0]

    def noop_step():
        f["fmi2DoStep"](handle, clock[0], 1e-3, 1)
        clock[0] += 1e-3

    rows.append({"fmu": "no-op pythonfmu FMU", "call": "fmi2DoStep", "seconds": _per_call(noop_step, n)})

    # ours: the variable lists the master exchanges in the shipped system, after a step
    from harness.run import system_for

    sc = scenario(1.0)
    system = system_for(sc, "lqg")
    params = {c.name: c.parameters for c in system.components}
    connected = {}
    for con in system.connections:
        connected.setdefault(con.source, []).append(con.source_variable)
    targets = {}
    for con in system.connections:
        targets.setdefault(con.target, []).append(con.target_variable)
    recorded = {}
    for name in sc.record:
        comp, var = name.split(".", 1)
        if var not in connected.get(comp, []):
            recorded.setdefault(comp, []).append(var)
    for comp in system.components:
        path = str(comp.fmu)
        fmu, vr = _open_with(path, comp.name, params[comp.name])
        fns, h = fmu._functions, fmu.component
        step_clock = [0.0]

        def do_step(fns=fns, h=h, step_clock=step_clock):
            fns["fmi2DoStep"](h, step_clock[0], 1e-3, 1)
            step_clock[0] += 1e-3

        rows.append({"fmu": comp.name, "call": "fmi2DoStep", "seconds": _per_call(do_step, n // 4)})
        for label, names in (("connected outputs", connected.get(comp.name)),
                             ("other recorded outputs", [v for v in recorded.get(comp.name, [])
                                                         if v != "saturated_samples"])):
            if not names:
                continue
            vrs = (c_uint * len(names))(*[vr[v] for v in names])
            count = len(names)

            def get_after_step(fns=fns, h=h, vrs=vrs, count=count, step_clock=step_clock):
                # the first get after a step pays for computing the outputs
                fns["fmi2DoStep"](h, step_clock[0], 1e-3, 1)
                step_clock[0] += 1e-3
                fns["fmi2GetReal"](h, vrs, count, buf)

            seconds = _per_call(get_after_step, n // 4) - _per_call(do_step, n // 4)
            rows.append({"fmu": comp.name, "call": f"fmi2GetReal, {count} {label} (first get after a step)",
                         "seconds": seconds})
            rows.append({"fmu": comp.name, "call": f"fmi2GetReal, {count} {label} (again)",
                         "seconds": _per_call(lambda: fns["fmi2GetReal"](h, vrs, count, buf), n)})
        names = targets.get(comp.name)
        if names:
            vrs = (c_uint * len(names))(*[vr[v] for v in names])
            values = (c_double * len(names))()
            count = len(names)
            rows.append({"fmu": comp.name, "call": f"fmi2SetReal, {count} connected inputs",
                         "seconds": _per_call(lambda: fns["fmi2SetReal"](h, vrs, count, values), n)})
    return {"rows": rows}


def _open_with(path: str, name: str, parameters: dict):
    """Like _open, with parameter start values set before initialization."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tempfile.mkdtemp(prefix="bench_fmu_")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(loggingOn=False)
    variables = {v.name: v for v in md.modelVariables}
    for key, value in parameters.items():
        v = variables[key]
        setter = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean,
                  "String": fmu.setString}[v.type]
        setter([v.valueReference], [value])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


# --------------------------------------------------------------------------------------
# 4./5. Real-time factor, scaling, memory
# --------------------------------------------------------------------------------------


def _series(kind: str, values: list, repeats: int, base_stop: float) -> list[dict]:
    import resource
    import statistics

    candidates = _all_outputs() if kind == "variables" else None
    points = []
    for value in values:
        controller = "lqg"
        if kind == "stop_time":
            sc = scenario(value)
        elif kind == "variables":
            sc = scenario(base_stop, record=candidates[:int(value)])
        elif kind == "interval":
            sc = scenario(base_stop, output_interval=value)
        elif kind == "rtf":
            sc, controller = scenario(base_stop), value
        else:
            raise ValueError(f"unknown series kind {kind!r}")
        times, totals, cpu = [], [], []
        for _ in range(repeats):
            out = run_harness(sc, controller, record=bool(sc.record))
            times.append(out["run_phase"])
            cpu.append(out["run_phase_cpu"])
            totals.append(out["run_total"] + out["construct"])
        settings = sc.run_settings()
        points.append({"value": value, "best": min(times), "median": statistics.median(times), "cpu": min(cpu),
                       "total_best": min(totals), "steps": out["steps"], "stop_time": sc.stop_time,
                       "rows": settings.n_steps // round(settings.interval / sc.step) + 1 if sc.record else 0,
                       "columns": len(sc.record),
                       "rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss})
    return points


@task
def scaling(args: dict) -> dict:
    """Run-phase seconds (best of N, median) for each point of several series, one process.

    Each entry of ``series`` has ``kind``: ``stop_time`` (values: stop times), ``variables``
    (values: record-list lengths, from all plant, controller and road outputs), ``interval``
    (output intervals) or ``rtf`` (values: controllers), and ``stop_time`` for the kinds that
    vary something else. ``memory`` (optional): arguments of :func:`memory`.
    """
    run_harness(scenario(0.05), "lqg")  # warm up (imports, extraction)
    out = {}
    for spec in args["series"]:
        out[spec["name"]] = _series(spec["kind"], spec["values"], int(spec.get("repeats", 1)),
                                    float(spec.get("stop_time", 1.0)))
    if args.get("memory"):
        out["memory"] = memory(args["memory"])["points"]
    return out


def _all_outputs() -> list[str]:
    """Every Real/Integer output of the plant and the controller, recorded ones first."""
    from harness.scenario import DEFAULT_RECORD
    from fullcar.linear import OUTPUT_NAMES

    names = list(DEFAULT_RECORD)
    names += [f"plant.{n}" for n in OUTPUT_NAMES if f"plant.{n}" not in names]
    names += [f"road.z0{i}" for i in range(1, 5)]
    return names


@task
def memory(args: dict) -> dict:
    """Peak memory of the run phase against stop time (tracemalloc), recording at a fixed interval.

    ``growth`` is the traced peak during the run phase above the traced size at its start
    (the recorder's preallocated buffer is allocated before: it is setup, and reported as
    ``buffer``). ``rss`` is the process's peak resident set size after the run.
    """
    import resource
    import tracemalloc

    out = []
    run_harness(scenario(0.05), "lqg")  # imports, extraction, first instantiation outside the trace
    for stop in args["stop_times"]:
        sc = scenario(stop, output_interval=args.get("output_interval"))
        marks: dict[str, int] = {}

        def on_start():
            gc.collect()
            tracemalloc.start()
            marks["start"] = tracemalloc.get_traced_memory()[0]

        def on_finish():
            current, peak = tracemalloc.get_traced_memory()
            marks["peak"], marks["end"] = peak, current
            tracemalloc.stop()

        result = run_harness(sc, "lqg", timer=PhaseTimer(on_start, on_finish))
        out.append({"stop_time": stop, "growth": marks["peak"] - marks["start"],
                    "retained": marks["end"] - marks["start"], "buffer": int(result["data"].nbytes),
                    "rows": int(len(result["data"])),
                    "rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss})
    return {"points": out}


@task
def model(args: dict) -> dict:
    """Seconds per call of the model code a macro step runs (no FMI), best of 7 loops.

    Also a prototype of the LQG sample with the matrices combined (one product for the
    estimate and the force), to show what ``fullcar.design.LqgRuntime.sample`` could cost.
    """
    import numpy as np

    from fullcar.design import LqgRuntime, LqgSettings, design_lqg
    from fullcar.params import VehicleParams
    from fullcar.plant import Plant
    from fullcar.road import RoadProfile, RoadSettings

    n = int(args.get("calls", 20000))
    rng = np.random.default_rng(0)
    plant = Plant(VehicleParams())
    plant.state = rng.standard_normal(14) * 1e-2  # the damped car stays near it over the loops
    z0, u = np.array([0.01, 0.02, -0.01, 0.005]), np.array([100.0, -50.0, 20.0, 10.0])
    design = design_lqg(VehicleParams(), LqgSettings())
    runtime = LqgRuntime(design)
    y = rng.standard_normal(7) * 1e-3
    road = RoadProfile(RoadSettings(profile="white_noise", speed=20.0))

    def step():
        plant.step(1e-3, z0, u)

    # the prototype: [x_post; u] = big @ [x_prior; y; u_prev], x_prior' = [Phi Gamma] @ [x_post; u]
    n_aug, C, D, M, K = design.Phi.shape[0], design.model.C, design.model.D, design.M, design.K
    post = np.hstack((np.eye(n_aug) - M @ C, M, -M @ D))
    big = np.vstack((post, -K @ post))
    advance = np.hstack((design.Phi, design.Gamma))
    limit = design.settings.u_max
    state = {"x": np.zeros(n_aug), "u": np.zeros(4)}
    buf = np.zeros(big.shape[1])

    def combined():
        buf[:n_aug], buf[n_aug:n_aug + 7], buf[n_aug + 7:] = state["x"], y, state["u"]
        r = big @ buf
        x_post, u_new = r[:n_aug], r[n_aug:]
        if (abs(u_new) > limit).any():
            u_new = u_new.clip(-limit, limit)
        state["u"] = u_new
        state["x"] = advance @ np.concatenate((x_post, u_new))

    rows = [("Plant.step (nonlinear, one 1 ms RK4 substep)", step),
            ("Plant.outputs (33 outputs)", lambda: plant.outputs(z0, u)),
            ("LqgRuntime.sample (18-state estimator + LQR)", lambda: runtime.sample(y)),
            ("the same sample with combined matrices (prototype)", combined),
            ("RoadProfile.elevations (white noise)", lambda: road.elevations(1.234))]
    return {"rows": [{"call": label, "seconds": _per_call(fn, n, 7)} for label, fn in rows]}


@task
def sweep(args: dict) -> dict:
    """harness.sweep.run_sweep on a LocalCluster with each worker count: wall time and rows."""
    from harness.sweep import run_sweep, sweep_from_data

    stop = float(args["stop_time"])
    n = int(args["points"])
    data = {"base": "paper", "controllers": ["lqg"],
            "set": [f"stop_time={stop!r}", f"settle_time={min(1.0, stop / 4)!r}"],
            "grid": {"controller.q1": [round(0.01 * 2 ** i, 6) for i in range(n)]}}
    runs = []
    for workers in args["workers"]:
        folder = tempfile.mkdtemp(prefix="bench_sweep_")
        sw = sweep_from_data(data, f"bench-{workers}")
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        report = run_sweep(sw, Path(folder) / "rows.csv", workers=int(workers))
        wall = time.perf_counter() - t0
        point_times = [float(r["wall_time"]) for r in report.rows if r.get("wall_time") not in ("", None)]
        runs.append({"workers": workers, "wall": wall, "points": len(report.rows), "ok": report.ok,
                     "load_before": load, "load_after": os.getloadavg()[0],
                     "failed": report.failed, "point_times": point_times,
                     "errors": [r.get("error") for r in report.rows if r.get("status") != "ok"][:3]})
    return {"stop_time": stop, "runs": runs}


# --------------------------------------------------------------------------------------


def main(argv: list[str]) -> None:
    name, raw = argv[0], (argv[1] if len(argv) > 1 else "{}")
    _keep_libraries_loaded()
    started = time.perf_counter()
    result = TASKS[name](json.loads(raw))
    result["process_to_task"] = started - _T_MODULE
    result["task_seconds"] = time.perf_counter() - started
    sys.stdout.write(MARKER + json.dumps(result) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except BaseException:  # noqa: BLE001 - reported to the parent, then the same hard exit
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        os._exit(1)
    os._exit(0)
