"""Markdown of verification section 5 (the paper's study and the trade-off), from a :class:`PaperStudy`.

The prose is ``templates/paper.md``; every number and count in it comes from the study.
"""
from __future__ import annotations

from math import prod

from ..plots import tradeoff_point
from .paper import FIGURES, SCENARIO, PaperStudy
from .templating import render_template

__all__ = ["figure_table", "reduced_count", "render"]

WHEELS = ("z1", "z2", "z3", "z4")
BODY = ("z5", "z6", "z7")


def reduced_count(metrics: dict[str, dict[str, float]]) -> int:
    """How many of the paper's displacement RMS values the active car lowers."""
    return sum(metrics["lqg"][f"rms_{var}"] < metrics["passive"][f"rms_{var}"] for _, var, _ in FIGURES)


def figure_table(metrics: dict[str, dict[str, float]]) -> str:
    """Markdown table of RMS and peak displacement per paper figure, passive against LQG."""
    lines = ["| paper figure | DOF | passive RMS | active (LQG) RMS | change | passive peak | active peak |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for fig, var, what in FIGURES:
        p, a = metrics["passive"][f"rms_{var}"], metrics["lqg"][f"rms_{var}"]
        pp, pa = metrics["passive"][f"peak_{var}"], metrics["lqg"][f"peak_{var}"]
        unit, scale = ("mrad", 1e3) if var in ("z6", "z7") else ("mm", 1e3)
        change = (a - p) / p * 100.0
        lines.append(f"| Fig. {fig} | {var}, {what} | {p * scale:.3f} {unit} | {a * scale:.3f} {unit} | "
                     f"{change:+.1f} % | {pp * scale:.2f} {unit} | {pa * scale:.2f} {unit} |")
    return "\n".join(lines)


def _grid(study: PaperStudy) -> str:
    """``q1 x q3 = 4 x 4 weights around Table 3``, or which part of that grid ran."""
    shape = study.sweep
    names = " x ".join(k.split(".")[-1] for k in shape.values)
    counts = " x ".join(str(len(v)) for v in shape.values.values())
    full = prod(len(v) for v in shape.values.values())
    text = f"{names} = {counts} weights around Table 3"
    return text if shape.points == full else f"{shape.points} of the {text}"


def _weights(r: dict) -> str:
    return f"q1 = {r['controller.q1']:g}, q3 = {r['controller.q3']:g}"


def render(study: PaperStudy) -> str:
    """The section's markdown (``templates/paper.md``)."""
    p, a = study.metrics["passive"], study.metrics["lqg"]
    sc = study.scenario
    rows = study.rows

    def change(key):
        return (a[key] / p[key] - 1.0) * 100.0

    wheels = [change(f"rms_{z}") for z in WHEELS]
    wheels_up = sum(c > 0 for c in wheels)
    body = [change(f"rms_{z}") for z in BODY]
    verdict = ("So the claim holds for the body, not for every displacement, and \"significantly\" is "
               f"a matter of degree: {-max(body):.0f} to {-min(body):.0f} %, not a factor."
               if all(c < 0 for c in body) else "So with these weights the claim does not hold as stated.")
    passive_point = study.passive_point
    better_both = [r for r in rows if tradeoff_point(r)[0] < passive_point[0]
                   and tradeoff_point(r)[1] < passive_point[1]]
    comfort = sorted(rows, key=lambda r: tradeoff_point(r)[0])[:1]
    holding = sorted(rows, key=lambda r: tradeoff_point(r)[1])[:1]
    same = bool(comfort and holding and comfort[0] is holding[0])
    road = sc.road
    values = {
        "scenario": SCENARIO, "plant": "linear" if sc.plant.get("linear") else "nonlinear",
        "road": (f"{road['profile'].replace('_', '-')} road {road['white_noise_rms'] * 1e3:g} mm RMS up to "
                 f"{road['white_noise_bandwidth']:g} Hz at {road['speed']:g} m/s"),
        "stop_time": f"{sc.stop_time:g}", "h_ms": f"{sc.step * 1e3:g}", "settle": f"{sc.settle_time:g}",
        "figure_table": figure_table(study.metrics), "reduced": reduced_count(study.metrics), "n_dof": len(FIGURES),
        "heave": f"{body[0]:+.1f}", "pitch": f"{body[1]:+.1f}", "roll": f"{body[2]:+.1f}", "wheels_up": wheels_up,
        "n_wheels": len(WHEELS),
        "wheel_rise": (f"by at most {max(wheels):.1f} %" if wheels_up else "by nothing"),
        "q3": f"{sc.controller['q3']:g}", "bandwidth": f"{road['white_noise_bandwidth']:g}", "verdict": verdict,
        "wk_passive": f"{p['wrms_heave_wk']:.3f}", "wk_lqg": f"{a['wrms_heave_wk']:.3f}",
        "we_passive": f"{p['wrms_pitch_we']:.3f}", "we_lqg": f"{a['wrms_pitch_we']:.3f}",
        "travel_passive": f"{p['peak_zr_max'] * 1e3:.1f}", "travel_lqg": f"{a['peak_zr_max'] * 1e3:.1f}",
        "power": f"{a['power_abs_u']:.0f}", "sweep": study.sweep.name, "grid": _grid(study),
        "sweep_stop": f"{study.sweep.stop_time:g}", "tradeoff_png": study.tradeoff_figure.name, "n_rows": len(rows),
        "better_both": len(better_both), "comfort": _weights(comfort[0]) if comfort else "-",
        "holding": _weights(holding[0]) if holding else "-",
        "designs": "are the same design" if same else "are different designs",
    }
    return render_template("paper.md", values)
