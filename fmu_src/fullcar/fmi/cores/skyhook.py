"""The SkyhookController core: skyhook/groundhook damping, active or semi-active (``fullcar.skyhook``)."""
from __future__ import annotations

from ...assembly import settings_from_parameters
from ...lqg_settings import LqgSettings
from ...params import VehicleParams
from ...skyhook import SKYHOOK_INPUTS, SkyhookRuntime, SkyhookSettings
from ..variables import skyhook_controller_vars
from .sampled import SampledLawCore


class SkyhookCore(SampledLawCore):
    """Skyhook/groundhook damping, active or semi-active (``fullcar.skyhook``)."""

    variables = skyhook_controller_vars()
    input_names = SKYHOOK_INPUTS

    def skyhook_inputs(self) -> tuple[LqgSettings, VehicleParams, SkyhookSettings]:
        """The LqgController parameters it accepts (validated alike), the vehicle and its own settings."""
        return settings_from_parameters(self.parameters(), LqgSettings, VehicleParams, SkyhookSettings,
                                        ignore=self._SWITCHES)

    def skyhook_settings(self) -> SkyhookSettings:
        return self.skyhook_inputs()[2]

    def check(self) -> None:
        self.skyhook_inputs()

    def build(self) -> None:
        _, vehicle, settings = self.skyhook_inputs()
        self.runtime = SkyhookRuntime(vehicle, settings)
