"""Scenarios as data (harness.scenario): loading, validation, parameter sharing, overrides, events.

Sources of truth: the scenario file format in the module docstring of ``harness.scenario``,
the shipped systems' contract (DESIGN.md: passive vs active is a swap of the controller FMU),
the FMUs' own values read back through fmi2Get, and the event semantics of ``harness.master``
(an event is applied before the step that starts at its time).
"""
from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fullcar.params import PARAMETER_NAMES, VehicleParams
from harness.errors import ScenarioError, SystemStructureError
from harness.master import Master, simulate
from harness.run import metrics_of, run_controller, system_for
from harness.scenario import CONTROLLERS, SCENARIO_DIR, Scenario, from_data, list_scenarios, load_scenario


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _refused(path: Path, *names: str) -> ScenarioError:
    """load_scenario(path) raises ScenarioError naming the file and every one of ``names``."""
    with pytest.raises(ScenarioError, match=re.escape(str(path))) as info:
        load_scenario(path)
    for name in names:
        assert name in str(info.value), f"{name!r} not named in: {info.value}"
    return info.value


# ---------------------------------------------------------------------- shipped scenarios


def test_shipped_scenarios_are_the_files_in_the_scenario_folder():
    """Source: list_scenarios documents the shipped scenarios = harness/scenarios/*.toml."""
    names = list_scenarios()
    assert names == sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    assert {"paper", "bump", "controller-switch-on"} <= set(names)


@pytest.mark.parametrize("name", list_scenarios())
def test_every_shipped_scenario_loads_and_builds_a_valid_system(name, fmus):
    """Source: the file format (controllers, stop_time, description) and the master's validation.

    Building a Master validates every parameter name and type against the FMUs and every
    event against its variable, without running, so a typo in a shipped [road] table
    would show up here.
    """
    s = load_scenario(name)
    assert s.name == name and s.source == str(SCENARIO_DIR / f"{name}.toml")
    assert s.description.strip()
    assert s.controllers and set(s.controllers) <= set(CONTROLLERS)
    assert s.stop_time > s.start_time
    assert s.run_settings().n_steps >= 1
    for label in s.controllers:
        Master(system_for(s, label), s.run_settings(), events=s.events)  # raises if invalid


# ------------------------------------------------------------------- refused scenario files


@pytest.mark.parametrize("body, names", [
    ("stop_time = 1.0\nstop_tme = 2.0\n", ["stop_tme"]),
    ("stop_time = 1.0\n[vehicle]\nmass = 1600.0\n", ["[vehicle]", "mass"]),
    ("stop_time = 1.0\n[controller.vehicle]\nJ8 = 10.0\n", ["[controller.vehicle]", "J8"]),
    ('stop_time = "ten"\n', ["stop_time", "'ten'"]),
    ("stop_time = nan\n", ["stop_time"]),
    ("stop_time = 1.0\n[[events]]\ntime = 0.5\ncomponent = 'controller'\nvariable = 'active'\n",
     ["events[0]", "value"]),
    ("stop_time = 1.0\n[[events]]\ntime = 0.5\ncomponent = 'controller'\nvariable = 'active'\n"
     "value = true\nwhen = 1\n", ["events[0]"]),
    ("stop_time = 1.0\n[[events]]\ntime = 'soon'\ncomponent = 'controller'\nvariable = 'active'\n"
     "value = true\n", ["events[0]", "time", "'soon'"]),
    ("stop_time = 1.0\n[vehicle]\nm = -5.0\n", ["m = -5.0"]),
    ("stop_time = 1.0\ncontrollers = ['passive', 'hydraulic']\n", ["hydraulic"]),
    ("description = 'no stop time'\n", ["stop_time"]),
], ids=["unknown-top-key", "unknown-vehicle-param", "unknown-design-vehicle-param", "stop-time-string",
        "stop-time-nan", "event-missing-value", "event-extra-key", "event-time-string", "vehicle-negative-mass",
        "unknown-controller", "no-stop-time"])
def test_invalid_scenario_is_refused_naming_key_and_file(tmp_path, body, names):
    """Source: module docstring, "unknown keys anywhere are refused with the key and the file named"."""
    _refused(_write(tmp_path, body), *names)


def test_bad_toml_is_refused_naming_the_file(tmp_path):
    """Source: load_scenario wraps TOML syntax errors into ScenarioError with the path."""
    message = _refused(_write(tmp_path, "stop_time = \n[road\n"))
    assert "TOML" in str(message)


def test_unknown_scenario_name_lists_the_shipped_ones():
    """Source: load_scenario's error message names the missing scenario and the shipped ones."""
    with pytest.raises(ScenarioError, match="no scenario 'no-such-road'") as info:
        load_scenario("no-such-road")
    assert "paper" in str(info.value)


@pytest.mark.parametrize("body, names", [
    ("stop_time = 0.3\nstep = 0.007\n", ["stop_time", "step = 0.007"]),
    ("stop_time = 0.3\nstep = 1e-3\noutput_interval = 1.5e-3\n", ["output_interval = 0.0015", "step = 0.001"]),
    ("stop_time = 0.3\nstep = 1e-3\noutput_interval = 5e-4\n", ["output_interval", "step"]),
], ids=["step-not-divisor", "interval-not-multiple", "interval-below-step"])
def test_time_grid_that_does_not_divide_is_refused(tmp_path, body, names):
    """Source: RunSettings contract, stop_time - start_time = n*step and output_interval = m*step (n, m integers)."""
    _refused(_write(tmp_path, body), *names)


def test_time_grid_that_divides_within_rounding_is_accepted(tmp_path):
    """Source: same contract; 0.3 / 0.1 is 2.9999999999999996 in binary, still 3 steps."""
    s = load_scenario(_write(tmp_path, "stop_time = 0.3\nstep = 0.1\noutput_interval = 0.2\nsettle_time = 0.1\n"
                                       "start_time = 0.1\n"))
    assert s.run_settings().n_steps == 2


# -------------------------------------------------------- parameters: set once, reach all


def test_vehicle_parameters_reach_plant_and_controller_and_road_wheelbase():
    """Source: module docstring, "[vehicle] vehicle parameters: reach the plant AND the controller's
    design model"; road wheelbase = a + b (DESIGN: rear wheels see the front track delayed by (a+b)/speed)."""
    s = from_data({"stop_time": 1.0, "vehicle": {"m": 1600.0, "a": 1.5, "b": 1.25}, "road": {"speed": 15.0}},
                  "share")
    params = s.component_parameters()
    assert set(PARAMETER_NAMES) <= set(params["plant"]) and set(PARAMETER_NAMES) <= set(params["controller"])
    for name in PARAMETER_NAMES:
        assert params["plant"][name] == params["controller"][name]
    assert params["plant"]["m"] == params["controller"]["m"] == 1600.0
    assert params["plant"]["J6"] == VehicleParams().J6  # untouched: the paper's default
    assert params["road"]["wheelbase"] == 1.5 + 1.25
    assert params["controller"]["speed"] == params["road"]["speed"] == 15.0
    assert "speed" not in params["plant"]


def test_controller_vehicle_is_a_mismatch_in_the_controller_only():
    """Source: module docstring, "[controller.vehicle] deliberate mismatch: the design model's vehicle differs"."""
    s = from_data({"stop_time": 1.0, "vehicle": {"m": 1600.0}, "controller": {"vehicle": {"m": 1300.0, "a": 2.0}}},
                  "mismatch")
    params = s.component_parameters()
    assert params["plant"]["m"] == 1600.0 and params["plant"]["a"] == VehicleParams().a
    assert params["controller"]["m"] == 1300.0 and params["controller"]["a"] == 2.0
    assert params["road"]["wheelbase"] == VehicleParams().a + VehicleParams().b  # the plant's, not the design's
    assert "vehicle" not in params["controller"]
    assert s.vehicle_params().m == 1600.0


def test_controller_design_speed_follows_the_road_unless_set():
    """Source: module docstring, "[road] ... speed also sets the controller's design speed"."""
    own = from_data({"stop_time": 1.0, "road": {"speed": 15.0}, "controller": {"speed": 25.0}}, "own")
    assert own.component_parameters()["controller"]["speed"] == 25.0
    assert own.component_parameters()["road"]["speed"] == 15.0
    unset = from_data({"stop_time": 1.0}, "unset").component_parameters()
    assert "speed" not in unset["controller"] and "speed" not in unset["road"]  # both keep their FMU defaults


def test_shared_parameters_reach_the_fmus(fmus):
    """Source: the FMUs themselves, their parameter values read back with fmi2GetReal after initialization."""
    s = from_data({"stop_time": 0.01, "vehicle": {"m": 1600.0, "a": 1.5}, "road": {"speed": 15.0},
                   "controller": {"vehicle": {"J6": 2000.0}}}, "fmu-values")
    names = ["plant.m", "plant.a", "plant.J6", "controller.m", "controller.J6",
             "controller.speed", "road.speed", "road.wheelbase"]
    row = simulate(system_for(s, "lqg"), s.run_settings(), variables=names).data[0]
    assert row["plant.m"] == row["controller.m"] == 1600.0
    assert row["plant.a"] == 1.5
    assert row["plant.J6"] == VehicleParams().J6 and row["controller.J6"] == 2000.0
    assert row["controller.speed"] == row["road.speed"] == 15.0
    assert row["road.wheelbase"] == 1.5 + VehicleParams().b


def test_vehicle_parameter_in_plant_section_is_used_for_the_metrics():
    """Regression (was a bug in) harness/scenario.py:86-103 (Scenario.vehicle_params / component_parameters, line 99)
    with harness/run.py metrics_of (line 116 as of writing,
    ``scenario.vehicle_params().static_wheel_loads()``): a vehicle parameter written in [plant]
    (``[plant] m = 1600`` or ``--set plant.m=1600``) is accepted and reaches the plant FMU
    (component_parameters builds ``{**vehicle, **self.plant}``), but ``vehicle_params()`` reads
    only [vehicle], so the metrics divide the tire forces by the static loads of a 1460 kg car
    (and the controller's design model and the road's wheelbase silently keep the defaults too).
    Either [plant] must refuse vehicle parameters (the docstring says [plant] is for "other
    VehiclePlant parameters") or the metrics must use the plant's values.

    Source of truth: load_ratio_i = RMS(Ft_i) / static load of the simulated car
    (METRIC_DESCRIPTIONS; VehicleParams.static_wheel_loads of the parameters the plant runs with).
    """
    s = from_data({"stop_time": 1.0, "plant": {"m": 1600.0}}, "plant-mass")
    assert s.component_parameters()["plant"]["m"] == 1600.0  # the plant FMU runs with 1600 kg
    t = np.arange(1001) * 1e-3
    data = np.zeros(t.size, dtype=[("time", "f8")] + [(f"plant.Ft{i}", "f8") for i in range(1, 5)])
    data["time"] = t
    for i in range(1, 5):
        data[f"plant.Ft{i}"] = 1000.0
    expected = 1000.0 / VehicleParams(m=1600.0).static_wheel_loads()[0]
    assert metrics_of(s, data)["load_ratio_1"] == pytest.approx(expected, rel=1e-12)


# ------------------------------------------------------------------------ --set overrides


def test_overrides_parse_numbers_and_bare_strings():
    """Source: with_overrides docstring, ``--set key=value`` with TOML values; a bare word is a string."""
    base = load_scenario("controller-switch-on")
    s = base.with_overrides(["road.speed=25", "controller.q1=1", "stop_time=0.5", "road.profile=bump",
                             "controller.vehicle.m=1300.5", "plant.linear=true"])
    assert s.road["speed"] == 25 and isinstance(s.road["speed"], int)
    assert s.controller["q1"] == 1
    assert s.stop_time == 0.5 and s.run_settings().n_steps == 500
    assert s.road["profile"] == "bump"
    assert s.design_vehicle == {"m": 1300.5}
    assert s.plant["linear"] is True
    params = s.component_parameters()
    assert params["controller"]["speed"] == 25 and params["controller"]["m"] == 1300.5
    assert params["controller"]["active"] is False and s.road["iso_class"] == "C"  # the rest is kept
    assert s.events == base.events
    # the original is untouched
    assert base.road["speed"] == 20.0 and base.road["profile"] == "iso8608" and base.stop_time == 5.0
    assert base.design_vehicle == {}


@pytest.mark.parametrize("item, named", [
    ("road.speed", "road.speed"),
    ("=5", "=5"),
    ("stop_time.x=1", "stop_time"),
    ("road=5", "[road]"),
    ("stop_tme=1", "stop_tme"),
    ("stop_time=soon", "stop_time"),
    ("vehicle.mass=1", "mass"),
])
def test_malformed_override_is_refused(item, named):
    """Source: with_overrides docstring (name=value into a section) and from_data's validation."""
    with pytest.raises(ScenarioError) as info:
        load_scenario("bump").with_overrides([item])
    assert named in str(info.value)


# ------------------------------------------------------------- systems and the master


def test_passive_and_lqg_systems_differ_only_in_the_controller_fmu(fmus):
    """Source: the shipped systems' contract (DESIGN.md): passive vs active is a swap of the
    controller FMU; connections, other components and their parameters stay the same, and each
    controller is sent only the parameters its model description declares."""
    from harness.ssp import variables_of

    s = load_scenario("paper")
    passive, lqg = system_for(s, "passive"), system_for(s, "lqg")
    assert passive.component("controller").fmu.name == "PassiveController.fmu"
    assert lqg.component("controller").fmu.name == "LqgController.fmu"
    assert passive.connections == lqg.connections
    assert [c.name for c in passive.components] == [c.name for c in lqg.components] == ["road", "plant", "controller"]
    for a, b in zip(passive.components, lqg.components):
        assert a.step_multiple == b.step_multiple
        if a.name != "controller":
            assert a.fmu == b.fmu and a.parameters == b.parameters
    passive_declared = set(variables_of(passive.component("controller").fmu, "parameter"))
    assert passive_declared == {"sample_period"}  # PassiveController has no design and no vehicle
    assert passive.component("controller").parameters == {"sample_period": s.controller["sample_period"]}
    assert lqg.component("controller").parameters["q1"] == s.controller["q1"]
    assert lqg.component("controller").parameters["m"] == VehicleParams().m  # the design vehicle
    assert system_for(s, "active").component("controller").fmu == lqg.component("controller").fmu
    # a fresh copy each time: parameters of one system do not leak into the next
    passive.component("plant").parameters["m"] = 1.0
    assert system_for(s, "passive").component("plant").parameters["m"] == VehicleParams().m


def test_parameter_the_fmu_lacks_is_refused_when_the_file_is_read(tmp_path, fmus):
    """Source: the FMU contract (fullcar.fmi.variables tables, which the modelDescriptions are
    written from): a key no FMU has is refused at load, naming the section, the key and the file."""
    path = _write(tmp_path, "stop_time = 0.2\n[plant]\nfoo = 1\n")
    with pytest.raises(ScenarioError, match=r"\[plant\] unknown parameter\(s\) foo") as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_parameter_the_fmu_lacks_is_refused_by_the_master(tmp_path, fmus):
    """Source: DESIGN.md Errors: the master checks parameters against the modelDescription before
    instantiating, naming component and variable (a Scenario built in code skips the file check)."""
    from dataclasses import replace

    s = replace(from_data({"stop_time": 0.2}, "code"), plant={"foo": 1})
    with pytest.raises(SystemStructureError, match=r"component 'plant', parameter 'foo'.*no variable 'foo'"):
        run_controller(s, "passive")


def test_unknown_controller_label_is_refused():
    """Source: resolve_controller, only passive, lqg (and its alias active) exist."""
    with pytest.raises(ScenarioError, match="hydraulic"):
        system_for(load_scenario("bump"), "hydraulic")


# --------------------------------------------------------------------------------- events


SWITCH_ON = """
    stop_time = 0.3
    step = 1e-3
    controllers = ["lqg"]
    record = ["controller.u1", "controller.u2", "controller.u3", "controller.u4"]

    [road]
    profile = "iso8608"
    iso_class = "C"
    speed = 20.0
    seed = 1

    [controller]
    active = false

    [[events]]
    time = 0.1
    component = "controller"
    variable = "active"
    value = true
"""


def test_switch_on_event_applies_before_the_step_that_starts_at_its_time(tmp_path, fmus):
    """Source: Event semantics (harness.master.Event): "set component.variable to value before the
    step that starts at time". The sample at t = 0.1 is the output of the step ending at 0.1,
    taken before the event, so u is exactly 0 up to and including t = 0.1, and the step from
    0.1 to 0.101 already runs with the controller active. The same road without the event gives
    nonzero forces before 0.1, so the zeros come from the event, not from a quiet road.
    """
    s = load_scenario(_write(tmp_path, SWITCH_ON))
    data = run_controller(s, "lqg").data
    t = data["time"]
    u = np.column_stack([data[f"controller.u{i}"] for i in range(1, 5)])
    k = 100
    assert t[k] == 100 * 1e-3
    assert np.all(u[:k + 1] == 0.0)
    assert np.all(u[k + 1] != 0.0)  # the very first step after the event
    assert np.count_nonzero(u[k + 1:]) > 0.9 * u[k + 1:].size

    always = run_controller(from_data({**_data_of(s), "events": [], "controller": {}}, "always-on"), "lqg").data
    assert np.any(always["controller.u1"][:k] != 0.0)


def _data_of(s: Scenario) -> dict:
    return {"stop_time": s.stop_time, "step": s.step, "controllers": list(s.controllers),
            "record": list(s.record), "road": dict(s.road)}


# ----------------------------------------------------------------------------- bugs found


@pytest.mark.parametrize("body, key", [
    ("stop_time = 1.0\ncontrollers = 5\n", "controllers"),
    ("stop_time = 1.0\nevents = 5\n", "events"),
    ("stop_time = 1.0\nrecord = 5\n", "record"),
    ("stop_time = 1.0\n[controller]\nvehicle = 5\n", "vehicle"),
    ("stop_time = 1.0\n[controller]\nvehicle = 'ab'\n", "vehicle"),
], ids=["controllers-int", "events-int", "record-int", "controller-vehicle-int", "controller-vehicle-str"])
def test_non_table_or_non_list_value_is_refused(tmp_path, body, key):
    """Regression (was a bug in) harness/scenario.py from_data, lines 169-186: ``controllers`` (175-176), ``events`` (180),
    ``record`` (185-186) and ``[controller] vehicle`` (169-172) are iterated without checking their type. An integer
    raises TypeError ("'int' object is not iterable"); ``vehicle = 'ab'`` passes the name check
    (the characters a, b are vehicle parameters) and then fails in component_parameters with
    TypeError "'str' object is not a mapping", which line 199 does not catch. The CLI then
    prints "internal error (TypeError)" without key or file.

    Source of truth: module docstring, invalid scenario files are refused with ScenarioError
    naming the key and the file.
    """
    _refused(_write(tmp_path, body), key)


def test_empty_controllers_list_is_refused(tmp_path):
    """Regression (was a bug in) harness/scenario.py from_data, lines 175-178: ``controllers = []`` is accepted, so
    ``fullcar compare`` runs nothing and fails late with "no results to plot" (harness/plots.py,
    called from harness/run.py compare), naming neither the key nor the file.

    Source of truth: module docstring, ``controllers`` is "what `fullcar compare` runs,
    first = baseline", so it needs at least one entry; invalid files are refused naming key and file.
    """
    _refused(_write(tmp_path, "stop_time = 1.0\ncontrollers = []\n"), "controllers")


def test_recording_a_controller_input_keeps_the_metrics(fmus):
    """Regression (was a bug in) harness/run.py metrics_of (line 115 as of writing): ``series_of(data, ("plant", "controller"))``
    merges every recorded plant and controller column under its short name and raises
    ResultsFormatError on a clash. The controller's inputs carry the names of the plant
    outputs that drive them (zr1..zr4, acc5, v6, v7, DESIGN.md FMU contract), so recording
    what the controller sees (``record = [..., "controller.zr1"]``, accepted by from_data)
    makes run_controller fail after the simulation completed, and ``compare`` marks the run
    INCOMPLETE. The metrics need only the controller's outputs u1..u4.

    Source of truth: module docstring, ``record`` takes any "component.variable" names;
    DESIGN.md, the controllers' inputs use "the same names as the plant's".
    """
    s = from_data({"stop_time": 0.02, "record": ["plant.zr1", "plant.Ft1", "controller.u1", "controller.zr1"]},
                  "record-controller-input")
    outcome = run_controller(s, "lqg")
    assert "rms_zr1" in outcome.metrics


def test_invalid_vehicle_value_in_plant_section_is_refused_before_running():
    """A vehicle parameter written in [plant] is validated with the vehicle (ParameterError ranges),
    so `--set plant.m=-5` is refused as a scenario error naming the file and the value."""
    with pytest.raises(ScenarioError, match=r"m = -5.0 must be > 0"):
        from_data({"stop_time": 1.0, "plant": {"m": -5.0}}, "neg", "neg.toml")


def test_a_controller_key_is_refused_only_if_no_controller_of_the_scenario_declares_it(tmp_path, fmus):
    """Source: the specified behaviour (each FMU declares only its own parameters; a key no
    controller of ``controllers`` declares is refused at load, one meant for another controller
    of the scenario is sent only to that one)."""
    with pytest.raises(ScenarioError, match=r"\[controller\] unknown parameter\(s\) q1 \(none of the controllers passive"):
        load_scenario(_write(tmp_path, 'stop_time = 0.2\ncontrollers = ["passive"]\n[controller]\nq1 = 1.0\n'))
    with pytest.raises(ScenarioError, match=r"unknown parameter\(s\) c_sky"):
        load_scenario(_write(tmp_path, 'stop_time = 0.2\ncontrollers = ["lqg"]\n[controller]\nc_sky = 100.0\n'))
    s = load_scenario(_write(tmp_path, 'stop_time = 0.2\ncontrollers = ["passive", "lqg"]\n[controller]\nq1 = 1.0\n'))
    assert system_for(s, "lqg").component("controller").parameters["q1"] == 1.0
    assert "q1" not in system_for(s, "passive").component("controller").parameters
    sky = load_scenario(_write(tmp_path, 'stop_time = 0.2\ncontrollers = ["skyhook"]\n[controller]\nc_sky = 100.0\n'))
    assert system_for(sky, "skyhook").component("controller").parameters == {
        "c_sky": 100.0, "a": VehicleParams().a, "b": VehicleParams().b, "s": VehicleParams().s}
