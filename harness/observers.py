"""Observers of a co-simulation run, under their former module: they are :mod:`harness.cosim.observers`."""
from __future__ import annotations

from .cosim.observers import Observer, ProgressObserver, Recorder

__all__ = ["Observer", "Recorder", "ProgressObserver"]
