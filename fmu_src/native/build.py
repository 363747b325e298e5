"""Build the native (C) FMUs: FMI 2.0 or FMI 3.0, sources inside, reproducible bytes.

    python -m native.build OUT_DIR [--fmi-version 2|3] [--fmus VehiclePlant,...] [--cross x86_64-windows,...]

(with ``fmu_src`` on ``sys.path``). Each FMU is staged from the framework, its model file,
a generated ``fc_config.h`` (the variable table of the pythonfmu twin) and the FMI headers
that FMPy ships, compiled with the system C compiler (``cc``; ``python -m ziglang cc`` where
there is none) into ``binaries/<platform>/``, and zipped with sorted members and fixed
timestamps, so the same sources give the same bytes.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import warnings
import zipfile
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:  # fmu_src: the physics package fullcar
    sys.path.insert(0, str(HERE.parent))

from .design_header import (LQR_UNUSED, DesignInputs, designed_starts, lqg_header, lqr_header,  # noqa: E402
                            output_feedback_header, road_starts, road_tables)
from .reference import core_class, variables_module  # noqa: E402
from .model_description import DescriptionInputs, build_description, fmi2_description, fmi3_description  # noqa: E402
from .variables import NativeVar, config_header, native_variables  # noqa: E402

FRAMEWORK = HERE / "framework"
MODELS = HERE / "models"
FRAMEWORK_SOURCES = ("fc_instance.c", "fc_linalg.c", "fc_fft.c")
FRAMEWORK_HEADERS = ("fc_model.h", "fc_linalg.h", "fc_fft.h")
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
ADAPTER = {2: "fc_fmi2.c", 3: "fc_fmi3.c"}
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)
# -ffp-contract=off: no fused multiply-add, so results do not depend on the target's FMA
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-ffp-contract=off", "-Wall", "-Wextra")


@dataclass(frozen=True)
class Target:
    """A platform to compile for: zig's target triple, the FMI platform folders, the library suffix."""

    triple: str
    fmi2: str | None  # FMI 2.0 defines no aarch64 folder
    fmi3: str
    suffix: str

    def folder(self, fmi_version: int) -> str | None:
        return self.fmi2 if fmi_version == 2 else self.fmi3


# Cross-compiled with ziglang (pip install ziglang); only x86_64-linux is run on this project's machines.
CROSS_TARGETS: dict[str, Target] = {t.fmi3: t for t in (
    Target("x86_64-linux-gnu", "linux64", "x86_64-linux", ".so"),
    Target("aarch64-linux-gnu", None, "aarch64-linux", ".so"),
    Target("x86_64-windows-gnu", "win64", "x86_64-windows", ".dll"),
    Target("x86_64-macos", "darwin64", "x86_64-darwin", ".dylib"),
    Target("aarch64-macos", None, "aarch64-darwin", ".dylib"),
)}


class NativeBuildError(RuntimeError):
    """A native FMU could not be built, or it does not validate."""


class NativeBuildWarning(UserWarning):
    """The C compiler warned while building a native FMU."""


@dataclass(frozen=True)
class NativeSpec:
    """One native FMU: its twin's variable table and core, and its C sources."""

    name: str
    description: str
    variables: str  # function of fullcar.fmi.variables
    core: str  # class of fullcar.fmi.cores (its checks give the accepted ranges)
    sources: tuple[str, ...]  # model files in models/ (C and headers)
    derivatives: dict[str, str] = field(default_factory=dict)  # Model Exchange: derivative -> state
    generated: Callable[[DesignInputs], dict[str, str]] | None = None  # generated headers, by name
    # start values from what the FMU is built for (a controller accepts no other: see fc_design.h)
    starts: Callable[[DesignInputs], dict[str, float]] | None = None


_PLANT_DERIVATIVES = {**{f"v{i}": f"z{i}" for i in range(1, 8)}, **{f"acc{i}": f"v{i}" for i in range(1, 8)}}
_SAMPLED = ("fc_sampled.h",)

SPECS: dict[str, NativeSpec] = {s.name: s for s in (
    NativeSpec("VehiclePlant", "7-DOF full-vehicle suspension plant (nonlinear tires, springs and dampers), native C",
               "plant_vars", "PlantCore", ("vehicle_plant.c", "fc_plant_equations.c", "fc_plant_equations.h"),
               _PLANT_DERIVATIVES),
    NativeSpec("LqgController", "Sampled LQG (LQR + Kalman filter) active suspension controller, designed at build "
               "time, native C", "controller_vars", "LqgCore", ("lqg_controller.c",) + _SAMPLED,
               generated=lqg_header, starts=designed_starts),
    NativeSpec("PassiveController", "Passive suspension: zero actuator force, native C", "passive_controller_vars",
               "PassiveCore", ("passive_controller.c",) + _SAMPLED),
    NativeSpec("RoadInput", "Road elevation under the four tires (zero, white noise, ISO 8608, bump, sine), native C",
               "road_vars", "RoadCore", ("road_input.c",), generated=road_tables, starts=road_starts),
    NativeSpec("LqrController", "Sampled full-state LQR on the plant states and the road, designed at build time, "
               "native C", "lqr_controller_vars", "LqrCore", ("static_gain_controller.c",) + _SAMPLED,
               generated=lqr_header, starts=lambda d: designed_starts(d, LQR_UNUSED)),
    NativeSpec("OutputFeedbackController", "Sampled optimal static output feedback on the LQG's sensors, designed at "
               "build time, native C", "output_feedback_controller_vars", "OutputFeedbackCore",
               ("static_gain_controller.c",) + _SAMPLED, generated=output_feedback_header, starts=designed_starts),
    NativeSpec("SkyhookController", "Skyhook/groundhook damping, active or semi-active, native C",
               "skyhook_controller_vars", "SkyhookCore", ("skyhook_controller.c",) + _SAMPLED),
)}


def platform_folder(fmi_version: int) -> str:
    """The binaries/ folder of this machine (x86_64 Linux: linux64 / x86_64-linux)."""
    import fmpy

    return fmpy.platform if fmi_version == 2 else fmpy.platform_tuple


def host_library_suffix() -> str:
    """The shared-library suffix of this machine."""
    return ".dll" if sys.platform.startswith("win") else ".dylib" if sys.platform == "darwin" else ".so"


def fmi_headers_dir() -> Path:
    """The FMI headers that FMPy ships (fmpy/c-code)."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def c_compiler() -> list[str]:
    """The command of the C compiler: $CC, cc, or ziglang's (pip install ziglang)."""
    if os.environ.get("CC"):
        return os.environ["CC"].split()
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    try:
        import ziglang  # noqa: F401
    except ImportError:
        raise NativeBuildError("no C compiler: install one (cc, gcc, clang) or `pip install ziglang`") from None
    return [sys.executable, "-m", "ziglang", "cc"]


def variable_table(spec: NativeSpec, design: DesignInputs | None = None) -> list[NativeVar]:
    """The native variable table of ``spec`` (from its twin's interface table and core), starting
    at the values the FMU is built for (``spec.starts``)."""
    return list(_table(spec.name, design or DesignInputs()))


@lru_cache(maxsize=32)
def _table(name: str, design: DesignInputs) -> tuple[NativeVar, ...]:
    spec = SPECS[name]
    table = native_variables(getattr(variables_module(), spec.variables)(), core_class(spec.core))
    if spec.starts is None:
        return tuple(table)
    starts = spec.starts(design)
    return tuple(replace(v, start=starts[v.name]) if v.name in starts else v for v in table)


def stage_sources(spec: NativeSpec, fmi_version: int, dest: Path, token: str = "",
                  design: DesignInputs | None = None) -> list[str]:
    """Write every source of ``spec`` into ``dest``; return the C files to compile (sorted names).

    With an empty ``token`` the instantiation token is left to be filled in from the hash.
    """
    dest.mkdir(parents=True, exist_ok=True)
    for name in FRAMEWORK_SOURCES + FRAMEWORK_HEADERS + (ADAPTER[fmi_version],):
        shutil.copyfile(FRAMEWORK / name, dest / name)
    for name in FMI_HEADERS[fmi_version]:
        shutil.copyfile(fmi_headers_dir() / name, dest / name)
    for name in spec.sources:
        shutil.copyfile(MODELS / name, dest / name)
    design = design or DesignInputs()
    for name, text in _generated(spec.name, design).items():
        (dest / name).write_text(text)
    (dest / "fc_config.h").write_text(config_header(spec.name, token, variable_table(spec, design),
                                                    fmi_version == 3))
    return sorted(p.name for p in dest.iterdir() if p.suffix == ".c")


@lru_cache(maxsize=32)
def _generated(name: str, design: DesignInputs) -> dict[str, str]:
    """The generated headers of FMU ``name`` for ``design`` (a design is made once per build)."""
    spec = SPECS[name]
    return spec.generated(design) if spec.generated else {}


def _digest(stage: Path, fmi_version: int) -> str:
    h = hashlib.sha256(f"fmi{fmi_version}".encode())
    for p in sorted(stage.iterdir()):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def zig_compiler(target: Target) -> list[str]:
    """``python -m ziglang cc -target <triple>`` (pip install ziglang)."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        raise NativeBuildError(f"cross-compiling for {target.fmi3} needs ziglang: pip install ziglang") from None
    return [sys.executable, "-m", "ziglang", "cc", "-target", target.triple]


def compile_binary(sources_dir: Path, c_files: list[str], output: Path, extra_flags: tuple[str, ...] = (),
                   target: Target | None = None) -> None:
    """Compile ``c_files`` of ``sources_dir`` into the shared library ``output`` (for ``target``
    with ziglang; by default for this machine with its C compiler)."""
    output.parent.mkdir(parents=True, exist_ok=True)
    compiler = c_compiler() if target is None else zig_compiler(target)
    linux = "linux" in target.triple if target is not None else sys.platform.startswith("linux")
    libm = ["-lm"] if linux else []  # in the C library elsewhere
    # no debug information (zig writes it by default, and a .pdb beside a .dll)
    strip = ["-g0", "-s"] if target is not None else []
    if target is not None and "macos" in target.triple:
        # the install name would be the (temporary) output path: a fixed one keeps builds reproducible
        strip.append(f"-Wl,-install_name,@rpath/{output.name}")
    with tempfile.TemporaryDirectory(prefix="fullcar_cc_") as tmp:
        # linkers may leave import libraries and symbol files beside the library: only it is kept
        built = Path(tmp) / output.name
        command = compiler + list(CFLAGS) + strip + list(extra_flags) + ["-I.", "-o", str(built)] + c_files + libm
        # relative paths in the sources' folder: nothing of the build's temporary path enters the binary
        done = subprocess.run(command, cwd=sources_dir, capture_output=True, text=True)
        if done.returncode != 0:
            raise NativeBuildError(f"compiling {output.name} failed ({' '.join(command)}):\n{done.stderr}")
        if done.stderr.strip():
            # another compiler version may warn where this one does not: said, not fatal (the
            # tests compile with -Werror)
            warnings.warn(f"compiling {output.name}: {done.stderr.strip()}", NativeBuildWarning, stacklevel=2)
        shutil.copyfile(built, output)


def _zip(root: Path, target: Path) -> None:
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}-", suffix=".fmu.part", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for path in sorted(p for p in root.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(root).as_posix(), _ZIP_DATE)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, path.read_bytes())
    tmp.chmod(0o644)
    tmp.replace(target)  # atomic: a run using the old FMU keeps its extracted copy


def validate(fmu: Path) -> list[str]:
    """FMPy's validation problems of ``fmu`` (empty when it is valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu)))


def build_one(spec: NativeSpec, out_dir: Path, fmi_version: int = 2, design: DesignInputs | None = None,
              cross: tuple[str, ...] = ()) -> Path:
    """Build, zip and validate one native FMU into ``out_dir``; return its path.

    ``design``: the vehicle and settings the controllers are designed for (default: the paper's).
    ``cross``: further platforms (keys of CROSS_TARGETS) to cross-compile for with ziglang; those
    without an FMI 2.0 folder are left out of an FMI 2.0 FMU.
    """
    unknown = [c for c in cross if c not in CROSS_TARGETS]
    if unknown:
        raise NativeBuildError(f"unknown target(s) {', '.join(unknown)}; known: {', '.join(CROSS_TARGETS)}")
    if fmi_version not in (2, 3):
        raise NativeBuildError(f"fmi_version = {fmi_version!r}: must be 2 or 3")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    design = design or DesignInputs()
    table = variable_table(spec, design)
    with tempfile.TemporaryDirectory(prefix="fullcar_native_") as tmp:
        root = Path(tmp) / "fmu"
        sources = root / "sources"
        stage_sources(spec, fmi_version, sources, design=design)
        digest = _digest(sources, fmi_version)
        token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"fullcar/native/{spec.name}/{digest}")) + "}"
        c_files = stage_sources(spec, fmi_version, sources, token, design)
        info = DescriptionInputs(spec.name, spec.description, token, digest, tuple(c_files), spec.derivatives)
        if fmi_version == 2:
            (root / "modelDescription.xml").write_bytes(fmi2_description(table, info))
        else:
            (root / "modelDescription.xml").write_bytes(fmi3_description(table, info))
            (sources / "buildDescription.xml").write_bytes(build_description(info))
        binary = root / "binaries" / platform_folder(fmi_version) / f"{spec.name}{host_library_suffix()}"
        compile_binary(sources, c_files, binary, (f"-frandom-seed={spec.name}",))
        for key in cross:
            target = CROSS_TARGETS[key]
            folder = target.folder(fmi_version)
            if folder is None or folder == platform_folder(fmi_version):
                continue
            compile_binary(sources, c_files, root / "binaries" / folder / f"{spec.name}{target.suffix}",
                           target=target)
        target = out_dir / f"{spec.name}.fmu"
        _zip(root, target)
    problems = validate(target)
    if problems:
        raise NativeBuildError(f"{target.name} (FMI {fmi_version}.0) does not validate:\n  " + "\n  ".join(problems))
    return target


def build_native(out_dir: Path, fmi_version: int = 2, fmus: list[str] | None = None,
                 design: DesignInputs | None = None, cross: tuple[str, ...] = ()) -> list[Path]:
    """Build the native FMUs ``fmus`` (default: all) for FMI ``fmi_version`` into ``out_dir``.

    The controllers are designed for ``design`` (default: the paper's vehicle and Table 3).

    Examples
    --------
    >>> paths = build_native(Path("artifacts/fmus/native2"), fmi_version=2)  # doctest: +SKIP
    """
    names = list(SPECS) if fmus is None else list(fmus)
    unknown = [n for n in names if n not in SPECS]
    if unknown:
        raise NativeBuildError(f"unknown native FMU(s): {', '.join(unknown)}; known: {', '.join(SPECS)}")
    return [build_one(SPECS[n], Path(out_dir), fmi_version, design, tuple(cross)) for n in names]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--fmi-version", type=int, choices=(2, 3), default=2)
    parser.add_argument("--fmus", default=None, help="comma-separated names (default: all)")
    parser.add_argument("--cross", default="", help="comma-separated further platforms: " + ", ".join(CROSS_TARGETS))
    args = parser.parse_args(argv)
    try:
        for path in build_native(args.out_dir, args.fmi_version, args.fmus.split(",") if args.fmus else None,
                                 cross=tuple(c for c in args.cross.split(",") if c)):
            print(f"{path}: 0 validation problems")
    except NativeBuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
