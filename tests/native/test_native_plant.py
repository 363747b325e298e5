"""The native VehiclePlant against the Python model, its pythonfmu twin, scipy and FMPy.

Sources of truth: ``fullcar.model`` / ``fullcar.linear`` (the reference physics), the pythonfmu
VehiclePlant (the reference FMU), scipy's DOP853 (an independent integrator) and FMPy's
validation.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from fullcar.linear import OUTPUT_NAMES, linearize
from fullcar.model import FullCarModel
from fullcar.params import PARAMETER_TABLE, VehicleParams
from native_helpers import ERROR, OK, NativeInstance, relative_rms

ROOT = Path(__file__).resolve().parents[2]
INPUTS = ("z01", "z02", "z03", "z04", "u1", "u2", "u3", "u4")


def _random_params(rng) -> VehicleParams:
    """Each parameter at 0.5x .. 2x its paper value (the nonlinear ones also at 0)."""
    values = {}
    for p in PARAMETER_TABLE:
        scale = rng.uniform(0.5, 2.0) if p.positive or rng.random() < 0.8 else 0.0
        values[p.name] = p.default * scale
    return VehicleParams(**values)


def test_generated_equations_are_current():
    """Regenerating the C from the Python model changes nothing (the committed file is not stale)."""
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from native.generate import stale_files

    assert stale_files() == []


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("linear", (False, True))
def test_equations_match_python_model(native_fmus, version, linear):
    """Derivatives and every output of the C plant equal the Python model's at 1e-12 relative, on
    random states, inputs and parameter sets (truth: fullcar.model.FullCarModel)."""
    rng = np.random.default_rng(12 + version + 2 * linear)
    for trial in range(8):
        p = _random_params(rng)
        model = FullCarModel(p, linear=linear)
        inst = NativeInstance(native_fmus[version]["VehiclePlant"], kind="ModelExchange")
        for name, value in p.as_dict().items():
            assert inst.set(name, value) == OK
        assert inst.set("linear", linear) == OK
        assert inst.init() == OK and inst.enter_continuous_time() == OK
        for _ in range(5):
            x = rng.normal(0.0, 0.05, 14)
            z0, u = rng.normal(0.0, 0.03, 4), rng.normal(0.0, 800.0, 4)
            assert inst.set_states(x.tolist()) == OK
            assert inst.set_many(INPUTS, np.concatenate((z0, u)).tolist()) == OK
            status, dx = inst.derivatives()
            assert status == OK
            expected = model.derivatives(x, z0, u)
            np.testing.assert_allclose(dx, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
            status, y = inst.get_many(OUTPUT_NAMES)
            expected = np.array(model.output_list(x.tolist(), z0.tolist(), u.tolist()))
            assert status == OK
            np.testing.assert_allclose(y, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        inst.free()


def test_linear_option_is_the_analytic_linearization(native_fmus):
    """With ``linear`` the C derivatives are A x + Br z0 + Bu u of fullcar.linear.linearize (derived
    analytically there, by differentiation here): 1e-12 relative."""
    rng = np.random.default_rng(5)
    p = _random_params(rng)
    lm = linearize(p)
    inst = NativeInstance(native_fmus[2]["VehiclePlant"], kind="ModelExchange")
    for name, value in p.as_dict().items():
        inst.set(name, value)
    inst.set("linear", True)
    assert inst.init() == OK and inst.enter_continuous_time() == OK
    for _ in range(5):
        x, z0, u = rng.normal(0, 0.05, 14), rng.normal(0, 0.03, 4), rng.normal(0, 800.0, 4)
        inst.set_states(x.tolist())
        inst.set_many(INPUTS, np.concatenate((z0, u)).tolist())
        expected = lm.A @ x + lm.Br @ z0 + lm.Bu @ u
        np.testing.assert_allclose(inst.derivatives()[1], expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    inst.free()


def _drive(step_fn, n_steps: int, h: float, seed: int):
    """Inputs of step k: a sine road per wheel and random actuator forces (seeded)."""
    rng = np.random.default_rng(seed)
    for k in range(n_steps):
        t = k * h
        z0 = 0.01 * np.sin(2 * np.pi * 1.3 * t + np.arange(4))
        u = rng.normal(0.0, 300.0, 4)
        step_fn(k, t, np.concatenate((z0, u)))


@pytest.mark.parametrize("version,linear,max_substep", (
    (2, False, 1e-3), (3, True, 1e-3),
    pytest.param(3, False, 1e-3, marks=pytest.mark.slow), pytest.param(2, True, 1e-3, marks=pytest.mark.slow),
    pytest.param(2, False, 2.5e-4, marks=pytest.mark.slow), pytest.param(3, False, 2.5e-4, marks=pytest.mark.slow)))
def test_twin_of_pythonfmu_plant(native_fmus, fmus, version, linear, max_substep):
    """Driven by the same inputs, every output of the native plant is within 1e-9 relative RMS of the
    pythonfmu VehiclePlant's (truth: the reference FMU)."""
    from fmu_helpers import open_fmu

    h, n = 1e-3, 1500
    native = NativeInstance(native_fmus[version]["VehiclePlant"])
    twin = open_fmu(fmus["VehiclePlant"], instance=f"twin{version}{linear}{max_substep}")
    for inst_set in (lambda k, v: native.set(k, v), lambda k, v: twin.set(**{k: v})):
        inst_set("linear", linear)
        inst_set("max_substep", max_substep)
        inst_set("m", 1500.0)
    assert native.init() == OK
    twin.init()
    out_native, out_twin = [], []
    twin_vr = [twin.vr[n] for n in OUTPUT_NAMES]
    in_vr = [twin.vr[n] for n in INPUTS]

    def step(k, t, w):
        assert native.set_many(INPUTS, w.tolist()) == OK
        twin.fmu.setReal(in_vr, w.tolist())
        out_native.append(native.get_many(OUTPUT_NAMES)[1])
        out_twin.append(twin.fmu.getReal(twin_vr))
        assert native.step(t, h) == OK
        twin.fmu.doStep(t, h)

    _drive(step, n, h, seed=3)
    a, b = np.array(out_native), np.array(out_twin)
    worst = max((relative_rms(a[:, j], b[:, j]), name) for j, name in enumerate(OUTPUT_NAMES))
    assert worst[0] < 1e-9, worst
    native.free()
    twin.close()


@pytest.mark.parametrize("version", (2, 3))
def test_model_exchange_with_cvode_matches_scipy(native_fmus, version):
    """FMPy's simulate_fmu (CVode) on the ME plant agrees with scipy's DOP853 on the Python model
    (truth: an independent solver on the reference equations) to 1e-6 relative RMS."""
    from fmpy import simulate_fmu
    from scipy.integrate import solve_ivp

    z0 = np.array([0.01, 0.012, 0.0, -0.004])
    u = np.array([100.0, -50.0, 0.0, 20.0])
    stop, dt = 2.0, 0.01
    rows = np.array([(0.0, *z0, *u), (stop, *z0, *u)], dtype=[("time", "f8")] + [(n, "f8") for n in INPUTS])
    result = simulate_fmu(str(native_fmus[version]["VehiclePlant"]), fmi_type="ModelExchange", stop_time=stop,
                          input=rows, output=["z1", "z3", "z5", "z6", "z7"], output_interval=dt,
                          relative_tolerance=1e-10)
    model = FullCarModel(VehicleParams())
    ref = solve_ivp(lambda t, x: model.derivatives(x, z0, u), (0.0, stop), np.zeros(14), method="DOP853",
                    t_eval=result["time"], rtol=1e-12, atol=1e-14)
    for name, i in (("z1", 0), ("z3", 2), ("z5", 4), ("z6", 5), ("z7", 6)):
        assert relative_rms(result[name], ref.y[i]) < 1e-6, name


@pytest.mark.parametrize("name", ["VehiclePlant"] + [pytest.param(n, marks=pytest.mark.slow) for n in (
    "RoadInput", "PassiveController", "LqgController", "LqrController", "OutputFeedbackController",
    "SkyhookController")])
def test_interface_matches_pythonfmu_twin(native_fmus, fmus, name):
    """Names, value references, causality, variability, units, starts and descriptions equal the
    pythonfmu twin's (truth: the reference FMU's modelDescription), in FMI 2.0 and 3.0; a String
    choice of the twin is an Enumeration whose start item is the twin's start."""
    from fmpy import read_model_description

    from native.variables import CHOICES

    twin = {v.name: v for v in read_model_description(str(fmus[name])).modelVariables}
    for version in (2, 3):
        native = {v.name: v for v in read_model_description(str(native_fmus[version][name])).modelVariables}
        native.pop("time", None)  # FMI 3.0's independent variable
        assert set(native) == set(twin)
        for var_name, v in twin.items():
            n = native[var_name]
            for attr in ("valueReference", "causality", "variability", "unit", "displayUnit", "description"):
                assert getattr(n, attr) == getattr(v, attr), (version, var_name, attr)
            assert (n.start is None) == (v.start is None), var_name
            if v.type == "String":
                assert n.type == "Enumeration" and CHOICES[var_name][int(n.start) - 1] == v.start, var_name
                continue
            if v.start is not None:
                as_number = (lambda x: float(x in ("true", True)) if v.type == "Boolean" else float(x))
                assert as_number(n.start) == as_number(v.start), var_name
            expected = {"Real": "Float64", "Integer": "Int32"}.get(v.type, v.type) if version == 3 else v.type
            assert n.type == expected, (version, var_name)


def _run(inst, start_step: int, n: int, h: float = 1e-3) -> list[list[float]]:
    out = []
    for k in range(start_step, start_step + n):
        t = k * h
        inst.set_many(INPUTS, [0.01 * math.sin(3 * t + i) for i in range(4)] + [100.0 * math.cos(5 * t + i)
                                                                               for i in range(4)])
        assert inst.step(t, h) == OK
        out.append(inst.get_many(OUTPUT_NAMES)[1])
    return out


@pytest.mark.parametrize("version", (2, 3))
def test_state_rollback_replays_bit_exactly(native_fmus, version):
    """Get state, run, set state, run again: identical bits; also through serialize/deserialize
    (truth: the specified behaviour of FMU state)."""
    inst = NativeInstance(native_fmus[version]["VehiclePlant"])
    assert inst.init() == OK
    _run(inst, 0, 200)
    state = inst.get_state()
    first = _run(inst, 200, 300)
    assert inst.set_state(state) == OK
    assert _run(inst, 200, 300) == first
    status, copy = inst.deserialize(inst.serialize(state))
    assert status == OK and inst.set_state(copy) == OK
    assert _run(inst, 200, 300) == first
    inst.free_state(state)
    inst.free_state(copy)
    inst.free()


@pytest.mark.parametrize("version", (2, 3))
def test_bad_state_bytes_are_refused_and_change_nothing(native_fmus, version):
    """Truncated, extended, flipped, foreign and other-interface bytes are refused with Error and a
    message; the instance then goes on exactly as a twin instance that saw no bad call."""
    path = native_fmus[version]["VehiclePlant"]
    inst, control = NativeInstance(path), NativeInstance(path, name="control")
    for i in (inst, control):
        assert i.init() == OK
        _run(i, 0, 100)
    good = inst.serialize(inst.get_state())
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x10
    magic = bytearray(good)
    magic[0] ^= 0xFF
    me = NativeInstance(path, kind="ModelExchange", name="me")
    me.init()
    foreign = me.serialize(me.get_state())
    bad = {"truncated": good[:-1], "extended": good + b"\0", "flipped": bytes(flipped), "magic": bytes(magic),
           "empty": b"", "model exchange": foreign}
    for what, data in bad.items():
        before = len(inst.log)
        status, state = inst.deserialize(data)
        assert status == ERROR, what
        assert any("refused" in line for line in inst.log[before:]), what
    assert _run(inst, 100, 100) == _run(control, 100, 100)
    for i in (inst, control, me):
        i.free()


@pytest.mark.slow
def test_build_is_reproducible(tmp_path):
    """Two builds of the same sources give the same bytes (FMI 2.0 and 3.0)."""
    from native.build import build_native

    for version in (2, 3):
        a = build_native(tmp_path / f"a{version}", version, ["VehiclePlant"])[0]
        b = build_native(tmp_path / f"b{version}", version, ["VehiclePlant"])[0]
        assert a.read_bytes() == b.read_bytes()
