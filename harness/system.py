"""Components, connections and systems, under their former module: they are :mod:`harness.cosim.system`."""
from __future__ import annotations

from .cosim.system import Component, Connection, ParameterValue, System

__all__ = ["Component", "Connection", "ParameterValue", "System"]
