"""Sample-by-sample comparison of a peer tool's recording with ours (verification section 2)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Comparison", "PeerRun", "VariableDifference", "compare", "libcosim_time_grid", "max_abs_difference"]


@dataclass(frozen=True)
class PeerRun:
    """One run of one tool: ``data`` (``time`` + recorded columns, as the tool stamps them)."""

    tool: str
    data: np.ndarray
    wall_time: float
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class VariableDifference:
    """Largest difference of one variable; ``max_rel`` is ``max_abs / max|ours|`` over the run."""

    name: str
    max_abs: float
    max_rel: float
    scale: float
    first_row: int | None  # our row index of the first differing sample, None if identical


@dataclass(frozen=True)
class Comparison:
    """A peer run against ours after alignment: peer row ``i`` is our row ``i + shift``."""

    shift: int
    rows: int
    time_offset: float  # max |t_peer[i] - t_ours[i + shift]|
    variables: tuple[VariableDifference, ...]

    @property
    def max_rel(self) -> float:
        return max(v.max_rel for v in self.variables)

    @property
    def max_abs(self) -> dict[str, float]:
        return {v.name: v.max_abs for v in self.variables}

    @property
    def identical(self) -> bool:
        """Bit for bit: every aligned sample equal."""
        return all(v.max_abs == 0.0 for v in self.variables)

    def variable(self, name: str) -> VariableDifference:
        return next(v for v in self.variables if v.name == name)


def compare(ours: np.ndarray, peer: np.ndarray, shift: int = 0,
            variables: Sequence[str] | None = None) -> Comparison:
    """Compare peer row ``i`` with our row ``i + shift`` for ``i`` where both exist.

    ``shift = 0``: the peer stamps the values at ``t_k`` with ``t_k`` (libcosim, the
    container under ``simulate_fmu``). ``shift = 1``: the peer's row ``i`` holds the values
    after the step from ``t_i`` to ``t_{i+1}`` but is stamped ``t_i`` (``simulate_ssp``).

    Examples
    --------
    >>> a = np.array([(0.0, 1.0), (1.0, 2.0)], dtype=[("time", float), ("x", float)])
    >>> compare(a, a).identical
    True
    """
    names = [n for n in (variables or peer.dtype.names) if n != "time"]
    rows = min(len(peer), len(ours) - shift)
    if rows <= 0:
        raise ValueError(f"nothing to compare: {len(peer)} peer rows, {len(ours)} of ours, shift {shift}")
    p, o = peer[:rows], ours[shift:shift + rows]
    diffs = []
    for name in names:
        d = np.abs(p[name].astype(float) - o[name].astype(float))
        scale = float(np.max(np.abs(ours[name])))
        nonzero = np.flatnonzero(d)
        max_abs = float(d.max())
        diffs.append(VariableDifference(name, max_abs, max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else math.inf),
                                        scale, int(nonzero[0]) + shift if len(nonzero) else None))
    offset = float(np.max(np.abs(p["time"] - o["time"])))
    return Comparison(shift, rows, offset, tuple(diffs))


def max_abs_difference(ours: np.ndarray, peer: np.ndarray, shift: int = 0) -> dict[str, float]:
    """Max absolute difference per variable after alignment (see :func:`compare`)."""
    return compare(ours, peer, shift).max_abs


def libcosim_time_grid(step_ns: int, n_steps: int, start_time: float = 0.0) -> dict[str, int]:
    """How libcosim's double times differ from ours (``t_k = start + k*h``) on one grid.

    libcosim (``cosim/time.hpp``) keeps time in integer nanoseconds and gives an FMU
    ``to_double_time_point(t_k) = k*h_ns / 1e9`` and ``to_double_duration(h, t_k) =
    t_{k+1} - t_k`` (the difference of the two doubles), while our master gives ``k*h`` and
    ``h``. Returns how many communication points and step sizes differ.
    """
    h = step_ns / 1e9
    k = np.arange(n_steps + 1)
    theirs = (k * step_ns) / 1e9
    ours = start_time + k * h
    steps = np.diff(theirs)
    return {"points": int(np.sum(theirs != ours)), "steps": int(np.sum(steps != h)), "n": n_steps,
            "max_point_error": float(np.max(np.abs(theirs - ours))),
            "max_step_error": float(np.max(np.abs(steps - h)))}
