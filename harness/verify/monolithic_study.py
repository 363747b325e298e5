"""Verification section 1 as data: the convergence study and what follows from it.

:func:`run` runs every case of :mod:`harness.verify.monolithic` at the chosen steps;
:func:`conclusions` derives the numbers the section states (observed orders, the error
against its first-order estimate, the Jacobi delay). :mod:`.monolithic_report` writes them.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from .monolithic import (BUMP_ROAD, DISPLACEMENTS, QUICK_STOP_TIME, STEPS, STOP_TIME, STUDY_SAMPLE_PERIOD, Case,
                         CaseResult, default_cases, observed_orders, run_study, shipped_period_cases)

__all__ = ["Conclusions", "JacobiDelay", "MonolithicStudy", "StudySettings", "conclusions", "run"]

# the first-order estimate (h/2) max|dz/dt| is compared with the error at steps up to this one
ESTIMATE_STEP_LIMIT = 1e-3  # [s]


@dataclass(frozen=True)
class StudySettings:
    """Steps, the steps whose error is decomposed, and the run length."""

    steps: tuple[float, ...] = STEPS
    decompose: tuple[float, ...] = tuple(h for h in STEPS if h >= 5e-4)
    stop_time: float = STOP_TIME

    @classmethod
    def quick(cls) -> "StudySettings":
        """Three steps, two decomposed, 1 s."""
        return cls((1e-4, 1e-3, 5e-3), (1e-3, 5e-3), QUICK_STOP_TIME)


@dataclass(frozen=True)
class MonolithicStudy:
    """Every case's result and the study's wall time."""

    settings: StudySettings
    results: tuple[CaseResult, ...]
    wall_time: float


def run(settings: StudySettings = StudySettings()) -> MonolithicStudy:
    """The full grid (:func:`default_cases`) and the shipped sample period (:func:`shipped_period_cases`)."""
    wall = _time.perf_counter()
    results = run_study(default_cases() + shipped_period_cases(), settings.steps, BUMP_ROAD, settings.stop_time,
                        settings.decompose)
    return MonolithicStudy(settings, tuple(results), _time.perf_counter() - wall)


@dataclass(frozen=True)
class JacobiDelay:
    """Jacobi against Gauss-Seidel in closed loop (LQG, nonlinear plant), ratios over h."""

    wheel_ratio: tuple[float, float]  # Jacobi / GS error, z1..z4, (min, max)
    force_ratio: tuple[float, float]  # u1..u4
    heave_ratio: tuple[float, float]  # z5
    delay_steps: tuple[float, ...]  # steps where the delay alone was separated
    delay_errors: tuple[float, ...]  # its wheel error at those steps [m]
    delay_order: float  # least-squares order of the delay's error (nan with fewer than 2 steps)


@dataclass(frozen=True)
class Conclusions:
    """What the section concludes, as numbers."""

    slopes: tuple[float, float]  # least-squares orders of the displacement groups, Ts = STUDY_SAMPLE_PERIOD
    estimate_ratio: tuple[float, float]  # GS error / (h/2) max|dz/dt|, displacements, h <= ESTIMATE_STEP_LIMIT
    estimate_step_limit: float
    jacobi: JacobiDelay | None
    open_loop_ratio: tuple[float, float] | None  # Jacobi / GS wheel error, passive nonlinear


def _span(values) -> tuple[float, float]:
    values = np.asarray(values, dtype=float)
    return float(values.min()), float(values.max())


def conclusions(study: MonolithicStudy) -> Conclusions:
    """The numbers of :class:`Conclusions` from the study's results."""
    results = study.results
    by = {r.case: r for r in results}
    ratios = []
    for r in results:
        for i, h in enumerate(r.steps):
            est = r.estimate[i]
            ratios += [r.errors[i][z] / est[z] for z in DISPLACEMENTS
                       if r.case.algorithm == "gauss-seidel" and r.case.sample_period == STUDY_SAMPLE_PERIOD
                       and est[z] > 0 and h <= ESTIMATE_STEP_LIMIT]
    slopes = [r.orders(g)[1] for r in results if r.case.sample_period == STUDY_SAMPLE_PERIOD
              for g in ("z1..z4", "z5", "z6", "z7")]
    jacobi = None
    gs, jac = by.get(Case("lqg", False, "gauss-seidel")), by.get(Case("lqg", False, "jacobi"))
    if gs and jac:
        hs, d = jac.delay_series("z1..z4")
        _, slope = observed_orders(hs, d) if len(hs) > 1 else ([], float("nan"))
        jacobi = JacobiDelay(
            wheel_ratio=_span(np.array(jac.series("z1..z4")) / np.array(gs.series("z1..z4"))),
            force_ratio=_span(np.array(jac.series("u1..u4")) / np.array(gs.series("u1..u4"))),
            heave_ratio=_span(np.array(jac.series("z5")) / np.array(gs.series("z5"))),
            delay_steps=tuple(hs), delay_errors=tuple(d), delay_order=slope if math.isfinite(slope) else math.nan)
    open_loop = None
    gp, jp = by.get(Case("passive", False, "gauss-seidel")), by.get(Case("passive", False, "jacobi"))
    if gp and jp:
        open_loop = _span(np.array(jp.series("z1..z4")) / np.array(gp.series("z1..z4")))
    return Conclusions(_span(slopes), _span(ratios), ESTIMATE_STEP_LIMIT, jacobi, open_loop)
