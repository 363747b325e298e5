"""Results files and run folders.

A result is what the master returns: a 1-D numpy structured array with a ``"time"``
field and one field per recorded variable named ``"<component>.<variable>"``, e.g.
``"plant.z1"`` or ``"controller.u1"``. This module writes it as

- ``<stem>.csv``: FMPy's CSV (``fmpy.util.write_csv``: quoted header, one row per
  sample), which ``fmpy.util.read_csv`` and the FMI cross-check tools read back;
- ``<stem>.mat``: a MATLAB 5 file (``scipy.io.savemat``) with one column vector per
  variable under a sanitized name (``plant.z1`` -> ``plant_z1``), plus ``names`` (cell
  array of the original names) and ``fields`` (cell array of the MATLAB names, in the
  same order), so ``data.(fields{k})`` is the variable ``names{k}``.

Every file goes to a temporary name in the target folder first and is moved into place
with :func:`os.replace`, so a crash never leaves a half-written file under the final name.

:class:`RunFolder` marks a run folder ``RUNNING`` while it runs, ``COMPLETE`` (with
``summary.json``) when it finished, ``INCOMPLETE`` (with the error) when it failed.
"""
from __future__ import annotations

import json
import math
import os
import re
import tempfile
import traceback
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, NamedTuple

import numpy as np

from harness.errors import HarnessError

__all__ = [
    "ResultFiles",
    "ResultsFormatError",
    "RunFolder",
    "atomic_write_text",
    "matlab_names",
    "read_results_csv",
    "series_of",
    "write_results",
]

TIME = "time"
_MATLAB_NAME_MAX = 63  # namelengthmax
_MAT_RESERVED = ("names", "fields")


class ResultsFormatError(HarnessError, ValueError):
    """A result is not a 1-D structured array with a float 'time' field, or a results file is malformed."""


class ResultFiles(NamedTuple):
    """Paths written by :func:`write_results`."""

    csv: Path
    mat: Path


# ---------------------------------------------------------------------- atomic writes


@contextmanager
def _staged(*finals: Path) -> Iterator[list[Path]]:
    """Yield fresh temporary paths next to `finals`; move them onto `finals` if the body succeeds.

    All files are synced before the first is moved. On any exception (including
    KeyboardInterrupt) the temporary files are removed and the final names are left as
    they were.
    """
    temps: list[Path] = []
    try:
        for final in finals:
            fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
            os.close(fd)
            temps.append(Path(tmp_name))
        yield temps
        for tmp in temps:
            _fsync(tmp)
        for tmp, final in zip(temps, finals):
            os.replace(tmp, final)
    except BaseException:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
        raise


def _fsync(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write `text` (UTF-8) to `path` through a temporary file and :func:`os.replace`."""
    final = Path(path)
    with _staged(final) as (tmp,):
        tmp.write_text(text, encoding="utf-8")
    return final


# ------------------------------------------------------------------------ validation


def _check_result(result: object) -> np.ndarray:
    names = getattr(getattr(result, "dtype", None), "names", None)
    if not names:
        raise ResultsFormatError(
            f"a result must be a numpy structured array, got {type(result).__name__}"
        )
    arr = np.asarray(result)
    if arr.ndim != 1:
        raise ResultsFormatError(f"a result must be 1-D (one row per sample), got shape {arr.shape}")
    if TIME not in names:
        raise ResultsFormatError(f"a result needs a {TIME!r} field; it has {', '.join(names)}")
    for name in names:
        kind = arr.dtype[name].kind
        if kind not in "fiub" or arr.dtype[name].shape != ():
            raise ResultsFormatError(
                f"field {name!r} has dtype {arr.dtype[name]}; only scalar numbers and booleans are written"
            )
    return arr


def _check_stem(stem: str) -> str:
    if not stem or stem in (".", "..") or "/" in stem or "\\" in stem or os.sep in stem:
        raise ResultsFormatError(f"stem must be a plain file name without a folder, got {stem!r}")
    return stem


def _as_float64(arr: np.ndarray) -> np.ndarray:
    """The same columns as float64 (booleans -> 0/1), as the CSV format holds numbers only."""
    dtype = np.dtype([(name, np.float64) for name in arr.dtype.names])
    if arr.dtype == dtype:
        return arr
    out = np.empty(arr.shape, dtype=dtype)
    for name in arr.dtype.names:
        out[name] = arr[name]
    return out


# --------------------------------------------------------------------------- writing


def matlab_names(names: Iterable[str]) -> list[str]:
    """Valid, unique MATLAB variable names for result field names, in the same order.

    Characters other than letters, digits and ``_`` become ``_``; a name not starting
    with a letter gets an ``x`` prefix; names are cut to 63 characters; clashes (with
    each other or with ``names`` and ``fields``) get a ``_2``, ``_3``, ... suffix.

    Examples
    --------
    >>> matlab_names(["time", "plant.z1", "plant_z1", "2nd.x"])
    ['time', 'plant_z1', 'plant_z1_2', 'x2nd_x']
    """
    taken = set(_MAT_RESERVED)
    out = []
    for name in names:
        base = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
        if not base or not base[0].isalpha():
            base = "x" + base
        base = base[:_MATLAB_NAME_MAX]
        candidate, k = base, 1
        while candidate in taken:
            k += 1
            suffix = f"_{k}"
            candidate = base[: _MATLAB_NAME_MAX - len(suffix)] + suffix
        taken.add(candidate)
        out.append(candidate)
    return out


def _write_mat(path: Path, arr: np.ndarray) -> None:
    from scipy.io import savemat

    names = list(arr.dtype.names)
    fields = matlab_names(names)
    data: dict[str, Any] = {field: np.ascontiguousarray(arr[name]) for field, name in zip(fields, names)}
    data["names"] = np.array(names, dtype=object)  # -> cell array of char
    data["fields"] = np.array(fields, dtype=object)
    with open(path, "wb") as f:  # a file object: savemat would append ".mat" to a temporary name
        savemat(f, data, oned_as="column", do_compression=True)


def write_results(result: np.ndarray, folder: str | os.PathLike, stem: str) -> ResultFiles:
    """Write a result as ``<stem>.csv`` (FMPy CSV) and ``<stem>.mat`` (MATLAB 5) into `folder`.

    Both files are written to temporary names first and moved into place only when both
    are complete; on an error neither final name is created or touched (an older file of
    that name stays as it was).

    Parameters
    ----------
    result : numpy structured array
        1-D, with a ``"time"`` field and numeric scalar fields (booleans and integers are
        written to the CSV as float64; the .mat file keeps their type).
    folder : path
        Existing or new folder (created with its parents).
    stem : str
        File name without extension, e.g. ``"passive"``.

    Returns
    -------
    ResultFiles
        ``(csv, mat)`` paths.

    Examples
    --------
    >>> import tempfile
    >>> r = np.zeros(3, dtype=[("time", "f8"), ("plant.z1", "f8")])
    >>> files = write_results(r, tempfile.mkdtemp(), "passive")
    >>> files.csv.name, files.mat.name
    ('passive.csv', 'passive.mat')
    """
    from fmpy.util import write_csv

    arr = _check_result(result)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = _check_stem(stem)
    csv_path, mat_path = folder / f"{stem}.csv", folder / f"{stem}.mat"
    with _staged(csv_path, mat_path) as (csv_tmp, mat_tmp):
        write_csv(csv_tmp, _as_float64(arr))
        _write_mat(mat_tmp, arr)
    return ResultFiles(csv_path, mat_path)


# --------------------------------------------------------------------------- reading


def read_results_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a CSV written by :func:`write_results` (or any FMPy scalar CSV) as a structured array.

    Returns
    -------
    numpy structured array
        One float64 field per column, named as in the header (quotes removed).
    """
    path = Path(path)
    with open(path, encoding="utf-8") as f:
        header = f.readline().rstrip("\r\n")
        if not header:
            raise ResultsFormatError(f"{path}: empty file, expected a header line of column names")
        names = [n.strip().strip('"') for n in header.split(",")]
        if TIME not in names:
            raise ResultsFormatError(f"{path}: no {TIME!r} column in the header")
        if len(set(names)) != len(names):
            raise ResultsFormatError(f"{path}: duplicate column names in the header")
        try:
            values = np.loadtxt(f, delimiter=",", dtype=np.float64, ndmin=2)
        except ValueError as exc:
            raise ResultsFormatError(f"{path}: cannot read the data rows: {exc}") from exc
    if values.size == 0:
        values = np.zeros((0, len(names)))
    if values.shape[1] != len(names):
        raise ResultsFormatError(
            f"{path}: {values.shape[1]} values per row but {len(names)} column names"
        )
    out = np.empty(values.shape[0], dtype=[(n, np.float64) for n in names])
    for k, name in enumerate(names):
        out[name] = values[:, k]
    return out


def series_of(result: np.ndarray, component: str | Iterable[str] = "plant") -> dict[str, np.ndarray]:
    """The columns of one or more components under their short names, for :func:`harness.metrics.ride_metrics`.

    Parameters
    ----------
    result : numpy structured array
        A result (see the module docstring).
    component : str or iterable of str
        Component name(s); ``("plant", "controller")`` gives the plant outputs and the
        actuator forces ``u1..u4`` that the actuator metrics need.

    Returns
    -------
    dict of str to ndarray
        ``"z1"`` -> copy of column ``"plant.z1"``, etc. (``"time"`` not included).

    Raises
    ------
    ResultsFormatError
        If two of the components have a variable of the same name.

    Examples
    --------
    >>> r = np.zeros(2, dtype=[("time", "f8"), ("plant.z1", "f8"), ("controller.u1", "f8")])
    >>> sorted(series_of(r, ("plant", "controller")))
    ['u1', 'z1']
    """
    arr = _check_result(result)
    components = [component] if isinstance(component, str) else list(component)
    out: dict[str, np.ndarray] = {}
    source: dict[str, str] = {}
    for comp in components:
        prefix = f"{comp}."
        for name in arr.dtype.names:
            if name.startswith(prefix):
                short = name[len(prefix):]
                if short in out:
                    raise ResultsFormatError(
                        f"variable {short!r} is in both {source[short]!r} and {name!r}; pass one component"
                    )
                out[short] = np.array(arr[name])
                source[short] = name
    return out


# ------------------------------------------------------------------------ run folders


def _json_safe(value: Any) -> Any:
    """numpy scalars/arrays -> Python, paths -> str, NaN/inf -> None (strict JSON)."""
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


class RunFolder:
    """A run's output folder, marked ``RUNNING``, ``COMPLETE`` or ``INCOMPLETE``.

    Creating one makes the folder, removes markers and ``summary.json`` of an earlier
    run in it and writes ``RUNNING``. :meth:`complete` writes ``summary.json`` and then
    replaces ``RUNNING`` by ``COMPLETE``; :meth:`fail` replaces it by ``INCOMPLETE``
    holding the error text. A run killed outright keeps ``RUNNING``, so only a folder
    with ``COMPLETE`` holds a finished run. As a context manager, an exception (or
    Ctrl-C) inside the block calls :meth:`fail` with its traceback and is re-raised;
    leaving the block without calling either marks the run incomplete too.

    Examples
    --------
    >>> import tempfile
    >>> with RunFolder(tempfile.mkdtemp()) as run:
    ...     _ = run.complete({"steps": 1000})
    >>> run.status
    'complete'
    """

    RUNNING = "RUNNING"
    COMPLETE = "COMPLETE"
    INCOMPLETE = "INCOMPLETE"
    SUMMARY = "summary.json"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        for name in (self.COMPLETE, self.INCOMPLETE, self.SUMMARY):
            (self.path / name).unlink(missing_ok=True)
        atomic_write_text(self.path / self.RUNNING, f"started pid {os.getpid()}\n")
        self._finished = False

    @property
    def status(self) -> str:
        """``"complete"``, ``"incomplete"``, ``"running"`` (or killed) or ``"unmarked"``."""
        return self.status_of(self.path)

    @classmethod
    def status_of(cls, path: str | os.PathLike) -> str:
        """Status of any run folder from its markers (see :attr:`status`)."""
        path = Path(path)
        for marker in (cls.COMPLETE, cls.INCOMPLETE, cls.RUNNING):
            if (path / marker).exists():
                return marker.lower()
        return "unmarked"

    def _finish(self, marker: str, text: str) -> Path:
        if self._finished:
            raise RuntimeError(f"run folder {self.path} is already marked {self.status}")
        self._finished = True
        final = atomic_write_text(self.path / marker, text)
        (self.path / self.RUNNING).unlink(missing_ok=True)
        return final

    def complete(self, summary: Mapping[str, Any]) -> Path:
        """Write ``summary.json`` (numpy values converted, NaN/inf as null), then mark ``COMPLETE``.

        Returns the path of ``summary.json``.
        """
        text = json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n"
        summary_path = atomic_write_text(self.path / self.SUMMARY, text)
        self._finish(self.COMPLETE, "complete\n")
        return summary_path

    def fail(self, error: str) -> Path:
        """Mark the run ``INCOMPLETE``, the file holding `error`. Returns the marker's path."""
        text = str(error)
        return self._finish(self.INCOMPLETE, text if text.endswith("\n") else text + "\n")

    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if not self._finished:
            if exc_type is not None:
                self.fail("".join(traceback.format_exception(exc_type, exc, tb)))
            else:
                self.fail("the run ended without calling RunFolder.complete()")
        return False
