"""Tests of the sampled-data LQG design, ``fullcar.design``.

Sources of truth: closed-form integrals and scipy's adaptive quadrature for the Van Loan
discretizations; scipy's DARE solver, discrete Lyapunov equations (policy evaluation) and
LQR optimality for the regulator; the PBH eigenvector test for observability; Monte Carlo
simulation of the discrete design model (seeded) for the Kalman filter's covariances.
"""
import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad, quad_vec
from scipy.linalg import expm, solve_discrete_are, solve_discrete_lyapunov

from fullcar.design import (
    N_AUG,
    SENSOR_NAMES,
    DesignError,
    LqgRuntime,
    LqgSettings,
    closed_loop_matrix,
    design_lqg,
    observability_rank,
    zoh_cost,
    zoh_noise,
)
from fullcar.params import ParameterError, VehicleParams


@pytest.fixture(scope="module")
def design():
    """The default design (paper's vehicle, Table 3 weights, 1 ms)."""
    return design_lqg(VehicleParams(), LqgSettings())


def cost_weight(d):
    """The continuous cost weight W of [x; u] built from the performance outputs (J of design.py)."""
    am = d.model
    czd = np.hstack((am.Cz, am.Dz))
    return czd.T @ am.Qz @ czd


# --------------------------------------------------------------------------------------
# 1. zoh_cost
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("a,b,q,r,T", [(-3.0, 2.0, 5.0, 0.7, 0.2), (1.5, -0.5, 2.0, 3.0, 0.1),
                                       (-40.0, 1.0, 1.0, 1e-3, 1e-3)])
def test_zoh_cost_scalar_closed_form(a, b, q, r, T):
    """Scalar x' = a x + b u, cost q x^2 + r u^2: Phi, Gamma, Qd, Rd, Nd in closed form.

    With x(t) = e^{at} x_k + g(t) u_k, g(t) = b (e^{at} - 1) / a:
      Phi = e^{aT}, Gamma = g(T), Qd = q (e^{2aT} - 1) / (2a),
      Nd = q (b/a) [(e^{2aT} - 1)/(2a) - (e^{aT} - 1)/a],
      Rd = r T + q (b/a)^2 [(e^{2aT} - 1)/(2a) - 2 (e^{aT} - 1)/a + T].
    Source of truth: these integrals (cross-checked against quad); rtol 1e-9.
    """
    e1, e2 = math.expm1(a * T), math.expm1(2 * a * T)
    phi = math.exp(a * T)
    gam = b * e1 / a
    qd = q * e2 / (2 * a)
    nd = q * (b / a) * (e2 / (2 * a) - e1 / a)
    rd = r * T + q * (b / a) ** 2 * (e2 / (2 * a) - 2 * e1 / a + T)
    g = lambda t: b * math.expm1(a * t) / a  # noqa: E731
    assert qd == pytest.approx(quad(lambda t: q * math.exp(2 * a * t), 0, T, epsabs=0, epsrel=1e-13)[0], rel=1e-10)
    assert nd == pytest.approx(quad(lambda t: q * math.exp(a * t) * g(t), 0, T, epsabs=0, epsrel=1e-13)[0],
                               rel=1e-8)
    assert rd == pytest.approx(quad(lambda t: q * g(t) ** 2 + r, 0, T, epsabs=0, epsrel=1e-13)[0], rel=1e-8)
    Phi, Gamma, Qd, Rd, Nd = zoh_cost(np.array([[a]]), np.array([[b]]), np.diag([q, r]), T)
    np.testing.assert_allclose([Phi[0, 0], Gamma[0, 0], Qd[0, 0], Rd[0, 0], Nd[0, 0]],
                               [phi, gam, qd, rd, nd], rtol=1e-9)


def van_loan_reference(A, B, W, T):
    """Phi, Gamma and integral_0^T e^{Abar' t} W e^{Abar t} dt by adaptive quadrature (quad_vec)."""
    n, m = B.shape
    abar = np.zeros((n + m, n + m))
    abar[:n, :n], abar[:n, n:] = A, B
    e = expm(abar * T)
    integral, _ = quad_vec(lambda t: expm(abar.T * t) @ W @ expm(abar * t), 0.0, T, epsabs=0.0, epsrel=1e-13)
    return e[:n, :n], e[:n, n:], integral[:n, :n], integral[n:, n:], integral[:n, n:]


def test_zoh_cost_2x2_vs_quadrature():
    """2x2 system, 2 inputs, full W with cross terms: zoh_cost equals quad_vec of the integrand.

    Source of truth: adaptive quadrature (epsrel 1e-13) of e^{Abar' t} W e^{Abar t}, which
    by definition gives sum x'Qx + 2x'Nu + u'Ru = integral of [x;u]'W[x;u]; rtol 1e-9.
    """
    A = np.array([[0.0, 1.0], [-30.0, -2.5]])
    B = np.array([[0.0, 0.3], [1.0, -0.2]])
    L = np.array([[1.0, 0.2, 0.0, 0.1], [0.0, 2.0, 0.3, 0.0], [0.5, 0.0, 1.5, 0.2], [0.0, 0.1, 0.0, 0.8]])
    W = L @ L.T
    T = 0.05
    got = zoh_cost(A, B, W, T)
    ref = van_loan_reference(A, B, W, T)
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-12 * np.max(np.abs(r)))


def test_design_discrete_cost_vs_quadrature(design):
    """The default design's Phi, Gamma, Qd, Rd, Nd (18 states, 1 ms) equal quad_vec of the integrand.

    Source of truth: adaptive quadrature over the sample period; rtol 1e-8 on each block's scale.
    """
    d = design
    ref = van_loan_reference(d.model.A, d.model.B, cost_weight(d), d.settings.sample_period)
    for g, r in zip((d.Phi, d.Gamma, d.Qd, d.Rd, d.Nd), ref):
        np.testing.assert_allclose(g, r, rtol=1e-8, atol=1e-10 * np.max(np.abs(r)))


# --------------------------------------------------------------------------------------
# 2. zoh_noise
# --------------------------------------------------------------------------------------


def test_zoh_noise_scalar_and_2x2():
    """zoh_noise = integral_0^T e^{At} GWG' e^{A't} dt: scalar closed form, 2x2 by quadrature.

    Scalar: g^2 w (e^{2aT} - 1) / (2a). Source of truth: that integral, and quad_vec (epsrel
    1e-13) for a lightly damped 2x2 system; rtol 1e-9.
    """
    a, gww, T = -4.0, 2.5, 0.3
    assert zoh_noise(np.array([[a]]), np.array([[gww]]), T)[0, 0] == pytest.approx(
        gww * math.expm1(2 * a * T) / (2 * a), rel=1e-10)
    A = np.array([[0.0, 1.0], [-50.0, -1.0]])
    G = np.array([[0.1], [1.0]])
    GWG = G @ G.T * 3.0
    T = 0.08
    ref, _ = quad_vec(lambda t: expm(A * t) @ GWG @ expm(A.T * t), 0.0, T, epsabs=0.0, epsrel=1e-13)
    np.testing.assert_allclose(zoh_noise(A, GWG, T), ref, rtol=1e-9, atol=1e-13)


def test_design_process_noise_vs_quadrature(design):
    """The default design's Wd equals quad_vec of e^{At} G W G' e^{A't} over 1 ms (rtol 1e-8)."""
    d = design
    A = d.model.A
    GWG = d.settings.road_intensity * d.model.G @ d.model.G.T
    ref, _ = quad_vec(lambda t: expm(A * t) @ GWG @ expm(A.T * t), 0.0, d.settings.sample_period,
                      epsabs=0.0, epsrel=1e-13)
    np.testing.assert_allclose(d.Wd, ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(ref)))


def test_road_intensity_matches_iso8608_psd():
    """The shaping filter's PSD equals ISO 8608's Gd(n) = Gd(n0) (n/n0)^-2 above the corner.

    z0' = -wc z0 + w, E[w w'] = W delta: one-sided PSD in Hz G(f) = 2 W / ((2 pi f)^2 + wc^2).
    ISO (spatial, one-sided) at speed v: G(f) = Gd(f/v) / v. Source of truth: these formulas;
    at f = 100 wc / (2 pi) the two agree to (1 + 1e-4).
    """
    s = LqgSettings()
    f = 100.0 * s.road_corner / (2.0 * math.pi)
    filt = 2.0 * s.road_intensity / ((2.0 * math.pi * f) ** 2 + s.road_corner**2)
    n = f / s.speed
    iso = s.road_roughness * (n / 0.1) ** -2 / s.speed
    assert filt == pytest.approx(iso, rel=2e-4)
    assert s.road_corner == pytest.approx(2.0 * math.pi * s.speed * s.road_cutoff, rel=1e-15)


# --------------------------------------------------------------------------------------
# 3. LQR gain
# --------------------------------------------------------------------------------------


def lqr_stage_cost(d, K):
    """Discrete stage weight of the law u = -K x: Qd - Nd K - K'Nd' + K'Rd K."""
    return d.Qd - d.Nd @ K - K.T @ d.Nd.T + K.T @ d.Rd @ K


def policy_cost_matrix(d, K):
    """Cost-to-go matrix of u = -K x on (Phi, Gamma): the discrete Lyapunov solution."""
    F = d.Phi - d.Gamma @ K
    return solve_discrete_lyapunov(F.T, lqr_stage_cost(d, K))


def test_lqr_gain_vs_scipy_dare(design):
    """K equals (Rd + G'SG)^-1 (G'S Phi + Nd') with S from scipy's solve_discrete_are.

    Source of truth: scipy's DARE solver, a direct Riccati solution. It is accurate on the
    vehicle block but not in the uncontrollable road-filter block (its eigenvalue 0.99874 is
    close to the unit circle: see test_lqr_riccati_solution_S_accurate), where the design
    evaluates S exactly from a Lyapunov equation and polishes K once. So: the vehicle block of S
    to 1e-6, and K to 1e-4 of max|K|.
    """
    d = design
    S = solve_discrete_are(d.Phi, d.Gamma, d.Qd, d.Rd, s=d.Nd)
    K = np.linalg.solve(d.Rd + d.Gamma.T @ S @ d.Gamma, d.Gamma.T @ S @ d.Phi + d.Nd.T)
    np.testing.assert_allclose(d.K, K, rtol=0, atol=1e-4 * np.max(np.abs(K)))
    v = slice(0, 14)
    np.testing.assert_allclose(d.S[v, v], S[v, v], rtol=1e-6, atol=1e-9 * np.max(np.abs(S[v, v])))


def optimal_gain_by_policy_iteration(d, K0, iterations=6):
    """Hewer's policy iteration: evaluate K by a Lyapunov solve, improve it, repeat (quadratic convergence)."""
    K = K0
    for _ in range(iterations):
        SK = policy_cost_matrix(d, K)
        K = np.linalg.solve(d.Rd + d.Gamma.T @ SK @ d.Gamma, d.Gamma.T @ SK @ d.Phi + d.Nd.T)
    return K, policy_cost_matrix(d, K)


def test_lqr_gain_matches_policy_iteration(design):
    """K equals the optimal gain found by Hewer's policy iteration to 1e-5 of max|K|.

    Source of truth: policy iteration (discrete Lyapunov solves, a different algorithm from
    the Riccati pencil), started from the design's K and iterated to a fixed point (steps
    < 1e-12 relative). Measured: the design's K is 4.6e-6 (of max|K|) from the fixed point;
    its effect on the cost is second order (~1e-11 relative).
    """
    d = design
    K_star, _ = optimal_gain_by_policy_iteration(d, d.K)
    K_next, _ = optimal_gain_by_policy_iteration(d, K_star, iterations=1)
    scale = np.max(np.abs(K_star))
    assert np.max(np.abs(K_next - K_star)) < 1e-10 * scale  # converged
    assert np.max(np.abs(d.K - K_star)) < 1e-5 * scale


def test_lqr_riccati_solution_S_accurate(design):
    """Regression: S once came from control.dlqr (scipy DARE), which is wrong in the road block.

    Source of truth: (a) the cost-to-go of the design's own K by policy evaluation,
    S_K = F'S_K F + Qd - NdK - K'Nd' + K'RdK, F = Phi - Gamma K (discrete Lyapunov; a doubling
    iteration agrees to 1e-13); (b) the DARE residual. The road-filter states are not
    controllable and their eigenvalue e^{-wc T} = 0.99874 lies close to the unit circle, where
    scipy's symplectic-pencil solver (python-control's backend without slycot) is inaccurate:
    the vehicle block of S is right to 1e-11, but the road-road block is off by up to 478
    (S_K entries ~150, and design.S is not even left/right symmetric there); the DARE residual
    is 1.2 against |S| = 478. K hardly depends on that block (4.6e-6, test above), but every
    use of S (expected cost trace(S Wd), see below) is wrong. Fix: S = policy_cost_matrix(K)
    (one Lyapunov solve), optionally one Hewer step to polish K.
    """
    d = design
    SK = policy_cost_matrix(d, d.K)
    G, P, S = d.Gamma, d.Phi, d.S
    residual = (P.T @ S @ P - S + d.Qd
                - (P.T @ S @ G + d.Nd) @ np.linalg.solve(d.Rd + G.T @ S @ G, G.T @ S @ P + d.Nd.T))
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(S)), "DARE residual of design.S"
    np.testing.assert_allclose(d.S, SK, rtol=1e-6, atol=1e-8 * np.max(np.abs(SK)))


def test_lqr_gain_is_locally_optimal(design):
    """Every random perturbation of K raises the expected cost trace(S_K Wd).

    Source of truth: LQR optimality (the optimal gain minimizes trace(S_K Wd) among
    stabilizing gains, and the cost is quadratic in the perturbation).
    """
    d = design
    base = np.trace(policy_cost_matrix(d, d.K) @ d.Wd)
    rng = np.random.default_rng(5)
    for _ in range(6):
        dK = rng.standard_normal(d.K.shape) * 0.01 * np.abs(d.K).max()
        assert np.trace(policy_cost_matrix(d, d.K + dK) @ d.Wd) > base


# --------------------------------------------------------------------------------------
# 4. Closed-loop eigenvalues
# --------------------------------------------------------------------------------------


def test_closed_loop_eigenvalues_inside_unit_circle(design):
    """Phi - Gamma K, Phi (I - M C) and the full LQG closed loop all have spectral radius < 1.

    Also (separation principle) the full closed-loop spectrum is the union of the regulator's
    and the estimator's spectra. Source of truth: eigenvalue computations.
    """
    d = design
    reg = np.linalg.eigvals(d.Phi - d.Gamma @ d.K)
    est = np.linalg.eigvals(d.Phi @ (np.eye(N_AUG) - d.M @ d.model.C))
    full = np.linalg.eigvals(closed_loop_matrix(d))
    assert np.max(np.abs(reg)) < 1.0
    assert np.max(np.abs(est)) < 1.0
    assert np.max(np.abs(full)) < 1.0
    union = np.concatenate((reg, est))
    # every closed-loop eigenvalue is one of the union (distance to nearest small)
    dist = np.min(np.abs(full[:, None] - union[None, :]), axis=1)
    assert np.max(dist) < 1e-6


def test_closed_loop_matrix_matches_runtime(design):
    """closed_loop_matrix propagates (x, x_prior) exactly as LqgRuntime does on the design model.

    Source of truth: stepping the runtime by hand with y = C x + D u_prev, no noise.
    """
    d = design
    rng = np.random.default_rng(3)
    x = rng.standard_normal(N_AUG) * 1e-3
    rt = LqgRuntime(d)
    rt.x_prior = x + rng.standard_normal(N_AUG) * 1e-4
    z = np.concatenate((x, rt.x_prior))
    for _ in range(5):
        u = rt.sample(d.model.C @ x + d.model.D @ rt.u)
        x = d.Phi @ x + d.Gamma @ u
        z = closed_loop_matrix(d) @ z
    np.testing.assert_allclose(z, np.concatenate((x, rt.x_prior)), rtol=1e-9, atol=1e-15)


# --------------------------------------------------------------------------------------
# 5. Observability
# --------------------------------------------------------------------------------------


def pbh_unobservable_dimension(A, C):
    """Dimension of the unobservable subspace by the PBH eigenvector test (A diagonalizable).

    A mode with eigenvector v is unobservable iff C v = 0; for a repeated eigenvalue the
    unobservable dimension is its multiplicity minus rank(C V) over its eigenvectors V.
    """
    lam, V = np.linalg.eig(A)
    V = V / np.linalg.norm(V, axis=0)
    assert np.linalg.matrix_rank(V) == A.shape[0]
    used = np.zeros(len(lam), bool)
    total = 0
    for i in range(len(lam)):
        if used[i]:
            continue
        group = np.abs(lam - lam[i]) < 1e-8 * max(1.0, abs(lam[i]))
        used |= group
        cv = C @ V[:, group]
        sv = np.linalg.svd(cv, compute_uv=False) if cv.size else np.zeros(0)
        total += int(np.count_nonzero(group)) - int(np.count_nonzero(sv > 1e-8))
    return total


def test_default_sensors_observable(design):
    """The default sensors (zr1..zr4, acc5, v6, v7) observe all 18 design states.

    Source of truth: PBH test (unobservable dimension 0) and ``observability_rank``.
    """
    assert SENSOR_NAMES == ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7")
    assert pbh_unobservable_dimension(design.Phi, design.model.C) == 0
    assert observability_rank(design.Phi, design.model.C) == 18


def test_pitch_and_roll_rate_sensors_alone_not_observable(design):
    """Only v6, v7: rank < 18 by ``observability_rank`` and by PBH.

    Why: the road filter's eigenvalue e^{-wc T} has four independent eigenvectors (one per
    wheel) but only two sensors, so at least two road directions are unobservable (PBH:
    rank [lambda I - Phi; C] <= 16). (For the default car, a != b couples heave to pitch, so
    heave and the wheels are seen through v6: the unobservable part is these two road modes.)
    For a symmetric car (a = b, m1 = m2, equal axles) heave also decouples from pitch and
    roll, so the heave/wheel-hop pair and the collective road mode become invisible too.
    """
    d = design
    C2 = d.model.C[[SENSOR_NAMES.index("v6"), SENSOR_NAMES.index("v7")]]
    assert observability_rank(d.Phi, C2) < 18
    assert pbh_unobservable_dimension(d.Phi, C2) == 2
    sym = VehicleParams(a=1.4, b=1.4, m2=40.0)
    ds = design_lqg(sym, LqgSettings())
    C2s = ds.model.C[[SENSOR_NAMES.index("v6"), SENSOR_NAMES.index("v7")]]
    assert observability_rank(ds.Phi, C2s) < 18
    # heave pair (4 states) + collective road mode, plus the two road modes above: >= 6
    assert pbh_unobservable_dimension(ds.Phi, C2s) >= 6


@pytest.mark.parametrize("sensors,expected_rank", [(("v6", "v7"), 16), (("v6",), 9)])
def test_observability_rank_with_few_sensors(design, sensors, expected_rank):
    """Regression: the stacked observability matrix gave rank 13 instead of 16 for (v6, v7), 7 instead of 9 for v6.

    Source of truth: the PBH eigenvector test on Phi (every vehicle mode has |C v| >= 2e-2,
    the road modes' C V has rank 2 resp. 1; structurally zero entries are ~1e-15), so the
    true ranks are 18 - 2 = 16 and 18 - 9 = 9. The Krylov matrix [C; C Phi; ...; C Phi^17]
    at T = 1 ms has singular values falling like (|lambda| T)^k, below the absolute
    tolerance 1e-9 after a few blocks, so the numerical rank undercounts. Harmless for the
    default 7 sensors (rank 18 is reached within three blocks), but it would reject
    observable designs with fewer sensors or a shorter sample period.
    """
    d = design
    C = d.model.C[[SENSOR_NAMES.index(n) for n in sensors]]
    assert pbh_unobservable_dimension(d.Phi, C) == 18 - expected_rank
    assert observability_rank(d.Phi, C) == expected_rank


# --------------------------------------------------------------------------------------
# 6. Kalman filter consistency on simulated data
# --------------------------------------------------------------------------------------

def test_kalman_covariance_by_lyapunov(design):
    """P is the steady a-priori error covariance of the filter with gain M; (I - MC)P the posterior.

    Source of truth: the error recursion of the current-estimator form,
    e_{k+1} = Phi (I - MC) e_k + w_k - Phi M v_k, whose steady covariance solves the discrete
    Lyapunov equation P = F P F' + Wd + Phi M Vd M' Phi', F = Phi (I - MC); and the Joseph
    form (I - MC) P (I - MC)' + M Vd M' of the posterior covariance. rtol 1e-6 on |P|.
    """
    d = design
    C, M, Phi = d.model.C, d.M, d.Phi
    I = np.eye(N_AUG)
    F = Phi @ (I - M @ C)
    P = solve_discrete_lyapunov(F, d.Wd + Phi @ M @ d.Vd @ M.T @ Phi.T)
    np.testing.assert_allclose(d.P, P, rtol=1e-6, atol=1e-6 * np.max(np.abs(P)))
    joseph = (I - M @ C) @ P @ (I - M @ C).T + M @ d.Vd @ M.T
    np.testing.assert_allclose(d.posterior_covariance, joseph, rtol=1e-6, atol=1e-6 * np.max(np.abs(P)))


N_SAMPLES = 20000
N_BURN = 3000


@pytest.fixture(scope="module")
def kalman_run(design):
    """Simulate the discrete design model under the LQG law (LqgRuntime), seeded.

    x_{k+1} = Phi x_k + Gamma u_k + w_k, w ~ N(0, Wd); y_k = C x_k + D u_{k-1} + v_k,
    v ~ N(0, Vd). Records the a-priori error x_k - x_prior, the posterior error x_k - x_post
    (x_post recovered from the runtime's next prior: Phi^-1 (x_prior' - Gamma u_k)) and the
    innovation y_k - C x_prior - D u_{k-1}.
    """
    d = design
    C, D = d.model.C, d.model.D
    rng = np.random.default_rng(20240607)
    lam, vec = np.linalg.eigh(d.Wd)
    Lw = vec * np.sqrt(np.clip(lam, 0.0, None))
    Lv = np.sqrt(np.diag(d.Vd))
    assert np.allclose(d.Vd, np.diag(np.diag(d.Vd)))
    rt = LqgRuntime(d)
    x = np.zeros(N_AUG)
    u_prev = np.zeros(4)
    prior, post, innov = (np.empty((N_SAMPLES, N_AUG)), np.empty((N_SAMPLES, N_AUG)), np.empty((N_SAMPLES, 7)))
    for k in range(N_SAMPLES + N_BURN):
        y = C @ x + D @ u_prev + Lv * rng.standard_normal(7)
        x_prior = rt.x_prior.copy()
        u = rt.sample(y)
        x_post = np.linalg.solve(d.Phi, rt.x_prior - d.Gamma @ u)
        if k >= N_BURN:
            i = k - N_BURN
            prior[i], post[i], innov[i] = x - x_prior, x - x_post, y - C @ x_prior - D @ u_prev
        x = d.Phi @ x + d.Gamma @ u + Lw @ rng.standard_normal(N_AUG)
        u_prev = u
    return prior, post, innov


def checked_combinations(d):
    """Error combinations c'e of measurable/important quantities: sensors and tire deflections."""
    combos = {name: d.model.C[i] for i, name in enumerate(SENSOR_NAMES)}
    for i in range(4):
        c = np.zeros(N_AUG)
        c[i], c[14 + i] = 1.0, -1.0  # z_i - z0_i
        combos[f"tire{i + 1}"] = c
    c = np.zeros(N_AUG)
    c[7] = 1.0  # v1, wheel velocity
    combos["v1"] = c
    return combos


def batch_standard_error(e2, batches=20):
    """Relative standard error of mean(e2) from batch means (accounts for autocorrelation)."""
    means = e2.reshape(batches, -1).mean(axis=1)
    return np.std(means, ddof=1) / math.sqrt(batches) / np.mean(e2)


def test_kalman_error_covariances_match(design, kalman_run):
    """Empirical a-priori / posterior error variances equal c'Pc / c'P+c within 10 %.

    Source of truth: Monte Carlo simulation of the design model. The checked combinations
    (sensor quantities, tire deflections, a wheel velocity) decorrelate within a few samples
    (integrated autocorrelation factor sum rho^2 <= ~5), so 20000 samples give >= 4000
    effective ones and a relative standard error of the variance <= sqrt(2/4000) = 2.2 %;
    10 % is > 4 sigma. The batch-means standard error (20 batches) is asserted <= 3 % so the
    claim is checked on the data. Absolute heights (z5, z1, road z0) are not checked: their
    error has a ~500 s time constant (a transmission zero of the road-to-sensor path at s = 0),
    far longer than any affordable run.
    """
    d = design
    prior, post, _ = kalman_run
    Ppost = d.posterior_covariance
    for name, c in checked_combinations(d).items():
        for err, P in ((prior @ c, d.P), (post @ c, Ppost)):
            e2 = err**2
            assert batch_standard_error(e2) < 0.03, name
            ratio = np.mean(e2) / (c @ P @ c)
            assert abs(ratio - 1.0) < 0.10, f"{name}: empirical / predicted variance = {ratio:.3f}"


def test_kalman_innovation_covariance_and_nis(design, kalman_run):
    """Innovation covariance equals C P C' + Vd; the mean NIS equals 7 within chi-square bounds.

    Source of truth: for the optimal filter the innovations are white with covariance
    S = C P C' + Vd, so with N = 20000 independent samples each diagonal variance has relative
    standard error sqrt(2/N) = 1 % (tolerance 5 %, 5 sigma), the whitened covariance
    S^-1/2 Sigma S^-1/2 has off-diagonals of standard error 1/sqrt(N) = 0.7 % (tolerance 4 %),
    and N * mean(NIS) ~ chi^2(7 N): the mean must lie within its 1e-4 / 1 - 1e-4 quantiles / N.
    """
    d = design
    _, _, innov = kalman_run
    C = d.model.C
    S = C @ d.P @ C.T + d.Vd
    emp = innov.T @ innov / len(innov)
    np.testing.assert_allclose(np.diag(emp) / np.diag(S), 1.0, atol=0.05)
    lam, vec = np.linalg.eigh(S)
    Sih = vec @ np.diag(lam**-0.5) @ vec.T
    white = Sih @ emp @ Sih
    assert np.max(np.abs(white - np.diag(np.diag(white)))) < 0.04
    nis = np.einsum("ij,jk,ik->i", innov, np.linalg.inv(S), innov)
    n = len(nis)
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], 7 * n) / n
    assert lo < np.mean(nis) < hi, f"mean NIS {np.mean(nis):.4f} outside [{lo:.4f}, {hi:.4f}]"
    # whiteness at lag 1 (a stale or wrong gain shows up here): |rho| < 5 / sqrt(N)
    wn = innov @ Sih
    lag1 = np.mean(wn[1:] * wn[:-1], axis=0)
    assert np.max(np.abs(lag1)) < 5.0 / math.sqrt(n)


# --------------------------------------------------------------------------------------
# 7. Saturation
# --------------------------------------------------------------------------------------


def test_saturation_clips_and_counts():
    """With a tiny u_max the runtime's force stays within +-u_max and each clip is counted."""
    d = design_lqg(VehicleParams(), LqgSettings(u_max=1e-3))
    rt = LqgRuntime(d)
    y = np.array([0.01, -0.02, 0.005, 0.0, 1.0, 0.05, -0.03])
    for k in range(1, 4):
        u = rt.sample(y)
        assert np.all(np.abs(u) <= 1e-3)
        assert np.max(np.abs(u)) == pytest.approx(1e-3)
        assert rt.saturated_samples == k
    u = rt.sample(y, enabled=False)
    assert np.all(u == 0.0) and rt.saturated_samples == 3 and rt.samples == 4


# --------------------------------------------------------------------------------------
# 8. Errors
# --------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("period", [10.0, 100.0])
def test_design_error_for_huge_sample_period(period):
    """A sample period of many seconds makes the Van Loan exponential overflow: DesignError."""
    with pytest.raises(DesignError, match="sample_period"):
        design_lqg(VehicleParams(), LqgSettings(sample_period=period))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_design_error_for_uncomputable_vehicle():
    """An absurdly stiff damper (1e9 N s/m) gives a non-finite discretization: DesignError."""
    with pytest.raises(DesignError):
        design_lqg(VehicleParams(k11=1e9), LqgSettings())
    assert issubclass(DesignError, ValueError)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("period", [1.0, 2.0])
def test_design_error_not_linalg_error_for_long_sample_period(period):
    """At sample_period = 1 s or 2 s the failure is a DesignError, not a bare LinAlgError.

    (Regression: there the Van Loan blocks are finite but garbage, observability_rank's
    Krylov rows overflow to inf/NaN and matrix_rank raises LinAlgError("SVD did not
    converge"); design_lqg's contract is DesignError.)
    """
    with pytest.raises(DesignError):
        design_lqg(VehicleParams(), LqgSettings(sample_period=period))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_zoh_cost_accurate_for_long_sample_period():
    """Regression: the one-shot Van Loan exponential gave Phi wrong by 1e-2 at T = 0.3 s, design accepted.

    Source of truth: scipy.linalg.expm(A T) for Phi. zoh_cost takes Phi and Gamma from the
    Van Loan block exponential of [[-Abar', W], [0, Abar]]; the -Abar' block grows like
    e^{+100 T} (the fastest wheel mode has Re(lambda) = -100 1/s), so the absolute rounding
    error of every block is ~1e-16 e^{100 T}: 1e-11 at 0.1 s, 1e-6 at 0.2 s, 1e-2 at 0.3 s,
    1e7 at 0.5 s. design_lqg only checks finiteness, so at 0.3 s it returns a design built on
    a wrong Phi (and Qd) without error. Expected: an accurate Phi (e.g. from expm(A T) and a
    scaled-and-squared cost integral) or DesignError.
    """
    T = 0.3
    try:
        d = design_lqg(VehicleParams(), LqgSettings(sample_period=T))
    except DesignError:
        return
    np.testing.assert_allclose(d.Phi, expm(d.model.A * T), rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["q1", "q2", "q3"])
def test_settings_reject_negative_weights(name):
    """q1..q3 must be >= 0 (0 allowed): ParameterError naming the field."""
    assert getattr(LqgSettings(**{name: 0.0}), name) == 0.0
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        LqgSettings(**{name: -1.0})


@pytest.mark.parametrize("name", ["q4", "sample_period", "speed", "road_roughness", "road_cutoff",
                                  "noise_zr", "noise_acc", "noise_rate", "u_max"])
@pytest.mark.parametrize("value", [0.0, -1e-3])
def test_settings_reject_nonpositive(name, value):
    """q4 (R > 0), the sample period and the other physical settings must be > 0."""
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        LqgSettings(**{name: value})


@pytest.mark.parametrize("name", ["q1", "q4", "sample_period", "noise_acc", "u_max"])
@pytest.mark.parametrize("value", [math.nan, math.inf, "fast"])
def test_settings_reject_nonfinite(name, value):
    """NaN, inf or a non-number: ParameterError naming the field."""
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        LqgSettings(**{name: value})


# --------------------------------------------------------------------------------------
# 9. Cost ordering
# --------------------------------------------------------------------------------------


def test_lqr_cost_below_passive_cost(design):
    """Expected cost per sample: LQR trace(S_K Wd) < passive (u = 0) trace(S0 Wd).

    S0 solves S0 = Phi' S0 Phi + Qd (Lyapunov, zero gain, same discrete cost Qd, Rd, Nd),
    S_K the same for the design's K (policy evaluation). Source of truth: LQR optimality (the
    zero gain is an admissible stabilizing law since Phi is stable). Both traces omit the
    same control-independent intersample noise cost. Measured: 6.05e-4 vs 6.52e-4.
    """
    d = design
    assert np.max(np.abs(np.linalg.eigvals(d.Phi))) < 1.0
    S0 = solve_discrete_lyapunov(d.Phi.T, d.Qd)
    passive = np.trace(S0 @ d.Wd)
    lqr = np.trace(policy_cost_matrix(d, d.K) @ d.Wd)
    assert lqr < passive
    _, S_star = optimal_gain_by_policy_iteration(d, d.K)
    assert lqr == pytest.approx(np.trace(S_star @ d.Wd), rel=1e-9)


def test_design_S_gives_lqr_cost_below_passive(design):
    """LQR optimality: trace(design.S Wd) below the passive cost (once violated by the inaccurate DARE S).

    The brief's check taken literally: with the design's Riccati solution S the LQR's expected
    cost per sample trace(S Wd) = 9.6e-4 exceeds the passive law's 6.52e-4 (Lyapunov), which
    LQR optimality forbids; the true LQR value is 6.05e-4 (test above).
    """
    d = design
    S0 = solve_discrete_lyapunov(d.Phi.T, d.Qd)
    assert np.trace(d.S @ d.Wd) < np.trace(S0 @ d.Wd)
