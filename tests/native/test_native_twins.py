"""Each native FMU against its pythonfmu twin, driven by the same inputs.

Source of truth: the pythonfmu FMUs (the reference implementation). Every recorded signal must
agree within 1e-9 relative RMS; the stochastic road is compared with its own statistics in
test_native_road.py, so the closed loops here feed the same recorded road to both sets.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu_helpers import open_fmu
from native_helpers import ERROR, OK, NativeInstance, relative_rms
from twin_loop import CONTROLLER_FMUS, SIGNALS, NativeUnit, PythonUnit, load_scenario, run_loop

FORCES = ("u1", "u2", "u3", "u4")


def _family(name: str) -> str:
    return name.rstrip("0123456789")


def _worst(a: np.ndarray, b: np.ndarray, names) -> tuple[float, str]:
    """The largest relative RMS difference over the signals.

    A signal that is zero but for rounding in the reference (roll on a symmetric bump: 1e-17 where
    heave is 1) has no meaningful relative error: it is measured against its family's scale (the
    largest RMS of the signals with the same name stem, e.g. acc1..acc7) instead.
    """
    rms = np.sqrt(np.mean(b * b, axis=0))
    scale = {f: max(rms[j] for j, n in enumerate(names) if _family(n) == f) for f in map(_family, names)}
    out = []
    for j, name in enumerate(names):
        floor = 1e-9 * scale[_family(name)]
        err = float(np.sqrt(np.mean((a[:, j] - b[:, j]) ** 2)))
        out.append((relative_rms(a[:, j], b[:, j]) if rms[j] > floor else err / max(scale[_family(name)], 1e-300),
                    name))
    return max(out)


_SLOW = pytest.mark.slow


@pytest.mark.parametrize("version,name,settings", (
    (2, "LqgController", {}),
    pytest.param(3, "LqgController", {}, marks=_SLOW), pytest.param(2, "PassiveController", {}, marks=_SLOW),
    pytest.param(3, "SkyhookController", {"mode": "semi_active", "c_ground": 1500.0}, marks=_SLOW),
    pytest.param(3, "PassiveController", {}, marks=_SLOW), pytest.param(2, "LqrController", {}, marks=_SLOW),
    pytest.param(3, "LqrController", {}, marks=_SLOW), pytest.param(2, "OutputFeedbackController", {}, marks=_SLOW),
    pytest.param(3, "OutputFeedbackController", {}, marks=_SLOW),
    pytest.param(2, "SkyhookController", {"mode": "active"}, marks=_SLOW),
    pytest.param(2, "SkyhookController", {"mode": "semi_active", "c_ground": 1500.0}, marks=_SLOW),
    pytest.param(3, "SkyhookController", {"mode": "active"}, marks=_SLOW),
))
def test_controller_twin_open_loop(native_fmus, fmus, version, name, settings):
    """The same random measurements into both controllers (``active`` switched off and on again on
    the way, at a sample period of 2 ms against 1 ms steps): u1..u4 within 1e-9 relative RMS and the
    same saturation count, with enough force that the limit clips sometimes."""
    native = NativeUnit(NativeInstance(native_fmus[version][name]))
    twin = PythonUnit(open_fmu(fmus[name], instance=f"open-{name}-{version}-{len(settings)}"))
    for unit in (native, twin):
        for k, v in settings.items():
            unit.set(k, v)
        unit.init()
    inputs = native.names("input")
    assert inputs == twin.names("input")
    rng = np.random.default_rng(7)
    h, rows_native, rows_twin, counts = 1e-3, [], [], []
    for k in range(1500):
        y = [rng.normal(0.0, 0.03 if n.startswith("z") else 0.5) for n in inputs]
        for unit in (native, twin):
            if k in (400, 900) and name != "PassiveController":  # the passive FMU has no `active`
                unit.set("active", k == 900)
            unit.set_reals(inputs, y)
            unit.step(k * h, h)
        rows_native.append(native.get_reals(FORCES))
        rows_twin.append(twin.get_reals(FORCES))
        counts.append((native.i.get("saturated_samples"), twin.o.get("saturated_samples")[0]))
    a, b = np.array(rows_native), np.array(rows_twin)
    if name != "PassiveController":
        assert np.abs(b).max() > 0.0
        worst = _worst(a, b, FORCES)
        assert worst[0] < 1e-9, worst
    else:
        assert not a.any() and not b.any()
    assert all(x == y for x, y in counts), counts[-1]
    native.close()
    twin.close()


_CLOSED = [("paper", "passive"), ("paper", "lqg"), ("paper", "lqr"), ("paper", "output"), ("paper", "skyhook"),
           ("bump", "passive"), ("bump", "lqg"), ("iso8608-C-20ms", "lqg"), ("linear-vs-nonlinear", "passive"),
           ("controller-switch-on", "lqg")]


def _closed_loop(native_fmus, fmus, version, scenario_name, controller, duration, plant_values=None):
    scenario = load_scenario(scenario_name)
    ctrl = CONTROLLER_FMUS[controller]
    tag = f"{scenario_name}-{controller}-{version}-{plant_values}"
    native = run_loop(NativeUnit(NativeInstance(native_fmus[version]["VehiclePlant"])),
                      NativeUnit(NativeInstance(native_fmus[version][ctrl])), scenario, duration,
                      plant_values=plant_values)
    twin = run_loop(PythonUnit(open_fmu(fmus["VehiclePlant"], instance=f"plant-{tag}")),
                    PythonUnit(open_fmu(fmus[ctrl], instance=f"ctrl-{tag}")), scenario, duration,
                    plant_values=plant_values)
    return native, twin


@pytest.mark.parametrize("version,scenario_name,controller",
                         [(2, "controller-switch-on", "lqg")] +
                         [pytest.param(v, s, c, marks=_SLOW) for v in (2, 3) for s, c in _CLOSED
                          if (v, s, c) != (2, "controller-switch-on", "lqg")])
def test_closed_loop_twin(native_fmus, fmus, version, scenario_name, controller):
    """Native plant and controller against the pythonfmu pair on the shipped scenario (its first
    2.5 s, which for controller-switch-on is after the switch at 2 s): every recorded signal (road,
    33 plant outputs, forces) within 1e-9 relative RMS."""
    native, twin = _closed_loop(native_fmus, fmus, version, scenario_name, controller, 2.5)
    signals = [s for j, s in enumerate(SIGNALS) if np.abs(twin[:, j]).max() > 0.0]
    cols = [SIGNALS.index(s) for s in signals]
    worst = _worst(native[:, cols], twin[:, cols], signals)
    assert worst[0] < 1e-9, worst


@pytest.mark.slow
def test_closed_loop_twin_linear_plant(native_fmus, fmus):
    """linear-vs-nonlinear with ``plant.linear = true`` (the zero-order-hold plant): within 1e-9."""
    native, twin = _closed_loop(native_fmus, fmus, 2, "linear-vs-nonlinear", "lqg", 2.0, {"linear": True})
    cols = [j for j in range(len(SIGNALS)) if np.abs(twin[:, j]).max() > 0.0]
    worst = _worst(native[:, cols], twin[:, cols], [SIGNALS[j] for j in cols])
    assert worst[0] < 1e-9, worst


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name,controller", _CLOSED)
def test_closed_loop_twin_full_length(native_fmus, fmus, scenario_name, controller):
    """As test_closed_loop_twin over the scenario's whole duration (FMI 2.0)."""
    scenario = load_scenario(scenario_name)
    native, twin = _closed_loop(native_fmus, fmus, 2, scenario_name, controller, scenario.stop_time)
    cols = [j for j in range(len(SIGNALS)) if np.abs(twin[:, j]).max() > 0.0]
    worst = _worst(native[:, cols], twin[:, cols], [SIGNALS[j] for j in cols])
    assert worst[0] < 1e-9, worst


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
def test_designed_values_are_readable_and_fixed(native_fmus, version):
    """LqgController carries the values its design was made for: they read back as the parameters'
    values, the same value is accepted, another is refused with Error naming the design (truth:
    fullcar.design.LqgSettings and the paper's vehicle, the build's default design)."""
    from fullcar.params import VehicleParams
    from native.design_header import LqgSettings

    inst = NativeInstance(native_fmus[version]["LqgController"])
    assert inst.set("q1", LqgSettings().q1) == OK
    assert inst.set("m", VehicleParams().m) == OK
    assert inst.set("q1", 2.0 * LqgSettings().q1) == ERROR
    assert "designed at build time for q1" in inst.log[-2]
    assert inst.init() == OK
    for name, value in {**LqgSettings().__dict__, **VehicleParams().as_dict()}.items():
        assert inst.get(name) == value, name
    inst.free()


@pytest.mark.slow
def test_redesigned_build_matches_redesigned_twin(fmus, tmp_path):
    """A native LqgController built for q1 = 1.0 equals the pythonfmu LqgController set to q1 = 1.0."""
    from dataclasses import replace

    from native.build import build_native
    from native.design_header import DesignInputs

    design = DesignInputs(settings=replace(DesignInputs().settings, q1=1.0))
    path = build_native(tmp_path, 2, ["LqgController"], design)[0]
    native = NativeUnit(NativeInstance(path))
    twin = PythonUnit(open_fmu(fmus["LqgController"], instance="redesigned"))
    twin.set("q1", 1.0)
    for unit in (native, twin):
        unit.init()
    rng = np.random.default_rng(2)
    a, b = [], []
    for k in range(500):
        y = rng.normal(0.0, 0.02, 7).tolist()
        for unit, rows in ((native, a), (twin, b)):
            unit.set_reals(unit.names("input"), y)
            unit.step(k * 1e-3, 1e-3)
            rows.append(unit.get_reals(FORCES))
    worst = _worst(np.array(a), np.array(b), FORCES)
    assert worst[0] < 1e-9, worst
    assert native.i.get("q1") == 1.0
    native.close()
    twin.close()
