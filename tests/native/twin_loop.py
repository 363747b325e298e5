"""One closed loop (road -> plant <-> controller) run the same way on native and pythonfmu FMUs.

Both sets go through the same Gauss-Seidel order at each step ``t = k h``: road outputs and the
controller's held forces into the plant, plant outputs into the controller, record, then every
FMU steps. So any difference between the two recordings is a difference of the FMUs.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import numpy as np

from fullcar.linear import FORCE_INPUTS, OUTPUT_NAMES, ROAD_INPUTS
from fullcar.road import RoadProfile, RoadSettings
from native_helpers import OK, NativeInstance
from native.variables import CHOICES

SCENARIOS = Path(__file__).resolve().parents[2] / "harness" / "scenarios"
CONTROLLER_FMUS = {"passive": "PassiveController", "lqg": "LqgController", "lqr": "LqrController",
                   "output": "OutputFeedbackController", "skyhook": "SkyhookController"}


@dataclass
class Scenario:
    """What a shipped scenario file says about the road, plant, controller and events."""

    name: str
    road: dict
    plant: dict
    controller: dict
    events: list = field(default_factory=list)
    stop_time: float = 1.0
    step: float = 1e-3


def load_scenario(name: str) -> Scenario:
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    return Scenario(name, data.get("road", {}), data.get("plant", {}), data.get("controller", {}),
                    data.get("events", []), float(data["stop_time"]), float(data["step"]))


class PythonUnit:
    """A pythonfmu FMU (tests/fmu_helpers.OpenFmu) behind the loop's four verbs."""

    def __init__(self, opened):
        self.o = opened

    def set(self, name, value):
        self.o.set(**{name: value})

    def set_reals(self, names, values):
        self.o.fmu.setReal([self.o.vr[n] for n in names], list(values))

    def get_reals(self, names):
        return list(self.o.fmu.getReal([self.o.vr[n] for n in names]))

    def step(self, t, h):
        self.o.fmu.doStep(t, h)

    def init(self):
        self.o.init()

    def names(self, causality):
        return [v.name for v in self.o.md.modelVariables if v.causality == causality]

    def close(self):
        self.o.close()


class NativeUnit:
    """A native FMU behind the same verbs; choices given by name become their Enumeration items."""

    def __init__(self, inst: NativeInstance):
        self.i = inst

    def set(self, name, value):
        if name in CHOICES and isinstance(value, str):
            value = CHOICES[name].index(value) + 1
        status = self.i.set(name, value)
        assert status == OK, self.i.log[-3:]

    def set_reals(self, names, values):
        assert self.i.set_many(names, list(values)) == OK, self.i.log[-3:]

    def get_reals(self, names):
        status, values = self.i.get_many(names)
        assert status == OK, self.i.log[-3:]
        return values

    def step(self, t, h):
        assert self.i.step(t, h) == OK, self.i.log[-3:]

    def init(self):
        assert self.i.init() == OK, self.i.log[-3:]

    def names(self, causality):
        return [v.name for v in self.i.md.modelVariables if v.causality == causality]

    def close(self):
        self.i.free()


def run_loop(plant, controller, scenario: Scenario, duration: float, road=None, plant_values=None) -> np.ndarray:
    """Record (road, plant outputs, forces) at each step; the road from the ``road`` unit or, when None,
    from ``fullcar.road`` (the same recorded road for both sets)."""
    h = scenario.step
    n = int(round(duration / h))
    profile = RoadProfile(RoadSettings(**scenario.road)) if road is None else None
    for unit, values in ((plant, {**scenario.plant, **(plant_values or {})}), (controller, scenario.controller)):
        declared = set(unit.names("parameter"))  # as the harness does: a key for another controller is not sent
        for name, value in values.items():
            if name in declared:
                unit.set(name, value)
    if road is not None:
        for name, value in scenario.road.items():
            road.set(name, value)
        road.init()
    plant.init()
    controller.init()
    sensors = controller.names("input")
    events = sorted(scenario.events, key=lambda e: e["time"])
    rows = []
    for k in range(n):
        t = k * h
        for e in [e for e in events if abs(e["time"] - t) < 0.5 * h]:
            {"controller": controller, "plant": plant, "road": road}[e["component"]].set(e["variable"], e["value"])
        z0 = road.get_reals(ROAD_INPUTS) if road is not None else profile.elevations(t).tolist()
        u = controller.get_reals(FORCE_INPUTS)
        plant.set_reals(ROAD_INPUTS + FORCE_INPUTS, z0 + u)
        y = plant.get_reals(OUTPUT_NAMES)
        controller.set_reals(sensors, [y[OUTPUT_NAMES.index(s)] if s in OUTPUT_NAMES else z0[ROAD_INPUTS.index(s)]
                                       for s in sensors])
        rows.append(z0 + y + u)
        for unit in (road, plant, controller):
            if unit is not None:
                unit.step(t, h)
    return np.array(rows)


SIGNALS = ROAD_INPUTS + OUTPUT_NAMES + FORCE_INPUTS
