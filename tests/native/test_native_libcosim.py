"""OSP libcosim (libcosimpy, FMI 2.0) runs the native plant and LQG controller in closed loop and
gives the pythonfmu pair's results under the same libcosim run.

Source of truth: the pythonfmu FMUs (the reference) in the same peer tool. Each run is in a child
process (libcosim and pythonfmu load libraries the test process must survive).
Note: libcosim (FMI Library) ignores FMI 2.0 Enumeration variables, so it cannot choose the native
road's profile; the road is left out here and a step under the front wheels drives the plant.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "reliability"))
from rel_helpers import run_python  # noqa: E402

pytest.importorskip("libcosimpy")

CHILD = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_step_size(step_size=1_000_000)
p = ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name="plant"))
c = ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[2], instance_name="controller"))
pv = {v.name.decode(): v.reference for v in ex.slave_variables(p)}
cv = {v.name.decode(): v.reference for v in ex.slave_variables(c)}
ex.real_initial_value(p, pv["z01"], 0.01)
ex.real_initial_value(p, pv["z02"], 0.01)
for i in range(1, 5):
    ex.connect_real_variables(c, cv[f"u{i}"], p, pv[f"u{i}"])
for s in ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7"):
    ex.connect_real_variables(p, pv[s], c, cv[s])
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
ok, values = True, []
for k in range(1, 16):  # every 0.1 s
    ok = ok and ex.simulate_until(k * 100_000_000)
    values += list(obs.last_real_values(p, [pv[n] for n in ("z1", "z5", "z6", "acc5")]))
    values += list(obs.last_real_values(c, [cv["u1"], cv["u3"]]))
print("RESULT", ok, *[repr(v) for v in values])
"""


def _run(plant: Path, controller: Path) -> list[float]:
    child = run_python(CHILD, args=(str(plant), str(controller)), timeout=300)
    assert child.returncode == 0, child.describe()
    line = next(ln for ln in child.stdout.splitlines() if ln.startswith("RESULT "))
    ok, *values = line.split()[1:]
    assert ok == "True"
    return [float(v) for v in values]


@pytest.mark.slow
def test_libcosim_runs_native_fmus(native_fmus, fmus):
    """Plant and LQG, native against pythonfmu, each pair run by libcosim for 1.5 s at 1 ms, sampled
    every 0.1 s: each signal within 1e-9 of its largest magnitude."""
    import numpy as np

    native = np.array(_run(native_fmus[2]["VehiclePlant"], native_fmus[2]["LqgController"])).reshape(15, 6)
    reference = np.array(_run(fmus["VehiclePlant"], fmus["LqgController"])).reshape(15, 6)
    scale = np.abs(reference).max(axis=0)
    assert (scale > 0).all()
    assert (np.abs(native - reference).max(axis=0) <= 1e-9 * scale).all()
