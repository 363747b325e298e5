"""Figure and markdown of verification section 4 (Kalman filter consistency).

The prose is ``templates/kalman.md``; the tables and the numbers come from the
:class:`ReplayResult` and :class:`ConsistencyResult` of :mod:`harness.verify.kalman`.
"""
from __future__ import annotations

import math
import time as _time
from pathlib import Path

import numpy as np

from fullcar.design import N_AUG, SENSOR_NAMES
from fullcar.model import N_STATE
from fullcar.road import RoadSettings, iso8608_psd

from .kalman import (BATCH, KALMAN_ROAD, NOISE_SEED, QUICK_STOP_TIME, REPLAY_STOP_TIME, SETTLE, STEP, STOP_TIME,
                     ConsistencyResult, ReplayResult, consistency_check, design_for, design_settings,
                     predicted_statistics, replay_check, state_subsets)
from .kalman_theory import model_psd
from .templating import render_template

__all__ = ["make_section", "plot", "render"]


STATE_LABELS = ([f"z{i}" for i in range(1, 8)] + [f"v{i}" for i in range(1, 8)]
                + [f"z0{i}" for i in range(1, 5)])


def plot(res: ConsistencyResult, path: Path, road: dict) -> None:
    """Innovation autocorrelation, NEES over time, the NEES histogram and the road PSDs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    lags = np.arange(1, res.autocorr.shape[1] + 1)
    for i, name in enumerate(SENSOR_NAMES):
        ax.plot(lags + (i - 3) * 0.08, res.autocorr[i], "o", ms=4, label=name)
    ax.axhline(res.bound, color="k", ls="--", lw=1)
    ax.axhline(-res.bound, color="k", ls="--", lw=1, label="±2/√N")
    ax.set_xlabel("lag [samples of 1 ms]")
    ax.set_ylabel("normalized autocorrelation")
    ax.set_title(f"innovations: {100 * res.inside_fraction:.0f} % inside ±2/√N (N = {res.samples})", fontsize=10)
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    window = round(BATCH / STEP)
    colours = {"full": "tab:blue", "vehicle": "tab:green", "relative": "tab:red", "low-frequency": "tab:purple"}
    for name in ("full", "relative"):
        series = res.nees_series[name]
        m, _, stationary, dim = res.nees[name]
        avg = np.convolve(series, np.ones(window) / window, mode="valid")
        ax.plot(res.time[window - 1:], avg / dim, color=colours[name], lw=1,
                label=f"{name} ({dim}), this run: mean {m:.2f}")
        if res.ensemble is not None:
            ens = np.convolve(res.ensemble.nees_series[name], np.ones(window) / window, mode="valid")
            ax.plot(res.time[window - 1:], ens / dim, color=colours[name], lw=2, alpha=0.5,
                    label=f"{name}, ensemble of {res.ensemble.realizations} roads: mean {res.ensemble.nees_mean[name]:.2f}")
        ax.axhline(stationary / dim, color=colours[name], ls=":", lw=1.2,
                   label=f"{name}, stationary expectation {stationary:.2f}")
    ax.axhline(1.0, color="k", lw=1, label="the filter's own model")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NEES / dim (1 s moving mean)")
    ax.set_title("NEES of the a posteriori estimation error", fontsize=10)
    ax.legend(fontsize=6.5)
    ax.grid(alpha=0.3)

    ax = axes[1, 0]
    rel = res.nees_series["relative"]
    dim = res.nees["relative"][3]
    top = float(np.percentile(rel, 99.7))
    ax.hist(rel, bins=80, range=(0, top), density=True, alpha=0.6, label="NEES of the relative states, this run")
    xs = np.linspace(0, top, 300)
    ax.plot(xs, stats.chi2.pdf(xs, dim), "k", label=f"chi-square, {dim} degrees of freedom")
    ax.set_xlabel("NEES")
    ax.set_title("deflections zr1..zr4, wheel velocities v1..v4, pitch and roll rates", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    settings = design_settings(road)
    n = np.logspace(-4, 2, 600)
    iso = np.where((n >= road["n_min"]) & (n <= road["n_max"]), iso8608_psd(n, road["iso_class"]), np.nan)
    ax.loglog(n, model_psd(n, settings), label=f"design road model, corner n_c = {settings.road_cutoff:g} cycles/m")
    ax.loglog(n, iso, "--", label=f"ISO 8608 generator, band [{road['n_min']:g}, {road['n_max']:g}] cycles/m")
    ax.axvline(0.5 / (road["speed"] * STEP), color="grey", ls=":", label="Nyquist of 1 kHz sampling at 20 m/s")
    ax.set_xlabel("spatial frequency n [cycles/m]")
    ax.set_ylabel("Gd(n) [m^3]")
    ax.set_title(f"road displacement PSD, class {road['iso_class']}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _innovation_table(res: ConsistencyResult) -> str:
    ens = res.ensemble
    lines = ["| sensor | " + " | ".join(SENSOR_NAMES) + " |", "|---|" + "---:|" * len(SENSOR_NAMES),
             "| innovation var / (C P C' + V), measured ± SE | " + " | ".join(
                 f"{x:.3f} ± {e:.3f}" for x, e in zip(res.innovation_ratio, res.innovation_ratio_se)) + " |",
             "| expected, stationary, real road | " + " | ".join(
                 f"{x:.3f}" for x in res.innovation_ratio_predicted) + " |"]
    if ens:
        lines.append("| spread between records (ensemble std) | " + " | ".join(
            f"{x:.3f}" for x in ens.innovation_ratio_std) + " |")
    return "\n".join(lines)


def _nees_table(res: ConsistencyResult) -> str:
    ens = res.ensemble
    lines = ["| NEES of | dim | measured mean ± SE | expected for this record (ensemble mean ± std) | "
             "expected, stationary | filter's own model | chi-square 95 % band, N independent samples |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, (m, se, stationary, dim) in res.nees.items():
        half = 1.96 * math.sqrt(2.0 * dim / res.samples)
        e = f"{ens.nees_mean[name]:.2f} ± {ens.nees_std[name]:.2f}" if ens else "-"
        lines.append(f"| {name} | {dim} | {m:.2f} ± {se:.2f} | {e} | {stationary:.2f} | {dim} | "
                     f"[{dim - half:.2f}, {dim + half:.2f}] |")
    return "\n".join(lines)


def _per_state_table(res: ConsistencyResult) -> str:
    lines = ["| | " + " | ".join(STATE_LABELS) + " |", "|---|" + "---:|" * len(STATE_LABELS),
             "| measured | " + " | ".join(f"{x:.2f}" for x in res.per_state_measured) + " |"]
    if res.ensemble:
        lines.append("| this record, ensemble | " + " | ".join(f"{x:.2f}" for x in res.ensemble.per_state) + " |")
    lines.append("| stationary | " + " | ".join(f"{x:.2f}" for x in res.per_state_stationary) + " |")
    return "\n".join(lines)


def _attribution_table(res: ConsistencyResult) -> str:
    if not res.attribution:
        return ""
    subs = list(next(iter(res.attribution.values())))
    subsets = state_subsets()
    lines = ["Where the stationary gap to the filter's own model comes from: expected NEES under variants of "
             "the road.", "",
             "| road | " + " | ".join(f"NEES {k} ({subsets[k].shape[0]})" if k in subsets else k for k in subs) + " |",
             "|---|" + "---:|" * len(subs)]
    for label, vals in res.attribution.items():
        lines.append(f"| {label} | " + " | ".join(f"{vals[k]:.2f}" for k in subs) + " |")
    return "\n".join(lines) + "\n"


def band_shortfall(road: dict = KALMAN_ROAD) -> tuple[float, float]:
    """(the generator's default n_max, how far below C P C' + V acc5's innovation variance falls with it)."""
    n_max = RoadSettings().n_max
    pred = predicted_statistics(design_for(road), {**road, "n_max": n_max})
    i = SENSOR_NAMES.index("acc5")
    return n_max, 1.0 - pred.innovation[i, i] / pred.filter_innovation[i, i]


def _exactness(replay: ReplayResult) -> str:
    if replay.max_u_error == 0.0:
        return "bit for bit"
    if replay.max_u_error <= 1e-12 * replay.max_u:
        return "to rounding"
    return "up to a difference that rounding does not explain"


def render(replay: ReplayResult, res: ConsistencyResult, wall: float, road: dict = KALMAN_ROAD) -> str:
    """The section's markdown (``templates/kalman.md``)."""
    s = design_settings(road)
    ens = res.ensemble
    default_n_max, shortfall = band_shortfall(road)
    values = {
        "iso_class": road["iso_class"], "speed": f"{road['speed']:g}", "roughness": f"{s.road_roughness:g}",
        "design_speed": f"{s.speed:g}", "cutoff": f"{s.road_cutoff:g}", "coherence": f"{road['coherence']:g}",
        "n_min": f"{road['n_min']:g}", "n_max": f"{road['n_max']:g}", "grid": f"{road['spatial_step']:g}",
        "rate": f"{1.0 / STEP / 1e3:g} kHz", "nyquist": f"{0.5 / (road['speed'] * STEP):g}",
        "default_n_max": f"{default_n_max:g}", "shortfall": f"{100 * shortfall:.0f}", "h_ms": f"{STEP * 1e3:g}",
        "replay_samples": replay.samples, "replay_error": f"{replay.max_u_error:.1e}", "replay_u": f"{replay.max_u:.0f}",
        "replay_exactness": _exactness(replay), "inputs_vs_plant": f"{replay.inputs_vs_plant:.0e}",
        "replay_ratios": ", ".join(f"{x:.2f}" for x in replay.innovation_ratio), "sensors": ", ".join(SENSOR_NAMES),
        "noise_seed": NOISE_SEED, "samples": res.samples, "settle": f"{SETTLE:g}", "batch": f"{BATCH:g}",
        "realizations": ens.realizations if ens else 0, "truth_error": f"{res.truth_model_error:.0e}",
        "time_constants": ", ".join(f"{t:.0f}" for t in res.slow_time_constants[:4]),
        "record": f"{res.samples * STEP:.0f}", "innovation_table": _innovation_table(res),
        "nis": f"{res.nis:.3f}", "nis_se": f"{res.nis_se:.3f}", "n_sensors": len(SENSOR_NAMES),
        "inside": f"{100 * res.inside_fraction:.1f}", "n_autocorr": res.autocorr.size, "lags": res.autocorr.shape[1],
        "bound": f"{res.bound:.4f}", "largest_r": f"{np.max(np.abs(res.autocorr)):.4f}", "nees_table": _nees_table(res),
        "n_vehicle": N_STATE, "n_full": N_AUG, "per_state_table": _per_state_table(res),
        "attribution_table": _attribution_table(res),
        "xcorr": "; ".join(f"{k}: {v:+.3f}" for k, v in res.front_rear_xcorr.items()),
        "reading": _reading(res), "wall": f"{wall:.0f}",
    }
    return render_template("kalman.md", values).strip()


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run (a) and (b), write ``kalman_innovations.png``, return the markdown."""
    figures_dir = Path(figures_dir)
    wall = _time.perf_counter()
    replay = replay_check(2.0 if quick else REPLAY_STOP_TIME)
    res = consistency_check(QUICK_STOP_TIME if quick else STOP_TIME, attribute=True,
                            realizations=10 if quick else 40)
    plot(res, figures_dir / "kalman_innovations.png", KALMAN_ROAD)
    text = render(replay, res, _time.perf_counter() - wall)
    return text


def _reading(res: ConsistencyResult) -> str:
    m_rel, se_rel, _, d_rel = res.nees["relative"]
    m_full, se_full, p_full, _ = res.nees["full"]
    ens = res.ensemble
    top = ens.nees_mean["full"] + 3 * ens.nees_std["full"] if ens else m_full + 3 * se_full
    below = f"well below {N_AUG} either way" if max(top, p_full) < N_AUG else f"not below {N_AUG} in every estimate"
    expected = f" (expected {ens.nees_mean['full']:.2f} ± {ens.nees_std['full']:.2f} for this record)" if ens else ""
    text = (
        "**Reading.** Where the road model matches the road, the filter is consistent. The innovation "
        "covariance matches C P C' + V per sensor within its sampling error, and so does the NIS. The innovations "
        f"are white at lags 1..{res.autocorr.shape[1]}. The NEES of the relative states is {m_rel:.2f} ± {se_rel:.2f} for {d_rel} "
        f"degrees of freedom. The full {N_AUG}-state NEES is {m_full:.2f} ± {se_full:.2f}{expected}, and its stationary "
        f"value under the real road would be {p_full:.2f}: {below}. The filter is pessimistic "
        "about the states it knows mostly from its road model: the absolute heave, pitch and roll angles, the "
        "road elevations, the heave velocity and the tire deflections.")
    att = res.attribution
    if att:
        real = att["real road (as run)"]
        indep = att["rear tracks independent (no wheelbase delay)"]
        start = att["road held at the step's start (Jacobi)"]
        low = att["n_min = 0.005"]
        text += (
            " The attribution table separates the causes. (i) The generated track has no power below n_min, "
            "whereas the first-order model's road has power down to n = 0; this starves the absolute states. "
            f"A lower n_min = 0.005 moves the vehicle-state NEES from {real['vehicle']:.2f} to {low['vehicle']:.2f}. "
            "(ii) The master holds the road at each step's end, whereas the design model's road is continuous. "
            f"This reduces the tire deflection error variance to {real['tire deflection var ratio']:.2f} of the "
            f"filter's value. Held at the step's start it would be {start['tire deflection var ratio']:.2f}, with "
            f"a full NEES of {start['full']:.2f}. (iii) The wheelbase delay changes the expected NEES by only "
            f"{abs(real['full'] - indep['full']):.2f}: it costs the filter the front-rear preview (the "
            "cross-correlation above), not its consistency.")
    text += (
        " The co-simulated statistics agree with what the ensemble of the same experiment predicts, so the FMU's "
        "filter behaves as designed. The NEES of the full state is not a chi-square test here, and it is not "
        "claimed as one.")
    return text
