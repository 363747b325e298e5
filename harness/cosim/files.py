"""FMU files: their checks, model descriptions and unpacked copies, each once per file version.

A file version is the resolved path with its mtime and size, so an FMU rebuilt in place is read
and unpacked again while runs that use the old copy keep it. Unpacked copies live in the
private cache of :mod:`harness.cosim.cache` (content-addressed, checked before use, outside
the temporary directory when it can be), not in one folder per run.
"""
from __future__ import annotations

import os
import threading
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
from fmpy.model_description import ModelDescription, ValidationError, read_model_description

from .archives import check_archive
from .cache import unpack
from .errors import ArchiveError, CacheError, SystemStructureError

__all__ = ["RUNNABLE_VERSIONS", "check_fmu_file", "extract", "load_model_description"]

RUNNABLE_VERSIONS = ("2.0", "3.0")
"""FMI versions the master runs (co-simulation)."""

# where an FMU keeps the binary for this platform, per FMI version
_PLATFORM_DIR = {"2.0": fmpy.platform, "3.0": fmpy.platform_tuple}

_cache_lock = threading.Lock()
_model_descriptions: dict[tuple, ModelDescription] = {}
_extracted: dict[tuple, str] = {}


def _file_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_mtime_ns, st.st_size)


def load_model_description(path: str | os.PathLike) -> ModelDescription:
    """The FMU's model description, read once per file version (path + mtime + size).

    The archive is checked against :data:`harness.cosim.archives.DEFAULT_LIMITS` first, so a
    compressed bomb is refused (:class:`~harness.cosim.errors.ArchiveError`) before anything in
    it is decompressed.

    Examples
    --------
    >>> load_model_description("artifacts/fmus/RoadInput.fmu").modelName   # doctest: +SKIP
    'RoadInput'
    """
    key = _file_key(Path(path))
    with _cache_lock:
        md = _model_descriptions.get(key)
        if md is None:
            check_archive(path)
            md = read_model_description(str(path))
            _model_descriptions[key] = md
        return md


def extract(path: Path) -> str:
    """The FMU unpacked into the private cache (:func:`harness.cosim.cache.unpack`), once per file version.

    The cache is content-addressed and checked against the archive before use; it lives
    outside the temporary directory when it can and persists between runs, so a run that
    ends (or is ended by a signal) leaves no unpacked copy behind in the temporary directory.
    """
    key = _file_key(path)
    with _cache_lock:
        unzipdir = _extracted.get(key)
        if unzipdir is None or not os.path.isdir(unzipdir):
            unzipdir = str(unpack(path, "fmu"))
            _extracted[key] = unzipdir
        return unzipdir


def _fmi_version(xml) -> str | None:
    """The root's fmiVersion, read before FMPy validates against the schema of that version."""
    try:
        for _, element in ElementTree.iterparse(xml, events=("start",)):
            return element.get("fmiVersion")
    except ElementTree.ParseError:
        return None
    return None


def check_fmu_file(path: str | os.PathLike, *, runnable: bool = True) -> tuple[ModelDescription | None, SystemStructureError | None]:
    """The FMU's model description, or None and why the file cannot be used.

    Checks, in this order: the file exists, is a zip archive within
    :data:`~harness.cosim.archives.DEFAULT_LIMITS` with safe member names, holds a
    modelDescription.xml of a supported FMI version that FMPy reads and validates. With
    ``runnable`` (the master's use) the FMU is also unpacked into the private cache (which
    checks every member's CRC), must support co-simulation, and must hold a
    binary for this platform; without it (describing a system, e.g. for SSP) the model
    description is all that is needed.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    runnable : bool
        Whether the master must be able to run it here.

    Returns
    -------
    (ModelDescription or None, SystemStructureError or None)
        The model description and None, or None and the error naming the file (an
        :class:`~harness.cosim.errors.ArchiveError` when the archive itself is refused).
    """
    path = Path(path)
    if not path.is_file():
        return None, SystemStructureError(f"FMU file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        return None, SystemStructureError(f"{str(path)!r} is not an FMU (not a zip archive)")
    try:
        # sizes and names from the zip's directory only: a bomb is refused undecompressed
        names = {info.filename for info in check_archive(path)}
    except ArchiveError as exc:
        return None, exc
    except OSError as exc:
        return None, SystemStructureError(f"cannot read FMU file {str(path)!r}: {exc}")
    if "modelDescription.xml" not in names:
        return None, SystemStructureError(f"{str(path)!r} has no modelDescription.xml")
    try:
        if runnable:
            unzipdir = extract(path)  # checks every member's CRC as it unpacks
            with open(Path(unzipdir, "modelDescription.xml"), "rb") as xml:
                version = _fmi_version(xml)
        else:
            with zipfile.ZipFile(path) as archive, archive.open("modelDescription.xml") as xml:
                version = _fmi_version(xml)
    except ArchiveError as exc:
        return None, exc
    except CacheError:
        raise
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        return None, SystemStructureError(f"cannot read the modelDescription.xml of {str(path)!r}: {exc}")
    if version is None:
        return None, SystemStructureError(f"the modelDescription.xml of {str(path)!r} is not XML with an fmiVersion")
    if version not in RUNNABLE_VERSIONS:
        supported = " and ".join(RUNNABLE_VERSIONS)
        return None, SystemStructureError(f"{str(path)!r} is FMI {version}, the master supports FMI {supported} only")
    try:
        md = load_model_description(path)
    except ValidationError as exc:
        return None, SystemStructureError(f"invalid modelDescription.xml in {str(path)!r}: "
                                          + "; ".join(exc.problems))
    except Exception as exc:  # lxml and FMPy raise plain exceptions on unreadable XML
        return None, SystemStructureError(f"cannot read modelDescription.xml of {str(path)!r}: {exc}")
    if not runnable:
        return md, None
    if md.coSimulation is None:
        return None, SystemStructureError(f"{str(path)!r} does not support co-simulation (model exchange only)")
    binary = f"binaries/{_PLATFORM_DIR[version]}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if binary not in names:
        return None, SystemStructureError(f"{str(path)!r} has no binary {binary!r} for this platform")
    return md, None
