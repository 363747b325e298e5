"""Figures of one or more runs, as PNG files.

Each ``plot_*`` function takes results (or metrics) and an output folder, writes PNG
file(s) and returns their path(s). Each has a ``figure_*`` twin that builds the
:class:`matplotlib.figure.Figure` without saving it (what the tests inspect). Figures
are drawn on the Agg canvas directly, without :mod:`matplotlib.pyplot`: no GUI backend,
no global figure registry to leak into, nothing to close, safe in worker threads.

Results are dicts ``label -> structured array`` as the master returns them (fields
``"time"`` and ``"<component>.<variable>"``). The first label is the reference (the
paper's passive suspension): drawn dashed, the others solid, each in its own colour.
Lengths are drawn in mm and angles in mrad, for readable tick labels.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from harness import metrics as _metrics
from harness.results import ResultsFormatError

__all__ = [
    "BAR_KEYS",
    "DOF_FIGURES",
    "FIGURE_TITLES",
    "figure_acceleration_psd",
    "figure_dof",
    "figure_metrics_bars",
    "figure_tradeoff",
    "plot_acceleration_psd",
    "plot_dofs",
    "plot_metrics_bars",
    "plot_tradeoff",
    "tradeoff_point",
]

_DPI = 120
_SIZE = (8.0, 4.5)  # inches

DOF_FIGURES: dict[int, tuple[int, str]] = {
    1: (4, "front-left wheel displacement"),
    2: (5, "front-right wheel displacement"),
    3: (6, "rear-left wheel displacement"),
    4: (7, "rear-right wheel displacement"),
    5: (8, "body heave displacement"),
    6: (9, "body pitch angle"),
    7: (10, "body roll angle"),
}
"""DOF i -> (the paper's figure number, what z_i is). The paper captions Figure 5 "z7";
between Figure 4 (z1) and Figure 6 (z3), with z7 again in Figure 10, it is z2."""

# Unit of a plant variable (by name stem) and how it is displayed: (scale, unit shown).
_DISPLAY = {
    "m": (1e3, "mm"),
    "rad": (1e3, "mrad"),
    "m/s": (1.0, "m/s"),
    "rad/s": (1.0, "rad/s"),
    "m/s^2": (1.0, "m/s²"),
    "rad/s^2": (1.0, "rad/s²"),
    "N": (1.0, "N"),
}

BAR_KEYS: tuple[str, ...] = (
    "wrms_heave_wk", "wrms_pitch_we", "wrms_roll_we", "vdv_heave_wk",
    "rms_z5", "rms_z6", "rms_z7", "peak_zr_max", "load_ratio_max",
)
"""Default metrics of :func:`plot_metrics_bars`: comfort, body motion, working space,
road holding. Actuator metrics are left out: they are 0 for a passive reference."""

_TRADEOFF_X = "weighted RMS heave acceleration a_w (ISO 2631-1 Wk) [m/s²]"
_TRADEOFF_Y = "dynamic tire load ratio RMS(Ft)/static load, worst corner [-]"

FIGURE_TITLES: dict[str, str] = {
    **{f"fig{n:02d}_z{i}": f"Figure {n} — z{i} {what}" for i, (n, what) in DOF_FIGURES.items()},
    "psd_acc5": "Body heave acceleration PSD",
    "metrics_bars": "Key metrics relative to the reference",
    "tradeoff": "Comfort vs road holding",
}
"""Stem of each file this module writes -> its title (the report's captions)."""


# -------------------------------------------------------------------------- helpers


def _variable_unit(variable: str) -> str:
    """SI unit of a plant variable such as ``plant.acc5`` from its name, '' if unknown."""
    short = variable.rsplit(".", 1)[-1]
    stem = short.rstrip("0123456789")
    index = short[len(stem):]
    angular = index in ("6", "7") and stem in ("z", "v", "acc")
    table = {"z": "m", "zr": "m", "v": "m/s", "vr": "m/s", "acc": "m/s^2", "Ft": "N", "u": "N"}
    unit = table.get(stem, "")
    if angular:
        unit = unit.replace("m", "rad", 1)
    return unit


def _column(result: np.ndarray, name: str, label: str) -> np.ndarray:
    names = getattr(getattr(result, "dtype", None), "names", None) or ()
    if name not in names:
        raise ResultsFormatError(
            f"result {label!r} has no variable {name!r}; it has {', '.join(names) or 'no fields'}"
        )
    return np.asarray(result[name], dtype=float)


def _check_labels(items: Mapping, what: str) -> list[str]:
    if not items:
        raise ResultsFormatError(f"no {what} to plot")
    return list(items)


def _style(k: int) -> dict:
    """Line style of the k-th label: the reference dashed, the others solid."""
    return {"color": f"C{k % 10}", "linestyle": "--" if k == 0 else "-",
            "linewidth": 1.6 if k == 0 else 1.2}


def _new_figure() -> Figure:
    fig = Figure(figsize=_SIZE, dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    fig.clear()
    return path


# ------------------------------------------------------------------------------ DOFs


def figure_dof(results: Mapping[str, np.ndarray], dof: int, component: str = "plant") -> Figure:
    """One DOF ``z<dof>`` of every run against time, as in the paper's Figures 4-10.

    z1..z5 are drawn in mm, z6 (pitch) and z7 (roll) in mrad. See :func:`plot_dofs`.
    """
    if dof not in DOF_FIGURES:
        raise ValueError(f"dof must be 1..7, got {dof}")
    number, what = DOF_FIGURES[dof]
    variable = f"{component}.z{dof}"
    scale, unit = _DISPLAY[_variable_unit(variable)]
    fig = _new_figure()
    ax = fig.add_subplot()
    for k, label in enumerate(_check_labels(results, "results")):
        t = _column(results[label], "time", label)
        ax.plot(t, scale * _column(results[label], variable, label), label=label, **_style(k))
    ax.set_title(f"Figure {number} — z{dof} {what}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"z{dof} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")
    return fig


def plot_dofs(results: Mapping[str, np.ndarray], folder: str | os.PathLike,
              component: str = "plant") -> list[Path]:
    """The paper's Figures 4-10: one PNG per DOF z1..z7, every run in one plot.

    The first label is drawn dashed (the paper's passive ``---``), the others solid
    (active ``-``), each in its own colour. Files ``fig04_z1.png`` .. ``fig10_z7.png``.
    The paper captions Figure 5 "Displacement of z7 DOF", but it stands between z1
    (Figure 4) and z3 (Figure 6) and z7 follows in Figure 10: it is z2, and is drawn so.

    Parameters
    ----------
    results : dict of str to structured array
        Label -> result with ``"time"`` and ``"<component>.z1"`` .. ``".z7"``.
    folder : path
        Output folder (created if missing).
    component : str
        Name of the plant component in the results. Default ``"plant"``.

    Returns
    -------
    list of Path
        The seven PNG files, z1 first.
    """
    folder = Path(folder)
    paths = []
    for dof, (number, _) in DOF_FIGURES.items():
        fig = figure_dof(results, dof, component)
        paths.append(_save(fig, folder / f"fig{number:02d}_z{dof}.png"))
    return paths


# ------------------------------------------------------------------------------- PSD


def figure_acceleration_psd(results: Mapping[str, np.ndarray], variable: str = "plant.acc5", *,
                            settle_time: float = 0.0, f_max: float | None = 100.0,
                            nperseg: int | None = None) -> Figure:
    """Welch PSD (:func:`harness.metrics.psd`) of `variable` for every run, log-log.

    See :func:`plot_acceleration_psd`.
    """
    unit = _variable_unit(variable)
    shown = _DISPLAY.get(unit, (1.0, unit))[1] if unit.endswith("^2") else unit
    fig = _new_figure()
    ax = fig.add_subplot()
    for k, label in enumerate(_check_labels(results, "results")):
        t = _column(results[label], "time", label)
        x = _column(results[label], variable, label)
        keep = t >= t[0] + settle_time
        f, pxx = _metrics.psd(t[keep], x[keep], nperseg)
        band = f > 0.0
        if f_max is not None:
            band &= f <= f_max
        ax.loglog(f[band], pxx[band], label=label, **_style(k))
    short = variable.rsplit(".", 1)[-1]
    title = FIGURE_TITLES["psd_acc5"] if short == "acc5" else f"PSD of {short}"
    ax.set_title(f"{title} (Welch, Hann, 50 % overlap)")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel(f"PSD of {short} [({shown})²/Hz]" if shown else f"PSD of {short} [1/Hz]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower left")
    return fig


def plot_acceleration_psd(results: Mapping[str, np.ndarray], folder: str | os.PathLike,
                          variable: str = "plant.acc5", *, settle_time: float = 0.0,
                          f_max: float | None = 100.0, nperseg: int | None = None) -> Path:
    """Power spectral density of a body acceleration for every run: ``psd_<variable>.png``.

    Parameters
    ----------
    results : dict of str to structured array
        Label -> result with ``"time"`` and `variable`.
    folder : path
        Output folder.
    variable : str
        Default ``"plant.acc5"``, the body heave acceleration [m/s²].
    settle_time : float
        Seconds at the start left out (a start-up transient). Default 0.
    f_max : float or None
        Highest frequency drawn [Hz]; default 100 Hz, the ISO 2631-1 band limit. ``None``:
        up to the Nyquist frequency.
    nperseg : int, optional
        Welch segment length in samples (frequency resolution ``1/(nperseg*dt)``); default
        that of :func:`harness.metrics.psd` (about 15 segments).

    Returns
    -------
    Path
    """
    fig = figure_acceleration_psd(results, variable, settle_time=settle_time, f_max=f_max,
                                  nperseg=nperseg)
    short = variable.rsplit(".", 1)[-1]
    return _save(fig, Path(folder) / f"psd_{short}.png")


# ---------------------------------------------------------------------- metric bars


def _relative(metrics: Mapping[str, Mapping[str, float]], keys: Sequence[str]
              ) -> tuple[list[str], list[str], dict[str, list[float]]]:
    """Percentages of the reference (first label) per key; keys the reference can't scale are dropped."""
    labels = _check_labels(metrics, "metrics")
    reference = metrics[labels[0]]
    shown, dropped = [], []
    for key in keys:
        ref = reference.get(key)
        if ref is None or not np.isfinite(ref) or ref == 0.0:
            dropped.append(key)
        else:
            shown.append(key)
    percent = {label: [100.0 * metrics[label].get(key, np.nan) / reference[key] for key in shown]
               for label in labels}
    return shown, dropped, percent


def figure_metrics_bars(metrics: Mapping[str, Mapping[str, float]],
                        keys: Sequence[str] | None = None) -> Figure:
    """Grouped bars of metrics in % of the first label. See :func:`plot_metrics_bars`."""
    keys = list(BAR_KEYS if keys is None else keys)
    if not keys:
        raise ValueError("keys must name at least one metric")
    shown, dropped, percent = _relative(metrics, keys)
    labels = list(percent)
    fig = _new_figure()
    ax = fig.add_subplot()
    x = np.arange(len(shown))
    width = 0.8 / len(labels)
    for k, label in enumerate(labels):
        ax.bar(x + (k - (len(labels) - 1) / 2) * width, percent[label], width,
               label=label, color=f"C{k % 10}", hatch="//" if k == 0 else None,
               edgecolor="white" if k == 0 else None)
    ax.axhline(100.0, color="0.3", linewidth=0.8)
    tallest = np.nanmax([100.0, *(v for values in percent.values() for v in values)])
    ax.set_ylim(0.0, 1.2 * tallest)  # room for the legend above the 100 % bars
    ax.set_xticks(x, shown, rotation=30, ha="right")
    ax.set_ylabel(f"% of {labels[0]}")
    ax.set_title(f"{FIGURE_TITLES['metrics_bars']} ({labels[0]} = 100 %)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper center", ncol=min(len(labels), 5))
    if dropped:
        ax.set_xlabel(f"not shown ({labels[0]} is 0 or missing): {', '.join(dropped)}",
                      fontsize=8, color="0.3")
    return fig


def plot_metrics_bars(metrics: Mapping[str, Mapping[str, float]], folder: str | os.PathLike,
                      keys: Sequence[str] | None = None) -> Path:
    """Grouped bar chart of key metrics, each normalised to the first label = 100 %.

    Normalising lets metrics of different units share one axis; the absolute values are
    in the report's table (:func:`harness.report.metrics_table_markdown`). A metric the
    first label has as 0, non-finite or not at all cannot be normalised and is left out
    (listed under the chart). A metric another label lacks leaves a gap.

    Parameters
    ----------
    metrics : dict of str to dict of str to float
        Label -> :func:`harness.metrics.ride_metrics` output.
    folder : path
        Output folder; writes ``metrics_bars.png``.
    keys : sequence of str, optional
        Metrics to show; default :data:`BAR_KEYS`.

    Returns
    -------
    Path
    """
    return _save(figure_metrics_bars(metrics, keys), Path(folder) / "metrics_bars.png")


# ------------------------------------------------------------------------- trade-off


def tradeoff_point(run_metrics: Mapping[str, float]) -> tuple[float, float]:
    """(comfort, road holding) of one run as :func:`plot_tradeoff` labels them by default.

    ``(wrms_heave_wk, load_ratio_max)``: ISO 2631-1 Wk-weighted RMS body heave
    acceleration [m/s²] and the worst corner's RMS dynamic tire load / static load [-].
    """
    return float(run_metrics["wrms_heave_wk"]), float(run_metrics["load_ratio_max"])


def figure_tradeoff(points: Mapping[str, tuple[float, float]],
                    family: Sequence[tuple[float, float]] | None = None, *,
                    family_label: str = "LQR weight family",
                    x_label: str = _TRADEOFF_X, y_label: str = _TRADEOFF_Y) -> Figure:
    """Comfort vs road-holding plane. See :func:`plot_tradeoff`."""
    labels = _check_labels(points, "points")
    fig = _new_figure()
    ax = fig.add_subplot()
    if family:
        fx, fy = np.asarray(family, dtype=float).reshape(-1, 2).T
        # markers only: a weight grid has no natural order to join its points in
        ax.plot(fx, fy, color="0.5", linestyle="none", marker="o", markersize=4, label=family_label)
    markers = "osD^v<>ph*"
    for k, label in enumerate(labels):
        x, y = (float(v) for v in points[label])
        ax.plot([x], [y], linestyle="none", marker=markers[k % len(markers)], markersize=8,
                color=f"C{k % 10}", label=label)
        ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.margins(0.12)  # room for the point labels
    ax.set_title(f"{FIGURE_TITLES['tradeoff']} (lower left is better)")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_tradeoff(points: Mapping[str, tuple[float, float]], folder: str | os.PathLike,
                  family: Sequence[tuple[float, float]] | None = None, *,
                  family_label: str = "LQR weight family",
                  x_label: str = _TRADEOFF_X, y_label: str = _TRADEOFF_Y) -> Path:
    """Each controller as a point in the comfort vs road-holding plane: ``tradeoff.png``.

    Parameters
    ----------
    points : dict of str to (float, float)
        Label -> (comfort, road holding); by default the axes are labelled for
        :func:`tradeoff_point`'s ``(wrms_heave_wk [m/s²], load_ratio_max [-])``. Pass
        `x_label`/`y_label` for other measures (e.g. RMS tire deflection).
    folder : path
        Output folder.
    family : sequence of (float, float), optional
        Points of a design family (e.g. LQR weight sweep), drawn as grey markers.

    Returns
    -------
    Path
    """
    fig = figure_tradeoff(points, family, family_label=family_label, x_label=x_label, y_label=y_label)
    return _save(fig, Path(folder) / "tradeoff.png")
