"""The SkyhookController core: skyhook/groundhook damping, active or semi-active (``fullcar.skyhook``)."""
from __future__ import annotations

from ...assembly import settings_from_parameters
from ...params import VehicleParams
from ...skyhook import SKYHOOK_INPUTS, SkyhookRuntime, SkyhookSettings
from ..variables import skyhook_controller_vars
from .sampled import SampledLawCore


class SkyhookCore(SampledLawCore):
    """Skyhook/groundhook damping, active or semi-active (``fullcar.skyhook``)."""

    variables = skyhook_controller_vars()
    input_names = SKYHOOK_INPUTS

    def skyhook_inputs(self) -> tuple[VehicleParams, SkyhookSettings]:
        """The vehicle (paper values but the declared geometry) and the skyhook settings."""
        return settings_from_parameters(self.parameters(), VehicleParams, SkyhookSettings, ignore=self._SWITCHES)

    def skyhook_settings(self) -> SkyhookSettings:
        return self.skyhook_inputs()[1]

    def check(self) -> None:
        self.skyhook_inputs()

    def build(self) -> None:
        vehicle, settings = self.skyhook_inputs()
        self.runtime = SkyhookRuntime(vehicle, settings)
