"""A temporary folder for peer tools that unpack FMUs under the temporary directory themselves.

libcosim unpacks an ``.ssp`` and each of its FMUs below the temporary directory (``TMPDIR``),
and so does FMPy's ``simulate_ssp``. pythonfmu 0.7 finds an FMU's resources only when that
path holds nothing but ``A-Z a-z 0-9 _ . - ~ /`` and space (see :mod:`harness.archives`); under
a ``TMPDIR`` with ``%``, ``#``, ``?`` or a non-ASCII letter the tool's process dies of SIGSEGV.
Such a tool's process therefore gets a ``TMPDIR`` of its own: a fresh folder (mode 0700) in the
private FMU cache, whose path pythonfmu can take, removed when the tool is done
(:func:`tool_temp_dir`, :func:`tool_env` for a child process; :func:`plain_process_temp` for a
process started some other way). Folders left by a process that was killed are removed once
they are a day old.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Mapping

from harness.archives import private_cache_root, pythonfmu_safe

__all__ = ["TEMP_VARIABLES", "plain_process_temp", "tool_env", "tool_temp_dir"]

TEMP_VARIABLES = ("TMPDIR", "TMP", "TEMP", "TEMPDIR")
"""The variables C++ (``boost::filesystem::temp_directory_path``) and Python read, in their order."""

_PREFIX = "tmp-"
_STALE_S = 86400.0  # no tool run lasts a day: an older folder was left by a killed process


def _remove_stale(root: Path) -> None:
    now = time.time()
    for child in root.iterdir():
        if not child.name.startswith(_PREFIX):
            continue
        try:
            if now - child.lstat().st_mtime > _STALE_S:
                shutil.rmtree(child, ignore_errors=True)
        except OSError:
            continue


@contextmanager
def tool_temp_dir(prefix: str = "") -> Iterator[Path]:
    """A fresh private folder at a path pythonfmu can take, removed on leaving the block.

    Parameters
    ----------
    prefix : str
        Start of the folder's name, after ``tmp-`` (say which tool it is for).

    Yields
    ------
    Path
        ``<private cache root>/tmp-<prefix><random>/``.

    Raises
    ------
    CacheError
        No private cache folder can be had (see :func:`harness.archives.private_cache_root`).

    Examples
    --------
    >>> with tool_temp_dir("libcosim-") as tmp:          # doctest: +SKIP
    ...     subprocess.run(cmd, env=tool_env(tmp))
    """
    root = private_cache_root()
    _remove_stale(root)
    folder = Path(tempfile.mkdtemp(prefix=_PREFIX + prefix, dir=root))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def tool_env(temp: str | os.PathLike, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with every temporary-directory variable set to ``temp``.

    Examples
    --------
    >>> tool_env("/home/ann/.cache/fullcar/tmp-x", {})["TMPDIR"]
    '/home/ann/.cache/fullcar/tmp-x'
    """
    env = dict(os.environ if base is None else base)
    env.update({name: os.fspath(temp) for name in TEMP_VARIABLES})
    return env


@contextmanager
def plain_process_temp() -> Iterator[Path]:
    """This process's temporary directory for the block, at a path pythonfmu can take.

    When ``tempfile.gettempdir()`` and every variable of :data:`TEMP_VARIABLES` that is set are
    such paths, they are kept (C++ reads the variables in another order). Otherwise a
    :func:`tool_temp_dir` is set for the block in the environment (which C and C++ libraries
    read) and in :mod:`tempfile`, and both are restored afterwards; for processes that run one
    tool, such as a peer runner.

    Yields
    ------
    Path
        The temporary directory in use.
    """
    current = tempfile.gettempdir()
    if pythonfmu_safe(current) and all(pythonfmu_safe(os.environ[v]) for v in TEMP_VARIABLES if v in os.environ):
        yield Path(current)
        return
    saved_env = {name: os.environ.get(name) for name in TEMP_VARIABLES}
    saved_tempdir = tempfile.tempdir
    with tool_temp_dir("process-") as folder:
        os.environ.update({name: str(folder) for name in TEMP_VARIABLES})
        tempfile.tempdir = str(folder)
        try:
            yield folder
        finally:
            tempfile.tempdir = saved_tempdir
            for name, value in saved_env.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
