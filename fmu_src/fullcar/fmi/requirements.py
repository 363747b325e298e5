"""The packages each FMU needs: written once, for its requirements.txt and for its instantiation.

``build_fmu.py`` writes ``resources/requirements.txt`` of each FMU from :data:`REQUIREMENTS`
(``pythonfmu deploy -f X.fmu`` installs what it lists), and an FMU checks at instantiation that
the packages it imports are there: a host without one gets one line naming the package and how
to install it (:class:`MissingPackage`), logged through the FMU's logger by pythonfmu, and the
instantiation is refused. ``pyproject.toml`` declares the union of these ranges (a test holds
them equal).

This module is read by ``build_fmu.py`` from its file, alone: it imports only the standard library.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, replace
from typing import Optional


@dataclass(frozen=True)
class Requirement:
    """One package: its pip name and range, the module it is imported as, and what needs it.

    ``needed_for`` names the option that needs it when the FMU's default use does not (it is then
    imported only when that option is used, and not checked at instantiation).
    """

    distribution: str
    versions: str
    module: str
    label: str
    needed_for: Optional[str] = None

    @property
    def pip(self) -> str:
        """The requirement as pip reads it, e.g. ``numpy>=1.26,<3``."""
        return f"{self.distribution}{self.versions}"


NUMPY = Requirement("numpy", ">=1.26,<3", "numpy", "numpy")
SCIPY = Requirement("scipy", ">=1.11,<2", "scipy", "SciPy")
CONTROL = Requirement("control", ">=0.10.1,<0.11", "control", "python-control")
# the designs run with one BLAS thread so that their gains do not depend on the host's thread
# settings (fullcar.threads); 3.5 is the first to find numpy's scipy-openblas
THREADPOOLCTL = Requirement("threadpoolctl", ">=3.5,<4", "threadpoolctl", "threadpoolctl")

_DESIGN = (NUMPY, SCIPY, CONTROL, THREADPOOLCTL)

REQUIREMENTS: dict[str, tuple[Requirement, ...]] = {
    "RoadInput": (NUMPY,),
    "VehiclePlant": (NUMPY, replace(SCIPY, needed_for="linear = true")),  # the zero-order hold of the linear model
    "PassiveController": (NUMPY,),
    "SkyhookController": (NUMPY,),
    "LqgController": _DESIGN,
    "LqrController": _DESIGN,
    "OutputFeedbackController": _DESIGN,
}


class MissingPackage(ImportError):
    """A package an FMU needs cannot be imported; the message names it and how to install it."""

    def __repr__(self) -> str:
        # pythonfmu logs repr(exception) of a failed instantiation, through a host logger that
        # reads the message as a printf format: the message alone, '%' escaped
        return str(self).replace("%", "%%")


def requirements_txt(fmu: str) -> str:
    """The text of ``fmu``'s resources/requirements.txt."""
    return "".join(f"{r.pip}\n" for r in REQUIREMENTS[fmu])


def _install_hint(fmu: str, requirement: Requirement) -> str:
    return f"pip install '{requirement.pip}' (or pythonfmu deploy -f {fmu}.fmu)"


def explain(fmu: str, exc: ImportError) -> str:
    """One line for an ImportError raised in ``fmu``: the package, what needs it, how to install it."""
    missing = (exc.name or "").partition(".")[0]
    for r in REQUIREMENTS.get(fmu, ()):
        if r.module == missing:
            what = f" for {r.needed_for}" if r.needed_for else ""
            return f"{fmu} needs {r.label}{what}, which cannot be imported ({exc}): {_install_hint(fmu, r)}"
    listed = " ".join(f"'{r.pip}'" for r in REQUIREMENTS.get(fmu, ()))
    return (f"{fmu} cannot import {missing or 'a module'} ({exc}); the packages it needs: "
            f"pip install {listed} (or pythonfmu deploy -f {fmu}.fmu)")


def check(fmu: str) -> None:
    """Import every package ``fmu`` needs by default; raise MissingPackage naming the first that fails.

    Raises
    ------
    MissingPackage
        With one line: the package, the reason, ``pip install '<name><range>'``.
    """
    for r in REQUIREMENTS[fmu]:
        if r.needed_for is not None:
            continue
        try:
            importlib.import_module(r.module)
        except ImportError as exc:
            # the reason says whether the package or something it imports is missing
            raise MissingPackage(f"{fmu} needs {r.label}, which cannot be imported ({exc}): "
                                 f"{_install_hint(fmu, r)}") from None
