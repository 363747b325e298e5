"""Markdown and figure of verification section 1 (monolithic reference), from a :class:`MonolithicStudy`.

The prose is ``templates/monolithic.md``; the tables and every number in it come from the
study and :func:`harness.verify.monolithic_study.conclusions`.
"""
from __future__ import annotations

import math
from functools import reduce
from pathlib import Path
from typing import Sequence

import numpy as np

from .monolithic import (ATOL, BUMP_ROAD, COMPARE_INTERVAL, GROUPS, RTOL, STUDY_SAMPLE_PERIOD, Case, CaseResult,
                         group_errors, road_rate_max, shipped_period_cases)
from .monolithic_study import Conclusions, MonolithicStudy, StudySettings, conclusions, run
from .templating import render_template

__all__ = ["make_section", "plot", "render"]

# the prose calls an observed order "order 1" within this distance of 1
ORDER_ONE = 0.1


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.2e}"


_STYLES = {("passive", False): ("tab:blue", "o"), ("passive", True): ("tab:cyan", "s"),
           ("lqg", False): ("tab:red", "o"), ("lqg", True): ("tab:orange", "s")}


def _style(c: Case) -> tuple[str, str, str]:
    colour, marker = _STYLES[(c.controller, c.linear)]
    if c.sample_period != STUDY_SAMPLE_PERIOD and c.controller == "lqg":
        colour, marker = "tab:purple", "^"
    return colour, marker, "-" if c.algorithm == "gauss-seidel" else "--"


def plot(results: Sequence[CaseResult], path: Path) -> None:
    """The errors against h, the Jacobi delay's share and what the coupling model leaves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("z1..z4", "wheel displacement error [m]"), ("z5", "body heave error [m]"),
              ("z6", "pitch error [rad]"), ("u1..u4", "actuator force error [N]"))
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    ticks = [0.1, 0.2, 0.5, 1, 2, 5]

    def finish(ax):
        ax.set_xlabel("communication step h [ms]")
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{t:g}" for t in ticks])
        ax.minorticks_off()
        ax.grid(True, which="major", alpha=0.3)

    for ax, (group, title) in zip([axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]], panels):
        shown = [r for r in results if not (r.case.controller == "passive" and group == "u1..u4")]
        for r in shown:
            colour, marker, ls = _style(r.case)
            ax.loglog(np.array(r.steps) * 1e3, r.series(group), ls, color=colour, marker=marker,
                      label=r.case.label, ms=5, alpha=0.8)
        h = np.array(results[0].steps) * 1e3
        e0 = max(r.series(group)[0] for r in shown)
        ax.loglog(h, 2 * e0 * h / h[0], ":", color="grey", label="slope 1")
        ax.set_title(f"vs truth: {title}", fontsize=10)
        finish(ax)
    axes[0, 0].legend(fontsize=6.5, loc="upper left")
    # the Jacobi force delay's share
    ax = axes[0, 2]
    for r in results:
        if not r.delay:
            continue
        colour, marker, _ = _style(r.case)
        for group, ls in (("z1..z4", "--"), ("z5", ":")):
            hs, es = r.delay_series(group)
            ax.loglog(np.array(hs) * 1e3, es, ls, color=colour, marker=marker, ms=5,
                      label=f"{r.case.label.replace('Jacobi ', '')}: {group}")
    ax.set_title("Jacobi: error due to the one-step force delay alone [m]\n"
                 "(vs the reference with Jacobi's road hold, no delay)", fontsize=9)
    finish(ax)
    ax.legend(fontsize=6.5)
    # what the coupling model leaves
    ax = axes[1, 2]
    for r in results:
        if not r.residual:
            continue
        colour, marker, ls = _style(r.case)
        hs = sorted(r.residual)
        ax.loglog(np.array(hs) * 1e3, [group_errors(r.residual[h])["z1..z4"] for h in hs], ls,
                  color=colour, marker=marker, ms=5)
    ax.set_title("wheel error vs the reference with the master's own coupling [m]\n"
                 "(road held as the master holds it; Jacobi force delay)", fontsize=9)
    finish(ax)
    ax.text(0.03, 0.72, "nonlinear plant: its RK4 substeps (<= 1 ms)", transform=ax.transAxes, fontsize=8)
    ax.text(0.03, 0.1, "linear plant: exact ZOH, rounding only", transform=ax.transAxes, fontsize=8)
    fig.suptitle("Co-simulation (our master, FMUs) vs monolithic DOP853 reference: max error over the bump run")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:g}"


def _multiple(steps: Sequence[float], ts: float) -> str:
    """Whether ``ts`` is the least common multiple of ``steps`` or only a common multiple."""
    micro = [round(h * 1e6) for h in steps]
    lcm = reduce(lambda a, b: a * b // math.gcd(a, b), micro)
    return "the least common multiple" if lcm == round(ts * 1e6) else "a common multiple"


def _error_table(results: Sequence[CaseResult]) -> str:
    lines = ["| case | h [ms] | " + " | ".join(f"{g} [{u}]" for g, _, u in GROUPS) + " |",
             "|---|---:|" + "---:|" * len(GROUPS)]
    for res in results:
        for i, h in enumerate(res.steps):
            ge = group_errors(res.errors[i])
            lines.append(f"| {res.case.label} | {h * 1e3:g} | " + " | ".join(
                "-" if (res.case.controller == "passive" and g == "u1..u4") else _fmt(ge[g])
                for g, _, _ in GROUPS) + " |")
    return "\n".join(lines)


def _order_table(results: Sequence[CaseResult]) -> str:
    lines = ["| case | z1..z4 | z5 | z6 | z7 | acc5 | u1..u4 |", "|---|---|---|---|---|---|---|"]
    for res in results:
        cells = []
        for g in ("z1..z4", "z5", "z6", "z7", "acc5", "u1..u4"):
            if res.case.controller == "passive" and g == "u1..u4":
                cells.append("-")
                continue
            pw, slope = res.orders(g)
            cells.append(f"{slope:.2f} ({', '.join(f'{p:.2f}' for p in pw)})")
        lines.append(f"| {res.case.label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _decomposition_table(results: Sequence[CaseResult]) -> str:
    lines = ["| case | h [ms] | vs truth z1..z4 [m] | vs own coupling z1..z4 [m] | vs own coupling u [N] | "
             "force delay alone z1..z4 [m] | force delay alone u [N] |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for res in results:
        for h in sorted(res.residual):
            i = [j for j, s in enumerate(res.steps) if abs(s - h) < 1e-12][0]
            tot = group_errors(res.errors[i])
            own = group_errors(res.residual[h])
            dly = group_errors(res.delay[h]) if h in res.delay else None
            lqg = res.case.controller == "lqg"
            lines.append(
                f"| {res.case.label} | {h * 1e3:g} | {_fmt(tot['z1..z4'])} | {_fmt(own['z1..z4'])} | "
                f"{_fmt(own['u1..u4']) if lqg else '-'} | {_fmt(dly['z1..z4']) if dly else '-'} | "
                f"{_fmt(dly['u1..u4']) if dly else '-'} |")
    return "\n".join(lines)


def _more_or_less(span: tuple[float, float]) -> str:
    return "larger" if span[0] > 1.0 else "smaller" if span[1] < 1.0 else "about as large"


def _jacobi_text(c: Conclusions) -> str:
    parts = []
    j = c.jacobi
    if j:
        first_order = math.isfinite(j.delay_order) and abs(j.delay_order - 1.0) <= ORDER_ONE
        parts.append(
            "\n**The Jacobi delay.** In closed loop Jacobi feeds the plant the force computed one step earlier. Its "
            f"error is {_more_or_less(j.wheel_ratio)} than Gauss-Seidel's in the wheels (ratio Jacobi/GS "
            f"{j.wheel_ratio[0]:.2f}-{j.wheel_ratio[1]:.2f} over h, LQG nonlinear) and in the force "
            f"({j.force_ratio[0]:.2f}-{j.force_ratio[1]:.2f}); "
            f"in body heave it is {_more_or_less(j.heave_ratio)} ({j.heave_ratio[0]:.2f}-{j.heave_ratio[1]:.2f}) "
            "because there Jacobi's late road and late "
            "force partly cancel. Separated from the road hold, the delay's own effect on the wheels is "
            + ", ".join(f"{e:.2e} m at {h * 1e3:g} ms" for h, e in zip(j.delay_steps, j.delay_errors))
            + (f" (order {j.delay_order:.2f})" if math.isfinite(j.delay_order) else "")
            + (": first order, as a delay of h is." if first_order or not math.isfinite(j.delay_order) else "."))
    if c.open_loop_ratio:
        lo, hi = c.open_loop_ratio
        parts.append(f"\nOpen loop (passive) the two schemes differ only in the road's side of the step: Jacobi/GS wheel "
                     f"error ratio {lo:.3f}-{hi:.3f}.")
    return "".join(p + "\n" for p in parts)


def render(study: MonolithicStudy) -> str:
    """The section's markdown (``templates/monolithic.md``)."""
    results, s = study.results, study.settings
    c = conclusions(study)
    r = BUMP_ROAD
    peaks = group_errors(results[0].reference_peaks)
    shipped = shipped_period_cases()[0].sample_period
    orders_one = all(abs(x - 1.0) <= ORDER_ONE for x in c.slopes)
    values = {
        "rtol": f"{RTOL:g}", "atol": f"{ATOL:g}", "bump_height": f"{r['bump_height'] * 1e3:g}",
        "bump_length": f"{r['bump_length']:g}", "bump_sides": r["bump_sides"], "bump_position": f"{r['bump_position']:g}",
        "speed": f"{r['speed']:g}", "road_rate": f"{road_rate_max(r):.3f}", "stop_time": f"{s.stop_time:g}",
        "steps": ", ".join(_ms(h) for h in s.steps), "interval": _ms(COMPARE_INTERVAL), "ts": _ms(STUDY_SAMPLE_PERIOD),
        "multiple": _multiple(s.steps, STUDY_SAMPLE_PERIOD), "shipped_ts": _ms(shipped),
        "error_table": _error_table(results),
        "peaks": ", ".join(f"{g} {peaks[g]:.3g} {u}" for g, _, u in GROUPS if g != "u1..u4"),
        "lqg_force": f"{max(group_errors(x.reference_peaks)['u1..u4'] for x in results):.3g}",
        "order_table": _order_table(results), "decomposition_table": _decomposition_table(results),
        "orders_claim": ("Every displacement converges with order 1" if orders_one
                         else "The displacements converge with the orders shown"),
        "slope_min": f"{c.slopes[0]:.3f}", "slope_max": f"{c.slopes[1]:.3f}",
        "estimate_min": f"{c.estimate_ratio[0]:.3f}", "estimate_max": f"{c.estimate_ratio[1]:.3f}",
        "estimate_limit": _ms(c.estimate_step_limit), "jacobi": _jacobi_text(c), "wall": f"{study.wall_time:.0f}",
    }
    return render_template("monolithic.md", values).strip()


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the convergence study, write ``monolithic_convergence.png``, return the markdown."""
    study = run(StudySettings.quick() if quick else StudySettings())
    plot(study.results, Path(figures_dir) / "monolithic_convergence.png")
    return render(study)
