"""The LQG runtime's sample in combined matrices against the current-estimator equations.

Source of truth: the current-estimator form the design states (``fullcar.design.LqgDesign``),
written here step by step as six products, an implementation independent of the runtime's one
product on (x_prior, y, u_prev). The runtime must agree with it to ~1e-12 relative over a long
closed-loop run on the design model, with saturation and with the controller switched off, and
count the same clipped samples; the rounding differs, so not bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from fullcar.design import LqgSettings, design_lqg
from fullcar.lqg_runtime import LqgRuntime
from fullcar.params import VehicleParams


class SixProducts:
    """x_post = x_prior + M (y - C x_prior - D u_prev); u = clip(-K x_post); x_prior' = Phi x_post + Gamma u."""

    def __init__(self, d):
        self.d, self.x_prior, self.u, self.saturated = d, np.zeros(d.Phi.shape[0]), np.zeros(4), 0

    def sample(self, y, enabled=True):
        d = self.d
        x_post = self.x_prior + d.M @ (y - d.model.C @ self.x_prior - d.model.D @ self.u)
        u = -d.K @ x_post if enabled else np.zeros(4)
        if np.any(np.abs(u) > d.settings.u_max):
            self.saturated += 1
            u = np.clip(u, -d.settings.u_max, d.settings.u_max)
        self.u, self.x_prior = u, d.Phi @ x_post + d.Gamma @ u
        return u


def _closed_loop(d, samples: int, seed: int, off=(), predict_every: int = 0):
    """Both runtimes on the same measurements of the design model driven by road and sensor noise.

    ``off`` is a range of samples with the controller disabled; every ``predict_every``-th sample
    is followed by one prediction (a step holding two sample instants)."""
    rng = np.random.default_rng(seed)
    ref, rt = SixProducts(d), LqgRuntime(d)
    road = np.linalg.cholesky(d.Wd + 1e-30 * np.eye(d.Wd.shape[0]))
    noise = np.sqrt(np.diag(d.Vd))
    x = np.zeros(d.Phi.shape[0])
    u_ref, u_rt, x_ref, x_rt = [], [], [], []
    for k in range(samples):
        y = d.model.C @ x + d.model.D @ rt.u + noise * rng.standard_normal(len(noise))
        enabled = k not in off
        u_ref.append(ref.sample(y, enabled))
        u_rt.append(rt.sample(y, enabled).copy())
        if predict_every and k % predict_every == 0:
            ref.x_prior = d.Phi @ ref.x_prior + d.Gamma @ ref.u
            rt.predict()
        x_ref.append(ref.x_prior)
        x_rt.append(rt.x_prior.copy())
        x = d.Phi @ x + d.Gamma @ u_rt[-1] + road @ rng.standard_normal(len(x))
    return ref, rt, *map(np.array, (u_ref, u_rt, x_ref, x_rt))


@pytest.mark.parametrize("u_max, off", [(5000.0, range(0)), (60.0, range(8000, 9000))],
                         ids=["unclipped", "clipped-and-off"])
def test_combined_sample_agrees_with_the_six_products(u_max, off):
    d = design_lqg(VehicleParams(), LqgSettings(u_max=u_max))
    ref, rt, u_ref, u_rt, x_ref, x_rt = _closed_loop(d, 20000, seed=5, off=off, predict_every=97)
    assert np.max(np.abs(u_ref)) > 10.0  # a moving force, of a size the tolerance is relative to
    assert np.max(np.abs(u_rt - u_ref)) <= 1e-12 * np.max(np.abs(u_ref))
    assert np.max(np.abs(x_rt - x_ref)) <= 1e-12 * np.max(np.abs(x_ref))
    assert rt.saturated_samples == ref.saturated and rt.samples == 20000
    if u_max < 100.0:
        assert 0 < ref.saturated < 20000 and np.all(u_rt[list(off)] == 0.0)


def test_state_round_trip_continues_bit_for_bit():
    """get_state/set_state restore a runtime that then gives exactly what the original gives."""
    d = design_lqg(VehicleParams(), LqgSettings(u_max=80.0))
    rng = np.random.default_rng(2)
    ys = rng.standard_normal((300, 7)) * np.sqrt(np.diag(d.Vd)) * 30.0
    a = LqgRuntime(d)
    for y in ys[:150]:
        a.sample(y)
    b = LqgRuntime(d)
    b.set_state(a.get_state())
    for y in ys[150:]:
        assert a.sample(y).tolist() == b.sample(y).tolist()
    assert a.get_state() == b.get_state() and a.saturated_samples > 0
