"""The LqrController core: full-state LQR u = -K (x, z0) on the measured vehicle state and road."""
from __future__ import annotations

from ...design import design_lqr
from ...laws import StaticGainRuntime
from ...linear import ROAD_INPUTS, STATE_NAMES
from ..variables import lqr_controller_vars
from .sampled import SampledLawCore


class LqrCore(SampledLawCore):
    """Full-state LQR u = -K (x, z0) on the measured vehicle state and road (``design_lqr``)."""

    variables = lqr_controller_vars()
    input_names = STATE_NAMES + ROAD_INPUTS

    def build(self) -> None:
        settings, vehicle = self.design_inputs()
        self.runtime = StaticGainRuntime(design_lqr(vehicle, settings).K, settings.u_max)
