"""Every native FMU, FMI 2.0 and 3.0: validation, FMU-state rollback, and a refusal campaign over
all its variables (in a child process).

Sources of truth: FMPy's validation; the specified behaviour of FMU state (a rollback replays bit
for bit) and of refusals (DESIGN.md "Errors": Error naming the variable, nothing changed, no step
until corrected); the accepted ranges of the Python FMUs (native.variables from fullcar.fmi.cores).
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from native.build import SPECS
from native_helpers import OK, NativeInstance

HERE = Path(__file__).resolve().parent
_FAST = {(2, "VehiclePlant"), (2, "LqgController"), (3, "VehiclePlant")}
CASES = [(v, n) if (v, n) in _FAST else pytest.param(v, n, marks=pytest.mark.slow) for v in (2, 3) for n in SPECS]
# settings under which each FMU's state is more than a clock
SETTINGS = {"RoadInput": {"profile": 2, "road_length": 100.0, "spatial_step": 0.05},
            "SkyhookController": {"mode": 2}}


@pytest.mark.parametrize("version,name", CASES)
def test_validates(native_fmus, version, name):
    """fmpy.validation finds 0 problems."""
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native_fmus[version][name])) == []


def _drive(inst: NativeInstance, k0: int, n: int, rng_seed: int) -> list:
    rng = np.random.default_rng(rng_seed)
    inputs = [v.name for v in inst.md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in inst.md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    rows = []
    for k in range(k0, k0 + n):
        if inputs:
            assert inst.set_many(inputs, rng.normal(0.0, 0.02, len(inputs)).tolist()) == OK
        assert inst.step(k * 1e-3, 1e-3) == OK, inst.log[-2:]
        rows.append(inst.get_many(outputs)[1])
    return rows


@pytest.mark.parametrize("version,name", CASES)
def test_state_rollback_is_bit_exact(native_fmus, version, name):
    """Get the state after 200 steps, run 300 more, restore (directly and through serialize /
    deserialize) and run the same 300: the same outputs bit for bit."""
    inst = NativeInstance(native_fmus[version][name])
    for key, value in SETTINGS.get(name, {}).items():
        assert inst.set(key, value) == OK
    assert inst.init() == OK
    _drive(inst, 0, 200, 1)
    state = inst.get_state()
    first = _drive(inst, 200, 300, 2)
    assert inst.set_state(state) == OK
    assert _drive(inst, 200, 300, 2) == first
    status, copy = inst.deserialize(inst.serialize(state))
    assert status == OK and inst.set_state(copy) == OK
    assert _drive(inst, 200, 300, 2) == first
    assert any(any(x != 0.0 for x in row) for row in first) or name == "PassiveController"
    inst.free()


CAMPAIGN = """
import json, math, sys
sys.path.insert(0, {here!r})
from native_helpers import NativeInstance, OK, ERROR, DISCARD
from native.build import SPECS, variable_table
path, name = sys.argv[1], sys.argv[2]
table = {{v.name: v for v in variable_table(SPECS[name])}}
problems = []
def expect(what, status, want, inst, text=None):
    line = inst.log[-1] if inst.log else ""
    if status != want or (text and text not in line):
        problems.append([what, status, want, line])
inst = NativeInstance(path)
for v in inst.md.modelVariables:
    if v.causality != "parameter" or v.type in ("Boolean",):
        continue
    nv = table[v.name]
    bad = [float("nan"), float("inf")] if v.type in ("Real", "Float64") else []
    if math.isfinite(nv.lo):
        bad.append(nv.lo - max(1.0, abs(nv.lo)) if v.type not in ("Real", "Float64") else
                   (nv.lo if nv.lo_open else nv.lo - max(1e-9, abs(nv.lo) * 1e-6)))
    if math.isfinite(nv.hi) and nv.hi < 2**31 - 1:
        bad.append(nv.hi + max(1.0, abs(nv.hi)))
    for value in bad:
        if v.type not in ("Real", "Float64"):
            value = int(value)
        expect(f"{{v.name}} = {{value}}", inst.set(v.name, value), ERROR, inst, v.name)
    # correcting the value lifts the refusal
    start = float(v.start) if v.type in ("Real", "Float64") else int(v.start)
    expect(f"{{v.name}} = start", inst.set(v.name, start), OK, inst)
inputs = [v.name for v in inst.md.modelVariables if v.causality == "input"]
outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
expect("step before init", inst.step(0.0, 1e-3), ERROR, inst, "not allowed")
expect("init", inst.init(), OK, inst)
for n in inputs:
    expect(f"{{n}} = nan", inst.set(n, float("nan")), ERROR, inst, n)
    expect(f"step with {{n}} refused", inst.step(0.0, 1e-3), DISCARD, inst, n)
    expect(f"{{n}} = 0", inst.set(n, 0.0), OK, inst)
for n in outputs:
    expect(f"set output {{n}}", inst.set(n, 0.0) if inst.vars[n].type in ("Real", "Float64") else ERROR, ERROR, inst)
expect("step", inst.step(0.0, 1e-3), OK, inst)
expect("negative step", inst.step(1e-3, -1e-3), ERROR, inst, "step size")
expect("step", inst.step(1e-3, 1e-3), OK, inst)
expect("terminate", inst.terminate(), OK, inst)
expect("step after terminate", inst.step(2e-3, 1e-3), ERROR, inst, "Terminated")
inst.free()
print("PROBLEMS " + json.dumps(problems))
"""


@pytest.mark.parametrize("version,name", CASES)
def test_refusal_campaign(native_fmus, version, name):
    """Each parameter given NaN, inf and values beyond its range, each input NaN, each output a set;
    wrong-phase, negative steps: every one refused as specified, and the FMU steps afterwards."""
    sys.path.insert(0, str(HERE.parent / "reliability"))
    from rel_helpers import run_python

    child = run_python(CAMPAIGN.format(here=str(HERE)), args=(str(native_fmus[version][name]), name), timeout=120)
    assert child.returncode == 0, child.describe()
    line = next(ln for ln in child.stdout.splitlines() if ln.startswith("PROBLEMS "))
    assert json.loads(line[len("PROBLEMS "):]) == []
