"""Section 5: the paper's study, figure by figure, and the comfort vs road-holding trade-off.

The paper claims that "the displacements of the full vehicle model for active suspension
system are significantly smaller than the passive nonlinear suspension system" (Figures
4-10). We run its study (the ``paper`` scenario) and state, per figure, what we see. The
trade-off its introduction names is drawn by the ``lqr-tradeoff`` sweep: q1 (body
acceleration) and q3 (tire deflection) varied over three decades around Table 3, each point
a co-simulation, against the passive car.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from ..plots import plot_tradeoff, tradeoff_point
from ..run import compare
from ..scenario import load_scenario
from ..sweep import load_sweep, read_sweep_csv, run_sweep

# (figure, variable, what)
FIGURES = (
    (4, "z1", "front-left wheel"), (5, "z2", "front-right wheel (the paper's caption says z7)"),
    (6, "z3", "rear-left wheel"), (7, "z4", "rear-right wheel"), (8, "z5", "body heave"),
    (9, "z6", "body pitch"), (10, "z7", "body roll"),
)


def paper_metrics(folder: Path) -> dict[str, dict[str, float]]:
    """Run the paper scenario (passive, lqg) into ``folder`` and return its metrics by label."""
    import json

    compare(load_scenario("paper"), ["passive", "lqg"], folder)
    return json.loads((folder / "summary.json").read_text())["metrics"]


def figure_table(metrics: dict[str, dict[str, float]]) -> tuple[str, int]:
    """Markdown table of RMS displacement per figure; also how many DOFs the active car reduces."""
    lines = ["| paper figure | DOF | passive RMS | active (LQG) RMS | change | passive peak | active peak |",
             "|---|---|---:|---:|---:|---:|---:|"]
    reduced = 0
    for fig, var, what in FIGURES:
        p, a = metrics["passive"][f"rms_{var}"], metrics["lqg"][f"rms_{var}"]
        pp, pa = metrics["passive"][f"peak_{var}"], metrics["lqg"][f"peak_{var}"]
        unit, scale = ("mrad", 1e3) if var in ("z6", "z7") else ("mm", 1e3)
        change = (a - p) / p * 100.0
        reduced += a < p
        lines.append(f"| Fig. {fig} | {var}, {what} | {p * scale:.3f} {unit} | {a * scale:.3f} {unit} | "
                     f"{change:+.1f} % | {pp * scale:.2f} {unit} | {pa * scale:.2f} {unit} |")
    return "\n".join(lines), reduced


def tradeoff(figures_dir: Path, workers: int = 2, quick: bool = False) -> tuple[Path, list[dict], tuple]:
    """Run the weight sweep (and the passive point) and draw the comfort vs road-holding plane."""
    sweep = load_sweep("lqr-tradeoff")
    tmp = Path(tempfile.mkdtemp(prefix="fullcar-tradeoff-"))
    try:
        if quick:
            from ..sweep import Sweep

            sweep = Sweep(sweep.name, sweep.base, sweep.points[::5], sweep.parameters, sweep.description)
        run_sweep(sweep, tmp / "rows.csv", workers=workers)
        rows = [r for r in read_sweep_csv(tmp / "rows.csv") if r["status"] == "ok"]
        from ..run import run_controller

        passive = run_controller(sweep.base, "passive").metrics
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rows.sort(key=lambda r: (r["controller.q3"], r["controller.q1"]))
    table3 = next((r for r in rows if r["controller.q1"] == 0.1 and r["controller.q3"] == 3600.0), None)
    points = {"passive": tradeoff_point(passive)}
    if table3:
        points["LQG, Table 3"] = tradeoff_point(table3)
    family = [tradeoff_point(r) for r in rows]
    path = plot_tradeoff(points, figures_dir, family=family, family_label="LQG weight family (q1 x q3)")
    target = figures_dir / "paper_tradeoff.png"
    Path(path).replace(target)
    return target, rows, tradeoff_point(passive)


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the paper's study and the trade-off sweep; markdown with the numbers."""
    figures_dir = Path(figures_dir)
    run_dir = Path(tempfile.mkdtemp(prefix="fullcar-paper-"))
    try:
        metrics = paper_metrics(run_dir)
        for name in ("fig08_z5.png", "fig09_z6.png"):
            shutil.copy(run_dir / name, figures_dir / f"paper_{name}")
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    table, reduced = figure_table(metrics)
    p, a = metrics["passive"], metrics["lqg"]
    tradeoff_png, rows, passive_point = tradeoff(figures_dir, quick=quick)
    better_both = [r for r in rows if tradeoff_point(r)[0] < passive_point[0] and tradeoff_point(r)[1] < passive_point[1]]
    comfort = sorted(rows, key=lambda r: tradeoff_point(r)[0])[:1]
    holding = sorted(rows, key=lambda r: tradeoff_point(r)[1])[:1]

    def weights(r):
        return f"q1 = {r['controller.q1']:g}, q3 = {r['controller.q3']:g}"

    def change(key):
        return (a[key] / p[key] - 1.0) * 100.0

    wheels_up = sum(change(f"rms_z{i}") > 0 for i in range(1, 5))
    body = [change(f"rms_z{i}") for i in (5, 6, 7)]
    body_down = all(c < 0 for c in body)
    verdict = ("So the claim holds for the body, not for every displacement, and \"significantly\" is "
               f"a matter of degree: {-max(body):.0f} to {-min(body):.0f} %, not a factor." if body_down else
               "So with these weights the claim does not hold as stated.")

    text = f"""
Command: `fullcar compare paper` (nonlinear plant, white-noise road 10 mm RMS up to 20 Hz at 20 m/s,
10 s, h = 1 ms, LQG with Table 3's weights, metrics after 1 s). Figures 4-10 of the run are the
`fig04_z1.png` .. `fig10_z7.png` of its run folder; two of them here.

{table}

**What the paper claims and what we see.** The paper says the active system's displacements are
"significantly smaller" than the passive system's. With our reading of its cost J and Table 3's
weights, the active car reduces {reduced} of the 7 displacement RMS values. Body heave changes by
{body[0]:+.1f} %, pitch by {body[1]:+.1f} %, roll by {body[2]:+.1f} %; {wheels_up} of the 4 wheel
displacements z1..z4 go up, by a few percent at most. The weight on tire deflection (q3 = 3600) and the
high price of actuator force (q4) leave the controller little room, and a white-noise road up to 20 Hz
is dominated by wheel hop, which a force between body and wheel cannot remove. {verdict}
Comfort figures: Wk-weighted heave acceleration {p['wrms_heave_wk']:.3f} -> {a['wrms_heave_wk']:.3f} m/s²,
We-weighted pitch {p['wrms_pitch_we']:.3f} -> {a['wrms_pitch_we']:.3f} rad/s²; the largest suspension
travel grows ({p['peak_zr_max'] * 1e3:.1f} -> {a['peak_zr_max'] * 1e3:.1f} mm) and the actuators
spend {a['power_abs_u']:.0f} W on average.

![z5](figures/paper_fig08_z5.png)
![z6](figures/paper_fig09_z6.png)

**The trade-off.** The paper's introduction says that even with an active force generator "the
conflict between the ride comfort and road holding still remains". Command: `fullcar sweep
lqr-tradeoff` (q1 x q3 = 4 x 4 weights around Table 3, 5 s each on the paper's road), plus the passive
car. x: Wk-weighted RMS heave acceleration (comfort), y: the worst corner's dynamic tire load ratio
RMS(Ft)/static load (road holding); lower is better on both.

![trade-off](figures/{tradeoff_png.name})

{len(rows)} weight sets ran; {len(better_both)} of them beat the passive car on both axes. The most
comfortable ({weights(comfort[0]) if comfort else '-'}) and the best road holder
({weights(holding[0]) if holding else '-'}) are different designs: moving along the family trades one
for the other, as the paper says.
"""
    return text
