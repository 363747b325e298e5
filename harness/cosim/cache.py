"""A private, content-addressed cache that FMU and SSP archives are unpacked into.

* **Unpacking** (after :mod:`harness.cosim.archives` checked the directory) streams each member
  into a staging folder, never writing more than its declared size, and fails with
  :class:`~harness.cosim.errors.ArchiveError` when its data do not match its CRC-32; the folder is
  renamed into place only when complete, so an entry is all or nothing.
* **The cache** is one folder per user (:func:`private_cache_root`): mode 0700, owned by the user,
  not a symbolic link, no ancestor another user could rename it in. Entries are
  ``<root>/<kind>/<sha256 of the archive>/``, used only after their files are checked against the
  archive's directory (exactly its files, plus the ``__pycache__/*.pyc`` Python writes for the
  archive's own sources, each with the declared size and CRC-32), else unpacked again.
* **Paths pythonfmu can take.** pythonfmu 0.7 turns the ``file:`` URI of an FMU's resources back
  into a path decoding ``%20`` only, so the root must consist of ``A-Z a-z 0-9 _ . - ~ /`` and
  space; candidates that do not are skipped. Candidates, first usable wins:
  ``$FULLCAR_CACHE_DIR`` (when set, the only one), ``$XDG_CACHE_HOME/fullcar`` or
  ``~/.cache/fullcar``, ``<temp dir>/fullcar-<uid>``, ``/tmp/fullcar-<uid>``,
  ``/var/tmp/fullcar-<uid>``; none usable: :class:`~harness.cosim.errors.CacheError` with each reason.

At most ``MAX_ENTRIES`` entries per kind are kept; beyond, the least recently used ones not used
in the last hour are removed when a new entry is made.
"""
from __future__ import annotations

import hashlib
import logging
import os
import re
import shutil
import stat
import tempfile
import time
import zipfile
import zlib
from pathlib import Path
from typing import Iterable, Sequence

from .archives import DEFAULT_LIMITS, ArchiveLimits, open_checked
from .errors import ArchiveError, CacheError

__all__ = ["CACHE_ENV", "MAX_ENTRIES", "private_cache_root", "pythonfmu_safe", "unpack"]

_log = logging.getLogger("harness.archives")

CACHE_ENV = "FULLCAR_CACHE_DIR"
"""Environment variable naming the cache root explicitly."""

MAX_ENTRIES = 64
_KEEP_RECENT_S = 3600.0  # an entry used this recently may be in use by another process
_CHUNK = 1 << 20
_SAFE_PATH = re.compile(r"[A-Za-z0-9_.\-~/ ]*")

# --------------------------------------------------------------------------------------
# The private cache root
# --------------------------------------------------------------------------------------


def pythonfmu_safe(path: str | os.PathLike) -> bool:
    """Whether pythonfmu 0.7 finds a folder at ``path`` from the ``file:`` URI FMPy gives it.

    FMPy quotes every byte but ``A-Z a-z 0-9 _ . - ~ /``; pythonfmu decodes ``%20`` only.

    Examples
    --------
    >>> pythonfmu_safe("/home/ann/.cache/fullcar"), pythonfmu_safe("/tmp/50%/x")
    (True, False)
    """
    return _SAFE_PATH.fullmatch(os.fspath(path)) is not None


def _euid() -> int:
    return os.geteuid()


def _default_candidates() -> list[Path]:
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return [Path(explicit)]
    candidates: list[Path] = []
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):
        candidates.append(Path(xdg) / "fullcar")
    else:
        try:
            candidates.append(Path.home() / ".cache" / "fullcar")
        except (RuntimeError, KeyError):  # no HOME and no passwd entry
            pass
    user = f"fullcar-{_euid()}"
    for tmp in (tempfile.gettempdir(), "/tmp", "/var/tmp"):
        candidates.append(Path(tmp) / user)
    unique: list[Path] = []
    for c in candidates:
        if c not in unique:
            unique.append(c)
    return unique


def _ancestor_problem(folder: Path) -> str | None:
    """Why another user could replace ``folder`` through one of its ancestors, or None."""
    euid = _euid()
    for parent in folder.parents:
        st = os.stat(parent)
        if st.st_uid not in (0, euid):
            return f"its ancestor {str(parent)!r} belongs to another user (uid {st.st_uid})"
        if st.st_mode & stat.S_IWOTH and not st.st_mode & stat.S_ISVTX:
            return f"its ancestor {str(parent)!r} is writable by every user and not sticky"
    return None


def _private_problem(folder: Path) -> str | None:
    """Why ``folder`` (existing) is not a private folder of this user, or None."""
    st = os.lstat(folder)
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    if st.st_uid != _euid():
        return f"it belongs to another user (uid {st.st_uid}, this process runs as uid {_euid()})"
    if st.st_mode & 0o077:
        return (f"its mode is {stat.S_IMODE(st.st_mode):#o}, not private (0o700); other users could "
                f"have changed what is in it (chmod 700 it after checking, or remove it)")
    return None


def _make_private(folder: Path, check_characters: bool) -> tuple[Path | None, str | None]:
    """``folder`` created (mode 0700) or found, resolved and checked: (path, None) or (None, why)."""
    try:
        if not folder.is_absolute():
            folder = Path.cwd() / folder
        parent = Path(os.path.realpath(folder.parent))
        folder = parent / folder.name
        if check_characters and not pythonfmu_safe(folder):
            bad = sorted(set(re.sub(r"[A-Za-z0-9_.\-~/ ]", "", str(folder))))
            return None, (f"its path contains {''.join(bad)!r}: pythonfmu 0.7 cannot find an FMU's "
                          f"resources there (only A-Z a-z 0-9, space and _ . - ~ / are safe)")
        parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        why = _private_problem(folder) or _ancestor_problem(folder)
    except OSError as exc:
        return None, f"it cannot be created or read: {exc}"
    return (None, why) if why else (folder, None)


def private_cache_root(candidates: Iterable[str | os.PathLike] | None = None) -> Path:
    """The per-user cache folder archives are unpacked into, created if needed.

    Parameters
    ----------
    candidates : iterable of path-like, optional
        Places to try in order; default: see the module docstring.

    Returns
    -------
    Path
        The first candidate that is (or could be made) a private folder of this user (mode
        0700, owned by the user, not a symbolic link, no ancestor writable by others) whose
        path pythonfmu can take.

    Raises
    ------
    CacheError
        No candidate qualifies; the message gives each one and why.

    Examples
    --------
    >>> private_cache_root(["/tmp/ex-cache"])            # doctest: +SKIP
    PosixPath('/tmp/ex-cache')
    """
    tried = [Path(c) for c in candidates] if candidates is not None else _default_candidates()
    reasons = []
    for candidate in tried:
        folder, why = _make_private(candidate, check_characters=True)
        if folder is not None:
            return folder
        reasons.append(f"{str(candidate)!r}: {why}")
    hint = f"; set {CACHE_ENV} to a private folder with a plain path" if candidates is None else ""
    raise CacheError("no private folder to unpack FMUs into:\n  " + "\n  ".join(reasons) + hint)


# --------------------------------------------------------------------------------------
# Unpacking into the cache
# --------------------------------------------------------------------------------------


def _digest(f) -> str:
    h = hashlib.sha256()
    f.seek(0)
    for block in iter(lambda: f.read(_CHUNK), b""):
        h.update(block)
    f.seek(0)
    return h.hexdigest()


def _files(infos: Iterable[zipfile.ZipInfo]) -> dict[str, zipfile.ZipInfo]:
    return {i.filename: i for i in infos if not i.is_dir()}


def _bytecode_of(rel: str, expected: dict[str, zipfile.ZipInfo]) -> bool:
    """Whether ``rel`` is the bytecode cache Python writes when it imports a module of the archive.

    An FMU's Python code (pythonfmu) is imported from the unpacked folder, and Python writes
    ``<folder>/__pycache__/<module>.<tag>.pyc`` next to each source it imports (unless told
    not to). Those files are allowed, for sources the archive holds and nothing else; Python
    itself checks each against its source's size and time stamp before using it.
    """
    folder, _, name = rel.rpartition("/")
    parent, _, cache = folder.rpartition("/")
    if cache != "__pycache__" or not name.endswith(".pyc"):
        return False
    source = f"{parent}/{name.split('.', 1)[0]}.py" if parent else f"{name.split('.', 1)[0]}.py"
    return source in expected


def _mismatch(entry: Path, infos: Sequence[zipfile.ZipInfo]) -> str | None:
    """How the unpacked ``entry`` differs from the archive's directory, or None when it matches."""
    expected = _files(infos)
    found: set[str] = set()
    for folder, dirs, names in os.walk(entry):
        for name in dirs:
            if os.path.islink(os.path.join(folder, name)):
                return f"{os.path.join(folder, name)!r} is a symbolic link"
        for name in names:
            full = os.path.join(folder, name)
            rel = os.path.relpath(full, entry).replace(os.sep, "/")
            info = expected.get(rel)
            st = os.lstat(full)
            if not stat.S_ISREG(st.st_mode):
                return f"{rel!r} is not a regular file"
            if info is None:
                if _bytecode_of(rel, expected):
                    continue
                return f"{rel!r} is not in the archive"
            if st.st_size != info.file_size:
                return f"{rel!r} has {st.st_size} bytes, the archive says {info.file_size}"
            crc = 0
            with open(full, "rb") as fh:
                for block in iter(lambda: fh.read(_CHUNK), b""):
                    crc = zlib.crc32(block, crc)
            if crc != info.CRC:
                return f"{rel!r} differs from the archive's member (CRC-32)"
            found.add(rel)
    missing = sorted(set(expected) - found)
    return f"{missing[0]!r} is missing" if missing else None


def _private_folders(staging: Path, parts: Sequence[str]) -> Path:
    """``staging/parts[0]/parts[1]/...``, each folder created with mode 0700 (``mkdir(parents=True)``
    would give the intermediate ones the default mode)."""
    folder = staging
    for part in parts:
        folder = folder / part
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
    return folder


def _unpack_into(zf: zipfile.ZipFile, label: str, infos: Sequence[zipfile.ZipInfo], staging: Path) -> None:
    for info in infos:
        parts = info.filename.rstrip("/").split("/")
        if info.is_dir():
            _private_folders(staging, parts)
            continue
        target = _private_folders(staging, parts[:-1]) / parts[-1]
        written = 0
        try:
            with zf.open(info) as src, \
                    os.fdopen(os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                                      0o600), "wb") as dst:
                while True:
                    block = src.read(_CHUNK)
                    if not block:
                        break
                    written += len(block)
                    if written > info.file_size:  # zipfile stops at the declared size; be sure
                        raise ArchiveError(f"{label}: member {info.filename!r} holds more than the "
                                           f"{info.file_size} bytes its directory entry declares")
                    dst.write(block)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError) as exc:
            raise ArchiveError(f"{label}: member {info.filename!r} fails its CRC check or cannot be "
                               f"decompressed ({exc})") from exc
        if written != info.file_size:
            raise ArchiveError(f"{label}: member {info.filename!r} holds {written} bytes, its directory "
                               f"entry declares {info.file_size}")


def _discard(folder: Path) -> None:
    """Remove ``folder``, first renaming it so no reader sees it half removed."""
    trash = folder.with_name(f".trash-{folder.name}-{os.getpid()}-{time.monotonic_ns()}")
    try:
        os.rename(folder, trash)
    except OSError:
        return
    shutil.rmtree(trash, ignore_errors=True)


_in_use: set[Path] = set()  # entries this process has handed out


def _prune(kind_dir: Path) -> None:
    now = time.time()
    entries = []
    for child in kind_dir.iterdir():
        try:
            mtime = child.lstat().st_mtime
        except OSError:
            continue
        if child.name.startswith((".staging-", ".trash-")):
            if now - mtime > _KEEP_RECENT_S:  # left by a process that was killed
                shutil.rmtree(child, ignore_errors=True)
        else:
            entries.append((mtime, child))
    entries.sort()
    for mtime, child in entries[:max(0, len(entries) - MAX_ENTRIES)]:
        if child not in _in_use and now - mtime > _KEEP_RECENT_S:
            _discard(child)


def _kind_dir(root: Path, kind: str) -> Path:
    folder = root / kind
    try:
        os.mkdir(folder, 0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise CacheError(f"cannot create the cache folder {str(folder)!r}: {exc}") from exc
    why = _private_problem(folder)
    if why:
        raise CacheError(f"cache folder {str(folder)!r} cannot be used: {why}")
    return folder


def unpack(path: str | os.PathLike, kind: str, *, limits: ArchiveLimits = DEFAULT_LIMITS,
           cache_dir: str | os.PathLike | None = None) -> Path:
    """Unpack the archive ``path`` into the cache, or find it there verified; its folder.

    Parameters
    ----------
    path : path-like
        The archive.
    kind : str
        Sub-folder of the cache (``"fmu"``, ``"ssp"``): archives of one kind share it.
    limits : ArchiveLimits
        What the archive may hold (checked before anything is decompressed).
    cache_dir : path-like, optional
        A private folder to use as the cache root instead of :func:`private_cache_root`
        (created with mode 0700; refused if it is not private to this user).

    Returns
    -------
    Path
        ``<root>/<kind>/<sha256 of the archive>/``, holding exactly the archive's files.

    Raises
    ------
    ArchiveError
        The archive breaks a limit, has an unsafe member name, or a member fails its CRC check.
    CacheError
        No usable cache folder, or writing into it failed (disk full ...).
    OSError
        The archive cannot be read.

    Examples
    --------
    >>> unpack("artifacts/fmus/RoadInput.fmu", "fmu").parent.name   # doctest: +SKIP
    'fmu'
    """
    label = str(path)
    if cache_dir is None:
        root = private_cache_root()
    else:
        root, why = _make_private(Path(cache_dir), check_characters=False)
        if root is None:
            raise CacheError(f"cache folder {str(cache_dir)!r} cannot be used: {why}")
    kind_dir = _kind_dir(root, kind)
    with open(path, "rb") as f:
        # the digest, the directory and the data all come from this one open file
        with open_checked(f, label, limits) as zf:
            infos = zf.infolist()
            entry = kind_dir / _digest(f)
            if entry.is_dir():
                mismatch = _mismatch(entry, infos)
                if mismatch is None:
                    _use(entry)
                    return entry
                _log.warning("cached copy %s of %s does not match the archive (%s): unpacking it again",
                             entry, label, mismatch)
                _discard(entry)
            try:
                staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=kind_dir))
            except OSError as exc:
                raise CacheError(f"cannot unpack {label} into {str(kind_dir)!r}: {exc}") from exc
            try:
                _unpack_into(zf, label, infos, staging)
                try:
                    os.rename(staging, entry)
                except OSError:
                    # another process unpacked the same archive first: use its copy if it matches
                    if not entry.is_dir() or _mismatch(entry, infos) is not None:
                        raise
            except OSError as exc:
                raise CacheError(f"cannot unpack {label} into {str(kind_dir)!r}: {exc}") from exc
            finally:
                if staging.exists():
                    shutil.rmtree(staging, ignore_errors=True)
    _use(entry)
    _prune(kind_dir)
    return entry


def _use(entry: Path) -> None:
    _in_use.add(entry)
    try:
        os.utime(entry)  # the entry's mtime is its last use, for pruning
    except OSError:
        pass
