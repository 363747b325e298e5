"""Where ``fullcar verify`` and ``fullcar bench`` write, and what they refuse.

By default a generated document goes under ``artifacts/<kind>/`` (``artifacts/verify/``,
``artifacts/bench/``). The committed ``docs/`` is rewritten only on an explicit request, and
only from a full run: a reduced run (``--quick``, ``--only``) must not replace the committed
numbers. Generated text carries no machine paths (:func:`scrub_machine_paths`).
"""
from __future__ import annotations

import getpass
import os
import re
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

from harness import paths
from harness.errors import HarnessError

__all__ = ["ARTIFACTS", "DOCS", "REPOSITORY", "OutputRequestError", "check_sections", "output_folder",
           "scrub_machine_paths"]

# a regular install has no committed docs/ (output_folder refuses --write-docs there)
REPOSITORY = paths.checkout_root() or paths.import_root()
DOCS = REPOSITORY / "docs"
ARTIFACTS = paths.artifacts_dir()


class OutputRequestError(HarnessError, ValueError):
    """A verify or bench request that would write the wrong thing (the message says why)."""


def check_sections(requested: Iterable[str] | None, valid: Sequence[str], what: str = "section") -> tuple[str, ...]:
    """The requested names, each checked against ``valid``; all of ``valid`` when none are requested.

    Raises
    ------
    OutputRequestError
        Naming every unknown name and listing the valid ones.

    Examples
    --------
    >>> check_sections(["b"], ["a", "b"])
    ('b',)
    """
    if requested is None:
        return tuple(valid)
    names = tuple(n.strip() for n in requested if n.strip())
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise OutputRequestError(f"unknown {what}{'s' if len(unknown) > 1 else ''} "
                                 f"{', '.join(repr(n) for n in unknown)}; valid {what}s: {', '.join(valid)}")
    if not names:
        raise OutputRequestError(f"no {what} named; valid {what}s: {', '.join(valid)}")
    return names


def output_folder(kind: str, out: Path | None, write_docs: bool, reduced: Sequence[str] = ()) -> Path:
    """The folder a document of ``kind`` (``verify``, ``bench``) is written to.

    ``out`` if given, ``docs/`` with ``write_docs``, else ``artifacts/<kind>/``. ``reduced``
    names the options that make this run less than a full one (e.g. ``["--quick"]``).

    Raises
    ------
    OutputRequestError
        ``write_docs`` together with a reduced run or with ``out``, or outside a checkout.
    """
    if write_docs:
        if reduced:
            raise OutputRequestError(f"--write-docs rewrites the committed docs/ only from a full run; "
                                     f"drop {' and '.join(reduced)} (or write elsewhere with --out)")
        if out is not None:
            raise OutputRequestError("--write-docs writes docs/; it cannot be combined with --out")
        if paths.checkout_root() is None:
            raise OutputRequestError("--write-docs rewrites the docs/ of a checkout; this is a regular install "
                                     "(write elsewhere with --out)")
        return DOCS
    return Path(out) if out is not None else ARTIFACTS / kind


def _machine_prefixes(extra: Iterable[str | os.PathLike]) -> list[tuple[str, str]]:
    """(machine-specific text, placeholder), longest first."""
    pairs = [(str(p), "<work>") for p in extra]
    pairs += [(str(REPOSITORY), "<repository>"), (sys.prefix, "<sys.prefix>"), (sys.exec_prefix, "<sys.prefix>"),
              (sys.base_prefix, "<sys.base_prefix>"), (sys.base_exec_prefix, "<sys.base_prefix>"),
              (str(Path(sys.executable).parent), "<python bin>"), (tempfile.gettempdir(), "<tmp>"),
              (str(Path.home()), "~")]
    libdir = sysconfig.get_config_var("LIBDIR")
    if libdir:
        pairs.append((libdir, "<LIBDIR>"))
    # keep the generic system folders readable: only prefixes that say something about this machine
    pairs = [(p.rstrip("/"), r) for p, r in pairs if p and p.rstrip("/") not in ("", "/", "/usr", "/usr/local", "/tmp")]
    return sorted(set(pairs), key=lambda pr: -len(pr[0]))


def scrub_machine_paths(text: str, extra: Iterable[str | os.PathLike] = ()) -> str:
    """``text`` with this machine's paths replaced by placeholders (``<repository>``, ``<sys.prefix>``,
    ``<tmp>``, ``~``, ...) and the user name in a path replaced by ``<user>``.

    ``extra``: more folders to hide (e.g. a work folder), shown as ``<work>``.

    Examples
    --------
    >>> scrub_machine_paths(str(REPOSITORY / "docs" / "x.md"))
    '<repository>/docs/x.md'
    """
    for prefix, placeholder in _machine_prefixes(extra):
        # a whole path prefix only: "/home/al" must not eat "/home/alice"
        text = re.sub(re.escape(prefix) + r"(?![\w.-])", lambda _m: placeholder, text)
    try:
        user = getpass.getuser()
    except (KeyError, OSError):
        user = ""
    if user:
        for sep in ("/", "\\"):
            text = text.replace(f"{sep}{user}{sep}", f"{sep}<user>{sep}")
    return text
