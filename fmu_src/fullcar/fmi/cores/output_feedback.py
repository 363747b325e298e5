"""The OutputFeedbackController core: optimal static output feedback u = -Kc y on LqgController's sensors."""
from __future__ import annotations

from ...feedback import design_output_feedback
from ...laws import StaticGainRuntime
from ...lqg_settings import SENSOR_NAMES
from ..variables import output_feedback_controller_vars
from .sampled import SampledLawCore


class OutputFeedbackCore(SampledLawCore):
    """Optimal static output feedback u = -Kc y on LqgController's sensors (``design_output_feedback``)."""

    variables = output_feedback_controller_vars()
    input_names = SENSOR_NAMES

    def build(self) -> None:
        settings, vehicle = self.design_inputs()
        # a design that finds no stabilizing gain raises DesignError with its reason
        self.runtime = StaticGainRuntime(design_output_feedback(vehicle, settings).K, settings.u_max)
