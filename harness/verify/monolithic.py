"""Monolithic reference: the closed loop as ONE system, and the co-simulation converging to it.

Source of truth
---------------
The plant (``fullcar.model.FullCarModel.derivatives``, nonlinear or linear), the road
(``fullcar.road.RoadProfile.elevations``, evaluated continuously) and the sampled LQG
controller (``fullcar.design.LqgRuntime`` on ``design_lqg``) integrated as one system by
scipy's DOP853 (rtol 1e-10, atol 1e-12). The controller is a zero-order hold at its sample
period ``Ts``: at ``t_j = j Ts`` it measures ``y(t_j)`` (suspension deflections, body heave
acceleration with the force applied *before* ``t_j``, pitch and roll rates), computes
``u_j`` and holds it on ``[t_j, t_{j+1})``. The integration restarts at every sample instant
and at every kink of the road (the bump's edges), so the tolerance holds on smooth pieces.

What the co-simulation adds
---------------------------
Our master couples the FMUs at communication points ``t_k = k h``:

* the plant sees the road only at communication points and holds it over the step. With
  Gauss-Seidel (order road -> controller -> plant) it is the value at the step's *end*
  ``z0(t_{k+1})``, with Jacobi the value at its *start* ``z0(t_k)``: an input error
  ``|dz0/dt| h`` at most, ``h/2`` on average, of opposite sign in the two schemes;
* with Jacobi the plant gets the controller's output of the previous communication point,
  so a new force reaches the plant one step ``h`` late (Gauss-Seidel: at once).

Both errors are first order in ``h``, so the co-simulation converges to the reference with
order 1, Jacobi with the larger constant in closed loop. The study keeps the controller's
sample instants identical for every ``h``: ``Ts = 10 ms``, the least common multiple of the
steps 0.1, 0.5, 1, 2 and 5 ms (with the shipped ``Ts = 1 ms``, ``h = 2`` or 5 ms can only
sample at communication points, i.e. every ``h``: a different controller, shown separately).

Comparison: every output at the common communication points (multiples of 10 ms); the
discontinuous signals (``u``, ``acc5``) as left limits, which is what the recorder sees
after a step (the controller's new force is computed in the next step).
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from fullcar.design import LqgRuntime, LqgSettings, design_lqg
from fullcar.model import N_DOF, FullCarModel
from fullcar.params import VehicleParams
from fullcar.road import RoadProfile, RoadSettings

__all__ = [
    "BUMP_ROAD", "STEPS", "STUDY_SAMPLE_PERIOD", "Case", "CaseResult", "Coupling", "Reference",
    "cosimulate", "default_cases", "first_order_estimate", "group_errors", "make_section", "max_errors",
    "observed_orders", "reference", "road_rate_max", "run_case", "run_study", "semantic_coupling",
    "shipped_period_cases",
]

# A 50 mm, 1 m cosine bump under the left wheels only (so roll and all four wheels move),
# 1 m ahead of the front axle at 10 m/s: front wheel on it at 0.1-0.2 s, rear at 0.38-0.48 s.
BUMP_ROAD: dict = {"profile": "bump", "bump_height": 0.05, "bump_length": 1.0, "bump_position": 1.0,
                   "bump_sides": "left", "speed": 10.0}
STEPS: tuple[float, ...] = (1e-4, 5e-4, 1e-3, 2e-3, 5e-3)  # communication steps h [s]
STUDY_SAMPLE_PERIOD = 1e-2  # [s] lcm of STEPS: every h samples at the same instants
COMPARE_INTERVAL = 1e-2  # [s] common communication points of every h in STEPS
STOP_TIME = 1.5  # [s] the bump and the body's settling
QUICK_STOP_TIME = 1.0
RTOL, ATOL = 1e-10, 1e-12

DISPLACEMENTS = tuple(f"z{i}" for i in range(1, 8))
VELOCITIES = tuple(f"v{i}" for i in range(1, 8))
FORCES = tuple(f"u{i}" for i in range(1, 5))
OUTPUTS: tuple[str, ...] = DISPLACEMENTS + VELOCITIES + ("acc5",) + FORCES
# columns of the report: (label, outputs, unit)
GROUPS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("z1..z4", DISPLACEMENTS[:4], "m"), ("z5", ("z5",), "m"), ("z6", ("z6",), "rad"),
    ("z7", ("z7",), "rad"), ("v1..v5", VELOCITIES[:5], "m/s"), ("v6, v7", VELOCITIES[5:], "rad/s"),
    ("acc5", ("acc5",), "m/s2"), ("u1..u4", FORCES, "N"),
)


@dataclass(frozen=True)
class Case:
    """One configuration of the loop: controller, plant model, coupling, sample period."""

    controller: str = "lqg"  # "passive" or "lqg"
    linear: bool = False
    algorithm: str = "gauss-seidel"  # or "jacobi"
    sample_period: float = STUDY_SAMPLE_PERIOD

    @property
    def label(self) -> str:
        algo = "GS" if self.algorithm == "gauss-seidel" else "Jacobi"
        plant = "linear" if self.linear else "nonlinear"
        ts = f", Ts={self.sample_period * 1e3:g} ms" if self.controller == "lqg" else ""
        return f"{algo} {self.controller} {plant}{ts}"


@dataclass(frozen=True)
class Reference:
    """The monolithic solution at ``times``: outputs by name (OUTPUTS), left limits."""

    times: np.ndarray
    values: dict[str, np.ndarray]
    wall_time: float


def _road_settings(road: dict, params: VehicleParams) -> RoadSettings:
    return RoadSettings(**{"wheelbase": params.wheelbase, **road})


def _road_kinks(road: RoadSettings, stop_time: float) -> list[float]:
    """Times where the road's second derivative jumps (the bump's edges under each axle)."""
    if road.profile != "bump":
        return []
    edges = []
    for offset in (0.0, road.wheelbase):
        for d in (road.bump_position, road.bump_position + road.bump_length):
            t = (d + offset) / road.speed
            if 0.0 < t < stop_time:
                edges.append(t)
    return edges


def road_rate_max(road: dict = BUMP_ROAD) -> float:
    """max |dz0/dt| [m/s] of a bump road: pi * height * speed / length."""
    return math.pi * abs(road["bump_height"]) * road["speed"] / road["bump_length"]


def lqg_settings(case: Case, road: dict) -> LqgSettings:
    """The controller's settings in the co-simulation: defaults, the case's Ts, design speed = road speed."""
    return LqgSettings(sample_period=case.sample_period, speed=road["speed"])


@dataclass(frozen=True)
class Coupling:
    """How a reference treats the road and the force (None step: the continuous truth).

    ``road_hold`` ``"end"`` holds ``z0(t_{k+1})`` on ``[t_k, t_{k+1})`` (what Gauss-Seidel
    gives the plant), ``"start"`` holds ``z0(t_k)`` (Jacobi); ``force_delay`` [s] delays
    each new force before it reaches the plant (Jacobi: one step).
    """

    step: float | None = None
    road_hold: str | None = None  # None (continuous), "end" or "start"
    force_delay: float = 0.0

    @classmethod
    def gauss_seidel(cls, step: float) -> "Coupling":
        return cls(step, "end", 0.0)

    @classmethod
    def jacobi(cls, step: float) -> "Coupling":
        return cls(step, "start", step)

    @classmethod
    def jacobi_road_only(cls, step: float) -> "Coupling":
        return cls(step, "start", 0.0)


TRUTH = Coupling()


def _merge(times: list[float], tol: float = 1e-12) -> list[float]:
    out: list[float] = []
    for t in sorted(times):
        if not out or t - out[-1] > tol:
            out.append(t)
    return out


def reference(case: Case, road: dict = BUMP_ROAD, stop_time: float = STOP_TIME,
              interval: float = COMPARE_INTERVAL, params: VehicleParams | None = None,
              coupling: Coupling = TRUTH, rtol: float = RTOL, atol: float = ATOL) -> Reference:
    """Integrate plant + sampled controller + road as one system (DOP853, rtol 1e-10, atol 1e-12).

    With the default ``coupling`` the road is continuous and every new force acts at once:
    the continuous-time truth. Returns the outputs at ``k * interval`` as the recorder sees
    them: the states, the controller's output ``u`` and ``acc5`` with the force the plant
    held on the interval that ends there (left limits).
    """
    wall = _time.perf_counter()
    params = params or VehicleParams()
    model = FullCarModel(params, linear=case.linear)
    profile = RoadProfile(_road_settings(road, params))
    n_out = round(stop_time / interval)
    out_times = [k * interval for k in range(n_out + 1)]
    runtime = LqgRuntime(design_lqg(params, lqg_settings(case, road))) if case.controller == "lqg" else None
    ts = case.sample_period
    samples = [j * ts for j in range(math.ceil(stop_time / ts - 1e-9))] if runtime else []
    delay = coupling.force_delay
    if delay > ts * (1 + 1e-9):
        raise ValueError(f"force_delay {delay} longer than the sample period {ts}")
    holds = []
    if coupling.road_hold is not None:
        n_hold = round(stop_time / coupling.step)
        holds = [k * coupling.step for k in range(n_hold + 1)]
        kinks = []
    else:
        kinks = _road_kinks(profile.settings, stop_time)
    applies = [t + delay for t in samples] if delay > 0 else []
    events = _merge(out_times + samples + holds + kinks + applies + [stop_time])
    events = [t for t in events if t <= stop_time + 1e-12]

    sample_set = {round(t / 1e-9) for t in samples}
    apply_set = {round(t / 1e-9) for t in applies}
    out_index = {round(t / 1e-9): k for k, t in enumerate(out_times)}

    x = np.zeros(2 * N_DOF)
    u_out = np.zeros(4)  # the controller's output
    u_plant = np.zeros(4)  # the force the plant is given
    pending: np.ndarray | None = None
    out = {name: np.zeros(n_out + 1) for name in OUTPUTS}

    def record(row, t, z0):
        acc = model.accelerations(x, z0, u_plant)
        for i in range(N_DOF):
            out[f"z{i + 1}"][row] = x[i]
            out[f"v{i + 1}"][row] = x[N_DOF + i]
        out["acc5"][row] = acc[4]
        for i in range(4):
            out[f"u{i + 1}"][row] = u_out[i]

    def road_on(a, b):
        """The road function on the segment [a, b] (a constant when held)."""
        if coupling.road_hold is None:
            return None
        k = math.floor(a / coupling.step + 1e-7)
        return profile.elevations((k + 1) * coupling.step if coupling.road_hold == "end" else k * coupling.step)

    z0_prev = profile.elevations(0.0)
    for i, a in enumerate(events):
        key = round(a / 1e-9)
        if key in out_index:
            record(out_index[key], a, z0_prev)  # left limits: forces and road before a
        if i == len(events) - 1:
            break
        if key in sample_set:
            # the sensors at t_j, acc5 from the force the plant held before t_j
            zr, _, _, _ = model.corner_forces(x, z0_prev, u_plant)
            acc = model.accelerations(x, z0_prev, u_plant)
            y = np.concatenate((zr, [acc[4], x[N_DOF + 5], x[N_DOF + 6]]))
            new = runtime.sample(y).copy()
        else:
            new = None
        if key in apply_set and pending is not None:
            u_plant, pending = pending, None
        if new is not None:
            u_out = new
            if delay > 0:
                pending = new
            else:
                u_plant = new
        b = events[i + 1]
        held = road_on(a, b)
        if held is None:
            fun = lambda t, s, u: model.derivatives(s, profile.elevations(t), u)  # noqa: E731
        else:
            fun = lambda t, s, u: model.derivatives(s, held, u)  # noqa: E731
        sol = solve_ivp(fun, (a, b), x, method="DOP853", rtol=rtol, atol=atol, args=(u_plant,))
        if not sol.success:
            raise RuntimeError(f"reference integration failed on [{a}, {b}]: {sol.message}")
        x = sol.y[:, -1]
        z0_prev = profile.elevations(b) if held is None else held
    return Reference(times=np.array(out_times), values=out, wall_time=_time.perf_counter() - wall)


def scenario_for(case: Case, step: float, road: dict = BUMP_ROAD, stop_time: float = STOP_TIME,
                 interval: float = COMPARE_INTERVAL):
    """The harness scenario of one co-simulation run of ``case`` at step ``h``."""
    from harness.scenario import from_data

    data = {
        "description": f"monolithic-reference study: {case.label}, h = {step * 1e3:g} ms",
        "controllers": [case.controller], "stop_time": stop_time, "step": step,
        "algorithm": case.algorithm, "output_interval": interval, "road": dict(road),
        "plant": {"linear": case.linear}, "controller": {"sample_period": case.sample_period},
        "record": [f"plant.{n}" for n in DISPLACEMENTS + VELOCITIES + ("acc5",)]
        + [f"controller.{n}" for n in FORCES],
    }
    return from_data(data, f"monolithic-{case.controller}-h{step * 1e3:g}ms")


def cosimulate(case: Case, step: float, road: dict = BUMP_ROAD, stop_time: float = STOP_TIME,
               interval: float = COMPARE_INTERVAL) -> tuple[np.ndarray, dict[str, np.ndarray], float]:
    """Run the FMUs through our master; returns (times, outputs by name, wall time)."""
    from harness.run import run_controller

    outcome = run_controller(scenario_for(case, step, road, stop_time, interval), case.controller)
    data = outcome.data
    values = {n: np.asarray(data[f"plant.{n}"]) for n in DISPLACEMENTS + VELOCITIES + ("acc5",)}
    values.update({n: np.asarray(data[f"controller.{n}"]) for n in FORCES})
    return np.asarray(data["time"]), values, outcome.summary.wall_time


def max_errors(values: dict[str, np.ndarray], ref: Reference) -> dict[str, float]:
    """max over the common time points of |co-simulation - reference|, per output."""
    return {n: float(np.max(np.abs(values[n] - ref.values[n]))) for n in OUTPUTS}


def group_errors(errors: dict[str, float]) -> dict[str, float]:
    """Max error over each column group of GROUPS."""
    return {label: max(errors[n] for n in names) for label, names, _ in GROUPS}


def observed_orders(steps: Sequence[float], errors: Sequence[float]) -> tuple[list[float], float]:
    """Orders between neighbouring steps, log(e_i+1/e_i)/log(h_i+1/h_i), and the least-squares slope."""
    h = np.asarray(steps, dtype=float)
    e = np.asarray(errors, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        pairwise = (np.log(e[1:] / e[:-1]) / np.log(h[1:] / h[:-1])).tolist()
        slope = float(np.polyfit(np.log(h), np.log(e), 1)[0]) if np.all(e > 0) else float("nan")
    return pairwise, slope


def semantic_coupling(case: Case, step: float) -> Coupling:
    """The reference that reproduces the master's coupling of ``case`` at step ``h`` exactly."""
    return Coupling.gauss_seidel(step) if case.algorithm == "gauss-seidel" else Coupling.jacobi(step)


def first_order_estimate(ref: Reference, step: float) -> dict[str, float]:
    """(h/2) max|dz/dt| per displacement: the error of a response shifted by half a step.

    A road held at the step's end (Gauss-Seidel) or start (Jacobi) leads or lags the true
    road by h/2 on average, so to first order the co-simulated response is the reference
    shifted in time by h/2, and its error is (h/2) * dz/dt.
    """
    return {z: 0.5 * step * float(np.max(np.abs(ref.values["v" + z[1:]]))) for z in DISPLACEMENTS}


@dataclass
class CaseResult:
    """Errors of one case at every step, and the decomposition of the error at some steps.

    ``errors[i]``: co-simulation at ``steps[i]`` vs the continuous truth. ``residual[h]``: vs
    the reference with the master's own coupling (road held as the master holds it, Jacobi's
    force delay): what the coupling model does not explain. ``delay[h]`` (Jacobi only): vs
    the reference with Jacobi's road hold but no force delay, i.e. the effect of the delay.
    """

    case: Case
    steps: tuple[float, ...]
    errors: list[dict[str, float]] = field(default_factory=list)
    residual: dict[float, dict[str, float]] = field(default_factory=dict)
    delay: dict[float, dict[str, float]] = field(default_factory=dict)
    estimate: list[dict[str, float]] = field(default_factory=list)
    reference_peaks: dict[str, float] = field(default_factory=dict)
    wall_times: list[float] = field(default_factory=list)
    reference_wall_time: float = 0.0

    def series(self, group: str) -> list[float]:
        return [group_errors(e)[group] for e in self.errors]

    def orders(self, group: str) -> tuple[list[float], float]:
        return observed_orders(self.steps, self.series(group))

    def delay_series(self, group: str) -> tuple[list[float], list[float]]:
        hs = sorted(self.delay)
        return hs, [group_errors(self.delay[h])[group] for h in hs]


def decomposable(case: Case, step: float) -> bool:
    """Whether the coupling reference exists: the controller's samples are communication points."""
    ratio = case.sample_period / step
    return case.controller == "passive" or abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1


def run_case(case: Case, steps: Sequence[float] = STEPS, road: dict = BUMP_ROAD,
             stop_time: float = STOP_TIME, ref: Reference | None = None,
             decompose: Sequence[float] = ()) -> CaseResult:
    """The truth once, and the co-simulation of ``case`` at each step compared with it.

    At the steps in ``decompose`` the co-simulation is also compared with the reference of
    its own coupling (and, for Jacobi, with the road hold alone).
    """
    ref = ref or reference(case, road, stop_time)
    result = CaseResult(case, tuple(steps), reference_wall_time=ref.wall_time,
                        reference_peaks={n: float(np.max(np.abs(v))) for n, v in ref.values.items()})
    for h in steps:
        times, values, wall = cosimulate(case, h, road, stop_time)
        if not np.allclose(times, ref.times, rtol=0, atol=1e-12):
            raise RuntimeError(f"recorded times of {case.label} at h = {h} differ from the reference grid")
        result.errors.append(max_errors(values, ref))
        result.estimate.append(first_order_estimate(ref, h))
        result.wall_times.append(wall)
        if any(abs(h - d) < 1e-12 for d in decompose) and decomposable(case, h):
            own = reference(case, road, stop_time, coupling=semantic_coupling(case, h))
            result.residual[h] = max_errors(values, own)
            if case.algorithm == "jacobi" and case.controller == "lqg":
                road_only = reference(case, road, stop_time, coupling=Coupling.jacobi_road_only(h))
                result.delay[h] = max_errors(values, road_only)
    return result


def default_cases() -> list[Case]:
    """The full grid: GS and Jacobi x passive and LQG x linear and nonlinear, Ts = 10 ms."""
    return [Case(controller=c, linear=lin, algorithm=a)
            for c in ("passive", "lqg") for lin in (False, True) for a in ("gauss-seidel", "jacobi")]


def shipped_period_cases() -> list[Case]:
    """LQG at the shipped Ts = 1 ms, nonlinear plant: h > Ts changes the controller."""
    return [Case(controller="lqg", linear=False, algorithm=a, sample_period=1e-3)
            for a in ("gauss-seidel", "jacobi")]


def run_study(cases: Sequence[Case], steps: Sequence[float] = STEPS, road: dict = BUMP_ROAD,
              stop_time: float = STOP_TIME, decompose: Sequence[float] = ()) -> list[CaseResult]:
    """run_case for every case (the truth is shared by the GS and Jacobi variants)."""
    refs: dict[tuple, Reference] = {}
    results = []
    for case in cases:
        key = (case.controller, case.linear, case.sample_period)
        if key not in refs:
            refs[key] = reference(case, road, stop_time)
        results.append(run_case(case, steps, road, stop_time, refs[key], decompose))
    return results


# --------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.2e}"


_STYLES = {("passive", False): ("tab:blue", "o"), ("passive", True): ("tab:cyan", "s"),
           ("lqg", False): ("tab:red", "o"), ("lqg", True): ("tab:orange", "s")}


def _style(c: Case) -> tuple[str, str, str]:
    colour, marker = _STYLES[(c.controller, c.linear)]
    if c.sample_period != STUDY_SAMPLE_PERIOD and c.controller == "lqg":
        colour, marker = "tab:purple", "^"
    return colour, marker, "-" if c.algorithm == "gauss-seidel" else "--"


def _plot(results: list[CaseResult], path: Path) -> None:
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


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the convergence study, write ``monolithic_convergence.png``, return the markdown."""
    figures_dir = Path(figures_dir)
    steps = (1e-4, 1e-3, 5e-3) if quick else STEPS
    decompose = (1e-3, 5e-3) if quick else tuple(h for h in STEPS if h >= 5e-4)
    stop_time = QUICK_STOP_TIME if quick else STOP_TIME
    cases = default_cases() + shipped_period_cases()
    wall = _time.perf_counter()
    results = run_study(cases, steps, BUMP_ROAD, stop_time, decompose)
    wall = _time.perf_counter() - wall
    _plot(results, figures_dir / "monolithic_convergence.png")
    return _markdown(results, steps, stop_time, wall)


def _markdown(results: list[CaseResult], steps, stop_time: float, wall: float) -> str:
    rate = road_rate_max(BUMP_ROAD)
    r = BUMP_ROAD
    lines = [
        "**Reference (the truth).** The same closed loop integrated as one system: the plant's equations "
        "(`FullCarModel.derivatives`, nonlinear or linear), the road `RoadProfile.elevations` evaluated "
        "continuously, the LQG controller (`LqgRuntime` on `design_lqg`) as a zero-order hold at its sample "
        "period, measuring y(t_j) just before its update (acc5 with the force held before t_j). scipy DOP853, "
        "rtol 1e-10, atol 1e-12, restarted at every sample instant, every output point and every edge of the bump.",
        "",
        f"**Run.** A {r['bump_height'] * 1e3:g} mm, {r['bump_length']:g} m cosine bump under the left wheels "
        f"({r['bump_position']:g} m ahead, {r['speed']:g} m/s; max |dz0/dt| = {rate:.3f} m/s), {stop_time:g} s, "
        f"communication steps h = {', '.join(f'{h * 1e3:g}' for h in steps)} ms, the FMUs through our master "
        "(`harness.run.run_controller`), Gauss-Seidel (derived order road, controller, plant) and Jacobi. "
        "Error = max over the common communication points (every 10 ms) of |co-simulation - reference|; "
        "u and acc5 as left limits (what the recorder sees after a step).",
        "",
        f"**Sample period.** The study runs the controller at Ts = {STUDY_SAMPLE_PERIOD * 1e3:g} ms, the "
        "least common multiple of the steps: every h then samples at the same instants and the discrete "
        "controller is the same, so what remains is the coupling error. At the shipped Ts = 1 ms "
        "(the `Ts=1 ms` rows) a step h > Ts can only sample at communication points, every h, with u held "
        "over h and the filter predicting without measurements in between: a different controller, whose "
        "difference from the 1 ms reference is also O(h) in the states but no longer regular in u.",
        "",
        "| case | h [ms] | " + " | ".join(f"{g} [{u}]" for g, _, u in GROUPS) + " |",
        "|---|---:|" + "---:|" * len(GROUPS),
    ]
    for res in results:
        for i, h in enumerate(res.steps):
            ge = group_errors(res.errors[i])
            lines.append(f"| {res.case.label} | {h * 1e3:g} | " + " | ".join(
                "-" if (res.case.controller == "passive" and g == "u1..u4") else _fmt(ge[g])
                for g, _, _ in GROUPS) + " |")
    peaks = group_errors(results[0].reference_peaks)
    lines += ["", "Peak values of the reference for scale (passive, nonlinear): " + ", ".join(
        f"{g} {peaks[g]:.3g} {u}" for g, _, u in GROUPS if g != "u1..u4") + "; LQG force "
        f"{max(group_errors(x.reference_peaks)['u1..u4'] for x in results):.3g} N.", ""]
    lines += ["**Observed order** p: least-squares slope of log e against log h over all steps (in brackets the "
              "orders between neighbouring steps, log(e_i+1/e_i) / log(h_i+1/h_i)).", "",
              "| case | z1..z4 | z5 | z6 | z7 | acc5 | u1..u4 |", "|---|---|---|---|---|---|---|"]
    for res in results:
        cells = []
        for g in ("z1..z4", "z5", "z6", "z7", "acc5", "u1..u4"):
            if res.case.controller == "passive" and g == "u1..u4":
                cells.append("-")
                continue
            pw, slope = res.orders(g)
            cells.append(f"{slope:.2f} ({', '.join(f'{p:.2f}' for p in pw)})")
        lines.append(f"| {res.case.label} | " + " | ".join(cells) + " |")
    lines += ["", "![convergence](figures/monolithic_convergence.png)", ""]
    lines += _decomposition(results)
    lines += _conclusions(results)
    lines.append(f"\n(Study wall time {wall:.0f} s.)")
    return "\n".join(lines)


def _decomposition(results: list[CaseResult]) -> list[str]:
    lines = ["**Where the error comes from.** Two more references per step, integrated the same way: one with the "
             "master's own coupling (road held at the step's end for Gauss-Seidel, at its start for Jacobi; "
             "Jacobi's new force reaching the plant one step late), one with Jacobi's road hold but no force "
             "delay. The co-simulation's distance to the first is what the coupling model does not explain "
             "(the plant's RK4 substeps of <= 1 ms; rounding for the exactly discretized linear plant); its "
             "distance to the second is the effect of the one-step delay alone.", "",
             "| case | h [ms] | vs truth z1..z4 [m] | vs own coupling z1..z4 [m] | vs own coupling u [N] | "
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
    lines.append("")
    return lines


def _conclusions(results: list[CaseResult]) -> list[str]:
    by = {r.case: r for r in results}
    out = []
    ratios = []
    for r in results:
        for i, h in enumerate(r.steps):
            est = r.estimate[i]
            ratios += [r.errors[i][z] / est[z] for z in DISPLACEMENTS
                       if r.case.algorithm == "gauss-seidel" and r.case.sample_period == STUDY_SAMPLE_PERIOD
                       and est[z] > 0 and h <= 1e-3]
    slopes = [r.orders(g)[1] for r in results if r.case.sample_period == STUDY_SAMPLE_PERIOD
              for g in ("z1..z4", "z5", "z6", "z7")]
    out.append(
        f"**What the orders mean.** Every displacement converges with order 1 (least-squares slopes "
        f"{min(slopes):.3f} to {max(slopes):.3f} over the Ts = 10 ms cases): the co-simulation's error is first order "
        "in the communication step, as a zero-order hold of a continuous input must be. The error is almost "
        "entirely the road hold: the master gives the plant the road at one end of each step, on average "
        "h/2 early (Gauss-Seidel) or late (Jacobi), so the response is the reference shifted by h/2 and its "
        "error is (h/2) max|dz/dt|; measured / that estimate = "
        f"{min(ratios):.3f} to {max(ratios):.3f} over all Gauss-Seidel displacements at h <= 1 ms. Against the "
        "reference that holds the road the same way the co-simulation agrees to the plant integrator's accuracy, "
        "so the master adds nothing else: Gauss-Seidel with the derived order (controller before plant) is an "
        "exact sampled-data loop when h divides Ts.")
    gs = by.get(Case("lqg", False, "gauss-seidel"))
    jac = by.get(Case("lqg", False, "jacobi"))
    if gs and jac:
        r_w = np.array(jac.series("z1..z4")) / np.array(gs.series("z1..z4"))
        r_u = np.array(jac.series("u1..u4")) / np.array(gs.series("u1..u4"))
        r_b = np.array(jac.series("z5")) / np.array(gs.series("z5"))
        hs, d = jac.delay_series("z1..z4")
        pw, slope = observed_orders(hs, d) if len(hs) > 1 else ([], float("nan"))
        out.append(
            "\n**The Jacobi delay.** In closed loop Jacobi feeds the plant the force computed one step earlier. Its "
            "error is larger than Gauss-Seidel's in the wheels (ratio Jacobi/GS "
            f"{r_w.min():.2f}-{r_w.max():.2f} over h, LQG nonlinear) and in the force ({r_u.min():.2f}-{r_u.max():.2f}); "
            f"in body heave it is smaller ({r_b.min():.2f}-{r_b.max():.2f}) because there Jacobi's late road and late "
            "force partly cancel. Separated from the road hold, the delay's own effect on the wheels is "
            + ", ".join(f"{e:.2e} m at {h * 1e3:g} ms" for h, e in zip(hs, d))
            + (f" (order {slope:.2f})" if math.isfinite(slope) else "")
            + ": first order, as a delay of h is.")
    gp = by.get(Case("passive", False, "gauss-seidel"))
    jp = by.get(Case("passive", False, "jacobi"))
    if gp and jp:
        r_p = np.array(jp.series("z1..z4")) / np.array(gp.series("z1..z4"))
        out.append(f"\nOpen loop (passive) the two schemes differ only in the road's side of the step: Jacobi/GS wheel "
                   f"error ratio {r_p.min():.3f}-{r_p.max():.3f}.")
    return out
