"""Where fullcar finds its data and sources, and where it writes: the one place that knows.

Two layouts are supported, and nothing else in the project looks at ``__file__`` to tell them apart:

- a checkout (``pip install -e .`` or ``PYTHONPATH``): the repository holds ``pyproject.toml``,
  ``fmu_src/`` and ``harness/``; outputs go to ``<repository>/artifacts/``;
- a regular install (``pip install .``): the shipped data are package data of ``harness``
  (read through :mod:`importlib.resources`), the FMU slave scripts are the package data
  ``fullcar_slaves`` next to the ``fullcar`` package, and outputs go to ``./artifacts/`` of the
  current directory.

``$FULLCAR_ARTIFACTS``, when set, is the artifacts folder in either layout.
"""
from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["ARTIFACTS_ENV", "FmuSources", "artifacts_dir", "checkout_root", "data_dir", "fmu_sources",
           "import_root"]

ARTIFACTS_ENV = "FULLCAR_ARTIFACTS"
"""Environment variable naming the artifacts folder (FMUs, runs, sweeps, verify and bench output)."""

# The installed package that holds the FMU slave scripts (fmu_src/*.py in a checkout).
SLAVES_PACKAGE = "fullcar_slaves"

_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class FmuSources:
    """What an FMU is built from: the ``fullcar`` package folder and the folder of the slave scripts."""

    package: Path
    slaves: Path

    @classmethod
    def tree(cls, root: str | os.PathLike) -> "FmuSources":
        """The sources of a tree laid out like ``fmu_src/`` (``fullcar/`` next to the slave scripts)."""
        root = Path(root)
        return cls(root / "fullcar", root)


def import_root() -> Path:
    """The folder that holds the ``harness`` package (the checkout, or ``site-packages``)."""
    return _HERE.parent


def checkout_root() -> Path | None:
    """The repository when ``harness`` runs from a checkout, else None (a regular install)."""
    root = _HERE.parent
    if (root / "pyproject.toml").is_file() and (root / "fmu_src" / "fullcar").is_dir():
        return root
    return None


def data_dir(name: str) -> Path:
    """The shipped data folder ``name`` of the ``harness`` package (``scenarios``, ``sweeps``, ``systems``).

    Raises
    ------
    FileNotFoundError
        When the folder is not installed, or the package is not on a file system (e.g. a zip).

    Examples
    --------
    >>> data_dir("scenarios").joinpath("paper.toml").is_file()
    True
    """
    folder = resources.files("harness") / name
    if not isinstance(folder, Path) or not folder.is_dir():
        raise FileNotFoundError(f"harness package data folder {name!r} not found at {folder}")
    return folder


def fmu_sources() -> FmuSources:
    """The sources the FMUs are built from: ``fmu_src/`` in a checkout, the installed packages otherwise.

    Raises
    ------
    FileNotFoundError
        When the installed ``fullcar`` or ``fullcar_slaves`` package is missing.
    """
    root = checkout_root()
    if root is not None:
        return FmuSources.tree(root / "fmu_src")
    return FmuSources(_package_folder("fullcar"), _package_folder(SLAVES_PACKAGE))


def _package_folder(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    locations = list(spec.submodule_search_locations or ()) if spec is not None else []
    if not locations:
        raise FileNotFoundError(f"the installed package {name!r} was not found; reinstall fullcar")
    return Path(locations[0]).resolve()


def artifacts_dir() -> Path:
    """The artifacts folder: ``$FULLCAR_ARTIFACTS``, else ``<repository>/artifacts`` in a checkout,
    else ``./artifacts`` of the current directory (resolved when called)."""
    env = os.environ.get(ARTIFACTS_ENV, "").strip()
    if env:
        return Path(env).expanduser().resolve()
    root = checkout_root()
    if root is not None:
        return root / "artifacts"
    return Path.cwd().resolve() / "artifacts"
