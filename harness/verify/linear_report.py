"""Figures and markdown of verification section 3 (linear theory), from a :class:`LinearStudy`.

The prose is ``templates/linear_theory.md``. The document states its own acceptance
criteria (:data:`CRITERIA`) and whether the runs meet them; the tests in
``tests/verification/test_linear_theory.py`` hold their own tolerances.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fullcar.params import VehicleParams

from harness.run import ensure_fmus

from .linear_checks import CovarianceCheck, FrequencyPoint, LinearSettings, LinearStudy, frequency_point, run_study
from .linear_theory import (CONTROLLERS, COV_SETTLE, NOISE_BANDWIDTH, NOISE_RMS, SETTLE_TRANSIENT, SINE_AMPLITUDE,
                            SPEED, SPREAD_SEEDS, STEP, continuous_plant, heave_response, modes, road_variance,
                            standard_loop)
from .templating import render_template

__all__ = ["CRITERIA", "Criteria", "figure_covariance", "figure_frequency_response", "make_section", "render"]


@dataclass(frozen=True)
class Criteria:
    """What the document calls a pass (the reasoning is in :mod:`harness.verify.linear_theory`)."""

    sampled: float = 1e-6  # relative complex error of acc5 against the exact sampled theory
    gain: float = 2e-3  # |gain / continuous gain - 1| with the hold, f <= 15 Hz, h = 1 ms
    phase: float = 0.1  # [deg] |phase - continuous phase - 180 f h| (the hold's lead removed)
    sigmas: float = 3.0  # stochastic check: |var / theory - 1| <= sigmas * sigma
    periodic: float = 1e-4  # periodic steady state of the recorded road against co-simulation


CRITERIA = Criteria()


_COLORS = {"passive": "tab:blue", "lqg": "tab:red"}
_LABELS = {"passive": "passive", "lqg": "active (LQG)"}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def figure_frequency_response(points: Sequence[FrequencyPoint], p: VehicleParams = VehicleParams(),
                              step: float = STEP) -> Figure:
    """Gain, phase and error of acc5 / z0: theory lines, co-simulation markers."""
    f = np.logspace(np.log10(0.3), np.log10(25.0), 600)
    fig = Figure(figsize=(8.0, 8.5))
    ax_g, ax_p, ax_e = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.6]})
    cont = heave_response(continuous_plant(p), f)
    ax_g.loglog(f, np.abs(cont), color="0.3", lw=2.5, alpha=0.5, label="passive, continuous theory $H_c(j\\omega)$")
    ax_p.semilogx(f, np.degrees(np.angle(cont)), color="0.3", lw=2.5, alpha=0.5)
    for ctrl in CONTROLLERS:
        pts = [q for q in points if q.controller == ctrl and math.isclose(q.step, step)]
        if not pts:
            continue
        hd = heave_response(standard_loop(ctrl, step), f)
        c = _COLORS[ctrl]
        ax_g.loglog(f, np.abs(hd), color=c, lw=1.2,
                    label=f"{_LABELS[ctrl]}, sampled-data theory $H_d(e^{{j\\omega h}})$")
        ax_p.semilogx(f, np.degrees(np.angle(hd)), color=c, lw=1.2)
        fq = np.array([q.frequency for q in pts])
        meas = np.array([q.measured for q in pts])
        ax_g.loglog(fq, np.abs(meas), "o", mfc="none", color=c, ms=8, mew=1.5, label=f"{_LABELS[ctrl]}, co-simulation")
        ax_p.semilogx(fq, np.degrees(np.angle(meas)), "o", mfc="none", color=c, ms=8, mew=1.5)
        ax_e.semilogx(fq, [q.error_sampled for q in pts], "o-", color=c, ms=5,
                      label=f"{_LABELS[ctrl]}: |co-sim − $H_d$| / |$H_d$|")
        if ctrl == "passive":
            ax_e.semilogx(fq, [abs(q.measured - q.continuous) / abs(q.continuous) for q in pts], "s--", color=c,
                          mfc="none", ms=5, label="passive: |co-sim − $H_c$| / |$H_c$| (hold)")
    ax_e.set_yscale("log")
    ax_e.axhline(CRITERIA.sampled, color="k", ls=":", lw=1)
    ax_g.set_ylabel("|acc5 / z0|  [(m/s²)/m]")
    ax_p.set_ylabel("phase [deg]")
    ax_e.set_ylabel("relative error")
    ax_e.set_xlabel("frequency [Hz]")
    ax_g.set_title(f"Linear plant, heave road (all wheels in phase) → body acceleration; h = {step * 1e3:g} ms")
    ax_g.legend(fontsize=8, loc="lower right")
    ax_e.legend(fontsize=7, loc="center left")
    for ax in (ax_g, ax_p, ax_e):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def figure_covariance(checks: Sequence[CovarianceCheck]) -> Figure:
    """Top: rms of co-simulation relative to theory with the 3-sigma sampling band and the seed spread.
    Bottom: the sharp check, co-simulated variance against the periodic steady state of the recorded road."""
    fig = Figure(figsize=(9.0, 7.0))
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.6]})
    signals = max((c.signals for c in checks), key=len) if checks else ()
    labels = [s.short for s in signals]
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(checks))
    for i, chk in enumerate(checks):
        idx = [labels.index(s.short) for s in chk.signals]
        xs = x[idx] + (i - (len(checks) - 1) / 2) * width
        c = _COLORS[chk.controller]
        # rms relative deviation is about half the variance's
        ax.bar(xs, np.sqrt(chk.ratio) - 1.0, width * 0.85, color=c, alpha=0.75,
               label=f"{_LABELS[chk.controller]}: rms co-sim / rms theory − 1 ({chk.window:g} s)")
        ax.errorbar(xs, np.zeros_like(xs), yerr=CRITERIA.sigmas * chk.sigma / 2.0, fmt="none", ecolor="k", capsize=4,
                    lw=1, label=f"±{CRITERIA.sigmas:g}σ bound (tolerance)" if i == 0 else None)
        ax.errorbar(xs, np.zeros_like(xs), yerr=chk.spread / 2.0, fmt="none", ecolor="0.55", capsize=0, lw=5,
                    alpha=0.6, label=f"±1 std over {SPREAD_SEEDS} road seeds" if i == 0 else None)
        ax2.semilogy(xs, np.maximum(chk.periodic_error, 1e-16), "o", color=c, label=_LABELS[chk.controller])
    ax.axhline(0.0, color="k", lw=0.8)
    ax2.axhline(CRITERIA.periodic, color="k", ls=":", lw=1, label="tolerance")
    ax2.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("relative rms difference")
    ax2.set_ylabel("|var / var_periodic − 1|")
    ax.set_title("Stationary covariance, band-limited white-noise road: co-simulation vs theory", fontsize=10)
    ax2.set_title("co-simulation vs theory on the recorded road (periodic steady state)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax2.legend(fontsize=7, loc="upper right")
    for a_ in (ax, ax2):
        a_.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def _fr_table(points: Sequence[FrequencyPoint]) -> str:
    lines = ["| loop | f [Hz] | gain co-sim | gain sampled theory | phase co-sim [deg] | phase theory [deg] "
             "| \\|error\\| vs sampled | settle / window [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for q in points:
        lines.append(f"| {_LABELS[q.controller]} | {q.frequency:g} | {abs(q.measured):.5g} | {abs(q.sampled):.5g} "
                     f"| {np.degrees(np.angle(q.measured)):.3f} | {np.degrees(np.angle(q.sampled)):.3f} "
                     f"| {q.error_sampled:.1e} | {q.settle:.2f} / {q.window:.2f} |")
    return "\n".join(lines)


def _hold_table(points: Sequence[FrequencyPoint]) -> str:
    lines = ["| h [ms] | f [Hz] | gain co-sim / continuous − 1 | phase co-sim − continuous [deg] "
             "| hold lead 180 f h [deg] "
             "| difference [deg] |",
             "|---|---|---|---|---|---|"]
    for q in points:
        if q.continuous is None:
            continue
        lines.append(f"| {q.step * 1e3:g} | {q.frequency:g} | {q.gain_ratio_continuous - 1:+.2e} "
                     f"| {q.phase_lead_continuous:+.4f} | {q.hold_lead:.4f} "
                     f"| {q.phase_lead_continuous - q.hold_lead:+.4f} |")
    return "\n".join(lines)


def _cov_table(chk: CovarianceCheck) -> str:
    lines = [f"**{_LABELS[chk.controller]}** ({chk.window:g} s window after {chk.settle:g} s; realized rms of "
             f"z01 {chk.road_rms * 1e3:.4f} mm; {chk.saturated} saturated samples; "
             f"co-simulation {chk.wall_time:.1f} s wall)\n",
             "| signal | rms co-sim | rms theory | rms, continuous plant | rms, white-noise Lyapunov "
             "| var ratio − 1 | σ bound | z = (ratio − 1)/σ | seed spread / σ | periodic steady state \\|Δvar\\| |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for i, s in enumerate(chk.signals):
        d = s.display
        rms = [math.sqrt(v) * d if np.isfinite(v) else v
               for v in (chk.measured[i], chk.theory[i], chk.continuous[i], chk.white_lyapunov[i])]
        lines.append(f"| {s.label} [{s.display_unit}] | {rms[0]:.5g} | {rms[1]:.5g} | {_fmt(rms[2], 5)} "
                     f"| {_fmt(rms[3], 5)} | {chk.ratio[i] - 1:+.4f} | {chk.sigma[i]:.4f} | {chk.z_score[i]:+.2f} "
                     f"| {_fmt(chk.spread[i] / chk.sigma[i], 2)} | {chk.periodic_error[i]:.1e} |")
    return "\n".join(lines)


def _verdict(ok: bool) -> str:
    return "**pass**" if ok else "**FAIL**"


def _default(fn, name: str):
    """A keyword default of ``fn`` (so the prose states what the code does)."""
    import inspect

    return inspect.signature(fn).parameters[name].default


def render(study: LinearStudy, criteria: Criteria = CRITERIA) -> str:
    """The section's markdown (``templates/linear_theory.md``)."""
    points, half, checks, s = study.points, study.half_step, study.checks, study.settings
    lqg = standard_loop("lqg")
    slow = [m for m in modes(lqg) if m.time_constant > 1.0]
    fr_ok = all(q.error_sampled <= criteria.sampled and q.saturated == 0 for q in points)
    hold_pts = [q for q in points + half if q.continuous is not None]
    hold_ok = all(abs(q.gain_ratio_continuous - 1) <= criteria.gain
                  and abs(q.phase_lead_continuous - q.hold_lead) <= criteria.phase for q in hold_pts)
    cov_ok = all(bool(np.all(np.abs(c.ratio - 1.0) <= criteria.sigmas * c.sigma)) for c in checks)
    per_ok = all(np.all(c.periodic_error <= criteria.periodic) and c.saturated == 0 for c in checks)
    g = NOISE_RMS**2 / NOISE_BANDWIDTH
    values = {
        "h_ms": f"{STEP * 1e3:g}", "speed": f"{SPEED:g}",
        "quick_note": (f"*Quick run: {len(s.frequencies)} frequencies, {s.window:g} s covariance windows.*"
                       if s.quick else ""),
        "nyquist": f"{0.5 / STEP:g}", "rate": f"{1.0 / STEP / 1e3:g} kHz", "lqg_states": lqg.nstates,
        "amplitude": f"{SINE_AMPLITUDE * 1e3:g}", "transient": f"{SETTLE_TRANSIENT:g}",
        "min_periods": _default(frequency_point, "min_periods"), "min_window": f"{_default(frequency_point, 'min_window'):g}",
        "fr_table": _fr_table(points), "tol_sampled": f"{criteria.sampled:g}",
        "worst_fr": f"{max(q.error_sampled for q in points):.1e}", "fr_verdict": _verdict(fr_ok),
        "tol_gain": f"{criteria.gain:g}", "tol_phase": f"{criteria.phase:g}", "hold_verdict": _verdict(hold_ok),
        "hold_table": _hold_table(hold_pts), "slow_modes": ", ".join(f"{m.time_constant:.3g} s" for m in slow),
        "slow_residue": f"{max(m.residue for m in slow):.1e}", "noise_rms": f"{NOISE_RMS * 1e3:g}",
        "bandwidth": f"{NOISE_BANDWIDTH:g}", "psd": f"{g:.3g}", "psd_half": f"{g / 2:.3g}",
        "simpson_points": _default(road_variance, "points"), "spread_seeds": SPREAD_SEEDS,
        "spread_ratio": f"{max(float(np.nanmax(c.spread / c.sigma)) for c in checks):.2f}",
        "sigmas": f"{criteria.sigmas:g}", "worst_z": f"{max(float(np.max(np.abs(c.z_score))) for c in checks):.2f}",
        "cov_verdict": _verdict(cov_ok), "tol_periodic": f"{criteria.periodic:g}",
        "worst_per": f"{max(float(np.max(c.periodic_error)) for c in checks):.1e}", "per_verdict": _verdict(per_ok),
        "cov_tables": "\n\n".join(_cov_table(c) for c in checks), "runtime": f"{study.wall_time:.0f}",
        "sine_runs": len(points) + len(half), "noise_runs": len(checks),
        "noise_seconds": f"{COV_SETTLE + s.window:g}",
    }
    return render_template("linear_theory.md", values)


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the checks, write ``linear_frequency_response.png`` and ``linear_covariance.png``, return markdown.

    ``quick``: frequencies 1, 5, 10 Hz, one hold run, 20 s covariance windows (about 1 min);
    otherwise the full grid and 200 s windows (about 4 min).
    """
    figures_dir = Path(figures_dir)
    ensure_fmus()
    study = run_study(LinearSettings.quick_run() if quick else LinearSettings(), CONTROLLERS)
    _save(figure_frequency_response(study.points), figures_dir / "linear_frequency_response.png")
    _save(figure_covariance(study.checks), figures_dir / "linear_covariance.png")
    return render(study)
