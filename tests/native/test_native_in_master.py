"""Native FMUs in our master (harness.master, its public API, unchanged): a system mixing native and
pythonfmu FMUs, and an all-native one, give the all-pythonfmu system's results.

Source of truth: the all-pythonfmu system (the reference FMUs) run by the same master. Each run
is in a child process: pythonfmu libraries are not safe to load twice in one process.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "reliability"))
from rel_helpers import run_python  # noqa: E402

CHILD = """
import json, sys
import numpy as np
from harness.master import RunSettings, simulate
from harness.system import Component, Connection, System
road, plant, controller, profile = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
profile = int(profile) if profile.isdigit() else profile
SENSORS = ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7")
RECORDED = ["plant.z1", "plant.z5", "plant.z6", "plant.acc5", "plant.Ft3", "controller.u1", "controller.u4"]
components = [Component("road", road, {"profile": profile, "speed": 10.0, "bump_position": 2.0,
                                       "bump_height": 0.04}),
              Component("plant", plant, {}), Component("controller", controller, {})]
connections = [Connection("road", f"z0{i}", "plant", f"z0{i}") for i in range(1, 5)]
connections += [Connection("controller", f"u{i}", "plant", f"u{i}") for i in range(1, 5)]
connections += [Connection("plant", s, "controller", s) for s in SENSORS]
result = simulate(System("bump-lqg", components, connections), RunSettings(stop_time=1.5, step=1e-3),
                  variables=RECORDED)
print("RESULT " + json.dumps({"status": result.summary.status,
                              "data": {n: np.asarray(result.data[n]).tolist() for n in RECORDED}}))
"""


def _run(road, plant, controller, profile) -> dict:
    child = run_python(CHILD, args=(str(road), str(plant), str(controller), str(profile)), timeout=300)
    assert child.returncode == 0, child.describe()
    line = next(ln for ln in child.stdout.splitlines() if ln.startswith("RESULT "))
    out = json.loads(line[len("RESULT "):])
    assert out["status"] == "completed"
    return out["data"]


@pytest.mark.parametrize("which", ("mixed", pytest.param("native", marks=pytest.mark.slow)))
def test_native_fmus_in_our_master(native_fmus, fmus, which):
    """Native road and plant with the pythonfmu LQG ("mixed"), or all three native: every recorded
    signal within 1e-9 relative RMS of the all-pythonfmu run (the bump profile is item 4 of the
    native road's Enumeration, the name "bump" for the pythonfmu road)."""
    import numpy as np

    from native_helpers import relative_rms

    reference = _run(fmus["RoadInput"], fmus["VehiclePlant"], fmus["LqgController"], "bump")
    controller = fmus["LqgController"] if which == "mixed" else native_fmus[2]["LqgController"]
    native = _run(native_fmus[2]["RoadInput"], native_fmus[2]["VehiclePlant"], controller, 4)
    for name, ref in reference.items():
        assert np.abs(ref).max() > 0.0, name
        assert relative_rms(native[name], ref) < 1e-9, name
