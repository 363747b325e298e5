"""The FMI adapter: one shared slave class, thin FMU classes, physics that knows no FMI.

Sources of truth: pythonfmu 0.7 itself (its builder's ``get_model_class``; the rule of its C++
``findClass``, PySlaveInstance.cpp: the class of the slave file whose MRO holds a class matching
``<class '....Fmi2Slave'>`` deepest), FMPy driving the built FMUs in a child process, and the
specified layout (the physics modules never import the adapter or pythonfmu; the FMU methods are
overridden in the class, not set on each instance).
"""
from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from pythonfmu import Fmi2Slave
from pythonfmu.builder import get_model_class

import build_fmu
from fullcar.fmi.slave import FullcarSlave

ROOT = Path(__file__).resolve().parents[1]
FMU_SRC = ROOT / "fmu_src"
FMI_METHODS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step", "terminate",
               "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer", "set_boolean",
               "set_string", "_get_fmu_state", "_set_fmu_state", "_fmu_state_to_bytes", "_fmu_state_from_bytes")
# modules of fullcar that only re-export the adapter under their former names
FORMER_NAMES = {"binding.py", "cores.py", "interface.py"}


@pytest.mark.parametrize("spec", build_fmu.FMUS, ids=lambda s: s.name)
def test_an_fmu_class_is_thin_and_found_by_pythonfmus_builder(spec):
    path = FMU_SRC / spec.script
    tree = ast.parse(path.read_text())
    classes = [n for n in tree.body if isinstance(n, ast.ClassDef)]
    assert [c.name for c in classes] == [spec.name]
    assert [ast.unparse(b) for b in classes[0].bases] == ["FullcarSlave"]
    body = classes[0].body
    assert all(isinstance(n, (ast.Expr, ast.Assign)) for n in body), "only a docstring and class attributes"
    assert {n.targets[0].id for n in body if isinstance(n, ast.Assign)} == {"description", "core_path"}
    imports = [ast.unparse(n) for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert imports == ["from fullcar.fmi.slave import FullcarSlave"]
    assert get_model_class(path).__name__ == spec.name


def _find_class_choice(namespace: dict) -> str:
    """The class pythonfmu 0.7's C++ findClass takes from a re-run slave file's namespace."""
    pattern = re.compile(r"<class '[^']+\.([^']+)'")
    deepest, chosen = 0, ""
    for key, value in namespace.items():
        if isinstance(value, type):
            for i, item in enumerate(value.__mro__):
                match = pattern.search(repr(item))
                if match and i > deepest and match.group(1) == "Fmi2Slave":
                    deepest, chosen = i, key
    return chosen


@pytest.mark.parametrize("spec", build_fmu.FMUS, ids=lambda s: s.name)
def test_pythonfmus_runtime_picks_the_fmu_class_over_the_shared_one(spec):
    namespace: dict = {}
    exec(compile((FMU_SRC / spec.script).read_text(), spec.script, "exec"), namespace)
    assert "FullcarSlave" in namespace  # imported into the file's namespace, and not the one chosen
    assert _find_class_choice(namespace) == spec.name


@pytest.mark.parametrize("spec", build_fmu.FMUS, ids=lambda s: s.name)
def test_fmi_methods_are_the_classs_not_patched_on_the_instance(spec):
    module = {}
    exec(compile((FMU_SRC / spec.script).read_text(), spec.script, "exec"), module)
    slave = module[spec.name](instance_name="probe", resources=str(FMU_SRC))
    assert not set(FMI_METHODS) & set(vars(slave)), sorted(set(FMI_METHODS) & set(vars(slave)))
    for name in FMI_METHODS:
        assert name in vars(FullcarSlave) and getattr(type(slave), name) is getattr(FullcarSlave, name), name
        assert getattr(Fmi2Slave, name, None) is not getattr(FullcarSlave, name), name


def _imported(path: Path) -> set[str]:
    """Modules ``path`` imports, relative ones written with their leading dots."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add("." * node.level + (node.module or ""))
            if node.module is None:
                names.update("." * node.level + alias.name for alias in node.names)
    return names


def test_the_physics_imports_neither_the_adapter_nor_pythonfmu():
    physics = [p for p in (FMU_SRC / "fullcar").glob("*.py") if p.name not in FORMER_NAMES]
    assert {"params.py", "model.py", "plant.py", "road.py", "design.py", "zoh.py", "lqg_runtime.py"} <= {p.name for p in physics}
    for path in physics:
        bad = {n for n in _imported(path) if n.split(".")[0] == "pythonfmu" or re.match(r"\.+fmi\b", n)}
        assert not bad, f"{path.name} imports {sorted(bad)}"


def test_only_the_slave_module_of_the_adapter_imports_pythonfmu():
    """So the harness can read the variable tables and the cores' checks without pythonfmu."""
    for path in (FMU_SRC / "fullcar" / "fmi").rglob("*.py"):
        uses = any(n.split(".")[0] == "pythonfmu" for n in _imported(path))
        assert uses == (path.name == "slave.py"), path


INSTANCES = 25


def test_many_instances_of_every_fmu_in_one_process(fmus):
    """pythonfmu's findClass drops one reference to the slave module's globals at each instantiation;
    FMU classes with no function of their own must not have them freed: 25 instances of each FMU in
    one process all instantiate, initialize and give the same outputs for the same inputs."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(FMU_SRC)]))
    proc = subprocess.run([sys.executable, __file__, json.dumps({n: str(p) for n, p in fmus.items()})],
                          capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert proc.returncode == 0 and line, f"child exited {proc.returncode}\n{proc.stderr[-3000:]}"
    for name, outputs in json.loads(line[len("RESULT "):]).items():
        assert len(outputs) == INSTANCES and all(o == outputs[0] for o in outputs), name


def _child(paths: dict[str, str]) -> None:
    import gc

    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from harness.archives import unpack  # a folder pythonfmu can take, whatever TMPDIR is
    from harness.cosim.fmi import keep_libraries_loaded

    keep_libraries_loaded()  # as the harness: a pythonfmu library is never unloaded
    result = {}
    for name, path in paths.items():
        md = read_model_description(path)
        unzipped = str(unpack(path, "fmu"))
        inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        instances, seen = [], []
        for k in range(INSTANCES):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"{name}{k}")
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            if inputs:
                fmu.setReal(inputs, [0.001 * (i + 1) for i in range(len(inputs))])
            for j in range(3):
                fmu.doStep(j * 1e-3, 1e-3)
            seen.append([float(x).hex() for x in fmu.getReal(outputs)])
            instances.append(fmu)  # all kept alive, as in a system with many of them
            gc.collect()
        result[name] = seen
    sys.stdout.write("RESULT " + json.dumps(result) + "\n")
    sys.stdout.flush()
    os._exit(0)  # pythonfmu 0.7 may corrupt the heap in interpreter finalization


if __name__ == "__main__":
    _child(json.loads(sys.argv[1]))
