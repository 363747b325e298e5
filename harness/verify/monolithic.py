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

from fullcar.assembly import settings_from_parameters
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
    return settings_from_parameters({"wheelbase": params.wheelbase, **road}, RoadSettings)[0]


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


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the convergence study, write ``monolithic_convergence.png``, return the markdown."""
    from .monolithic_report import make_section as _make_section

    return _make_section(figures_dir, quick)
