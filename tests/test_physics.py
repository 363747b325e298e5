"""Tests of the vehicle physics: ``fullcar.params``, ``fullcar.model``, ``fullcar.linear``, ``fullcar.plant``.

Source of truth throughout is the paper (Likaj et al., "Design and control of full vehicle
suspension system", shared/reference/000_5351516b0d8a7d60.txt), eqs. (1)-(7) and Tables 1-2,
with DESIGN.md's symbol exchange (z6 = pitch with arms a, b; z7 = roll with arm s), written
out below by hand, scalar by scalar, independently of the package's matrix formulation.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fullcar.linear import OUTPUT_NAMES, linearize
from fullcar.model import FullCarModel
from fullcar.params import GRAVITY, PARAMETER_NAMES, ParameterError, VehicleParams
from fullcar.plant import DivergenceError, Plant, PlantSettings

# --------------------------------------------------------------------------------------
# Independent transcription of the paper's eqs. (1)-(7) (DESIGN.md symbol exchange)
# --------------------------------------------------------------------------------------


def paper_accelerations(p, x, z0, u, linear=False):
    """q'' from eqs. (1)-(7) of the paper, transcribed scalar by scalar.

    The paper writes z7 with the arms a, b and z6 with s; DESIGN.md keeps the physics and
    exchanges the two symbols, so here z6 is pitch (arms a, -b) and z7 roll (arms -s, +s).
    The actuator force u_i acts in parallel with spring i and damper i, with their sign.
    With ``linear`` only the linear terms of eqs. (4)-(6) are kept.
    """
    z1, z2, z3, z4, z5, z6, z7 = (float(v) for v in x[:7])
    v1, v2, v3, v4, v5, v6, v7 = (float(v) for v in x[7:14])
    z01, z02, z03, z04 = (float(v) for v in z0)
    u1, u2, u3, u4 = (float(v) for v in u)
    a, b, s = p.a, p.b, p.s
    # Table 2 equalities: a21 = a11, a41 = a31, c21 = c11, c41 = c31, k21 = k11, k41 = k31, ...
    a11 = a21 = p.a11
    a12 = a22 = p.a12
    a13 = a23 = p.a13
    a31 = a41 = p.a31
    a32 = a42 = p.a32
    a33 = a43 = p.a33
    c11 = c21 = p.c11
    c12 = c22 = p.c12
    c31 = c41 = p.c31
    c32 = c42 = p.c32
    k11 = k21 = p.k11
    k12 = k22 = p.k12
    k31 = k41 = p.k31
    k32 = k42 = p.k32
    if linear:
        a12 = a22 = a13 = a23 = a32 = a42 = a33 = a43 = 0.0
        c12 = c22 = c32 = c42 = 0.0
        k12 = k22 = k32 = k42 = 0.0
    # (1) spring deflections
    zr1 = z5 + a * z6 - s * z7 - z1
    zr2 = z5 + a * z6 + s * z7 - z2
    zr3 = z5 - b * z6 - s * z7 - z3
    zr4 = z5 - b * z6 + s * z7 - z4
    # (2) relative velocities
    dzr1 = v5 + a * v6 - s * v7 - v1
    dzr2 = v5 + a * v6 + s * v7 - v2
    dzr3 = v5 - b * v6 - s * v7 - v3
    dzr4 = v5 - b * v6 + s * v7 - v4
    # (3) tire deformations
    zr5 = z1 - z01
    zr6 = z2 - z02
    zr7 = z3 - z03
    zr8 = z4 - z04
    # (4) tires
    F1 = a11 * zr5 + a12 * zr5**2 - a13 * zr5**3
    F2 = a21 * zr6 + a22 * zr6**2 - a23 * zr6**3
    F5 = a31 * zr7 + a32 * zr7**2 - a33 * zr7**3
    F6 = a41 * zr8 + a42 * zr8**2 - a43 * zr8**3
    # (5) springs
    F3 = c11 * zr1 + c12 * zr1**3
    F4 = c21 * zr2 + c22 * zr2**3
    F7 = c31 * zr3 + c32 * zr3**3
    F8 = c41 * zr4 + c42 * zr4**3
    # (6) shock absorbers
    F9 = k11 * dzr1 + k12 * dzr1**2 * math.copysign(1.0, dzr1) * (dzr1 != 0.0)
    F10 = k21 * dzr2 + k22 * dzr2**2 * math.copysign(1.0, dzr2) * (dzr2 != 0.0)
    F11 = k31 * dzr3 + k32 * dzr3**2 * math.copysign(1.0, dzr3) * (dzr3 != 0.0)
    F12 = k41 * dzr4 + k42 * dzr4**2 * math.copysign(1.0, dzr4) * (dzr4 != 0.0)
    # actuators in parallel with spring and damper
    S1, S2, S3, S4 = F3 + F9 + u1, F4 + F10 + u2, F7 + F11 + u3, F8 + F12 + u4
    # (7) with the symbol exchange
    dd1 = (S1 - F1) / p.m1
    dd2 = (S2 - F2) / p.m1
    dd3 = (S3 - F5) / p.m2
    dd4 = (S4 - F6) / p.m2
    dd5 = -(S1 + S2 + S3 + S4) / p.m
    dd6 = ((S3 + S4) * b - (S1 + S2) * a) / p.J6  # the paper's J7 line: pitch
    dd7 = (S1 + S3 - S2 - S4) * s / p.J7  # the paper's J6 line: roll
    return np.array([dd1, dd2, dd3, dd4, dd5, dd6, dd7])


def paper_derivatives(p, x, z0, u, linear=False):
    """dx/dt = (q', q'') from ``paper_accelerations``."""
    return np.concatenate((np.asarray(x[7:14], dtype=float), paper_accelerations(p, x, z0, u, linear)))


def random_params(rng):
    """Vehicle parameters with every value drawn independently, front and rear different."""
    def draw(lo, hi):
        return float(rng.uniform(lo, hi))

    return VehicleParams(
        m1=draw(25, 60), m2=draw(25, 60), m=draw(900, 2200), J6=draw(1500, 3500), J7=draw(300, 800),
        a=draw(0.9, 1.9), b=draw(0.9, 1.9), s=draw(0.6, 0.9),
        a11=draw(5e4, 3e5), a12=draw(1e4, 8e4), a13=draw(1e4, 5e4),
        a31=draw(5e4, 3e5), a32=draw(1e4, 8e4), a33=draw(1e4, 5e4),
        c11=draw(1e4, 6e4), c12=draw(1e3, 2e4), c31=draw(1e4, 6e4), c32=draw(1e3, 2e4),
        k11=draw(1e3, 8e3), k12=draw(100, 2000), k31=draw(1e3, 8e3), k32=draw(100, 2000),
    )


def random_point(rng):
    """A random state (deflections ~ cm, rates ~ 0.5 m/s), road and actuator forces."""
    x = np.concatenate((rng.normal(0.0, 0.03, 7), rng.normal(0.0, 0.5, 7)))
    z0 = rng.normal(0.0, 0.03, 4)
    u = rng.normal(0.0, 800.0, 4)
    return x, z0, u


PARAM_CASES = [VehicleParams()] + [random_params(np.random.default_rng(seed)) for seed in (1, 2, 3)]


# --------------------------------------------------------------------------------------
# 1. Equations of motion
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("linear", [False, True], ids=["nonlinear", "linear"])
@pytest.mark.parametrize("case", range(len(PARAM_CASES)))
def test_accelerations_match_paper_eq7(case, linear):
    """FullCarModel.accelerations equals the hand transcription of eqs. (1)-(7).

    Source of truth: ``paper_accelerations`` above (the paper's equations, DESIGN.md
    exchange), for the paper's parameters and for random ones with front != rear so that any
    corner/axle or pitch/roll index mix-up shows. Both are the same arithmetic in a different
    order, so agreement is to rounding: rtol 1e-11 on the acceleration scale.
    """
    p = PARAM_CASES[case]
    model = FullCarModel(p, linear=linear)
    rng = np.random.default_rng(100 + case)
    for _ in range(25):
        x, z0, u = random_point(rng)
        expected = paper_accelerations(p, x, z0, u, linear=linear)
        got = model.accelerations(x, z0, u)
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-11 * scale)
        np.testing.assert_allclose(model.derivatives(x, z0, u), paper_derivatives(p, x, z0, u, linear),
                                   rtol=1e-11, atol=1e-11 * scale)


def test_linear_model_drops_only_nonlinear_terms():
    """linear=True equals the nonlinear model of the same vehicle with a12=a13=c12=k12=...=0.

    Source of truth: eqs. (4)-(6) with the nonlinear coefficients zero are exactly linear.
    """
    p = PARAM_CASES[2]
    zero = p.with_values(a12=0.0, a13=0.0, a32=0.0, a33=0.0, c12=0.0, c32=0.0, k12=0.0, k32=0.0)
    rng = np.random.default_rng(7)
    for _ in range(10):
        x, z0, u = random_point(rng)
        np.testing.assert_allclose(FullCarModel(p, linear=True).accelerations(x, z0, u),
                                   FullCarModel(zero).accelerations(x, z0, u), rtol=1e-12, atol=1e-9)


def test_corner_forces_match_eqs_1_to_6():
    """zr, vr, Fc, Ft of ``corner_forces`` equal eqs. (1)-(6) (hand-written for corner 3).

    Source of truth: eq. (1) zr3 = z5 - b z6 - s z7 - z3 (exchanged), (2), (4) F5, (5) F7, (6) F11.
    """
    p = PARAM_CASES[1]
    rng = np.random.default_rng(11)
    x, z0, u = random_point(rng)
    zr, vr, fc, ft = FullCarModel(p).corner_forces(x, z0, u)
    zr3 = x[4] - p.b * x[5] - p.s * x[6] - x[2]
    vr3 = x[11] - p.b * x[12] - p.s * x[13] - x[9]
    zt3 = x[2] - z0[2]
    assert zr[2] == pytest.approx(zr3, rel=1e-13, abs=1e-16)
    assert vr[2] == pytest.approx(vr3, rel=1e-13, abs=1e-16)
    assert fc[2] == pytest.approx(p.c31 * zr3 + p.c32 * zr3**3 + p.k31 * vr3 + p.k32 * vr3 * abs(vr3) + u[2],
                                  rel=1e-12)
    assert ft[2] == pytest.approx(p.a31 * zt3 + p.a32 * zt3**2 - p.a33 * zt3**3, rel=1e-12)


def test_equilibrium_is_zero():
    """Zero state, road and force give zero derivatives (deviations from static equilibrium)."""
    d = FullCarModel(VehicleParams()).derivatives(np.zeros(14), np.zeros(4), np.zeros(4))
    assert np.all(d == 0.0)


# --------------------------------------------------------------------------------------
# 2. Linearization
# --------------------------------------------------------------------------------------


def central_jacobian(f, x0, h):
    """Central finite-difference Jacobian of f at x0 with step h."""
    cols = []
    for j in range(len(x0)):
        e = np.zeros(len(x0))
        e[j] = h
        cols.append((f(x0 + e) - f(x0 - e)) / (2.0 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("case", [0, 1, 3])
def test_linearize_state_matrices_vs_finite_differences(case):
    """A, Br, Bu of ``linearize`` vs central differences of the nonlinear derivatives at equilibrium.

    Source of truth: the nonlinear model's Jacobian at the origin. With step h = 1e-8 (m, m/s;
    1 N for u) the central difference is exact for the quadratic tire term, off by
    c12 h^2 / c11 ~ 1e-16 relative for the cubic terms and by k12 h / k11 ~ 4e-9 for the odd
    k12 v|v| damper term (whose central difference at 0 is k12 h), rounding ~1e-8 (eps / h):
    rtol 1e-6 is ample.
    (The nonlinear model itself is checked against the paper in the tests above.)
    """
    p = PARAM_CASES[case]
    model = FullCarModel(p)
    lm = linearize(p)
    x0, z00, u0 = np.zeros(14), np.zeros(4), np.zeros(4)
    A_fd = central_jacobian(lambda x: model.derivatives(x, z00, u0), x0, 1e-8)
    Br_fd = central_jacobian(lambda z: model.derivatives(x0, z, u0), z00, 1e-8)
    Bu_fd = central_jacobian(lambda u: model.derivatives(x0, z00, u), u0, 1.0)
    for got, fd in ((lm.A, A_fd), (lm.Br, Br_fd), (lm.Bu, Bu_fd)):
        np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(fd)))


@pytest.mark.parametrize("case", [0, 2])
def test_linearize_output_matrices_vs_finite_differences(case):
    """C, Dr, Du of ``linearize`` vs central differences of ``Plant.outputs`` at equilibrium.

    Source of truth: the Jacobian of the nonlinear output map (z, v, acc, zr, vr, Ft in
    OUTPUT_NAMES order) of the nonlinear plant; same step and tolerance argument as for A.
    """
    p = PARAM_CASES[case]
    plant = Plant(p)
    lm = linearize(p)
    assert len(OUTPUT_NAMES) == 7 * 3 + 4 * 3

    def out(x, z0, u):
        plant.state = np.array(x, dtype=float)
        return plant.outputs(z0, u)

    x0, z00, u0 = np.zeros(14), np.zeros(4), np.zeros(4)
    C_fd = central_jacobian(lambda x: out(x, z00, u0), x0, 1e-8)
    Dr_fd = central_jacobian(lambda z: out(x0, z, u0), z00, 1e-8)
    Du_fd = central_jacobian(lambda u: out(x0, z00, u), u0, 1.0)
    for got, fd in ((lm.C, C_fd), (lm.Dr, Dr_fd), (lm.Du, Du_fd)):
        np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(fd)))


# --------------------------------------------------------------------------------------
# 3. Natural frequencies
# --------------------------------------------------------------------------------------


def quarter_car_omega2(ms, mu, ks, kt):
    """Roots w^2 of ms mu w^4 - (ms (ks + kt) + mu ks) w^2 + ks kt = 0 (undamped 2-DOF quarter car)."""
    bq = ms * (ks + kt) + mu * ks
    disc = math.sqrt(bq * bq - 4.0 * ms * mu * ks * kt)
    return [(bq - disc) / (2.0 * ms * mu), (bq + disc) / (2.0 * ms * mu)]


def undamped_omega2(p):
    """Eigenvalues w^2 of M^-1 K, K the stiffness of the linearized model (from -A[q'', q])."""
    A = linearize(p).A
    w2 = np.linalg.eigvals(-A[7:, :7])
    assert np.max(np.abs(w2.imag)) < 1e-9 * np.max(np.abs(w2))
    return np.sort(w2.real)


@pytest.mark.parametrize("lever,mu,J6,J7,ks,kt", [
    (1.4, 40.0, 2460.0, 460.0, 30000.0, 80000.0),
    (1.25, 55.0, 1800.0, 650.0, 22000.0, 190000.0),
])
def test_symmetric_vehicle_modes_closed_form(lever, mu, J6, J7, ks, kt):
    """Undamped frequencies of a symmetric car (a = b, m1 = m2, front = rear) in closed form.

    Derivation (each corner: spring ks, tire kt, wheel mass mu; body m, J6, J7):
      - heave (z1 = .. = z4 = zw, z5): m z5'' = -4 ks (z5 - zw), mu zw'' = ks (z5 - zw) - kt zw,
        i.e. the quarter car with sprung mass m/4;
      - pitch (z1 = z2 = -z3 = -z4 = zf, y = a z6): J6 z6'' = -4 a ks (a z6 - zf), so
        (J6 / (4 a^2)) y'' = -ks (y - zf): the quarter car with sprung mass J6 / (4 a^2);
      - roll (z2 = z4 = -z1 = -z3 = w, y = s z7): J7 z7'' = -4 s ks (s z7 - w): the quarter
        car with sprung mass J7 / (4 s^2);
      - warp (z1 = -z2 = -z3 = z4, body still): mu w'' = -(ks + kt) w, w^2 = (ks + kt) / mu.
    These 7 exhaust the 7 DOF. Source of truth: the quadratic formula; rtol 1e-9.
    """
    m, s = 1460.0, 0.75
    p = VehicleParams(m1=mu, m2=mu, m=m, J6=J6, J7=J7, a=lever, b=lever, s=s,
                      a11=kt, a31=kt, c11=ks, c31=ks, k11=1.0, k31=1.0)
    expected = (quarter_car_omega2(m / 4.0, mu, ks, kt) + quarter_car_omega2(J6 / (4 * lever**2), mu, ks, kt)
                + quarter_car_omega2(J7 / (4 * s**2), mu, ks, kt) + [(ks + kt) / mu])
    np.testing.assert_allclose(undamped_omega2(p), np.sort(expected), rtol=1e-9)


def test_default_damped_model_is_stable():
    """All eigenvalues of the default linear A have negative real part.

    Source of truth: a passive spring-damper system with positive definite stiffness and
    damping that couples every mode is asymptotically stable.
    """
    eig = np.linalg.eigvals(linearize(VehicleParams()).A)
    assert np.max(eig.real) < 0.0


def test_default_frequencies_sanity_range():
    """Default car: lowest body mode within 1-1.5 Hz, the four wheel-hop modes within 8-9 Hz.

    Source of truth (a sanity range, not a precise value): the quarter-car estimates with
    sprung mass m/4 = 365 kg, ks = 30 kN/m, kt = 80 kN/m: body 1.23 Hz, wheel hop 8.35 Hz
    (front, 40 kg) and 8.87 Hz (rear, 35.5 kg). The full car's body modes are each within a
    factor 1.5 of the quarter-car body estimate and its wheel modes within 3 %.
    """
    p = VehicleParams()
    f = np.sqrt(undamped_omega2(p)) / (2.0 * math.pi)
    body, wheel = f[:3], f[3:]
    assert 1.0 <= body[0] <= 1.5
    assert np.all((wheel >= 8.0) & (wheel <= 9.0))
    qc_body = math.sqrt(quarter_car_omega2(p.m / 4, p.m1, p.c11, p.a11)[0]) / (2 * math.pi)
    qc_front = math.sqrt(quarter_car_omega2(p.m / 4, p.m1, p.c11, p.a11)[1]) / (2 * math.pi)
    qc_rear = math.sqrt(quarter_car_omega2(p.m / 4, p.m2, p.c31, p.a31)[1]) / (2 * math.pi)
    assert np.all((body > qc_body / 1.5) & (body < qc_body * 1.5))
    np.testing.assert_allclose(wheel[:2], qc_front, rtol=0.03)
    np.testing.assert_allclose(wheel[2:], qc_rear, rtol=0.03)


# --------------------------------------------------------------------------------------
# 4. Plant integrator vs scipy
# --------------------------------------------------------------------------------------

STEP = 1e-3
DURATION = 3.0
SPEED = 20.0


def scenario_inputs(p, t):
    """Road z01..z04 and actuator forces u1..u4 at time t.

    Front: a cosine bump (10 cm on the left, 6 cm on the right, 0.5 m long at 20 m/s) at
    t = 0.2 s; rear: the same bump delayed by (a + b) / speed; plus a 1.5 Hz sine road
    (1 cm, phase different per wheel). Actuators: sines of a few hundred newton.
    """
    def bump(tau, height):
        length = 0.5 / SPEED
        if 0.0 <= tau <= length:
            return 0.5 * height * (1.0 - math.cos(2.0 * math.pi * tau / length))
        return 0.0

    delay = (p.a + p.b) / SPEED
    heights = (0.10, 0.06, 0.10, 0.06)
    delays = (0.0, 0.0, delay, delay)
    z0 = np.array([bump(t - 0.2 - d, h) + 0.01 * math.sin(2 * math.pi * 1.5 * t + 0.7 * i)
                   for i, (h, d) in enumerate(zip(heights, delays))])
    u = np.array([300.0 * math.sin(2 * math.pi * 2.0 * t + i) for i in range(4)])
    return z0, u


def reference_trajectory(p, linear):
    """Held-input trajectory from scipy's DOP853 (rtol 1e-10, atol 1e-12) restarted each step.

    The derivative is the independent transcription of eq. (7), ``paper_derivatives``.
    """
    n = round(DURATION / STEP)
    x = np.zeros(14)
    out = np.empty((n + 1, 14))
    out[0] = x
    for k in range(n):
        z0, u = scenario_inputs(p, k * STEP)
        sol = solve_ivp(lambda _t, y: paper_derivatives(p, y, z0, u, linear), (0.0, STEP), x,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
        out[k + 1] = x
    return out


def plant_trajectory(p, settings):
    plant = Plant(p, settings)
    n = round(DURATION / STEP)
    out = np.empty((n + 1, 14))
    out[0] = plant.state
    for k in range(n):
        z0, u = scenario_inputs(p, k * STEP)
        plant.step(STEP, z0, u)
        out[k + 1] = plant.state
    return out


@pytest.mark.parametrize("case,linear", [(0, False), (0, True), (2, False)],
                         ids=["nonlinear", "linear", "nonlinear-random-vehicle"])
def test_plant_matches_scipy_reference(case, linear):
    """Plant at h = 1 ms with held inputs tracks DOP853 on the paper's equations to < 1e-6.

    Source of truth: scipy DOP853 at rtol 1e-10 / atol 1e-12 integrating the independent
    transcription of eq. (7) over each step with the same held inputs (restarted per step).
    Requirement: every displacement z1..z7 within 1e-6 (m or rad) over 3 s; the excitation
    is a 10 cm bump (front, delayed rear), a sine road and actuator forces; the paper's car
    and a random one (front != rear). Measured: ~1.4e-8 (nonlinear RK4), ~2e-16 (linear ZOH).
    """
    p = PARAM_CASES[case]
    got = plant_trajectory(p, PlantSettings(linear=linear))
    ref = reference_trajectory(p, linear)
    err = np.max(np.abs(got[:, :7] - ref[:, :7]), axis=0)
    assert np.max(np.abs(ref[:, :7])) > 0.02  # the scenario really moves the car
    assert np.all(err < 1e-6), f"max displacement error per DOF: {err}"


# --------------------------------------------------------------------------------------
# 5. Plant errors
# --------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("linear", [False, True], ids=["nonlinear", "linear"])
def test_plant_raises_divergence_on_huge_road_step(linear):
    """A 1e4 m road step raises DivergenceError instead of returning huge or non-finite states.

    Source of truth: the contract in plant.py (states beyond 1e3 SI units are divergence).
    """
    plant = Plant(VehicleParams(), PlantSettings(linear=linear))
    with pytest.raises(DivergenceError):
        for _ in range(10):
            plant.step(1e-3, np.full(4, 1e4), np.zeros(4))
    assert np.all(np.isfinite(plant.state))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_plant_raises_divergence_on_nan_input():
    """A NaN road input is not silently propagated into the state."""
    plant = Plant(VehicleParams())
    with pytest.raises(DivergenceError):
        plant.step(1e-3, np.array([0.0, math.nan, 0.0, 0.0]), np.zeros(4))
    assert np.all(np.isfinite(plant.state))


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_plant_rejects_bad_step(dt):
    """Non-positive or non-finite step sizes raise ValueError (nonlinear and linear plant)."""
    for linear in (False, True):
        with pytest.raises(ValueError):
            Plant(VehicleParams(), PlantSettings(linear=linear)).step(dt, np.zeros(4), np.zeros(4))


# --------------------------------------------------------------------------------------
# 6. VehicleParams
# --------------------------------------------------------------------------------------

# Typed from the paper: Table 1 and Table 2 (with the equalities under Table 2:
# c11 = c21, c12 = c22, k11 = k21, k12 = k22, c31 = c41, c32 = c42; I6, I7 = J6, J7).
PAPER_TABLES = {
    "m1": 40.0, "m2": 35.5, "m": 1460.0, "J6": 2460.0, "J7": 460.0, "a": 1.8, "b": 1.0, "s": 0.75,
    "a11": 80000.0, "a12": 40000.0, "a13": 20000.0, "a31": 80000.0, "a32": 40000.0, "a33": 20000.0,
    "c11": 30000.0, "c12": 6000.0, "c31": 30000.0, "c32": 6000.0,
    "k11": 4000.0, "k12": 800.0, "k31": 4000.0, "k32": 800.0,
}


def test_defaults_are_paper_tables():
    """VehicleParams() equals Tables 1-2 of the paper (typed above from the paper's text)."""
    assert set(PARAMETER_NAMES) == set(PAPER_TABLES)
    assert VehicleParams().as_dict() == PAPER_TABLES


@pytest.mark.parametrize("name", ["m1", "m2", "m", "J6", "J7", "a", "b", "s", "a11", "a31", "c11", "c31",
                                  "k11", "k31"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_nonpositive_required_positive_parameter_rejected(name, value):
    """Masses, inertias, lengths and linear coefficients must be > 0: ParameterError naming it."""
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        VehicleParams(**{name: value})


@pytest.mark.parametrize("name", PARAMETER_NAMES)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "heavy"])
def test_nonfinite_parameter_rejected(name, value):
    """NaN, +-inf or a non-number raise ParameterError whose message names the parameter."""
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        VehicleParams(**{name: value})


@pytest.mark.parametrize("name", ["a12", "a13", "a32", "a33", "c12", "c32", "k12", "k32"])
def test_nonlinear_coefficients_zero_allowed_negative_rejected(name):
    """Nonlinear coefficients may be 0 (a linear vehicle) but not negative (ParameterError)."""
    assert getattr(VehicleParams(**{name: 0.0}), name) == 0.0
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        VehicleParams(**{name: -1.0})


def test_with_values_validates_and_from_mapping_rejects_unknown():
    """with_values re-validates; from_mapping names unknown parameters."""
    with pytest.raises(ParameterError, match=r"\bm\b"):
        VehicleParams().with_values(m=-5.0)
    with pytest.raises(ParameterError, match="wheelmass"):
        VehicleParams.from_mapping({"wheelmass": 3.0})
    assert VehicleParams.from_mapping({"m": 1600.0}).m == 1600.0


@pytest.mark.parametrize("case", range(len(PARAM_CASES)))
def test_static_wheel_loads_balance(case):
    """Static loads: vertical balance (sum = (m + 2 m1 + 2 m2) g) and moments about the CG.

    Source of truth: statics of the rigid body: the body's share of each axle load times its
    lever arm balances (front body share * a = rear body share * b); left = right.
    """
    p = PARAM_CASES[case]
    assert GRAVITY == 9.80665  # standard gravity
    f1, f2, f3, f4 = p.static_wheel_loads()
    g = 9.80665
    assert f1 + f2 + f3 + f4 == pytest.approx((p.m + 2 * p.m1 + 2 * p.m2) * g, rel=1e-13)
    assert f1 == f2 and f3 == f4
    body_front = f1 + f2 - 2 * p.m1 * g
    body_rear = f3 + f4 - 2 * p.m2 * g
    assert body_front * p.a == pytest.approx(body_rear * p.b, rel=1e-12)
    assert body_front + body_rear == pytest.approx(p.m * g, rel=1e-13)
