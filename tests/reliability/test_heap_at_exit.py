"""pythonfmu 0.7 and interpreter exit: how often a process that used the FMUs aborts at exit.

Recorded, in child processes, for four ways of loading the FMUs (each child runs the road and the
plant ten times, 10 ms each, then exits normally):

* ``fmpy-default``: ``fmpy.simulate_fmu`` as it is: every call extracts the FMU again (another copy
  of the pythonfmu library is loaded) and unloads that copy at the end (in freeInstance);
* ``keep-loaded``: the same with unloading disabled (``keep_libraries_loaded``, as tests/conftest.py
  does): every call still loads another copy, and all copies stay loaded;
* ``one-copy``: unloading disabled and every call on one extraction per FMU (one copy each);
* ``harness``: the master (one extraction per FMU file version, never unloaded).

glibc reports the corruption as "corrupted double-linked list" and aborts (SIGABRT, exit code 134).
Only the ways with one copy per FMU are asserted never to abort; the counts are printed (pytest -s)
and discussed in docs/reliability.md.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from rel_helpers import run_python

RUNS = 10
REPS = 10

FMPY = """
    from fmpy import extract, simulate_fmu
    one = {{name: extract(f"{fmu_dir}/{{name}}.fmu") for name in ("RoadInput", "VehiclePlant")}}
    for _ in range({reps}):
        for name in ("RoadInput", "VehiclePlant"):
            simulate_fmu(one[name] if {one_copy} else f"{fmu_dir}/{{name}}.fmu", stop_time=0.01, step_size=1e-3)
    print("end", flush=True)
"""
HARNESS = """
    from harness.master import RunSettings, simulate
    from harness.ssp import shipped_system
    for _ in range({reps}):
        simulate(shipped_system("passive"), RunSettings(stop_time=0.01, step=1e-3), variables=["plant.z5"])
    print("end", flush=True)
"""
SCRIPTS = {  # name: (keep libraries loaded, script, one library copy per FMU)
    "fmpy-default": (False, FMPY, False),
    "keep-loaded": (True, FMPY, False),
    "one-copy": (True, FMPY, True),
    "harness": (False, HARNESS, True),
}


def _once(config: str, fmu_dir: str) -> str:
    keep, script, one_copy = SCRIPTS[config]
    child = run_python(script.format(fmu_dir=fmu_dir, reps=REPS, one_copy=one_copy), timeout=300,
                       keep_libraries=keep, exit_now=False)
    if child.returncode == 0 and "end" in child.stdout:
        return "clean"
    if "corrupted" in child.stderr or child.signal_name == "SIGABRT":
        return "abort at exit" if "end" in child.stdout else "abort"
    return child.describe()


@pytest.mark.slow
def test_heap_corruption_at_exit(fmus, capsys):
    fmu_dir = str(fmus["VehiclePlant"].parent)
    jobs = [(c, i) for c in SCRIPTS for i in range(RUNS)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        outcomes = list(pool.map(lambda job: (job[0], _once(job[0], fmu_dir)), jobs))
    counts = {c: sum(1 for cc, o in outcomes if cc == c and o != "clean") for c in SCRIPTS}
    with capsys.disabled():
        print("\nabnormal exits of", RUNS, "runs each:", counts)
        for c, o in outcomes:
            if o not in ("clean", "abort at exit"):
                print(c, o)
    assert all(o in ("clean", "abort at exit") for _, o in outcomes), outcomes  # never during the run
    assert counts["one-copy"] == 0 and counts["harness"] == 0, counts
