"""The running LQG controller: the current estimator and the control law, sample by sample.

The design (``fullcar.design.LqgDesign``) gives the current-estimator form

    x_post = x_prior + M (y - C x_prior - D u_prev),   u = -K x_post (clipped at +-u_max),
    x_prior' = Phi x_post + Gamma u.

Written on ``w = (x_prior, y, u_prev)`` that is ``x_post = A_post w`` with
``A_post = [I - M C, M, -M D]``, so an unclipped sample is one matrix-vector product giving
``u = -K A_post w`` and ``x_prior' = (Phi A_post - Gamma K A_post) w`` together, instead of
six products and the vector sums between them (about twice as fast; the rounding differs from
the six-product form in the last bits, ~1e-15 relative). A clipped or disabled sample takes
``x_prior' = Phi A_post w + Gamma u`` with the force actually applied.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .threads import single_threaded


@single_threaded
def _combined_matrices(design: Any) -> tuple[np.ndarray, np.ndarray]:
    """``[-K A_post; Phi A_post - Gamma K A_post]`` and ``Phi A_post`` (one BLAS thread: the same
    bits in every process, like the design itself)."""
    C, D, M, K = design.model.C, design.model.D, design.M, design.K
    n = M.shape[0]
    a_post = np.hstack((np.eye(n) - M @ C, M, -M @ D))
    u_of_w = -K @ a_post
    phi_post = design.Phi @ a_post
    return np.vstack((u_of_w, phi_post + design.Gamma @ u_of_w)), phi_post


class LqgRuntime:
    """The running controller: estimator state and the control law, sample by sample.

    Examples
    --------
    >>> from fullcar.design import LqgSettings, design_lqg
    >>> from fullcar.params import VehicleParams
    >>> rt = LqgRuntime(design_lqg(VehicleParams(), LqgSettings()))
    >>> rt.sample(np.zeros(7)).tolist()
    [0.0, 0.0, 0.0, 0.0]
    """

    def __init__(self, design: Any):
        self.design = design
        n_state, n_force = design.Gamma.shape
        self.x_prior = np.zeros(n_state)
        self.u = np.zeros(n_force)
        self.saturated_samples = 0
        self.samples = 0
        self._n_force = n_force
        self._u_max = design.settings.u_max
        self._unclipped, self._free = _combined_matrices(design)

    def sample(self, y: np.ndarray, enabled: bool = True) -> np.ndarray:
        """Measurement update with sensors ``y`` (SENSOR_NAMES order); returns the new force u.

        With ``enabled`` False the force is zero, and the estimator goes on tracking the
        plant with that zero force, so switching on later starts from a good estimate.
        """
        w = np.concatenate((self.x_prior, y, self.u))
        n, limit = self._n_force, self._u_max
        if enabled:
            both = self._unclipped @ w
            u = both[:n]
            if abs(u).max() > limit:  # as np.any(|u| > limit), NaN included, at a third of its cost
                self.saturated_samples += 1
                u = np.clip(u, -limit, limit)
                x_prior = self._free @ w + self.design.Gamma @ u
            else:
                x_prior = both[n:]
        else:
            u = np.zeros(n)
            x_prior = self._free @ w
        self.samples += 1
        self.u = u
        self.x_prior = x_prior
        return u

    def predict(self) -> None:
        """Time update over one sample period with u held (no measurement available)."""
        d = self.design
        self.x_prior = d.Phi @ self.x_prior + d.Gamma @ self.u

    def get_state(self) -> dict:
        """Internal state for FMU get/set state."""
        return {"x_prior": self.x_prior.tolist(), "u": self.u.tolist(),
                "saturated_samples": self.saturated_samples, "samples": self.samples}

    def set_state(self, state: dict) -> None:
        """Restore what ``get_state`` returned."""
        self.x_prior = np.array(state["x_prior"], dtype=float)
        self.u = np.array(state["u"], dtype=float)
        self.saturated_samples = int(state["saturated_samples"])
        self.samples = int(state["samples"])
