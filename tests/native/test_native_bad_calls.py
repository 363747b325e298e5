"""Bad calls on native FMUs, each campaign in a child process (a crash is an observed exit code).

Source of truth: the specified behaviour (FMI state machine; DESIGN.md's "Errors"): every bad call
is refused with Error (or Discard for a step the FMU cannot take) and a log message naming what was
wrong, changes nothing, and the instance goes on as an instance that never saw the call.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "reliability"))
from rel_helpers import run_python  # noqa: E402

PRELUDE = f"""
import json, math, sys
sys.path.insert(0, {str(HERE)!r})
from native_helpers import NativeInstance, OK, ERROR, DISCARD
results = {{}}
def record(name, status, inst, expect_text=None):
    text = inst.log[-1] if inst.log else ""
    results[name] = [status, text]
"""


def _child(code: str, *paths: Path) -> dict:
    child = run_python(PRELUDE + code + "\nprint('RESULTS ' + json.dumps(results))\n",
                       args=tuple(str(p) for p in paths), timeout=120)
    assert child.returncode == 0, child.describe()
    line = next(ln for ln in child.stdout.splitlines() if ln.startswith("RESULTS "))
    return json.loads(line[len("RESULTS "):])


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
def test_wrong_token_and_type_are_refused(native_fmus, version):
    """A wrong GUID / instantiation token gives no instance and a message with both tokens; so does
    model exchange of a co-simulation-only FMU."""
    out = _child("""
path, controller = sys.argv[1], sys.argv[2]
bad = NativeInstance(path, token="{00000000-0000-0000-0000-000000000000}")
results["token"] = [bad.ok, bad.log[-1] if bad.log else ""]
me = NativeInstance(controller, kind="ModelExchange")
results["me"] = [me.ok, me.log[-1] if me.log else ""]
""", native_fmus[version]["VehiclePlant"], native_fmus[version]["PassiveController"])
    ok, text = out["token"]
    assert not ok and "{00000000-0000-0000-0000-000000000000}" in text and "is not this FMU's" in text
    ok, text = out["me"]
    assert not ok and "co-simulation only" in text


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
def test_wrong_phase_calls_are_refused_and_change_nothing(native_fmus, version):
    """Step before initialization, get in Instantiated, a fixed parameter after initialization,
    initialization twice, model-exchange calls on a co-simulation instance, anything after terminate:
    Error with the phase named; the instance then runs exactly as a clean one."""
    out = _child("""
path = sys.argv[1]
inst, clean = NativeInstance(path), NativeInstance(path, name="clean")
record("step before init", inst.step(0.0, 1e-3), inst)
try:
    inst.get("z1"); results["get in instantiated"] = [OK, ""]
except RuntimeError:
    record("get in instantiated", ERROR, inst)
record("exit before enter", inst.exit_init(), inst)
assert inst.init() == OK and clean.init() == OK
record("init twice", inst.enter_init(), inst)
record("fixed parameter after init", inst.set("m", 1500.0), inst)
record("continuous time on co-simulation", inst.call("EnterContinuousTimeMode"), inst)
a, b = [], []
for k in range(300):
    for i, rows in ((inst, a), (clean, b)):
        i.set("u1", 100.0 * math.sin(0.01 * k)); i.set("z01", 0.01)
        assert i.step(k * 1e-3, 1e-3) == OK
        rows.append(i.get_many(["z1", "z5", "acc5"])[1])
results["same as clean"] = [a == b, ""]
assert inst.terminate() == OK
record("step after terminate", inst.step(0.3, 1e-3), inst)
record("input after terminate", inst.set("u1", 1.0), inst)
record("terminate twice", inst.terminate(), inst)
""", native_fmus[version]["VehiclePlant"])
    assert out.pop("same as clean") == [True, ""]
    for what, (status, text) in out.items():
        assert status == 3, (what, status, text)
        assert "refused" in text or "not allowed" in text, (what, text)
    assert "Instantiated" in out["step before init"][1]
    assert "m (fixed parameter)" in out["fixed parameter after init"][1]


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
def test_non_finite_and_out_of_range_values_are_refused_by_name(native_fmus, version):
    """NaN / inf inputs and parameters, out-of-range parameters, unknown value references, wrong
    types and a step too long: Error naming the variable; the FMU does not step (Discard, naming the
    variable) until the value is corrected, and then goes on as a clean instance."""
    out = _child("""
plant, road = sys.argv[1], sys.argv[2]
inst, clean = NativeInstance(plant), NativeInstance(plant, name="clean")
record("nan parameter", inst.set("k11", float("nan")), inst)
record("negative mass", inst.set("m", -1.0), inst)
record("zero mass", inst.set("m1", 0.0), inst)
record("too small substep", inst.set("max_substep", 1e-9), inst)
results["kept"] = [inst.set("m", 1460.0), ""]
assert inst.init() == OK and clean.init() == OK
record("step with refused parameters", inst.step(0.0, 1e-3), inst)
results["fixed parameters stay refused"] = [inst.set("k11", 4000.0), ""]
record("nan input", inst.set("z02", float("nan")), inst)
record("inf input", inst.set("u3", float("inf")), inst)
record("step with refused inputs", inst.step(0.0, 1e-3), inst)
inst.set("z02", 0.0); inst.set("u3", 0.0)
import ctypes
refs, vals = (ctypes.c_uint * 1)(99999), (ctypes.c_double * 1)(0.0)
record("unknown reference", inst.call("SetReal", refs, 1, vals) if inst.version == 2 else
       inst.call("SetFloat64", refs, 1, vals, 1), inst)
flag = (ctypes.c_int * 1)(1) if inst.version == 2 else (ctypes.c_bool * 1)(True)
record("wrong type", inst.call("SetBoolean", (ctypes.c_uint * 1)(inst.vr("m")), 1, flag) if inst.version == 2
       else inst.call("SetBoolean", (ctypes.c_uint * 1)(inst.vr("m")), 1, flag, 1), inst)
# the inputs' refusals were corrected; the parameters' cannot be: a fresh instance with only the
# input refusals must step exactly as a clean one
fresh = NativeInstance(plant, name="fresh")
assert fresh.init() == OK
fresh.set("u2", float("nan")); fresh.set("u2", 0.0)
record("huge step", fresh.step(0.0, 1e4), fresh)
record("nan step", fresh.step(0.0, float("nan")), fresh)
record("wrong time", fresh.step(1.0, 1e-3), fresh)
a = [fresh.step(k * 1e-3, 1e-3) for k in range(50)] + [fresh.get_many(["z1", "z5"])[1]]
b = [clean.step(k * 1e-3, 1e-3) for k in range(50)] + [clean.get_many(["z1", "z5"])[1]]
results["same as clean"] = [a == b and a[0] == OK, ""]
r = NativeInstance(road)
r.set("profile", 4)  # bump
assert r.init() == OK
results["road huge step"] = [r.step(0.0, 1.7e308), ""]
record("road time overflows", r.step(1.7e308, 1.7e308), r)
r2 = NativeInstance(road, name="road2")
record("road profile out of range", r2.set("profile", 9), r2)
""", native_fmus[version]["VehiclePlant"], native_fmus[version]["RoadInput"])
    assert out.pop("same as clean") == [True, ""]
    assert out.pop("kept") == [0, ""]
    assert out.pop("road huge step") == [0, ""]
    # a refused fixed parameter cannot be corrected after initialization: that instance never steps
    assert out.pop("fixed parameters stay refused")[0] == 3
    status, text = out.pop("step with refused parameters")
    assert status == 2 and "m1, k11, max_substep" in text
    names = {"nan parameter": "k11", "negative mass": "m = -1", "zero mass": "m1 = 0", "too small substep":
             "max_substep", "nan input": "z02 = nan", "inf input": "u3 = inf",
             "step with refused inputs": "z02, u3", "huge step": "limit", "nan step": "step size nan",
             "wrong time": "the FMU is at t = 0", "unknown reference": "unknown value reference 99999",
             "wrong type": "m (value reference 43) is of type Real, not Boolean", "road time overflows": "step size", "road profile out of range":
             "profile = 9"}
    for what, (status, text) in out.items():
        assert status == (2 if what == "step with refused inputs" else 3), (what, status, text)
        assert names[what] in text, (what, text)


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
def test_logger_gets_messages_never_as_format(native_fmus, version):
    """Text from the host that ends up in a message (a wrong instantiation token, a log category)
    full of printf directives (%s %n) arrives as text: the FMU hands the logger "%s" and the message,
    so the directives are never interpreted (a message used as the format would read or write
    through them)."""
    out = _child("""
import ctypes
evil = "{%s%s%s%n%n%x%p}"
bad = NativeInstance(sys.argv[1], token=evil)
results["token"] = [bad.ok, bad.log[-1] if bad.log else ""]
inst = NativeInstance(sys.argv[1], name="evil %s%n%x%%")
names = (ctypes.c_char_p * 1)(b"%n%n%s%s")
record("category", inst.call("SetDebugLogging", 1, ctypes.c_size_t(1), names), inst)
record("step", inst.step(0.0, 1e-3), inst)
""", native_fmus[version]["PassiveController"])
    ok, text = out["token"]
    assert not ok and "{%s%s%s%n%n%x%p}" in text
    assert out["category"][0] == 3 and '"%n%n%s%s"' in out["category"][1]
    assert out["step"][0] == 3 and "not allowed in Instantiated" in out["step"][1]


def test_many_instances_are_independent(native_fmus):
    """Eight plants and eight LQG controllers in one process, interleaved, with different inputs:
    each gives what it gives alone (no shared state)."""
    out = _child("""
plant, lqg = sys.argv[1], sys.argv[2]
def run(insts, k0=0):
    rows = {id(i): [] for i in insts}
    for k in range(200):
        for j, i in enumerate(insts):
            name = "u1" if "Plant" in i.md.modelName else "zr1"
            i.set(name, (j + 1) * (100.0 if name == "u1" else 0.001) * math.sin(0.05 * k))
            assert i.step(k * 1e-3, 1e-3) == OK
            rows[id(i)].append(i.get_many(["z5"] if name == "u1" else ["u1"])[1][0])
    return [rows[id(i)] for i in insts]
together = [NativeInstance(plant if j % 2 == 0 else lqg, name=f"i{j}") for j in range(16)]
for i in together: assert i.init() == OK
mixed = run(together)
alone = []
for j in range(16):
    i = NativeInstance(plant if j % 2 == 0 else lqg, name=f"alone{j}"); assert i.init() == OK
    # alone, but with the input it had at position j
    rows = []
    for k in range(200):
        name = "u1" if j % 2 == 0 else "zr1"
        i.set(name, (j + 1) * (100.0 if name == "u1" else 0.001) * math.sin(0.05 * k))
        assert i.step(k * 1e-3, 1e-3) == OK
        rows.append(i.get_many(["z5"] if name == "u1" else ["u1"])[1][0])
    alone.append(rows)
results["same"] = [mixed == alone, ""]
results["distinct"] = [len({tuple(r) for r in mixed}) == 16, ""]
""", native_fmus[2]["VehiclePlant"], native_fmus[2]["LqgController"])
    assert out == {"same": [True, ""], "distinct": [True, ""]}


def test_foreign_state_is_refused(native_fmus):
    """A state of another FMU (the road's, serialized) given to the plant: Error, state unchanged."""
    out = _child("""
plant, road = NativeInstance(sys.argv[1]), NativeInstance(sys.argv[2])
assert plant.init() == OK and road.init() == OK
data = road.serialize(road.get_state())
status, state = plant.deserialize(data)
record("road state into plant", status, plant)
""", native_fmus[2]["VehiclePlant"], native_fmus[2]["RoadInput"])
    status, text = out["road state into plant"]
    assert status == 3 and "refused, the instance keeps its state" in text
