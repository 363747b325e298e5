"""Markdown report of a run: scenario, metrics table, figures, notes.

The metrics table has one row per metric and, for labels ``ref, b, c, ...`` (the first
label is the reference, e.g. ``passive``), the columns

``metric | unit | ref | b | c | b change % | c change % | description``

with ``change % = (value - ref) / ref * 100``. Values are printed with 4 significant
digits (``{:.4g}``), changes with a sign and one decimal (``+12.3 %``); a metric a label
lacks is ``—``, a change against a reference of 0 is ``n/a`` (``+0.0 %`` if both are 0).
The reference is not made absolute: for a negative reference (e.g. ``power_in_u`` of an
absorbing actuator) a negative change means a smaller magnitude.
"""
from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from urllib.parse import quote

from harness.metrics import METRIC_DESCRIPTIONS
from harness.plots import FIGURE_TITLES
from harness.results import atomic_write_text

__all__ = ["REPORT_KEYS", "change_percent", "metrics_table_markdown", "write_report"]

REPORT_KEYS: tuple[str, ...] = (
    *(f"rms_z{i}" for i in range(1, 8)),
    "wrms_heave_wk", "wrms_pitch_we", "wrms_roll_we", "vdv_heave_wk",
    "peak_zr_max",
    *(f"load_ratio_{i}" for i in range(1, 5)),
    "lift_off_max",
    *(f"rms_u{i}" for i in range(1, 5)),
    "peak_u_max", "power_in_u", "power_abs_u",
)
"""Default rows of the metrics table: RMS of every DOF, ISO 2631-1 weighted comfort
values and heave VDV, working space, road holding, actuator effort. Rows no label has
are left out."""

MISSING = "—"
NOT_AVAILABLE = "n/a"


def change_percent(value: float | None, reference: float | None) -> float | None:
    """``(value - reference) / reference * 100``; 0 if both are 0; None if undefined.

    Examples
    --------
    >>> change_percent(0.75, 1.0)
    -25.0
    >>> change_percent(1.0, 0.0) is None
    True
    """
    if value is None or reference is None:
        return None
    value, reference = float(value), float(reference)
    if not (math.isfinite(value) and math.isfinite(reference)):
        return None
    if reference == 0.0:
        return 0.0 if value == 0.0 else None
    return (value - reference) / reference * 100.0


def _number(value: float | None) -> str:
    if value is None:
        return MISSING
    value = float(value)
    return f"{value:.4g}" if math.isfinite(value) else NOT_AVAILABLE


def _percent(value: float | None, reference: float | None) -> str:
    if value is None or reference is None:
        return MISSING
    p = change_percent(value, reference)
    return NOT_AVAILABLE if p is None else f"{p:+.1f} %"


def _cell(text: object) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _select_keys(metrics: Mapping[str, Mapping[str, float]], keys: Sequence[str] | str | None) -> list[str]:
    present = set().union(*(m.keys() for m in metrics.values()))
    if keys is None:
        return [k for k in REPORT_KEYS if k in present]
    if isinstance(keys, str):
        if keys != "all":
            raise ValueError(f"keys must be None, 'all' or a sequence of metric names, got {keys!r}")
        known = [k for k in METRIC_DESCRIPTIONS if k in present]
        return known + sorted(present - set(known))
    return list(keys)


def metrics_table_markdown(metrics: Mapping[str, Mapping[str, float]],
                           keys: Sequence[str] | str | None = None) -> str:
    """The metrics of several runs as a Markdown table (see the module docstring).

    Parameters
    ----------
    metrics : dict of str to dict of str to float
        Label -> :func:`harness.metrics.ride_metrics` output; the first label is the
        reference of the change columns.
    keys : sequence of str, ``"all"`` or None
        Rows, in order. None: :data:`REPORT_KEYS` that any label has; ``"all"``: every
        key any label has, in the order of :data:`harness.metrics.METRIC_DESCRIPTIONS`.

    Returns
    -------
    str
        The table, ending in a newline.

    Examples
    --------
    >>> print(metrics_table_markdown({"passive": {"rms_z5": 0.01}, "active": {"rms_z5": 0.008}}))
    | metric | unit | passive | active | active change % | description |
    |---|---|---:|---:|---:|---|
    | `rms_z5` | m | 0.01 | 0.008 | -20.0 % | RMS displacement z5, body heave |
    <BLANKLINE>
    """
    if not metrics:
        raise ValueError("no metrics to tabulate")
    labels = list(metrics)
    ref, others = labels[0], labels[1:]
    header = ["metric", "unit", *labels, *(f"{label} change %" for label in others), "description"]
    align = ["---", "---", *(["---:"] * (len(labels) + len(others))), "---"]
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "|".join(align) + "|"]
    for key in _select_keys(metrics, keys):
        unit, description = METRIC_DESCRIPTIONS.get(key, ("", ""))
        values = [metrics[label].get(key) for label in labels]
        changes = [_percent(metrics[label].get(key), metrics[ref].get(key)) for label in others]
        row = [f"`{key}`", unit, *(_number(v) for v in values), *changes, description]
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def _fence(text: str) -> str:
    """A backtick fence longer than any run of backticks in `text`."""
    longest, run = 0, 0
    for ch in text:
        run = run + 1 if ch == "`" else 0
        longest = max(longest, run)
    return "`" * max(3, longest + 1)


def _link(figure: Path, folder: Path) -> str:
    try:
        rel = os.path.relpath(figure.resolve(), folder.resolve())
    except ValueError:  # another drive on Windows
        return figure.resolve().as_uri()
    return quote(Path(rel).as_posix())


def write_report(folder: str | os.PathLike, scenario_name: str, scenario_text: str,
                 metrics: Mapping[str, Mapping[str, float]], figures: Iterable[str | os.PathLike],
                 notes: Iterable[str] = (), *, keys: Sequence[str] | str | None = None) -> Path:
    """Write ``<folder>/report.md``: header, scenario, metrics table, figures, notes.

    Parameters
    ----------
    folder : path
        Run folder (created if missing); figure links are relative to it.
    scenario_name : str
        Shown in the title.
    scenario_text : str
        The scenario file's text, shown as a fenced TOML block.
    metrics : dict of str to dict of str to float
        Label -> metrics; the first label is the reference (see :func:`metrics_table_markdown`).
    figures : iterable of path
        PNG files to embed, in order; captioned from :data:`harness.plots.FIGURE_TITLES`
        (or the file name).
    notes : iterable of str
        Bullet points at the end (settle time, warnings, ...).
    keys : sequence of str, ``"all"`` or None
        Table rows, see :func:`metrics_table_markdown`.

    Returns
    -------
    Path
        The report file, written atomically (temporary file, then :func:`os.replace`).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    labels = list(metrics)
    fence = _fence(scenario_text)
    parts = [
        f"# fullcar report — {scenario_name}",
        "",
        f"Runs: {', '.join(f'`{label}`' for label in labels)}. "
        + (f"Change columns: (run − `{labels[0]}`) / `{labels[0]}` × 100."
           if len(labels) > 1 else ""),
        "",
        "## Scenario",
        "",
        f"{fence}toml",
        scenario_text.rstrip("\n"),
        fence,
        "",
        "## Metrics",
        "",
        metrics_table_markdown(metrics, keys).rstrip("\n"),
        "",
    ]
    figures = [Path(f) for f in figures]
    if figures:
        parts += ["## Figures", ""]
        for figure in figures:
            title = FIGURE_TITLES.get(figure.stem, figure.stem)
            parts += [f"### {title}", "", f"![{title}]({_link(figure, folder)})", ""]
    notes = [str(n) for n in notes]
    if notes:
        parts += ["## Notes", "", *(f"- {n}" for n in notes), ""]
    return atomic_write_text(folder / "report.md", "\n".join(parts))
