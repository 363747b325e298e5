"""Co-simulation against the monolithic reference (harness.verify.monolithic).

Source of truth: the same closed loop (plant equations, continuous road, sampled LQG
controller as a zero-order hold) integrated as one system by scipy's DOP853 at rtol 1e-10,
atol 1e-12. The co-simulation holds the road over each communication step (Gauss-Seidel:
its value at the step's end, Jacobi: at its start) and, with Jacobi, gives the plant the
force one step late; both are first-order errors in the step h, which the tests assert as
convergence properties, and as agreement to integrator accuracy with references that
reproduce the master's coupling exactly.

Run: the 50 mm bump under the left wheels at 10 m/s (BUMP, stated here), 1.5 s, controller
Ts = 10 ms (every step in the study divides it, so the controller samples at the same instants
for every h). Every tolerance is this file's, with its reason next to it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.verify import monolithic as mono
from harness.verify.monolithic import Case, Coupling, group_errors, max_errors, observed_orders

# The run, stated here so that the bounds below follow from it: a 50 mm, 1 m cosine bump under
# the left wheels, 1 m ahead of the front axle, at 10 m/s.
BUMP = {"profile": "bump", "bump_height": 0.05, "bump_length": 1.0, "bump_position": 1.0,
        "bump_sides": "left", "speed": 10.0}
# z0(x) = H/2 (1 - cos(2 pi x / L)) has the largest slope pi H / L; at speed V the road rate is
# pi H V / L (closed form)
ROAD_RATE = math.pi * BUMP["bump_height"] * BUMP["speed"] / BUMP["bump_length"]
DISPLACEMENTS = tuple(f"z{i}" for i in range(1, 8))
STUDY_TS = 1e-2  # [s] the study's controller period: a multiple of every step below
GS_LQG = Case("lqg", linear=False, algorithm="gauss-seidel", sample_period=STUDY_TS)
JACOBI_LQG = Case("lqg", linear=False, algorithm="jacobi", sample_period=STUDY_TS)
FAST_STEPS = (1e-3, 5e-4, 1e-4)
GRID_STEPS = (1e-4, 5e-4, 1e-3, 2e-3, 5e-3)
# the plant's RK4 substeps (<= 1 ms) agree with a tight reference to ~1e-8 m (fullcar.plant)
RK4_BOUND = 1e-7  # [m], [rad]


def first_order_error(ref: mono.Reference, step: float) -> dict[str, float]:
    """(h/2) max|dz/dt| per displacement: the error of a response shifted by half a step.

    A road held at one end of the step leads or lags the true road by h/2 on average, so to
    first order the response is the truth shifted by h/2 (Taylor: e = (h/2) dz/dt).
    """
    return {z: 0.5 * step * float(np.max(np.abs(ref.values["v" + z[1:]]))) for z in DISPLACEMENTS}


def test_observed_orders_of_a_power_law():
    """Source of truth: closed form. e = c h^p gives order p between any two steps and as the slope."""
    h = [1e-4, 1e-3, 5e-3]
    pairwise, slope = observed_orders(h, [3.0 * x**1.5 for x in h])
    assert pairwise == pytest.approx([1.5, 1.5], rel=1e-12) and slope == pytest.approx(1.5, rel=1e-12)


@pytest.fixture(scope="module")
def truth(fmus):
    return mono.reference(GS_LQG, BUMP)


@pytest.fixture(scope="module")
def gs(fmus, truth):
    """{h: (errors vs truth, outputs)} for Gauss-Seidel, LQG, nonlinear plant."""
    out = {}
    for h in FAST_STEPS:
        _, values, _ = mono.cosimulate(GS_LQG, h, BUMP)
        out[h] = (max_errors(values, truth), values)
    return out


@pytest.fixture(scope="module")
def jacobi_1ms(fmus, truth):
    _, values, _ = mono.cosimulate(JACOBI_LQG, 1e-3, BUMP)
    return max_errors(values, truth), values


def test_reference_is_converged():
    """The reference's own error: rtol 1e-10 against rtol 1e-12, far below any co-simulation error here."""
    loose = mono.reference(GS_LQG, BUMP, stop_time=0.6)
    tight = mono.reference(GS_LQG, BUMP, stop_time=0.6, rtol=1e-12, atol=1e-14)
    diff = max(float(np.max(np.abs(loose.values[z] - tight.values[z]))) for z in DISPLACEMENTS)
    assert diff < 1e-9


def test_gauss_seidel_converges_with_order_one(gs):
    """Halving h from 1 ms halves the error of every displacement: order >= 0.8 (and not above 1.2)."""
    for z in DISPLACEMENTS:
        e1, e05, e01 = (gs[h][0][z] for h in FAST_STEPS)
        (p1, p2), _ = observed_orders([1e-3, 5e-4, 1e-4], [e1, e05, e01])
        assert e05 / e1 <= 0.5 ** 0.8, (z, e1, e05)
        assert 0.8 <= p1 <= 1.2 and 0.8 <= p2 <= 1.2, (z, p1, p2)


def test_error_at_smallest_step_is_the_road_hold(gs, truth):
    """At h = 0.1 ms the error is bounded by the road-hold error and equals its first-order estimate.

    The plant sees the road held over each step, an input error of at most |dz0/dt|max * h
    (1.6e-4 m here). Displacements follow the road with gain <= 1 at these time scales, and
    an angle is a displacement difference over a lever arm of at least s = 0.75 m. Sharper:
    held at the step's end the road leads by h/2 on average, so the response is the truth
    shifted by h/2 and the error is (h/2) max|dz/dt| to first order.
    """
    h = 1e-4
    errors = gs[h][0]
    bound = ROAD_RATE * h
    lever = min(0.75, 1.0, 1.8)  # s, b, a of the paper's vehicle
    for z in DISPLACEMENTS:
        limit = bound if z in ("z1", "z2", "z3", "z4", "z5") else bound / lever
        assert errors[z] <= limit, (z, errors[z], limit)
    estimate = first_order_error(truth, h)
    for z in DISPLACEMENTS:
        assert 0.9 <= errors[z] / estimate[z] <= 1.1, (z, errors[z], estimate[z])


def test_master_adds_nothing_but_its_coupling(gs, jacobi_1ms):
    """Against references that hold the road as the master does (and delay Jacobi's force by h), the
    co-simulation agrees to the plant integrator's accuracy: that is all the coupling error there is."""
    h = 1e-3
    own_gs = mono.reference(GS_LQG, BUMP, coupling=Coupling.gauss_seidel(h))
    own_jacobi = mono.reference(JACOBI_LQG, BUMP, coupling=Coupling.jacobi(h))
    for values, own in ((gs[h][1], own_gs), (jacobi_1ms[1], own_jacobi)):
        err = max_errors(values, own)
        assert max(err[z] for z in DISPLACEMENTS) < RK4_BOUND
        # forces through the gain K ~ 1e4 N/m from state errors ~1e-8
        assert max(err[f"u{i}"] for i in range(1, 5)) < 1e-2


def test_jacobi_one_step_delay(gs, jacobi_1ms):
    """Jacobi's force reaches the plant one step late: a larger wheel and force error than Gauss-Seidel's,
    and, separated from the road hold, an O(h) error of its own far above integrator accuracy."""
    h = 1e-3
    e_gs, e_j = group_errors(gs[h][0]), group_errors(jacobi_1ms[0])
    assert e_j["z1..z4"] > 1.05 * e_gs["z1..z4"]
    assert e_j["u1..u4"] > 1.05 * e_gs["u1..u4"]
    road_only = mono.reference(JACOBI_LQG, BUMP, coupling=Coupling.jacobi_road_only(h))
    delay = group_errors(max_errors(jacobi_1ms[1], road_only))
    # the delay alone: a shift of h in a force of ~100 N changing over ~0.1 s
    assert 100 * RK4_BOUND < delay["z1..z4"] < e_j["z1..z4"]
    assert delay["z1..z4"] > 0.05 * e_j["z1..z4"]


# --------------------------------------------------------------------------------------
# The full grid
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def grid(fmus):
    cases = mono.default_cases() + mono.shipped_period_cases()
    assert {c.sample_period for c in mono.default_cases()} == {STUDY_TS}
    return {r.case: r for r in mono.run_study(cases, GRID_STEPS, BUMP, decompose=(5e-4, 1e-3, 2e-3, 5e-3))}


@pytest.mark.slow
def test_grid_orders(grid):
    """Every displacement, every case at Ts = 10 ms: least-squares order 1 +- 0.05, each interval >= 0.8."""
    for case, res in grid.items():
        if case.sample_period != STUDY_TS:
            continue
        groups = ["z1..z4", "z5", "z6", "z7"] + (["u1..u4"] if case.controller == "lqg" else [])
        for g in groups:
            pairwise, slope = res.orders(g)
            assert 0.95 <= slope <= 1.05, (case.label, g, slope)
            assert min(pairwise) >= 0.8, (case.label, g, pairwise)


@pytest.mark.slow
def test_grid_coupling_residual(grid):
    """At every decomposed step the co-simulation equals the reference of its own coupling:
    to RK4 accuracy for the nonlinear plant, to rounding for the exactly discretized linear one."""
    for case, res in grid.items():
        assert res.residual, case.label
        limit = 1e-12 if case.linear else RK4_BOUND
        for h, err in res.residual.items():
            assert max(err[z] for z in DISPLACEMENTS) < limit, (case.label, h)


@pytest.mark.slow
def test_grid_jacobi_delay(grid):
    """Closed loop: Jacobi's wheel and force errors exceed Gauss-Seidel's at every h, and the delay's own
    error has order 1. Open loop: the two schemes differ only in the road's side of the step (+-5 %)."""
    for linear in (False, True):
        for controller in ("passive", "lqg"):
            g = grid[Case(controller, linear, "gauss-seidel", STUDY_TS)]
            j = grid[Case(controller, linear, "jacobi", STUDY_TS)]
            ratio = np.array(j.series("z1..z4")) / np.array(g.series("z1..z4"))
            if controller == "lqg":
                assert np.all(ratio > 1.05), (linear, ratio)
                assert np.all(np.array(j.series("u1..u4")) > 1.05 * np.array(g.series("u1..u4")))
                hs, d = j.delay_series("z1..z4")
                _, slope = observed_orders(hs, d)
                assert 0.9 <= slope <= 1.1, (linear, slope)
            else:
                assert np.all(np.abs(ratio - 1.0) < 0.05), (linear, ratio)


@pytest.mark.slow
def test_grid_shipped_sample_period(grid):
    """Ts = 1 ms: for h <= Ts the displacements converge with order 1 like the Ts = 10 ms study; for h > Ts
    the controller samples only every h, and the force error stops following the coupling's order."""
    for algorithm in ("gauss-seidel", "jacobi"):
        res = grid[Case("lqg", False, algorithm, sample_period=1e-3)]
        for g in ("z1..z4", "z5", "z6", "z7"):
            pairwise, _ = res.orders(g)
            assert all(0.95 <= p <= 1.05 for p in pairwise[:2]), (algorithm, g, pairwise)
        u = res.series("u1..u4")
        # e(h_i+1) / e(h_i) relative to h_i+1 / h_i: 1 for an error proportional to h
        regular = [u[i + 1] / u[i] / (GRID_STEPS[i + 1] / GRID_STEPS[i]) for i in range(len(GRID_STEPS) - 1)]
        assert math.isclose(regular[0], 1.0, rel_tol=0.05), regular
        assert any(abs(r - 1.0) > 0.2 for r in regular[2:]), regular
