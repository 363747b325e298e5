"""Scenarios as data: a TOML file says what to run, this module turns it into a run.

A scenario file (``harness/scenarios/<name>.toml``)::

    description = "..."
    controllers = ["passive", "lqg"]      # what `fullcar compare` runs, first = baseline
    stop_time = 10.0                      # [s]
    step = 1e-3                           # [s] base communication step
    algorithm = "gauss-seidel"            # or "jacobi"
    output_interval = 1e-3                # [s] recorder interval
    settle_time = 1.0                     # [s] metrics ignore the start-up transient
    record = ["plant.z1", ...]            # default: DEFAULT_RECORD

    [road]        # RoadInput parameters (speed also sets the controller's design speed)
    [vehicle]     # vehicle parameters: reach the plant AND the controller's design model
    [plant]       # other VehiclePlant parameters (e.g. linear = true); a vehicle parameter
                  # here changes the plant only (e.g. a loaded car against the design)
    [controller]  # controller parameters (q1..q4, sample_period, u_max, ...)
    [controller.vehicle]   # deliberate mismatch: the design model's vehicle differs
    [[events]]    # time, component, variable, value

Unknown keys anywhere are refused with the key and the file named.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fullcar.params import PARAMETER_NAMES, VehicleParams

from .errors import ScenarioError
from .master import Event, RunSettings

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

# Controller label -> FMU file that plays the `controller` component.
CONTROLLERS: dict[str, str] = {
    "passive": "PassiveController.fmu",
    "lqg": "LqgController.fmu",
    "lqr": "LqrController.fmu",
    "output": "OutputFeedbackController.fmu",
    "skyhook": "SkyhookController.fmu",
}
ALIASES = {"active": "lqg"}

DEFAULT_RECORD: tuple[str, ...] = (
    tuple(f"plant.z{i}" for i in range(1, 8))
    + ("plant.acc5", "plant.acc6", "plant.acc7")
    + tuple(f"plant.{g}{i}" for g in ("zr", "vr", "Ft") for i in range(1, 5))
    + tuple(f"controller.u{i}" for i in range(1, 5))
    + ("controller.saturated_samples",)
)

_TOP_KEYS = {"description", "controllers", "stop_time", "step", "algorithm", "output_interval",
             "settle_time", "record", "road", "vehicle", "plant", "controller", "events", "start_time"}
_EVENT_KEYS = {"time", "component", "variable", "value"}


@dataclass(frozen=True)
class Scenario:
    """A scenario read from TOML (or built in code)."""

    name: str
    stop_time: float
    step: float = 1e-3
    description: str = ""
    controllers: tuple[str, ...] = ("passive", "lqg")
    start_time: float = 0.0
    algorithm: str = "gauss-seidel"
    output_interval: float | None = None
    settle_time: float = 0.0
    record: tuple[str, ...] = DEFAULT_RECORD
    road: dict[str, Any] = field(default_factory=dict)
    vehicle: dict[str, Any] = field(default_factory=dict)
    plant: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    design_vehicle: dict[str, Any] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    source: str = "<code>"
    text: str = ""

    def run_settings(self) -> RunSettings:
        """The master's settings for this scenario."""
        return RunSettings(start_time=self.start_time, stop_time=self.stop_time, step=self.step,
                           algorithm=self.algorithm, output_interval=self.output_interval)

    def vehicle_params(self) -> VehicleParams:
        """The vehicle the plant runs with: paper defaults, then ``[vehicle]``, then vehicle
        parameters written in ``[plant]`` (a plant that differs from the controller's design)."""
        own = {k: v for k, v in self.plant.items() if k in PARAMETER_NAMES}
        return VehicleParams.from_mapping({**self.vehicle, **own})

    def component_parameters(self) -> dict[str, dict[str, Any]]:
        """Parameter start values per component, with the shared values propagated.

        The vehicle reaches the plant and the controller's design model; the road's speed
        is also the controller's design speed and the vehicle's wheelbase the road's, unless
        the scenario sets them explicitly.
        """
        vehicle = self.vehicle_params()
        road = {"wheelbase": vehicle.wheelbase, **self.road}
        plant = {**vehicle.as_dict(), **self.plant}
        design = VehicleParams.from_mapping({**self.vehicle, **self.design_vehicle}).as_dict()
        controller = {**design, **self.controller}
        if "speed" in self.road:
            controller.setdefault("speed", self.road["speed"])
        return {"road": road, "plant": plant, "controller": controller}

    def with_overrides(self, assignments: list[str]) -> "Scenario":
        """Apply ``--set key=value`` overrides (``road.speed=25``, ``controller.q1=1``, ``stop_time=5``)."""
        data = _as_data(self)
        for item in assignments:
            key, sep, raw = item.partition("=")
            if not sep or not key.strip():
                raise ScenarioError(f"--set {item!r}: expected name=value")
            target = data
            parts = key.strip().split(".")
            for part in parts[:-1]:
                target = target.setdefault(part, {})
                if not isinstance(target, dict):
                    raise ScenarioError(f"--set {item!r}: {part} is not a section")
            target[parts[-1]] = _parse_value(raw.strip())
        note = "\n".join(f"# --set {item}" for item in assignments)
        text = f"{self.text.rstrip()}\n\n# overrides applied on top of the file above:\n{note}\n"
        return from_data(data, self.name, f"{self.source} with --set", text)


def _parse_value(raw: str) -> Any:
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw  # a bare word is a string: profile=bump


def _as_data(s: Scenario) -> dict[str, Any]:
    data: dict[str, Any] = {
        "description": s.description, "controllers": list(s.controllers), "start_time": s.start_time,
        "stop_time": s.stop_time, "step": s.step, "algorithm": s.algorithm, "settle_time": s.settle_time,
        "record": list(s.record), "road": dict(s.road), "vehicle": dict(s.vehicle), "plant": dict(s.plant),
        "controller": {**s.controller, **({"vehicle": dict(s.design_vehicle)} if s.design_vehicle else {})},
        "events": [{"time": e.time, "component": e.component, "variable": e.variable, "value": e.value}
                   for e in s.events],
    }
    if s.output_interval is not None:
        data["output_interval"] = s.output_interval
    return data


def _number(data: dict, key: str, source: str, default: Any = None) -> Any:
    value = data.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{source}: {key} = {value!r} is not a finite number")
    return float(value)


def _section(data: dict, key: str, source: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{source}: [{key}] must be a table, got {value!r}")
    return dict(value)


def from_data(data: dict[str, Any], name: str, source: str = "<data>", text: str = "") -> Scenario:
    """Validate a parsed scenario and build it; unknown keys raise ScenarioError naming key and file."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: unknown key(s) {', '.join(unknown)} "
                            f"(allowed: {', '.join(sorted(_TOP_KEYS))})")
    if "stop_time" not in data:
        raise ScenarioError(f"{source}: stop_time is required")
    controller = _section(data, "controller", source)
    design_vehicle = _section(controller, "vehicle", f"{source}: [controller]")
    controller.pop("vehicle", None)
    vehicle = _section(data, "vehicle", source)
    for key, values in (("vehicle", vehicle), ("controller.vehicle", design_vehicle)):
        bad = sorted(set(values) - set(PARAMETER_NAMES))
        if bad:
            raise ScenarioError(f"{source}: [{key}] unknown vehicle parameter(s) {', '.join(bad)}")
    controllers = data.get("controllers", ["passive", "lqg"])
    if not _list_of(controllers, str) or not controllers:
        raise ScenarioError(f"{source}: controllers must be a non-empty list of names, got {controllers!r}")
    controllers = tuple(resolve_controller(c, source) for c in controllers)
    events = []
    if not isinstance(data.get("events", []), list):
        raise ScenarioError(f"{source}: events must be a list of tables ([[events]])")
    for i, ev in enumerate(data.get("events", [])):
        if not isinstance(ev, dict) or set(ev) != _EVENT_KEYS:
            raise ScenarioError(f"{source}: events[{i}] needs exactly the keys {sorted(_EVENT_KEYS)}")
        events.append(Event(time=_number(ev, "time", f"{source}: events[{i}]"), component=str(ev["component"]),
                            variable=str(ev["variable"]), value=ev["value"]))
    record = data.get("record", list(DEFAULT_RECORD))
    if not _list_of(record, str) or not all("." in r for r in record):
        raise ScenarioError(f"{source}: record must be a list of 'component.variable' names")
    _check_component_keys({k: _section(data, k, source) for k in ("road", "plant")}, controller, events, source)
    scenario = Scenario(
        name=name, description=str(data.get("description", "")), controllers=controllers,
        start_time=_number(data, "start_time", source, 0.0), stop_time=_number(data, "stop_time", source),
        step=_number(data, "step", source, 1e-3), algorithm=str(data.get("algorithm", "gauss-seidel")),
        output_interval=_number(data, "output_interval", source), settle_time=_number(data, "settle_time", source, 0.0),
        record=tuple(record), road=_section(data, "road", source), vehicle=vehicle,
        plant=_section(data, "plant", source), controller=controller, design_vehicle=design_vehicle,
        events=tuple(events), source=source, text=text)
    try:
        scenario.run_settings()
        scenario.component_parameters()
    except (ScenarioError, ValueError) as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    if not 0.0 <= scenario.settle_time < scenario.stop_time - scenario.start_time:
        raise ScenarioError(f"{source}: settle_time = {scenario.settle_time} must be in [0, run length)")
    return scenario


def _known_variables() -> dict[str, set[str]]:
    """Settable variables (parameters and inputs) of each component role, from fullcar.interface;
    the controller role takes any variable of any registered controller."""
    from fullcar import interface

    def settable(table):
        return {v.name for v in table if v.causality in ("parameter", "input")}

    controllers = set().union(*(settable(f()) for f in (
        interface.controller_vars, interface.lqr_controller_vars,
        interface.output_feedback_controller_vars, interface.skyhook_controller_vars)))
    return {"road": settable(interface.road_vars()), "plant": settable(interface.plant_vars()),
            "controller": controllers}


def _check_component_keys(data: dict, controller: dict, events: list[Event], source: str) -> None:
    known = _known_variables()
    for section, values in (("road", data.get("road", {})), ("plant", data.get("plant", {})),
                            ("controller", controller)):
        bad = sorted(set(values) - known[section])
        if bad:
            raise ScenarioError(f"{source}: [{section}] unknown parameter(s) {', '.join(bad)}")
    for i, ev in enumerate(events):
        if ev.component not in known:
            raise ScenarioError(f"{source}: events[{i}] component {ev.component!r} is not one of "
                                f"{', '.join(known)}")
        if ev.variable not in known[ev.component]:
            raise ScenarioError(f"{source}: events[{i}] {ev.component} has no variable {ev.variable!r}")


def _list_of(value: Any, kind: type) -> bool:
    return isinstance(value, list) and all(isinstance(v, kind) for v in value)


def resolve_controller(label: str, source: str = "<cli>") -> str:
    """Canonical controller label (``active`` means ``lqg``); unknown labels raise ScenarioError."""
    label = ALIASES.get(label, label)
    if label not in CONTROLLERS:
        raise ScenarioError(f"{source}: unknown controller {label!r} (known: {', '.join(CONTROLLERS)}, active)")
    return label


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read a shipped scenario by name (``paper``) or a scenario file by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = ", ".join(list_scenarios())
        raise ScenarioError(f"no scenario {str(name_or_path)!r} (no file {path}); shipped: {known}")
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return from_data(data, path.stem, str(path), text)


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


__all__ = ["CONTROLLERS", "DEFAULT_RECORD", "Scenario", "from_data", "list_scenarios", "load_scenario",
           "resolve_controller"]
