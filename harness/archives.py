"""Archive checks and the private unpack cache, under their former module: they are
:mod:`harness.cosim.archives` (checks from the zip directory) and :mod:`harness.cosim.cache`."""
from __future__ import annotations

from .cosim.archives import DEFAULT_LIMITS, ArchiveLimits, check_archive
from .cosim.cache import CACHE_ENV, MAX_ENTRIES, private_cache_root, pythonfmu_safe, unpack

__all__ = ["ArchiveLimits", "CACHE_ENV", "DEFAULT_LIMITS", "MAX_ENTRIES", "check_archive", "private_cache_root",
           "pythonfmu_safe", "unpack"]
