"""The RoadInput core: road elevations under the four wheels at the FMU's current time."""
from __future__ import annotations

from ...assembly import settings_from_parameters
from ...road import RoadProfile, RoadSettings
from ..fmu_state import StateRefused
from ..variables import road_vars
from .base import Core


class RoadCore(Core):
    """Road elevations under the four wheels at the FMU's current time."""

    variables = road_vars()

    def __init__(self) -> None:
        super().__init__()
        self.profile: RoadProfile | None = None
        self.time = 0.0
        self._z: list[float] | None = None

    def settings(self) -> RoadSettings:
        (road,) = settings_from_parameters(self.parameters(), RoadSettings)
        return road

    def check(self) -> None:
        self.settings()

    def build(self) -> None:
        self.profile = RoadProfile(self.settings())
        self._z = None

    def start(self, start_time: float) -> None:
        super().start(start_time)
        self.time = start_time
        self._z = None

    def output_values(self) -> list[float]:
        if self._z is None:
            self.ensure_built()
            self._z = self.profile.elevations(self.time).tolist()
        return self._z

    def output(self, name: str) -> float:
        return self.output_values()[int(name[2:]) - 1]

    def step(self, t: float, h: float) -> None:
        self.time = t + h
        self._z = None

    def get_state(self) -> dict:
        return {"time": self.time}

    def check_state(self, state: dict, time: float) -> None:
        if not abs(state["time"] - time) <= 1e-9 * max(1.0, abs(time)):
            raise StateRefused(f"core.time = {state['time']!r} differs from the FMU's time {time!r}")

    def set_state(self, state: dict) -> None:
        self.time = float(state["time"])
        self._z = None
