"""Checking FMU and SSP archives from their zip directory, before anything is decompressed.

Archives come from anywhere (an ``.ssp`` from another tool, an FMU mailed around), so nothing in
one is trusted before it is checked. The limits are read from the zip's central directory alone:
members, total uncompressed size, and compression ratio, per member and for the whole archive
(:class:`ArchiveLimits`). Member names must be plain relative paths: no absolute path, drive,
backslash, ``.``/``..`` or empty part, no duplicates; no encrypted member. The first breach raises
:class:`~harness.cosim.errors.ArchiveError` naming the archive, the member and the limit.

Unpacking, into a private content-addressed cache that is checked again before each use, is
:mod:`harness.cosim.cache`.
"""
from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from typing import Sequence

from .errors import ArchiveError

__all__ = ["ArchiveLimits", "DEFAULT_LIMITS", "check_archive", "open_checked"]

_COMPRESSIONS = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}

@dataclass(frozen=True)
class ArchiveLimits:
    """What an archive may hold; anything beyond is refused before it is decompressed.

    Parameters
    ----------
    max_members : int
        Entries in the zip's central directory.
    max_total_size : int
        Sum of the members' uncompressed sizes [bytes].
    max_ratio : float
        Largest uncompressed / compressed size, of a member and of the whole archive, checked
        for members (and archives) of at least ``ratio_floor`` uncompressed bytes: deflate
        gives 2-10 on code and text, a zip bomb about 1000.
    ratio_floor : int
        Below this uncompressed size [bytes] the ratio is not checked (small files of zeros
        compress well and cost nothing).

    Examples
    --------
    >>> ArchiveLimits().max_total_size // 2**20
    512
    """

    max_members: int = 10_000
    max_total_size: int = 512 * 2**20
    max_ratio: float = 100.0
    ratio_floor: int = 2**20


DEFAULT_LIMITS = ArchiveLimits()


# --------------------------------------------------------------------------------------
# Checking an archive from its directory
# --------------------------------------------------------------------------------------


def _bad_name(name: str) -> str | None:
    """Why ``name`` cannot be unpacked below a folder, or None."""
    if "\x00" in name:
        return "holds a NUL character"
    if "\\" in name:
        return "holds a backslash"
    if name.startswith("/"):
        return "is absolute"
    if ":" in name:
        return "holds ':' (a drive or a stream name)"
    parts = name.rstrip("/").split("/")
    if any(p in ("", ".", "..") for p in parts):
        return "has an empty, '.' or '..' part"
    return None


def _member_count(f) -> int | None:
    """Entries the end-of-central-directory record declares, read before zipfile parses them all."""
    try:
        record = zipfile._EndRecData(f)  # noqa: SLF001 - the only reader of that record
    except (OSError, ValueError):
        return None
    finally:
        f.seek(0)
    return None if record is None else int(record[zipfile._ECD_ENTRIES_TOTAL])  # noqa: SLF001


def _check_infos(label: str, infos: Sequence[zipfile.ZipInfo], archive_size: int,
                 limits: ArchiveLimits) -> None:
    if len(infos) > limits.max_members:
        raise ArchiveError(f"{label}: {len(infos)} members, more than the limit of {limits.max_members}")
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = info.filename
        where = f"{label}: member {name!r}"
        reason = _bad_name(name)
        if reason:
            raise ArchiveError(f"{where}: unsafe name: it {reason}")
        key = name.rstrip("/")
        if key in seen:
            raise ArchiveError(f"{where}: appears twice in the archive")
        seen.add(key)
        if info.flag_bits & 0x1:
            raise ArchiveError(f"{where}: is encrypted")
        if info.compress_type not in _COMPRESSIONS:
            raise ArchiveError(f"{where}: unsupported compression method {info.compress_type}")
        if info.file_size >= limits.ratio_floor:
            ratio = info.file_size / max(info.compress_size, 1)
            if ratio > limits.max_ratio:
                raise ArchiveError(
                    f"{where}: compression ratio {ratio:.0f} ({info.file_size} bytes from "
                    f"{info.compress_size}) is over the limit of {limits.max_ratio:g} (a zip bomb?)")
        total += info.file_size
        if total > limits.max_total_size:
            raise ArchiveError(
                f"{where}: the members up to this one unpack to {total} bytes, over the limit of "
                f"{limits.max_total_size} bytes")
    files = {i.filename for i in infos if not i.is_dir()}
    folders = {name[:i] for name in files for i, c in enumerate(name) if c == "/"}
    clash = sorted(files & folders)
    if clash:
        raise ArchiveError(f"{label}: member {clash[0]!r} is both a file and a folder")
    if total >= limits.ratio_floor and total / max(archive_size, 1) > limits.max_ratio:
        raise ArchiveError(
            f"{label}: unpacks to {total} bytes from {archive_size}, a ratio over the limit of "
            f"{limits.max_ratio:g} (a zip bomb?)")


def open_checked(f, label: str, limits: ArchiveLimits) -> zipfile.ZipFile:
    """``f`` (an open binary file) as a ZipFile, after its directory passed :func:`check_archive`'s checks."""
    count = _member_count(f)
    if count is not None and count > limits.max_members:
        raise ArchiveError(f"{label}: {count} members, more than the limit of {limits.max_members}")
    size = os.fstat(f.fileno()).st_size
    try:
        zf = zipfile.ZipFile(f)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as exc:
        raise ArchiveError(f"{label}: not a readable zip archive: {exc}") from exc
    try:
        _check_infos(label, zf.infolist(), size, limits)
    except BaseException:
        zf.close()
        raise
    return zf


def check_archive(path: str | os.PathLike, limits: ArchiveLimits = DEFAULT_LIMITS) -> list[zipfile.ZipInfo]:
    """The members of the zip archive ``path``, after checking them against ``limits``.

    Reads only the central directory: a zip bomb is refused without being decompressed.

    Parameters
    ----------
    path : path-like
        The archive (``.fmu``, ``.ssp``).
    limits : ArchiveLimits
        What the archive may hold.

    Returns
    -------
    list of zipfile.ZipInfo

    Raises
    ------
    ArchiveError
        Not a zip, too many members, too large, too compressed, an unsafe or repeated member
        name, an encrypted member; the message names the archive, the member and the limit.
    OSError
        The file cannot be read.

    Examples
    --------
    >>> [i.filename for i in check_archive("artifacts/fmus/RoadInput.fmu")][:1]  # doctest: +SKIP
    ['modelDescription.xml']
    """
    with open(path, "rb") as f, open_checked(f, str(path), limits) as zf:
        return zf.infolist()

