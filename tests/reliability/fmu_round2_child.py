"""Child-process side of the round-2 FMU checks: run controllers and print their outputs exactly.

``python fmu_round2_child.py controllers NAME=PATH ...`` instantiates each controller FMU
through FMPy's low-level API, initializes it with the default parameters (so it designs its
gains), drives its inputs with a fixed deterministic signal for ``STEPS`` steps and prints one
line ``RESULT <json>``: per FMU, every u1..u4 sample as ``float.hex`` (exact), plus the LQG
design of ``fullcar.design`` computed in this process (its K and M, also as hex), so that
the parent compares processes bit for bit. It also reports the BLAS thread counts threadpoolctl
sees, to show that the processes did differ in their threading.

``python fmu_round2_child.py states NAME PATH`` abuses fmi2DeSerializeFMUstate and
fmi2SetFMUstate of one FMU with bad bytes (:func:`bad_bytes`) and with valid states edited
to invalid content (:func:`edits`), each case starting from the same good state S at
t = 10 h; it prints ``RESULT <json>``: per case the statuses, the Error lines, and whether the
instance then continued from S exactly as an untouched instance does.

``python fmu_round2_child.py instantiate JSON`` calls fmi2Instantiate raw (ctypes) with the
resourceLocation, GUID and fmuType given, then initializes and steps what it returned.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent), str(HERE.parents[1] / "fmu_src")]

from harness.cosim.fmi import keep_libraries_loaded  # noqa: E402

keep_libraries_loaded()  # as the harness: never unload a pythonfmu library

from rel_helpers import errors, inputs_of, open_once  # noqa: E402

STEPS = 200
H = 1e-3


def signal(name: str, k: int) -> float:
    """A deterministic, varying input (different frequency and size per input name)."""
    seed = sum(map(ord, name))
    return 0.01 * (1 + seed % 7) * math.sin(0.05 * (1 + seed % 11) * k + seed)


def run_controller(path: str, name: str) -> dict:
    f = open_once(path, name)
    try:
        f.init()
        names = inputs_of(f)
        vrs = [f.vr[f"u{i}"] for i in range(1, 5)]
        samples = []
        for k in range(STEPS):
            f.set(**{n: signal(n, k) for n in names})
            f.fmu.doStep(k * H, H)
            samples.append([float(x).hex() for x in f.fmu.getReal(vrs)])
        return {"u": samples, "errors": errors(f)}
    finally:
        f.close()


def library_design() -> dict:
    """The LQG design as the harness computes it in its own process (fullcar.design)."""
    from fullcar.design import LqgSettings, design_lqg
    from fullcar.params import VehicleParams

    d = design_lqg(VehicleParams(), LqgSettings())
    return {"K": [float(x).hex() for x in d.K.ravel()], "M": [float(x).hex() for x in d.M.ravel()]}


def blas_threads() -> list[int]:
    import numpy  # noqa: F401  (load the BLAS libraries before asking)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    return sorted(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")


# ---- states ------------------------------------------------------------------------------

PLANT_INPUTS = {"z01": 0.01, "z02": 0.02, "z03": -0.01, "z04": 0.0, "u1": 100.0, "u2": 0.0, "u3": -50.0, "u4": 0.0}
SENSOR_VALUES = {"zr1": 0.003, "zr2": -0.002, "zr3": 0.001, "zr4": 0.0, "acc5": 0.5, "v6": 0.01, "v7": -0.02}


def prepared(path: str, instance: str):
    """An instance with the reference parameters and inputs, initialized and stepped to 10 h."""
    f = open_once(path, instance)
    if "RoadInput" in instance:
        f.set(profile="iso8608", iso_class="D", seed=3)
    f.init()
    names = inputs_of(f)
    f.set(**{n: PLANT_INPUTS.get(n, SENSOR_VALUES.get(n, 0.1)) for n in names})
    for k in range(10):
        f.fmu.doStep(k * H, H)
    return f


def continue_steps(f, steps: int = 10) -> list[list[str]]:
    """Outputs (exact, as hex) after each of ``steps`` steps from t = 10 h."""
    outs = [v.valueReference for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
    rows = []
    for k in range(10, 10 + steps):
        f.fmu.doStep(k * H, H)
        rows.append([float(x).hex() for x in f.fmu.getReal(outs)])
    return rows


def bad_bytes(good: bytes) -> dict[str, bytes]:
    """Bytes that are not a state: random, truncated, not UTF-8, empty, other JSON, hostile."""
    import random

    rng = random.Random(20240611)
    cases = {f"random-{n}": rng.randbytes(n) for n in (1, 16, len(good))}
    cases.update({f"truncated-{k}": good[:k] for k in (1, len(good) // 2, len(good) - 1)})
    cases.update({
        "empty": b"", "not-utf8": b"\xff\xfe" + good[2:], "utf8-bom": b"\xef\xbb\xbf" + good,
        "latin1": "{\"phase\": \"\u00e9\"}".encode("latin-1"), "zero-bytes": b"\x00" * 64,
        "json-list": b"[1, 2]", "json-null": b"null", "json-number": b"1", "json-string": b'"state"',
        "json-empty-object": b"{}", "json-nan": b"NaN", "deep-nesting": b"[" * 100000,
        "huge-integer": b'{"time": ' + b"9" * 5000 + b"}", "trailing-garbage": good + b"xyz",
    })
    return cases


def _set(state: dict, path: tuple, value) -> dict:
    node = state
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return state


_DELETE = object()


def _exists(state: dict, path: tuple) -> bool:
    node = state
    for key in path:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            return False
    return True


def _dotted(path: tuple) -> str:
    """("core", "x", 3) -> "core.x[3]", as the FMU's messages name a place in a state."""
    text = str(path[0])
    for key in path[1:]:
        text += f"[{key}]" if isinstance(key, int) else f".{key}"
    return text


def edits(state: dict) -> dict[str, tuple]:
    """Valid serializations edited to content this FMU can never be in: (path, new value)."""
    nan, inf = float("nan"), float("inf")
    first_real = next(k for k, v in state["values"].items() if isinstance(v, float))
    cases = {
        "time-nan": (("time",), nan), "time-inf": (("time",), inf), "time-minus-inf": (("time",), -inf),
        "time-string": (("time",), "0.01"), "time-bool": (("time",), True), "time-null": (("time",), None),
        "time-before-start": (("time",), -1.0), "start-time-nan": (("start_time",), nan),
        "start-after-time": (("start_time",), 1.0), "phase-unknown": (("phase",), "running"),
        "format-other": (("format",), 2), "fmu-other": (("fmu",), "SomeOtherFmu"),
        "key-missing": (("core",), _DELETE), "key-unknown": (("extra",), 1),
        "value-nan": (("values", first_real), nan), "value-string": (("values", first_real), "1.0"),
        "value-missing": (("values", first_real), _DELETE), "value-unknown": (("values", "no_such_variable"), 1.0),
        "values-not-object": (("values",), [1, 2]), "core-not-object": (("core",), 7),
    }
    if "m" in state["values"]:
        cases["value-below-min"] = (("values", "m"), -1.0)
    if "seed" in state["values"]:
        cases["integer-beyond-int32"] = (("values", "seed"), 2**32 + 5)
        cases["integer-as-float"] = (("values", "seed"), 3.5)
    if "linear" in state["values"]:
        cases["boolean-as-number"] = (("values", "linear"), 1)
    if "profile" in state["values"]:
        cases["string-as-number"] = (("values", "profile"), 3)
    core = state["core"]
    if "x" in core:  # plant
        cases.update({"x-nan": (("core", "x", 3), nan), "x-short": (("core", "x"), core["x"][:5]),
                      "x-beyond-limit": (("core", "x", 0), 1e9), "x-string": (("core", "x", 0), "0")})
    if "next_sample" in core:  # controllers
        cases.update({"next-sample-negative": (("core", "next_sample"), -1),
                      "next-sample-ahead": (("core", "next_sample"), 10**6),
                      "next-sample-float": (("core", "next_sample"), 10.0),
                      "time-moved": (("time",), 5.0)})
    if "runtime" in core:
        cases.update({"samples-negative": (("core", "runtime", "samples"), -1),
                      "saturated-above-samples": (("core", "runtime", "saturated_samples"), 10**6),
                      "u-beyond-u-max": (("core", "runtime", "u", 0), 1e9),
                      "u-nan": (("core", "runtime", "u", 1), nan)})
        if "x_prior" in core["runtime"]:
            cases["x-prior-nan"] = (("core", "runtime", "x_prior", 0), nan)
    if set(core) == {"time"}:  # road
        cases.update({"core-time-mismatch": (("core", "time"), 5.0), "time-moved": (("time",), 5.0)})
    return cases


def abuse_states(path: str, name: str) -> dict:
    reference = prepared(path, name + "-reference")
    expected = continue_steps(reference)
    reference.close()

    f = prepared(path, name + "-abused")
    good_state = f.fmu.getFMUstate()
    good = f.fmu.serializeFMUstate(good_state)
    parsed = json.loads(good)
    cases: dict[str, bytes] = {f"bytes:{k}": v for k, v in bad_bytes(good).items()}
    names_it: dict[str, str] = {}  # what the refusal of an edit must name
    for label, (where, value) in edits(parsed).items():
        cases[f"edit:{label}"] = json.dumps(_set(json.loads(good), where, value)).encode()
        names_it[f"edit:{label}"] = where[-1] if value is _DELETE or not _exists(parsed, where) else _dotted(where)
    cases["control:unchanged"] = good  # a valid state: restored, no error

    out = {"cases": {}, "expected_steps": len(expected), "names": names_it}
    for label, data in cases.items():
        f.fmu.setFMUstate(good_state)  # every case starts from S
        n = len(f.log)
        record = {}
        try:
            state = f.fmu.deSerializeFMUstate(data)
            record["deserialize"] = "ok"
        except Exception as exc:  # a status other than OK
            record["deserialize"] = str(exc)
            state = None
        if state is not None:
            try:
                f.fmu.setFMUstate(state)
                record["set"] = "ok"
            except Exception as exc:
                record["set"] = str(exc)
        record["errors"] = errors(f, n)
        try:
            record["continued_same"] = continue_steps(f) == expected
        except Exception as exc:
            record["continued_same"] = f"stepping failed: {exc}; log {f.log[-2:]}"
        out["cases"][label] = record
        print("CASE", label, flush=True)
    # a doStep at a time that is not the instance's is refused, NaN included
    wrong = {}
    for label, t in (("nan", float("nan")), ("ahead", 0.5), ("behind", 0.0)):
        f.fmu.setFMUstate(good_state)
        n = len(f.log)
        try:
            f.fmu.doStep(t, H)
            wrong[label] = {"status": "ok", "errors": errors(f, n)}
        except Exception as exc:
            wrong[label] = {"status": str(exc), "errors": errors(f, n)}
    out["wrong_time"] = wrong
    f.close()
    return out


# ---- instantiate -------------------------------------------------------------------------

def instantiate(path: str, unzipdir: str, resource_location: str | None, guid: str | None = None,
                fmu_type: int = 1) -> dict:
    """A raw fmi2Instantiate with the given resourceLocation, GUID and fmuType (1: fmi2CoSimulation,
    0: fmi2ModelExchange); then, if it returned an instance, initialize and step it."""
    from ctypes import byref

    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmu_helpers import STATUS

    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="raw")
    log: list[str] = []
    from harness.cosim.fmi import fmi2_callbacks

    callbacks = fmi2_callbacks(logger=lambda status, category, message: log.append(f"[{STATUS[status]}] {message}"))
    fmu.callbacks = callbacks
    print("INSTANTIATING", flush=True)
    component = fmu.fmi2Instantiate(b"raw", fmu_type, (md.guid if guid is None else guid).encode(),
                                    None if resource_location is None else resource_location.encode("utf-8"),
                                    byref(callbacks), 0, 1)
    out: dict = {"instance": component is not None, "log": log}
    if component is None:
        return out
    fmu.component = component
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, H)
        out["stepped"] = True
    except Exception as exc:
        out["stepped"] = str(exc)
    return out


def main(argv: list[str]) -> int:
    if argv[:1] == ["controllers"]:
        result = {"threads": blas_threads(), "library": library_design(), "fmus": {}}
        for item in argv[1:]:
            name, path = item.split("=", 1)
            result["fmus"][name] = run_controller(path, name)
    elif argv[:1] == ["states"] and len(argv) == 3:
        result = abuse_states(argv[2], argv[1])
    elif argv[:1] == ["instantiate"] and len(argv) == 2:
        # one JSON argument: path, unzipdir, resource_location (null: NULL), guid, fmu_type
        result = instantiate(**json.loads(argv[1]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    print("RESULT " + json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    code = main(sys.argv[1:])
    sys.stdout.flush()
    import os

    os._exit(code)  # no interpreter finalization (pythonfmu 0.7 may corrupt the heap at exit)
