"""The FMI 3.0 test FMUs of tests/master_fmus3/ are right, checked with FMPy alone.

Sources of truth: FMPy's validator and the FMI 3.0 schema (validate_fmu), the closed forms
in the slaves' docstrings run by FMPy's own runner (simulate_fmu), the FMI 3.0 state
semantics (a restored state continues as the run it was taken from), and the FMUs' observed
behaviour (an output depends on an input iff setting the input changes it without a step).
Step sizes are binary fractions (0.125), so the closed forms hold to the bit.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmu3_helpers import (NAMES, SLAVES, Fmu3BuildError, build_fmu3, built_digest, fmi3_fmus,  # noqa: F401
                          open_fmu3, patch_model_description, run_child, slave_digest)

H = 0.125
N = 16
T = np.arange(N + 1) * H  # the grid FMPy's runner must produce: k * H, exactly


@pytest.fixture
def opened():
    """Instances opened by a test; closed after it."""
    instances = []
    yield lambda *args: instances.append(open_fmu3(*args)) or instances[-1]
    for inst in instances:
        inst.close()


# ---- the FMUs as files -------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_every_fmu_validates_and_declares_state_support(fmi3_fmus, name):
    """FMPy's validator (schema, causality/variability/initial, ModelStructure): 0 problems;
    and the flags the master relies on are set."""
    assert validate_fmu(str(fmi3_fmus[name])) == []
    md = read_model_description(str(fmi3_fmus[name]))
    assert md.fmiVersion == "3.0"
    cs = md.coSimulation
    assert (cs.canGetAndSetFMUstate, cs.canSerializeFMUstate, cs.canHandleVariableCommunicationStepSize) == (
        True, True, True)
    assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]


# What the slaves' equations say (their docstrings): output -> inputs it depends on directly.
FEEDTHROUGH = {
    "source": {"y": [], "n": [], "odd": [], "label": [], "big": [], "ubig": [], "phase": [], "reads": []},
    "gain": {"y": ["u"], "m2": ["m"], "nflag": ["flag"], "s2": ["s"], "l2": ["l"], "w2": ["w"], "e2": ["e"]},
    "integrator": {"x": []},
    "faulty": {"y": []},
}
# ... and the inputs and parameters their initial values depend on.
INITIAL = {
    "source": {"y": ["a", "b"], "n": [], "odd": [], "label": [], "big": [], "ubig": [], "phase": [], "reads": []},
    "gain": {"y": ["k", "u"], "m2": ["m"], "nflag": ["flag"], "s2": ["s"], "l2": ["l"], "w2": ["w"], "e2": ["e"]},
    "integrator": {"x": ["x0"]},
    "faulty": {"y": []},
}


@pytest.mark.parametrize("name", NAMES)
def test_model_structure_declares_the_equations_dependencies(fmi3_fmus, name):
    """Specified behaviour: every output is listed with exactly the inputs of its equation
    (pythonfmu3 alone lists none, which FMI 3.0 reads as "depends on every input")."""
    md = read_model_description(str(fmi3_fmus[name]))
    outputs = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    initial = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
    assert outputs == FEEDTHROUGH[name]
    assert initial == INITIAL[name]
    assert all(u.dependencies is not None for u in md.outputs + md.initialUnknowns)


# One value per input type that differs from its start value.
PERTURB = {"u": 1.5, "m": 7, "flag": True, "s": "ab", "l": 5, "w": 9, "e": 2}


@pytest.mark.parametrize("name", ["gain", "integrator"])
def test_declared_dependencies_match_observed_feedthrough(fmi3_fmus, opened, name):
    """Observed behaviour: setting an input (no step) changes exactly the outputs that
    declare a dependency on it."""
    inst = opened(fmi3_fmus[name])
    inst.init()
    md = inst.md
    outputs = [u.variable.name for u in md.outputs]
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    for var in [v for v in md.modelVariables if v.causality == "input"]:
        before = dict(zip(outputs, inst.get(*outputs)))
        inst.set(**{var.name: PERTURB.get(var.name, 0.5)})
        after = dict(zip(outputs, inst.get(*outputs)))
        changed = {o for o in outputs if after[o] != before[o]}
        assert changed == {o for o in outputs if var.name in declared[o]}, var.name


def test_build_is_reproducible_cached_and_follows_the_source(tmp_path):
    """Specified behaviour of build_fmu3: same sources, same bytes; an unchanged source is
    not rebuilt; a changed one is, under another digest and module name."""
    slave = SLAVES / "master3_test_integrator.py"
    a = build_fmu3(slave, tmp_path / "a")
    b = build_fmu3(slave, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    stamp = a.stat().st_mtime_ns
    assert build_fmu3(slave, tmp_path / "a") == a and a.stat().st_mtime_ns == stamp
    changed = tmp_path / "src" / slave.name
    changed.parent.mkdir()
    changed.write_text(slave.read_text() + "\n# changed\n")
    c = build_fmu3(changed, tmp_path / "a")
    assert built_digest(c) == slave_digest(changed) != slave_digest(slave)
    with zipfile.ZipFile(c) as z:
        module = z.read("resources/slavemodule.txt").decode().strip()
    assert module == f"master3_test_integrator_{slave_digest(changed)}"


def test_dependency_table_errors_are_named():
    """Bad input: a table that misses an output or names a non-input is refused by name."""
    xml = b"""<fmiModelDescription fmiVersion="3.0" modelName="M" instantiationToken="x">
      <CoSimulation modelIdentifier="M" canGetAndSetFMUState="true" canSerializeFMUState="true"
                    canHandleVariableCommunicationStepSize="true"/>
      <ModelVariables>
        <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
        <Float64 name="u" valueReference="1" causality="input" start="0"/>
        <Float64 name="y" valueReference="2" causality="output"/>
        <Float64 name="z" valueReference="3" causality="output"/>
      </ModelVariables>
      <ModelStructure><Output valueReference="2"/><Output valueReference="3"/></ModelStructure>
    </fmiModelDescription>"""
    with pytest.raises(Fmu3BuildError, match="output 'z' has no entry"):
        patch_model_description(xml, {"y": ("u",)}, "seed", "1")
    with pytest.raises(Fmu3BuildError, match="'y' depends on 'z', which is no input or parameter"):
        patch_model_description(xml, {"y": ("z",), "z": ()}, "seed", "1")
    with pytest.raises(Fmu3BuildError, match="'y' depends on 'v', which is no variable"):
        patch_model_description(xml, {"y": ("v",), "z": ()}, "seed", "1")
    patched = patch_model_description(xml, {"y": ("u",), "z": ()}, "seed", "1")
    assert b'<Output valueReference="2" dependencies="1"' in patched
    assert b'<Output valueReference="3" dependencies=""' in patched


# ---- standalone runs with FMPy's runner --------------------------------------------------


def test_source_matches_closed_form_in_simulate_fmu(fmi3_fmus):
    """Closed form (docstring): after k steps y = b + a t_k, n = k, odd = k odd,
    big = k 2^40, ubig = 2^63 + k, phase = 1 + k mod 2; reads grows by one per read."""
    a, b = 3.0, -1.0
    r = simulate_fmu(str(fmi3_fmus["source"]), start_time=0.0, stop_time=N * H, output_interval=H,
                     start_values={"a": a, "b": b})
    k = np.arange(N + 1)
    assert np.array_equal(r["time"], T)
    assert np.array_equal(r["y"], b + a * T)
    assert np.array_equal(r["n"], k) and r["n"].dtype == np.int32
    assert np.array_equal(r["odd"], k % 2 == 1)
    assert np.array_equal(r["big"], k * 2**40) and r["big"].dtype == np.int64
    assert np.array_equal(r["ubig"], np.uint64(2**63) + k.astype(np.uint64)) and r["ubig"].dtype == np.uint64
    assert np.array_equal(r["phase"], 1 + k % 2)
    assert np.array_equal(np.diff(r["reads"]), np.ones(N))


def test_integrator_matches_closed_form_in_simulate_fmu(fmi3_fmus):
    """Closed form of x' = u under a zero-order hold: constant u gives x_k = x0 + k h u;
    the ramp u(t) = t, held at t_i over each step, gives x_k = x0 + h^2 k (k - 1) / 2."""
    x0, u = 2.0, -0.75
    k = np.arange(N + 1)
    r = simulate_fmu(str(fmi3_fmus["integrator"]), stop_time=N * H, output_interval=H,
                     start_values={"x0": x0, "u": u})
    assert np.array_equal(r["time"], T)
    assert np.array_equal(r["x"], x0 + k * H * u)
    ramp = np.array(list(zip(T, T)), dtype=[("time", np.float64), ("u", np.float64)])
    r = simulate_fmu(str(fmi3_fmus["integrator"]), stop_time=N * H, output_interval=H,
                     start_values={"x0": x0}, input=ramp)
    assert np.array_equal(r["x"], x0 + H * H * k * (k - 1) / 2)


def test_gain_matches_closed_form_in_simulate_fmu(fmi3_fmus):
    """Closed form y = k u, m2 = 2 m, nflag = not flag, l2 = 2 l, w2 = w + 1, e2 = 3 - e, of the
    inputs in force: FMPy sets the inputs of t_j before the step from t_j and samples after
    it, so sample j >= 1 shows the inputs of t_{j-1} and sample 0 those of t_0."""
    k = 3.0
    j = np.arange(N + 1)
    rows = [(t, 1.0 + t, i - 5, i % 3 == 0, i * 2**40 - 2**62, 2**63 + i, 1 + i % 2) for i, t in enumerate(T)]
    signals = np.array(rows, dtype=[("time", np.float64), ("u", np.float64), ("m", np.int32), ("flag", np.bool_),
                              ("l", np.int64), ("w", np.uint64), ("e", np.int64)])
    r = simulate_fmu(str(fmi3_fmus["gain"]), stop_time=N * H, output_interval=H, input=signals,
                     start_values={"k": k}, output=["y", "m2", "nflag", "l2", "w2", "e2"])
    held = np.concatenate([[0], j[:-1]])  # the index of the input sample in force at sample j
    s = signals[held]
    assert np.array_equal(r["time"], T)
    assert np.array_equal(r["y"], k * s["u"])
    assert np.array_equal(r["m2"], 2 * s["m"])
    assert np.array_equal(r["nflag"], ~s["flag"])
    assert np.array_equal(r["l2"], 2 * s["l"])
    assert np.array_equal(r["w2"], s["w"] + np.uint64(1))
    assert np.array_equal(r["e2"], 3 - s["e"])


# ---- FMPy's low-level FMU3Slave API ------------------------------------------------------


def test_gain_every_type_at_its_edges(fmi3_fmus, opened):
    """Closed forms at the types' edges, visible without a step (direct feedthrough) and
    unchanged by one; two instances of one FMU keep their own values."""
    g = opened(fmi3_fmus["gain"], "g1")
    other = opened(fmi3_fmus["gain"], "g2")
    g.set(k=-2.5)
    other.set(k=4.0)
    g.init()
    other.init()
    text = "Grüße, 100% %s%n ✓"
    g.set(u=0.1, m=-2**30, flag=True, s=text, l=-2**62, w=2**64 - 2, e=2)
    other.set(u=0.1)
    expected = [-2.5 * 0.1, -2**31, False, text + text, -2**63, 2**64 - 1, 1]
    names = ("y", "m2", "nflag", "s2", "l2", "w2", "e2")
    assert g.get(*names) == expected
    g.fmu.doStep(0.0, H)
    assert g.get(*names) == expected
    assert g.get("time") == [H]
    assert other.get("y") == [4.0 * 0.1]
    assert g.log == [] and other.log == []


def test_source_string_and_time_after_steps(fmi3_fmus, opened):
    """Closed form: after k steps label = "step k", time = t_k = k h, y = b + a t_k."""
    src = opened(fmi3_fmus["source"])
    src.init()
    for k in range(1, 6):
        assert src.fmu.doStep((k - 1) * H, H) == (False, False, False, k * H)
        assert src.get("label", "time", "y", "n") == [f"step {k}", k * H, 1.0 + 2.0 * k * H, k]


def _drive(inst, name, k):
    """Inputs and parameters of step k, chosen so every step changes the state."""
    if name == "gain":
        inst.set(u=0.5 * k, m=k, flag=k % 2 == 0, s="x" * k, l=3 * k, w=2**63 + k, e=1 + k % 2)
    elif name == "integrator":
        inst.set(u=0.25 * k - 1.0)
    elif name == "source" and k == 2:
        inst.set(a=5.0)


STATE_OUTPUTS = {"source": ("y", "n", "odd", "label", "big", "ubig", "phase", "time"),
                 "gain": ("y", "m2", "nflag", "s2", "l2", "w2", "e2", "time"),
                 "integrator": ("x", "time")}


def _run(inst, name, steps):
    rows = []
    for k in steps:
        _drive(inst, name, k)
        inst.fmu.doStep(k * H, H)
        rows.append(inst.get(*STATE_OUTPUTS[name]))
    return rows


@pytest.mark.parametrize("name", ["source", "gain", "integrator"])
def test_state_get_set_and_serialize_roll_back(fmi3_fmus, opened, name):
    """FMI 3.0 state semantics: restoring a state taken at t_3 (in the same instance, or
    serialized and deserialized into another one) continues exactly as the run did from there."""
    inst = opened(fmi3_fmus[name], "first")
    inst.init()
    _run(inst, name, range(3))
    state = inst.fmu.getFMUState()
    at_state = inst.get(*STATE_OUTPUTS[name])
    reference = _run(inst, name, range(3, 8))
    inst.fmu.setFMUState(state)
    assert inst.get(*STATE_OUTPUTS[name]) == at_state
    assert _run(inst, name, range(3, 8)) == reference

    blob = inst.fmu.serializeFMUState(state)
    assert isinstance(json.loads(blob), dict)  # pythonfmu3 serializes the slave's dict as JSON
    other = opened(fmi3_fmus[name], "second")
    other.init()
    restored = other.fmu.deserializeFMUState(blob)
    other.fmu.setFMUState(restored)
    assert other.get(*STATE_OUTPUTS[name]) == at_state
    assert _run(other, name, range(3, 8)) == reference
    inst.fmu.freeFMUState(state)
    other.fmu.freeFMUState(restored)


# ---- failures and processes (child processes: pythonfmu3 can abort the host) -------------

FAULTY = """
    from ctypes import byref, c_bool, c_double
    from harness.cosim.fmi import keep_libraries_loaded
    keep_libraries_loaded()
    from fmu3_helpers import open_fmu3
    results = {}
    for mode in ("fail_time", "error_time", "refuse_time", "stop_time"):
        f = open_fmu3(PATH, mode)
        f.set(**{mode: 0.5})
        f.init()
        ok = f.fmu.doStep(0.0, 0.5)
        event, terminate, early, last = c_bool(), c_bool(), c_bool(), c_double(-1.0)
        status = f.fmu._functions["fmi3DoStep"](f.fmu.component, 0.5, 0.5, True, byref(event),
                                                byref(terminate), byref(early), byref(last))
        results[mode] = [list(ok), status, terminate.value, last.value, [list(x) for x in f.log]]
        if status < 3:
            f.close()
        elif status == 3:  # after fmi3Error: free only; after fmi3Fatal no call at all
            f.fmu.fmi3FreeInstance(f.fmu.component)
    print("RESULT", repr(results), flush=True)
"""


def test_faulty_reports_each_failure_status_with_its_log(fmi3_fmus):
    """Specified behaviour (slave docstring, pythonfmu3's mapping): raise -> fmi3Fatal,
    Fmi3StepResult(status=error) -> fmi3Error, False -> fmi3Discard with lastSuccessfulTime
    = the step's start, terminateSimulation -> OK with the flag; each with its log line."""
    child = run_child(f"PATH = {str(fmi3_fmus['faulty'])!r}\n" + FAULTY.replace("\n    ", "\n"))
    assert child.returncode == 0, child.describe()
    line = next(x for x in child.stdout.splitlines() if x.startswith("RESULT "))
    r = eval(line[len("RESULT "):])  # noqa: S307 - our own child's repr of plain data
    for mode in r:
        assert r[mode][0] == [False, False, False, 0.5], mode  # the first step, before the threshold
    assert r["fail_time"][1] == 4
    assert r["fail_time"][4][-1][0] == "FATAL" and "deliberate failure at t=0.5" in r["fail_time"][4][-1][2]
    assert r["error_time"][1] == 3
    assert r["error_time"][4] == [["ERROR", "logStatusError", "deliberate error at t=0.5"]]
    assert r["refuse_time"][1:4] == [2, False, 0.5]
    assert r["refuse_time"][4] == [["DISCARD", "logStatusDiscard", "refusing the step at t=0.5"]]
    assert r["stop_time"][1:4] == [0, True, 1.0]
    assert r["stop_time"][4] == [["WARNING", "logStatusWarning", "asking to terminate at t=0.5"]]


@pytest.fixture(scope="module")
def fmi2_gain(tmp_path_factory) -> Path:
    """The FMI 2.0 gain of tests/master_fmus/, built with pythonfmu as tests/test_master.py does."""
    from pythonfmu import FmuBuilder

    here = Path(__file__).resolve().parent / "master_fmus"
    return Path(FmuBuilder.build_FMU(here / "master_test_gain.py", dest=tmp_path_factory.mktemp("fmi2_gain")))


MIXED = """
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    from harness.cosim.fmi import keep_libraries_loaded
    keep_libraries_loaded()  # as the harness: libraries stay loaded
    from fmu3_helpers import extracted

    def load(path, cls, name):
        md = read_model_description(path)
        fmu = cls(guid=md.guid, unzipDirectory=extracted(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
        fmu.instantiate()
        return fmu, {v.name: v.valueReference for v in md.modelVariables}

    first, second = ((FMI2, FMU2Slave, "g2"), (FMI3, FMU3Slave, "g3"))[::ORDER]
    loaded = dict([(n, load(p, c, n)) for p, c, n in (first, second)])
    (f2, v2), (f3, v3) = loaded["g2"], loaded["g3"]
    f2.setReal([v2["k"]], [2.0])
    f3.setFloat64([v3["k"]], [3.0])
    f2.setupExperiment(startTime=0.0)
    f2.enterInitializationMode(); f2.exitInitializationMode()
    f3.enterInitializationMode(startTime=0.0); f3.exitInitializationMode()
    rows = []
    for k in range(8):
        t = k * 0.125
        f2.setReal([v2["u"]], [t]); f3.setFloat64([v3["u"]], [t])
        f2.doStep(t, 0.125); f3.doStep(t, 0.125)
        rows.append((f2.getReal([v2["y"]])[0], f3.getFloat64([v3["y"]])[0]))
    f2.terminate(); f3.terminate()
    f2.fmi2FreeInstance(f2.component); f3.fmi3FreeInstance(f3.component)
    print("ROWS", rows, flush=True)
"""


@pytest.mark.parametrize("order", [1, -1], ids=["fmi2-first", "fmi3-first"])
def test_fmi2_and_fmi3_pythonfmu_fmus_share_a_process(fmi3_fmus, fmi2_gain, order):
    """A pythonfmu (FMI 2.0) and a pythonfmu3 FMU loaded, instantiated and stepped in one
    process, either loaded first: closed forms y = 2 u and y = 3 u, and the child exits 0
    through normal interpreter finalization."""
    code = (f"FMI2 = {str(fmi2_gain)!r}\nFMI3 = {str(fmi3_fmus['gain'])!r}\nORDER = {order}\n"
            + MIXED.replace("\n    ", "\n"))
    child = run_child(code)
    assert child.returncode == 0, child.describe()
    line = next(x for x in child.stdout.splitlines() if x.startswith("ROWS "))
    rows = eval(line[len("ROWS "):])  # noqa: S307 - our own child's repr of plain data
    assert rows == [(2.0 * k * 0.125, 3.0 * k * 0.125) for k in range(8)]
