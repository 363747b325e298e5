"""Each FMU's requirements are written once (``fullcar.fmi.requirements``) and are what its code imports.

Sources of truth: the code itself (the third-party imports reachable from each FMU's slave and core,
found by reading the modules' syntax trees, an analysis independent of the table), pyproject.toml
(the package declares the union of the FMUs' ranges, equal range for equal package) and the built
FMUs (their resources/requirements.txt is what ``pythonfmu deploy`` installs).
"""
from __future__ import annotations

import ast
import sys
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement as Pep508
from packaging.specifiers import SpecifierSet

import build_fmu
from fullcar.fmi.requirements import REQUIREMENTS

ROOT = Path(__file__).resolve().parents[1]
FULLCAR = ROOT / "fmu_src" / "fullcar"
NAMES = [spec.name for spec in build_fmu.FMUS]
BUNDLED = {"fullcar", "pythonfmu", "__future__"}  # the bundle itself; pythonfmu ships in every FMU


def _module_file(dotted: str) -> Path:
    parts = dotted.split(".")[1:]
    base = FULLCAR.joinpath(*parts)
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def _resolve(module: str, node: ast.ImportFrom) -> list[str]:
    """The fullcar modules a relative ``from`` import in ``module`` loads."""
    package = module.split(".")
    if not _module_file(module).name == "__init__.py":
        package = package[:-1]
    base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
    target = ".".join(base + ([node.module] if node.module else []))
    if node.module:
        return [target]
    # "from . import a, b": each name is a module of the package
    return [f"{target}.{alias.name}" for alias in node.names]


def _imports(module: str) -> tuple[set[str], set[str], set[str]]:
    """(fullcar modules imported, third-party packages imported at module level, in functions)."""
    tree = ast.parse(_module_file(module).read_text())
    ours, top, lazy = set(), set(), set()
    in_function: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(n) for n in ast.walk(fn) if n is not fn)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            ours.update(_resolve(module, node))
            continue
        if isinstance(node, ast.ImportFrom):
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            first = name.split(".")[0]
            if first in BUNDLED or first in sys.stdlib_module_names:
                continue
            (lazy if id(node) in in_function else top).add(first)
    return ours, top, lazy


def _reachable(fmu: str) -> tuple[set[str], set[str], set[str]]:
    """Modules, module-level and lazy third-party imports reachable from ``fmu``'s slave and core."""
    script = next(s.script for s in build_fmu.FMUS if s.name == fmu)
    core_path = next(node.value.value for node in ast.walk(ast.parse((ROOT / "fmu_src" / script).read_text()))
                     if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "core_path")
    todo = ["fullcar.fmi.slave", f"fullcar.fmi.cores.{core_path.split(':')[0]}"]
    seen, top, lazy = set(), set(), set()
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        parts = module.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # the packages are imported too
        ours, t, lz = _imports(module)
        todo += sorted(ours)
        top |= t
        lazy |= lz
    return seen, top, lazy


@pytest.mark.parametrize("fmu", NAMES)
def test_the_table_lists_what_the_fmu_code_imports(fmu):
    """What the FMU's modules import when they load is in its table, as a package checked at
    instantiation; everything else it lists is imported by a function it reaches (threadpoolctl
    by the designs, scipy by the linear plant's zero-order hold), so the table lists nothing the
    code does not import.

    A function-level import is not proof of a need: the zero-order hold (scipy) is reachable from
    every FMU's variable table through ``fullcar.plant`` and runs only in a linear plant; that
    the other FMUs do not load scipy is shown by running them (test_fmu_runtime_imports.py)."""
    _, top, lazy = _reachable(fmu)
    table = REQUIREMENTS[fmu]
    checked = {r.module for r in table if r.needed_for is None}
    assert top <= checked, f"{fmu} imports {sorted(top - checked)} when it loads, not checked at instantiation"
    assert {r.module for r in table} - top <= lazy, f"{fmu} lists {sorted({r.module for r in table} - top - lazy)}"
    assert not {r.module for r in table if r.needed_for} & top  # an optional package is not imported on load


def test_light_fmus_reach_no_design_code():
    """The road, the plant, passive and skyhook reach no design module (their cores do not design)."""
    for fmu in ("RoadInput", "VehiclePlant", "PassiveController", "SkyhookController"):
        modules, top, lazy = _reachable(fmu)
        assert not {"fullcar.design", "fullcar.feedback", "fullcar.loops", "fullcar.weights"} & modules, fmu
        assert top == {"numpy"}, (fmu, top)


def test_pyproject_declares_every_fmu_requirement_with_the_same_range():
    deps = {Pep508(d).name: Pep508(d) for d in tomllib.loads((ROOT / "pyproject.toml").read_text())
            ["project"]["dependencies"]}
    for fmu, table in REQUIREMENTS.items():
        for r in table:
            assert r.distribution in deps, f"{fmu} needs {r.distribution}, which pyproject.toml does not declare"
            assert deps[r.distribution].specifier == SpecifierSet(r.versions), (fmu, r.pip, str(deps[r.distribution]))


def test_every_built_fmu_carries_its_own_requirements(fmus):
    assert set(REQUIREMENTS) == set(NAMES) == set(fmus)
    for name, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            lines = z.read("resources/requirements.txt").decode().splitlines()
        assert [Pep508(line).name for line in lines] == [r.distribution for r in REQUIREMENTS[name]]
        assert all(Pep508(line).specifier == SpecifierSet(r.versions) for line, r in zip(lines, REQUIREMENTS[name]))
    with zipfile.ZipFile(fmus["RoadInput"]) as z:
        assert z.read("resources/requirements.txt") == b"numpy>=1.26,<3\n"
