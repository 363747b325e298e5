"""Verification against independent references and peer tools: the verification document.

Each section module computes its checks as data and renders them with a template:
``make_section(figures_dir, quick) -> str`` returns markdown whose figure links are relative
to the document (``figures/<name>.png``). :func:`run_verification` runs the chosen sections and
writes ``verification.md`` with its ``figures/`` into the output folder: by default
``artifacts/verify/``; the committed ``docs/`` only with ``write_docs`` and from a full run.

``fullcar verify`` (or ``python -m harness.verify``) is the command line.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from .output import OutputRequestError, check_sections, output_folder, scrub_machine_paths

__all__ = ["SECTIONS", "SECTION_NAMES", "OutputRequestError", "VerifySettings", "run_verification", "write_document"]

# (module, title) in document order
SECTIONS: tuple[tuple[str, str], ...] = (
    ("monolithic", "1. Monolithic reference and convergence in the communication step"),
    ("peers", "2. Peer master algorithms on the same FMUs and SSP file"),
    ("linear_theory", "3. Linear theory: frequency response and covariance"),
    ("kalman", "4. Kalman filter consistency on co-simulated data"),
    ("paper", "5. The paper's study and the comfort vs road-holding trade-off"),
    ("c_host", "6. A host that is not Python"),
)
SECTION_NAMES: tuple[str, ...] = tuple(name for name, _ in SECTIONS)
DOCUMENT = "verification.md"


@dataclass(frozen=True)
class VerifySettings:
    """What ``fullcar verify`` runs and where it writes.

    ``quick``: fewer points and shorter runs. ``only``: section names (None: all).
    ``out``: output folder (default ``artifacts/verify/``). ``write_docs``: write the
    committed ``docs/verification.md`` instead; refused with ``quick``, ``only`` or ``out``.
    """

    quick: bool = False
    only: tuple[str, ...] | None = None
    out: Path | None = None
    write_docs: bool = False

    def sections(self) -> tuple[str, ...]:
        """The section names to run, in document order (OutputRequestError for unknown names)."""
        chosen = set(check_sections(self.only, SECTION_NAMES))
        return tuple(name for name in SECTION_NAMES if name in chosen)

    def folder(self) -> Path:
        """The output folder (OutputRequestError when ``write_docs`` meets a reduced run)."""
        reduced = (["--quick"] if self.quick else []) + (["--only"] if self.only is not None else [])
        return output_folder("verify", self.out, self.write_docs, reduced)


def run_verification(settings: VerifySettings = VerifySettings()) -> Path:
    """Run the chosen sections and write the document; returns its path.

    Every check of the settings happens before anything runs or is written.
    """
    from .templating import render_template

    sections, folder = settings.sections(), settings.folder()
    figures = folder / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    titles = dict(SECTIONS)
    parts = []
    for name in sections:
        module = importlib.import_module(f"{__name__}.{name}")
        parts.append(f"\n## {titles[name]}\n\n{module.make_section(figures, settings.quick).strip()}\n")
    text = render_template("document.md", {"command": "fullcar verify --write-docs", "sections": "\n".join(parts)})
    out = folder / DOCUMENT
    out.write_text(scrub_machine_paths(text).rstrip("\n") + "\n")
    return out


def write_document(quick: bool = False, only: list[str] | None = None) -> Path:
    """``run_verification`` with ``quick`` and ``only``, into ``artifacts/verify/``."""
    return run_verification(VerifySettings(quick=quick, only=tuple(only) if only is not None else None))
