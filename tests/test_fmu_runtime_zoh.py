"""The zero-order hold, written once (``fullcar.zoh``), and used by the plant and the designs.

Sources of truth: closed forms (a scalar lag, an integrator, a double integrator), scipy's
``signal.cont2discrete`` (a peer implementation), and the specified structure (the linear plant
and the design's discretization take their Phi and Gamma from this one helper).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from fullcar.design import LqgSettings, augmented_model, cost_weight, zoh_cost
from fullcar.linear import linearize
from fullcar.params import VehicleParams
from fullcar.plant import Plant, PlantSettings
from fullcar.zoh import zoh


@pytest.mark.parametrize("a, b, T", [(-3.0, 2.0, 0.1), (0.5, -1.0, 1e-3), (-40.0, 7.0, 2.0)])
def test_scalar_lag(a, b, T):
    """x' = a x + b u: Phi = e^{aT}, Gamma = (e^{aT} - 1) / a * b."""
    Phi, Gamma = zoh([[a]], [[b]], T)
    assert Phi[0, 0] == pytest.approx(math.exp(a * T), rel=1e-14)
    assert Gamma[0, 0] == pytest.approx(math.expm1(a * T) / a * b, rel=1e-13)


def test_integrators():
    """a = 0 (singular A): Gamma = b T; the double integrator: [[1, T], [0, 1]], (T^2/2, T)."""
    Phi, Gamma = zoh([[0.0]], [[3.0]], 0.25)
    assert Phi.tolist() == [[1.0]] and Gamma[0, 0] == pytest.approx(0.75, rel=1e-15)
    T = 0.3
    Phi, Gamma = zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], T)
    np.testing.assert_allclose(Phi, [[1.0, T], [0.0, 1.0]], rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(Gamma[:, 0], [T * T / 2.0, T], rtol=1e-15)


def test_the_vehicle_model_agrees_with_scipys_cont2discrete():
    lm = linearize(VehicleParams())
    B = np.hstack((lm.Br, lm.Bu))
    Phi, Gamma = zoh(lm.A, B, 1e-3)
    peer = cont2discrete((lm.A, B, np.eye(lm.A.shape[0]), np.zeros(B.shape)), 1e-3, method="zoh")
    np.testing.assert_allclose(Phi, peer[0], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Gamma, peer[1], rtol=1e-12, atol=1e-18)
    assert Phi.flags.c_contiguous and Gamma.flags.c_contiguous


def test_shapes_that_do_not_fit_are_refused_by_name():
    with pytest.raises(ValueError, match=r"A is \(2, 3\), B is \(2, 1\)"):
        zoh(np.zeros((2, 3)), np.zeros((2, 1)), 1.0)


def test_the_linear_plant_and_the_design_use_it():
    """One step of the linear plant from rest is Gamma (z0, u); the design's Phi and Gamma are zoh's,
    bit for bit (the same computation, written once)."""
    p = VehicleParams()
    lm = linearize(p)
    Phi, Gamma = zoh(lm.A, np.hstack((lm.Br, lm.Bu)), 2e-3)
    plant = Plant(p, PlantSettings(linear=True))
    inputs = np.array([0.01, 0.0, -0.02, 0.005, 100.0, 0.0, -50.0, 20.0])
    plant.step(2e-3, inputs[:4], inputs[4:])
    assert plant.state.tolist() == (Gamma @ inputs).tolist()
    am = augmented_model(p, LqgSettings())
    Phi_d, Gamma_d, *_ = zoh_cost(am.A, am.B, cost_weight(am), 1e-3)
    Phi_z, Gamma_z = zoh(am.A, am.B, 1e-3)
    assert np.array_equal(Phi_d, Phi_z) and np.array_equal(Gamma_d, Gamma_z)
