"""Running scenarios: one controller, or several on the same road with a report.

This is the vehicle-aware layer over the FMI-only master: it builds the system for a
scenario and a controller (the shipped ``active`` system with the controller component's
FMU swapped), records, computes the ride metrics and writes result files, figures and
``report.md`` into a run folder that is marked COMPLETE only when everything is written.
"""
from __future__ import annotations

import copy
import datetime as _dt
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import SystemStructureError
from .master import Master, RunSummary
from .metrics import ride_metrics
from .observers import ProgressObserver, Recorder
from .results import RunFolder, series_of, write_results
from .scenario import CONTROLLERS, Scenario, resolve_controller
from .ssp import FMU_DIR, shipped_system
from .system import Connection, System

_log = logging.getLogger("harness.run")
RUNS_DIR = FMU_DIR.parent / "runs"


@dataclass(frozen=True)
class RunOutcome:
    """One controller's run: recorded data, metrics and the master's summary."""

    label: str
    data: np.ndarray
    metrics: dict[str, float]
    summary: RunSummary


def ensure_fmus(quiet: bool = True) -> list[Path]:
    """Build the FMUs into artifacts/fmus/ if they are missing or out of date."""
    import build_fmu

    paths = build_fmu.build_all()
    if not quiet:
        for p in paths:
            print(f"{p}: 0 validation problems")
    return paths


def system_for(scenario: Scenario, controller: str) -> System:
    """The shipped system with ``controller``'s FMU and the scenario's parameters.

    A controller reads plant (or road) outputs through inputs of the same names; the
    connections to it are made for every such input its FMU declares, so controllers with
    other sensor sets (a full-state LQR reading the road too, skyhook) swap in without
    another system file.
    """
    label = resolve_controller(controller)
    system = copy.deepcopy(shipped_system("active"))
    system.name = f"{scenario.name}-{label}"
    fmu = FMU_DIR / CONTROLLERS[label]
    system.component("controller").fmu = fmu
    system.connections = [c for c in system.connections if c.target != "controller"]
    sources = {name: comp for comp in ("road", "plant")  # plant outputs win a name clash
               for name in _variables(system.component(comp).fmu, "output")}
    for name in _variables(fmu, "input"):
        if name in sources:
            system.connections.append(Connection(sources[name], name, "controller", name))
    for name, values in scenario.component_parameters().items():
        system.component(name).parameters.update(values)
    return system


def _variables(fmu: Path, causality: str) -> list[str]:
    """Names of the FMU's variables of one causality (missing file: none; the master reports it)."""
    from .master import load_model_description

    try:
        md = load_model_description(fmu)
    except Exception:  # noqa: BLE001 - validation of the system says what is wrong with the file
        return []
    return [v.name for v in md.modelVariables if v.causality == causality]


def recorder_for(scenario: Scenario) -> Recorder:
    """A recorder of the scenario's variables at its output interval."""
    return Recorder(list(scenario.record), scenario.run_settings().interval)


def run_controller(scenario: Scenario, controller: str, progress: bool = False,
                   recorder: Recorder | None = None) -> RunOutcome:
    """Run ``scenario`` with one controller and compute its metrics.

    Pass your own ``recorder`` to keep the rows recorded before a failure.

    Raises
    ------
    HarnessError
        From the master (FMU errors name component, call and time).
    """
    label = resolve_controller(controller)
    recorder = recorder or recorder_for(scenario)
    observers: list = [recorder]
    if progress:
        observers.append(ProgressObserver(description=f"{scenario.name} [{label}]"))
    try:
        master = Master(system_for(scenario, label), scenario.run_settings(), events=scenario.events,
                        observers=observers)
    except SystemStructureError as exc:
        raise SystemStructureError(f"{scenario.source}: {exc}") from None
    master.run()
    data = recorder.result()
    return RunOutcome(label, data, metrics_of(scenario, data), master.summary)


def metrics_of(scenario: Scenario, data: np.ndarray) -> dict[str, float]:
    """Ride metrics of one recording, plus the actuator saturation count."""
    # the controller's inputs carry plant output names; only its forces matter here
    series = series_of(data[[n for n in data.dtype.names if n == "time" or n.startswith("plant.")
                             or n.startswith("controller.u")]], ("plant", "controller"))
    loads = scenario.vehicle_params().static_wheel_loads()
    metrics = ride_metrics(data["time"], series, loads, settle_time=scenario.settle_time)
    if "controller.saturated_samples" in data.dtype.names:
        metrics["saturated_samples"] = float(data["controller.saturated_samples"][-1])
    return metrics


def default_folder(scenario: Scenario) -> Path:
    """artifacts/runs/<scenario>-<timestamp>/ (a new folder per run)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    folder = RUNS_DIR / f"{scenario.name}-{stamp}"
    n = 1
    while folder.exists():
        n += 1
        folder = RUNS_DIR / f"{scenario.name}-{stamp}-{n}"
    return folder


def compare(scenario: Scenario, controllers: Sequence[str] | None = None, folder: Path | None = None,
            progress: bool = False) -> Path:
    """Run each controller on the scenario's road; write results, figures and report.md.

    Returns the run folder. It holds ``COMPLETE`` only when every file was written; a
    failure or Ctrl-C leaves ``INCOMPLETE`` with the error, and the partial recordings as
    ``<label>.partial.csv``.
    """
    from . import plots
    from .report import write_report

    labels = [resolve_controller(c) for c in (controllers or scenario.controllers)]
    folder = Path(folder) if folder else default_folder(scenario)
    outcomes: dict[str, RunOutcome] = {}
    recorders = {label: recorder_for(scenario) for label in labels}
    run_folder = RunFolder(folder)
    try:
        for label in labels:
            outcome = run_controller(scenario, label, progress, recorders[label])
            write_results(outcome.data, folder, label)
            outcomes[label] = outcome  # only once its files exist: else _save_partial keeps it
        data = {k: o.data for k, o in outcomes.items()}
        metrics = {k: o.metrics for k, o in outcomes.items()}
        figures = plots.plot_dofs(data, folder)
        figures.append(plots.plot_acceleration_psd(data, folder, settle_time=scenario.settle_time))
        if len(labels) > 1:
            figures.append(plots.plot_metrics_bars(metrics, folder))
        figures.append(plots.plot_tradeoff({k: plots.tradeoff_point(m) for k, m in metrics.items()}, folder))
        notes = [f"{k}: {o.summary.steps_taken} steps in {o.summary.wall_time:.2f} s wall time "
                 f"({(o.summary.end_time - scenario.start_time) / max(o.summary.wall_time, 1e-9):.1f}x real time)"
                 for k, o in outcomes.items()]
        notes += [f"{k}: the actuator limit u_max clipped the force at {int(m['saturated_samples'])} samples"
                  for k, m in metrics.items() if m.get("saturated_samples")]
        write_report(folder, scenario.name, scenario.text or scenario_text(scenario), metrics, figures, notes)
        run_folder.complete({"scenario": scenario.name, "controllers": labels,
                             "metrics": metrics, "runs": {k: o.summary.__dict__ for k, o in outcomes.items()}})
    except BaseException as exc:
        _save_partial(folder, recorders, outcomes)
        run_folder.fail(f"{type(exc).__name__}: {exc}")
        raise
    return folder


def _save_partial(folder: Path, recorders: dict[str, Recorder], done: dict[str, RunOutcome]) -> None:
    for label, recorder in recorders.items():
        if label in done:
            continue
        try:
            rows = recorder.result()
            if len(rows):
                write_results(rows, folder, f"{label}.partial")
        except Exception as exc:  # noqa: BLE001 - saving what exists must not hide the real error
            _log.warning("could not save the partial recording of %s: %s", label, exc)


def scenario_text(scenario: Scenario) -> str:
    """A readable TOML-like summary for scenarios built in code."""
    lines = [f"stop_time = {scenario.stop_time}", f"step = {scenario.step}"]
    for section in ("road", "vehicle", "plant", "controller"):
        values = getattr(scenario, section)
        if values:
            lines.append(f"[{section}]")
            lines += [f"{k} = {v!r}" for k, v in values.items()]
    return "\n".join(lines)
