"""Verification against independent references and peer tools; writes docs/verification.md.

Each module here contributes one section: ``make_section(figures_dir, quick) -> str``
returns markdown whose figure links are relative to ``docs/`` (``figures/<name>.png``).
``fullcar verify`` (or ``python -m harness.verify``) regenerates the whole document.
"""
from __future__ import annotations

import importlib
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs"

# (module, title) in document order
SECTIONS: tuple[tuple[str, str], ...] = (
    ("monolithic", "1. Monolithic reference and convergence in the communication step"),
    ("peers", "2. Peer master algorithms on the same FMUs and SSP file"),
    ("linear_theory", "3. Linear theory: frequency response and covariance"),
    ("kalman", "4. Kalman filter consistency on co-simulated data"),
    ("paper", "5. The paper's study and the comfort vs road-holding trade-off"),
    ("c_host", "6. A host that is not Python"),
)


def write_document(quick: bool = False, only: list[str] | None = None) -> Path:
    """Run every section's checks and write docs/verification.md (figures in docs/figures/)."""
    figures = DOCS / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    parts = ["# Verification\n",
             "How far the co-simulation agrees with independent references. Regenerate with\n\n"
             "```bash\nfullcar verify\n```\n\n"
             "Each section's check also runs as a test in `tests/verification/` "
             "(long ones behind the `slow` marker, which `.ci/run` runs too).\n"]
    for module, title in SECTIONS:
        if only and module not in only:
            continue
        try:
            mod = importlib.import_module(f"{__name__}.{module}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{module}":
                raise
            parts.append(f"\n## {title}\n\nNot written yet.\n")
            continue
        parts.append(f"\n## {title}\n\n{mod.make_section(figures, quick).strip()}\n")
    out = DOCS / "verification.md"
    out.write_text("\n".join(parts))
    return out
