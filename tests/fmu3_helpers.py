"""FMI 3.0 test FMUs: build the pythonfmu3 slaves of tests/master_fmus3/, open them with FMPy.

:func:`build_fmu3` builds one slave reproducibly and patches what pythonfmu3 0.3.4 writes
incompletely into its modelDescription.xml (see :func:`patch_model_description`);
:func:`open_fmu3` instantiates an FMU through FMPy's ``FMU3Slave`` with its log captured;
:func:`fmi3_fmus` is a session fixture with every test FMU built (import it into a test module
or a conftest to use it).
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

SLAVES = Path(__file__).resolve().parent / "master_fmus3"
NAMES = ("source", "gain", "integrator", "faulty")
HASH_FILE = "resources/fmu3_build.txt"
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)

# Set explicitly: pythonfmu3 0.3.4 defaults both state flags to false, and writes
# canHandleVariableCommunicationStepSize from the wrong option (false unless passed).
BUILD_OPTIONS = {"canGetAndSetFMUState": True, "canSerializeFMUState": True,
                 "canHandleVariableCommunicationStepSize": True}

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL"]


class Fmu3BuildError(RuntimeError):
    """A test slave could not be built into a valid FMI 3.0 FMU."""


# ---- building ----------------------------------------------------------------------------


def slave_digest(slave_path: Path) -> str:
    """Hash of everything that goes into the FMU built from ``slave_path``.

    Parameters
    ----------
    slave_path : Path
        The slave's Python file.

    Returns
    -------
    str
        12 hex digits over the slave, this builder, the build options and pythonfmu3's version.
    """
    import pythonfmu3

    h = hashlib.sha256()
    h.update(slave_path.name.encode())
    h.update(slave_path.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(repr(sorted(BUILD_OPTIONS.items())).encode())
    h.update(pythonfmu3.__version__.encode())
    return h.hexdigest()[:12]


def built_digest(fmu: Path) -> str | None:
    """The digest an FMU built by :func:`build_fmu3` carries, or None."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read(HASH_FILE).decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def build_fmu3(slave_path: Path, out_dir: Path) -> Path:
    """Build the pythonfmu3 slave ``slave_path`` into ``out_dir/<stem>.fmu``, unless it is there.

    The slave module is bundled as ``<stem>_<digest>``: pythonfmu3 imports it by that name into
    the host's ``sys.modules``, so two FMUs, or two versions of one, never share a module.
    The result is byte-for-byte the same for the same sources.

    Parameters
    ----------
    slave_path : Path
        A Python file with one ``Fmi3Slave`` subclass that has a ``dependencies`` table
        (output name -> the inputs and parameters it depends on).
    out_dir : Path
        Where the FMU goes (created if needed).

    Returns
    -------
    Path
        The FMU, validated by ``fmpy.validation.validate_fmu``.

    Raises
    ------
    Fmu3BuildError
        When the slave is missing, its ``dependencies`` table is wrong or the FMU does not validate.
    """
    from fmpy.validation import validate_fmu
    from pythonfmu3 import FmuBuilder

    slave_path = Path(slave_path)
    if not slave_path.is_file():
        raise Fmu3BuildError(f"no slave file {str(slave_path)!r}")
    digest = slave_digest(slave_path)
    out_dir = Path(out_dir)
    target = out_dir / f"{slave_path.stem}.fmu"
    if built_digest(target) == digest:
        return target
    with tempfile.TemporaryDirectory(prefix="fmu3_build_") as tmp:
        staged = Path(tmp) / f"{slave_path.stem}_{digest}.py"
        shutil.copyfile(slave_path, staged)
        dependencies = _dependencies(staged)
        raw = FmuBuilder.build_FMU(staged, dest=Path(tmp) / "raw", **BUILD_OPTIONS)
        out_dir.mkdir(parents=True, exist_ok=True)
        _rezip(Path(raw), target, digest, lambda xml: patch_model_description(
            xml, dependencies, f"fullcar-tests/{slave_path.stem}/{digest}", digest))
    problems = validate_fmu(str(target))
    if problems:
        raise Fmu3BuildError(f"{target.name} does not validate:\n  " + "\n  ".join(problems))
    return target


def _dependencies(script: Path) -> dict[str, tuple[str, ...]]:
    """The ``dependencies`` table of the slave class in ``script`` (imported outside sys.modules)."""
    from pythonfmu3 import Fmi3SlaveBase

    spec = importlib.util.spec_from_file_location(f"_fmu3_table_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    classes = [c for c in vars(module).values()
               if isinstance(c, type) and issubclass(c, Fmi3SlaveBase) and c.__module__ == module.__name__]
    if len(classes) != 1:
        raise Fmu3BuildError(f"{script.name}: expected one Fmi3Slave subclass, found {len(classes)}")
    table = getattr(classes[0], "dependencies", None)
    if not isinstance(table, dict):
        raise Fmu3BuildError(f"{script.name}: {classes[0].__name__} has no 'dependencies' table "
                             "(output name -> names of the inputs and parameters it depends on)")
    return {name: tuple(deps) for name, deps in table.items()}


def patch_model_description(xml: bytes, dependencies: dict[str, tuple[str, ...]], token_seed: str,
                            version: str) -> bytes:
    """Complete pythonfmu3 0.3.4's modelDescription.xml.

    pythonfmu3 writes ``Output`` and ``InitialUnknown`` without ``dependencies``, which
    FMI 3.0 reads as "depends on every known": every output would look like direct
    feedthrough. Here each ``Output`` gets the inputs it depends on and each
    ``InitialUnknown`` the inputs and parameters, from the slave's table. The random
    ``instantiationToken`` and the build time are replaced, so the build is reproducible.

    Parameters
    ----------
    xml : bytes
        The modelDescription.xml pythonfmu3 wrote.
    dependencies : dict
        Output name -> names of the inputs and parameters it depends on; one entry per output.
    token_seed : str
        Seed of the instantiationToken (a name-based UUID).
    version : str
        The model's ``version`` attribute.

    Returns
    -------
    bytes
        The patched XML.

    Raises
    ------
    Fmu3BuildError
        If the table misses an output, names an unknown variable or one that is no input or
        parameter, or a build option did not reach the modelDescription.
    """
    root = ET.fromstring(xml)
    root.set("instantiationToken", "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, token_seed)) + "}")
    root.set("version", version)
    root.attrib.pop("generationDateAndTime", None)
    cosim = root.find("CoSimulation")
    for option, value in BUILD_OPTIONS.items():
        if cosim.get(option) != str(value).lower():
            raise Fmu3BuildError(f"CoSimulation/@{option} is {cosim.get(option)!r}, not {str(value).lower()!r}")

    variables = {v.get("name"): v for v in root.find("ModelVariables")}
    by_vr = {v.get("valueReference"): v for v in variables.values()}
    outputs = {name for name, v in variables.items() if v.get("causality") == "output"}
    problems = [f"output {name!r} has no entry in 'dependencies'" for name in sorted(outputs - set(dependencies))]
    problems += [f"'dependencies' names {name!r}, which is no output" for name in sorted(set(dependencies) - outputs)]
    for output, names in dependencies.items():
        for name in names:
            if name not in variables:
                problems.append(f"output {output!r} depends on {name!r}, which is no variable")
            elif variables[name].get("causality") not in ("input", "parameter"):
                problems.append(f"output {output!r} depends on {name!r}, which is no input or parameter")
    if problems:
        raise Fmu3BuildError("; ".join(problems))

    def refs(names, causalities):
        vrs = sorted(int(variables[n].get("valueReference")) for n in names
                     if variables[n].get("causality") in causalities)
        return " ".join(map(str, vrs))

    for unknown in root.find("ModelStructure"):
        name = by_vr[unknown.get("valueReference")].get("name")
        if unknown.tag == "Output":
            unknown.set("dependencies", refs(dependencies[name], ("input",)))
        elif unknown.tag == "InitialUnknown":
            unknown.set("dependencies", refs(dependencies[name], ("input", "parameter")))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _rezip(src: Path, dest: Path, digest: str, patch) -> None:
    """Rewrite the FMU sorted, with fixed timestamps and the patched modelDescription."""
    with zipfile.ZipFile(src) as zin:
        names = sorted(n for n in zin.namelist() if not n.endswith("/"))
        # a unique temporary name: two test sessions may build at once
        fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.stem}-", suffix=".fmu.part", dir=dest.parent)
        os.close(fd)
        tmp = Path(tmp_name)
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zout:
            for name in names:
                data = zin.read(name)
                if name == "modelDescription.xml":
                    data = patch(data)
                zout.writestr(zipfile.ZipInfo(name, _ZIP_DATE), data, compress_type=zipfile.ZIP_DEFLATED)
            zout.writestr(zipfile.ZipInfo(HASH_FILE, _ZIP_DATE), digest + "\n")
    tmp.chmod(0o644)
    tmp.replace(dest)  # atomic: a user of the old FMU keeps its file


@pytest.fixture(scope="session")
def fmi3_fmus(tmp_path_factory) -> dict[str, Path]:
    """The FMI 3.0 test FMUs by short name (``source``, ``gain``, ``integrator``, ``faulty``)."""
    out = tmp_path_factory.getbasetemp() / "master_fmus3"
    return {name: build_fmu3(SLAVES / f"master3_test_{name}.py", out) for name in NAMES}


# ---- opening -----------------------------------------------------------------------------

# FMI 3.0 variable type -> the FMU3Slave accessor suffix (Enumerations are Int64 in FMI 3.0).
ACCESSOR = {"Float32": "Float32", "Float64": "Float64", "Int8": "Int8", "UInt8": "UInt8", "Int16": "Int16",
            "UInt16": "UInt16", "Int32": "Int32", "UInt32": "UInt32", "Int64": "Int64", "UInt64": "UInt64",
            "Boolean": "Boolean", "String": "String", "Enumeration": "Int64"}


@dataclass
class OpenFmu3:
    """An instantiated FMI 3.0 co-simulation FMU, its variables by name and its captured log."""

    fmu: object
    md: object
    log: list[tuple[str, str, str]] = field(default_factory=list)  # (status, category, message)

    def var(self, name: str):
        return next(v for v in self.md.modelVariables if v.name == name)

    def set(self, **values) -> None:
        """Set variables by name with the setter of their type."""
        for name, value in values.items():
            var = self.var(name)
            getattr(self.fmu, "set" + ACCESSOR[var.type])([var.valueReference], [value])

    def get(self, *names) -> list:
        """Values of the named variables (one call per name)."""
        out = []
        for name in names:
            var = self.var(name)
            out.append(getattr(self.fmu, "get" + ACCESSOR[var.type])([var.valueReference])[0])
        return out

    def init(self, start: float = 0.0, stop: float | None = None) -> None:
        self.fmu.enterInitializationMode(tolerance=None, startTime=start, stopTime=stop)
        self.fmu.exitInitializationMode()

    def close(self) -> None:
        """Terminate and free once, with fmi3FreeInstance: FMPy's freeInstance would unload the library."""
        if self.fmu is None:
            return
        fmu, self.fmu = self.fmu, None
        try:
            fmu.terminate()
        finally:
            fmu.fmi3FreeInstance(fmu.component)


_EXTRACTED: dict[tuple, str] = {}


def extracted(path: Path) -> str:
    """``path`` unpacked into the private FMU cache (:func:`harness.archives.unpack`), looked up
    once per file version; one folder per archive content, so one copy of its library in the process.

    The archive is checked before it is unpacked, and the cache's path holds no ``%``:
    pythonfmu3 0.3.4 turns every ``%20`` of the resource path it is given into a space. The
    cache keeps its folders (other processes may use them).
    """
    from harness.archives import unpack

    path = Path(path)
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _EXTRACTED or not Path(_EXTRACTED[key]).is_dir():
        _EXTRACTED[key] = str(unpack(path, "fmu"))
    return _EXTRACTED[key]


def open_fmu3(path: Path, instance: str = "instance") -> OpenFmu3:
    """Instantiate the FMI 3.0 co-simulation FMU ``path`` with logging on.

    Parameters
    ----------
    path : Path
        The FMU file.
    instance : str
        The instance name.

    Returns
    -------
    OpenFmu3
        The instance; its ``log`` collects (status, category, message) of every log call.
    """
    from fmpy import read_model_description
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extracted(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance)
    opened = OpenFmu3(fmu=fmu, md=md)

    def log_message(environment, status, category, message):
        # an exception must not cross back into the FMU's C++ code
        try:
            label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
            opened.log.append((label, (category or b"").decode("utf-8", "replace"),
                               (message or b"").decode("utf-8", "replace")))
        except Exception:  # noqa: BLE001
            pass

    fmu.instantiate(loggingOn=True, logMessage=log_message)
    return opened


# ---- child processes ---------------------------------------------------------------------


@dataclass(frozen=True)
class ChildRun:
    """Outcome of :func:`run_child`: return code (None after a timeout), stdout, stderr."""

    returncode: int | None
    stdout: str
    stderr: str

    def describe(self) -> str:
        return f"child returned {self.returncode}\n--- stdout\n{self.stdout[-3000:]}\n--- stderr\n{self.stderr[-3000:]}"


def run_child(code: str, timeout: float = 120.0) -> ChildRun:
    """Run ``code`` in a fresh interpreter with tests/ on its path; a timeout kills it.

    For calls that can abort the process (pythonfmu3 throws C++ exceptions through the C API).
    The child exits normally (interpreter finalization included) unless ``code`` says otherwise.
    """
    env = dict(os.environ)
    tests = str(Path(__file__).resolve().parent)
    env["PYTHONPATH"] = tests + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        out, err = proc.communicate(timeout=timeout)
        return ChildRun(proc.returncode, out, err)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return ChildRun(None, out, err)
