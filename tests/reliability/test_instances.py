"""Campaign item 4: several instances, several processes, FMUs rebuilt under a run, several builds.

Source of truth: a single pristine instance's reference run (rel_helpers.reference_run) — any number
of instances in one process, stepped interleaved, must each reproduce it bit for bit unless their own
parameters differ; the same run in two processes gives the same bytes; a run keeps the FMU it
started with (the master's extraction cache is keyed by path, mtime and size).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import build_fmu
from harness.results import RunFolder, read_results_csv
from rel_helpers import EXIT_NOW, KEEP_LIBRARIES, child_env, fullcar_command, run_python

HEAVY = {"LqrController", "OutputFeedbackController"}
# a parameter of each FMU that changes its outputs within 20 steps (instance 0 gets it)
DISTINCT = {"VehiclePlant": ("m", 1600.0), "RoadInput": ("seed", 4), "LqgController": ("q1", 1.0),
            "LqrController": ("q1", 1.0), "OutputFeedbackController": ("q1", 1.0),
            "SkyhookController": ("c_sky", 1000.0), "PassiveController": None}


@pytest.mark.parametrize("name", [pytest.param(s.name, marks=pytest.mark.slow) if s.name in HEAVY else s.name
                                  for s in build_fmu.FMUS])
def test_twenty_instances_in_one_process_are_independent(fmus, name):
    """20 instances of one FMU, stepped interleaved (each step of every instance before the next step):
    instances 1..19 reproduce the single-instance reference bit for bit; instance 0, given another
    parameter value, differs from it (so parameters are not shared either)."""
    distinct = DISTINCT.get(name)
    child = run_python(f"""
        import json
        import numpy as np
        from rel_helpers import H, PLANT_INPUTS, SENSOR_VALUES, inputs_of, open_once, outputs_of, prepare, reference_run
        path, name, distinct = {str(fmus[name])!r}, {name!r}, {distinct!r}
        reference = reference_run(path, name)
        group = [open_once(path, f"i{{i}}") for i in range(20)]
        for i, f in enumerate(group):
            prepare(name, f)
            if i == 0 and distinct:
                f.set(**{{distinct[0]: distinct[1]}})
            f.init()
            names = inputs_of(f)
            if names:
                f.set(**{{n: PLANT_INPUTS.get(n, SENSOR_VALUES.get(n, 0.0)) for n in names}})
        rows = [[] for _ in group]
        for k in range(20):
            for i, f in enumerate(group):
                f.fmu.doStep(k * H, H)
                rows[i].append([float(x) for x in f.get(*outputs_of(f))])
        errors = [line for f in group for line in f.log if line.startswith(("[ERROR]", "[FATAL]"))]
        same = [bool(np.array_equal(np.array(r), reference)) for r in rows]
        print("RESULT", json.dumps({{"same": same, "errors": errors[:5]}}))
        for f in group:
            f.close()
    """, timeout=180)
    assert child.returncode == 0, child.describe()
    result = json.loads(child.stdout.split("RESULT ", 1)[1])
    assert not result["errors"], result["errors"]
    assert all(result["same"][1:]), f"instances differing from the reference: {result['same']}"
    if distinct:
        assert not result["same"][0], f"instance 0 with {distinct} should differ from the reference"


def test_two_processes_at_once_give_identical_results(fmus, tmp_path):
    """Two `fullcar run` processes on the same scenario, started together into different folders:
    both COMPLETE, byte-identical result files and equal metrics."""
    outs = [tmp_path / "a", tmp_path / "b"]
    cmd = lambda out: fullcar_command("run", "bump", "--controller", "passive", "--set", "stop_time=1.0",  # noqa: E731
                                      "--out", str(out))
    procs = [subprocess.Popen(cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env())
             for out in outs]
    results = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, results):
        assert p.returncode == 0, err
    for out in outs:
        assert RunFolder.status_of(out) == "complete"
    assert (outs[0] / "passive.csv").read_bytes() == (outs[1] / "passive.csv").read_bytes()
    summaries = [json.loads((out / "summary.json").read_text()) for out in outs]
    assert summaries[0]["metrics"] == summaries[1]["metrics"]
    assert len(read_results_csv(outs[0] / "passive.csv")) == 1001


@pytest.fixture(scope="module")
def changed_tree(tmp_path_factory) -> Path:
    """A copy of fmu_src with the body mass default changed to 1600 kg (an "older build" of the plant)."""
    src = tmp_path_factory.mktemp("changed") / "fmu_src"
    shutil.copytree(build_fmu.FMU_SRC.slaves, src, ignore=shutil.ignore_patterns("__pycache__"))
    params = src / "fullcar" / "params.py"
    text = params.read_text()
    assert 'ParamInfo("m", 1460.0' in text
    params.write_text(text.replace('ParamInfo("m", 1460.0', 'ParamInfo("m", 1600.0'))
    return src


PLANT_SPEC = next(s for s in build_fmu.FMUS if s.name == "VehiclePlant")

RUN_SCRIPT = """
    import json, time
    from pathlib import Path
    import numpy as np
    from harness import master
    from harness.master import RunSettings, simulate
    from harness.ssp import shipped_system
    fmu_dir = Path({fmu_dir!r})
    system = shipped_system("passive", fmu_dir=fmu_dir)
    system.component("road").parameters.update(profile="bump", bump_position=2.0, speed=10.0)
    settings = RunSettings(stop_time=1.0, step=1e-3)

    class Handshake:
        def start(self, info): pass
        def finish(self, summary): pass
        def step(self, k, t):
            if k == 300:  # mid-run: let the parent rebuild the plant FMU, wait until it has
                Path({ready!r}).write_text("ready")
                deadline = time.time() + 120
                while not Path({rebuilt!r}).exists() and time.time() < deadline:
                    time.sleep(0.05)

    def run(observers=()):
        return simulate(system, settings, observers=list(observers), variables=["plant.z5", "plant.acc5"]).data

    before = run()
    during = run([Handshake()])
    after = run()
    plant = fmu_dir / "VehiclePlant.fmu"
    keys = [k for k in master._extracted if k[0] == str(plant.resolve())]
    print("RESULT", json.dumps({{
        "during_equals_before": bool(np.array_equal(during, before)),
        "after_equals_before": bool(np.array_equal(after, before)),
        "extractions_of_plant": len(keys),
        "old_extraction_kept": all(Path(master._extracted[k]).is_dir() for k in keys),
    }}))
"""


def test_fmu_rebuilt_while_a_run_uses_it(fmus, tmp_path, changed_tree):
    """A run in another process is paused at step 300; the plant FMU is rebuilt (from a changed tree)
    into the same path; the run resumes on its extracted copy and gives exactly the results of the run
    before the rebuild; the next run in that process sees the new FMU (the extraction cache is keyed by
    mtime and size), so its results change; both extractions exist."""
    fmu_dir = tmp_path / "fmus"
    fmu_dir.mkdir()
    for n in ("RoadInput", "VehiclePlant", "PassiveController"):
        shutil.copy2(fmus[n], fmu_dir)
    ready, rebuilt = tmp_path / "ready", tmp_path / "rebuilt"
    script = RUN_SCRIPT.format(fmu_dir=str(fmu_dir), ready=str(ready), rebuilt=str(rebuilt))
    proc = subprocess.Popen([sys.executable, "-c", KEEP_LIBRARIES + textwrap.dedent(script) + EXIT_NOW],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env())
    try:
        deadline = time.time() + 120
        while not ready.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.05)
        assert ready.exists(), proc.communicate(timeout=10)
        old = (fmu_dir / "VehiclePlant.fmu").stat().st_mtime_ns
        build_fmu.build_one(PLANT_SPEC, fmu_dir, src=changed_tree)
        assert (fmu_dir / "VehiclePlant.fmu").stat().st_mtime_ns != old
        rebuilt.write_text("rebuilt")
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    result = json.loads(out.split("RESULT ", 1)[1])
    assert result == {"during_equals_before": True, "after_equals_before": False,
                      "extractions_of_plant": 2, "old_extraction_kept": True}, result


def test_extraction_cache_is_keyed_by_mtime(fmus, tmp_path, changed_tree):
    """harness.master: the same file version is extracted once; a replaced file (new mtime) is
    extracted again and its model description re-read; the old extraction stays for runs using it."""
    from harness.master import _extract, load_model_description

    path = tmp_path / "VehiclePlant.fmu"
    shutil.copy(fmus["VehiclePlant"], path)
    first, md_first = _extract(path), load_model_description(path)
    assert _extract(path) == first and load_model_description(path) is md_first
    changed = build_fmu.build_one(PLANT_SPEC, tmp_path / "changed", src=changed_tree)
    staged = tmp_path / "staged.fmu"
    shutil.copy(changed, staged)
    staged.replace(path)  # as build_fmu does: an atomic replace
    second, md_second = _extract(path), load_model_description(path)
    assert second != first and Path(first).is_dir()
    assert md_second.guid != md_first.guid
    start = {v.name: v.start for v in md_second.modelVariables}
    assert float(start["m"]) == 1600.0


def test_older_build_next_to_the_installed_package(fmus, tmp_path, changed_tree):
    """A plant built from a changed tree (m = 1600 kg) and the regular one run alternately in one
    process that imported the host's fullcar: each build reproduces itself exactly, the two differ,
    and the host's fullcar keeps its own defaults (each FMU bundles fullcar under a build-unique name)."""
    changed_dir = tmp_path / "changed_fmus"
    changed_dir.mkdir()
    for n in ("RoadInput", "PassiveController"):
        shutil.copy2(fmus[n], changed_dir)
    build_fmu.build_one(PLANT_SPEC, changed_dir, src=changed_tree)
    child = run_python(f"""
        import json, sys
        import numpy as np
        import fullcar.params
        from harness.master import RunSettings, simulate
        from harness.ssp import shipped_system

        def run(fmu_dir):
            system = shipped_system("passive", fmu_dir=fmu_dir)
            system.component("road").parameters.update(profile="bump", bump_position=2.0, speed=10.0)
            return simulate(system, RunSettings(stop_time=0.5, step=1e-3), variables=["plant.z5"]).data

        regular, changed = {str(fmus["VehiclePlant"].parent)!r}, {str(changed_dir)!r}
        a1, b1, a2, b2 = run(regular), run(changed), run(regular), run(changed)
        bundles = sorted(m for m in sys.modules if m.startswith("fullcar_") and "." not in m)
        print("RESULT", json.dumps({{
            "regular_repeats": bool(np.array_equal(a1, a2)), "changed_repeats": bool(np.array_equal(b1, b2)),
            "builds_differ": not np.array_equal(a1, b1),
            "host_default_m": fullcar.params.PARAMETER_INFO["m"].default,
            "host_module": fullcar.params.__file__, "bundles": len(bundles)}}))
    """, timeout=180)
    assert child.returncode == 0, child.describe()
    result = json.loads(child.stdout.split("RESULT ", 1)[1])
    assert result["regular_repeats"] and result["changed_repeats"] and result["builds_differ"], result
    assert result["host_default_m"] == 1460.0 and "fmu_src/fullcar" in result["host_module"]
    assert result["bundles"] >= 4, result  # road, passive and two plant builds, each its own package
