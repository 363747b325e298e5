"""Section 5: the paper's study, figure by figure, and the comfort vs road-holding trade-off.

The paper claims that "the displacements of the full vehicle model for active suspension
system are significantly smaller than the passive nonlinear suspension system" (Figures
4-10). We run its study (the ``paper`` scenario) and state, per figure, what we see. The
trade-off its introduction names is drawn by the ``lqr-tradeoff`` sweep: q1 (body
acceleration) and q3 (tire deflection) varied around Table 3, each point a co-simulation,
against the passive car. :func:`run_study` returns it all as a :class:`PaperStudy`;
:mod:`harness.verify.paper_report` writes the section.
"""
from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..plots import plot_tradeoff, tradeoff_point
from ..run import compare, run_controller
from ..scenario import Scenario, load_scenario
from ..sweep import Sweep, load_sweep, read_sweep_csv, run_sweep

__all__ = ["FIGURES", "PaperStudy", "SweepShape", "make_section", "paper_metrics", "run_study", "tradeoff"]

# (figure, variable, what)
FIGURES = (
    (4, "z1", "front-left wheel"), (5, "z2", "front-right wheel (the paper's caption says z7)"),
    (6, "z3", "rear-left wheel"), (7, "z4", "rear-right wheel"), (8, "z5", "body heave"),
    (9, "z6", "body pitch"), (10, "z7", "body roll"),
)
SCENARIO = "paper"
SWEEP = "lqr-tradeoff"
QUICK_EVERY = 5  # a quick run keeps every 5th point of the sweep
TABLE3 = {"controller.q1": 0.1, "controller.q3": 3600.0}


def paper_metrics(folder: Path) -> dict[str, dict[str, float]]:
    """Run the paper scenario (passive, lqg) into ``folder`` and return its metrics by label."""
    compare(load_scenario(SCENARIO), ["passive", "lqg"], folder)
    return json.loads((folder / "summary.json").read_text())["metrics"]


@dataclass(frozen=True)
class SweepShape:
    """What the trade-off sweep ran: its name, the values of each varied parameter, the points."""

    name: str
    values: dict[str, tuple[Any, ...]]  # parameter -> distinct values among the points run
    points: int
    stop_time: float  # [s] of each point

    @classmethod
    def of(cls, sweep: Sweep) -> "SweepShape":
        values = {k: tuple(sorted({v for p in sweep.points for kk, v in p.values if kk == k}))
                  for k in sweep.parameters}
        return cls(sweep.name, values, len(sweep.points), sweep.base.stop_time)


def tradeoff(figures_dir: Path, workers: int = 2, quick: bool = False) -> tuple[Path, list[dict], tuple, SweepShape]:
    """Run the weight sweep (and the passive point) and draw the comfort vs road-holding plane."""
    sweep = load_sweep(SWEEP)
    tmp = Path(tempfile.mkdtemp(prefix="fullcar-tradeoff-"))
    try:
        if quick:
            sweep = Sweep(sweep.name, sweep.base, sweep.points[::QUICK_EVERY], sweep.parameters, sweep.description)
        run_sweep(sweep, tmp / "rows.csv", workers=workers)
        rows = [r for r in read_sweep_csv(tmp / "rows.csv") if r["status"] == "ok"]
        passive = run_controller(sweep.base, "passive").metrics
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rows.sort(key=lambda r: (r["controller.q3"], r["controller.q1"]))
    table3 = next((r for r in rows if all(r[k] == v for k, v in TABLE3.items())), None)
    points = {"passive": tradeoff_point(passive)}
    if table3:
        points["LQG, Table 3"] = tradeoff_point(table3)
    family = [tradeoff_point(r) for r in rows]
    path = plot_tradeoff(points, figures_dir, family=family, family_label="LQG weight family (q1 x q3)")
    target = figures_dir / "paper_tradeoff.png"
    Path(path).replace(target)
    return target, rows, tradeoff_point(passive), SweepShape.of(sweep)


@dataclass(frozen=True)
class PaperStudy:
    """The paper scenario's metrics and the trade-off sweep's rows, with what was run."""

    scenario: Scenario
    metrics: dict[str, dict[str, float]]  # label ("passive", "lqg") -> metric -> value
    rows: tuple[dict, ...]  # the sweep's finished rows
    passive_point: tuple[float, float]  # (comfort, road holding) of the passive car
    sweep: SweepShape
    tradeoff_figure: Path


def run_study(figures_dir: Path, quick: bool = False) -> PaperStudy:
    """The paper's comparison (two of its figures copied to ``figures_dir``) and the trade-off sweep."""
    figures_dir = Path(figures_dir)
    run_dir = Path(tempfile.mkdtemp(prefix="fullcar-paper-"))
    try:
        metrics = paper_metrics(run_dir)
        for name in ("fig08_z5.png", "fig09_z6.png"):
            shutil.copy(run_dir / name, figures_dir / f"paper_{name}")
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    png, rows, passive_point, shape = tradeoff(figures_dir, quick=quick)
    return PaperStudy(load_scenario(SCENARIO), metrics, tuple(rows), passive_point, shape, png)


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the paper's study and the trade-off sweep; markdown with the numbers."""
    from .paper_report import render

    return render(run_study(figures_dir, quick))

