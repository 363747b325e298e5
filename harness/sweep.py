"""Scenario sweeps on Dask: many runs of one base scenario with parameters varied.

A sweep file (``harness/sweeps/<name>.toml``)::

    base = "paper"                  # a shipped scenario name or a path (relative to the file)
    controllers = ["lqg"]           # each point runs with each controller
    set = ["stop_time=5"]           # overrides applied to every point

    [grid]                          # full factorial: every combination
    "controller.q1" = [0.01, 0.1, 1.0]
    "road.speed" = [10.0, 20.0]

    [random]                        # or/and: a seeded random sample
    n = 50
    seed = 0
    [random.uniform]                # key = [low, high]
    "road.speed" = [10.0, 30.0]
    [random.loguniform]
    "controller.q4" = [1e-7, 1e-5]

Each point runs in a Dask worker process (the FMUs are instantiated there) and returns
one row of metrics. Rows land in one CSV as they finish (flushed and fsynced), so an
interrupted sweep keeps what finished and ``--resume`` skips it; a failed point is a row
with ``status = failed`` and its error, and does not stop the sweep.
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import ScenarioError
from .metrics import METRIC_DESCRIPTIONS
from .scenario import Scenario, load_scenario, resolve_controller

SWEEP_DIR = Path(__file__).resolve().parent / "sweeps"
_TOP_KEYS = {"base", "controllers", "set", "grid", "random", "description"}
_FIXED_COLUMNS = ("task", "controller", "status", "error", "wall_time")
METRIC_COLUMNS = tuple(METRIC_DESCRIPTIONS) + ("saturated_samples",)


@dataclass(frozen=True)
class Point:
    """One run of a sweep: a controller and the overrides of the base scenario."""

    controller: str
    values: tuple[tuple[str, Any], ...]

    @property
    def task_id(self) -> str:
        """Stable id of the point (same point, same id, in any expansion order)."""
        text = json.dumps([self.controller, sorted(self.values)], sort_keys=True, default=repr)
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    def assignments(self) -> list[str]:
        """``key=value`` overrides in the form ``Scenario.with_overrides`` takes."""
        return [f"{k}={_toml_value(v)}" for k, v in self.values]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


@dataclass(frozen=True)
class Sweep:
    """A base scenario and the points to run."""

    name: str
    base: Scenario
    points: tuple[Point, ...]
    parameters: tuple[str, ...]
    description: str = ""
    source: str = "<code>"

    def columns(self) -> list[str]:
        """Header of the results CSV."""
        return list(_FIXED_COLUMNS) + list(self.parameters) + list(METRIC_COLUMNS)


def load_sweep(name_or_path: str | Path) -> Sweep:
    """Read a sweep file (by shipped name or path); invalid content raises ScenarioError."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SWEEP_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ScenarioError(f"no sweep {str(name_or_path)!r} (no file {path})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return sweep_from_data(data, path.stem, str(path), base_dir=path.parent)


def sweep_from_data(data: dict, name: str, source: str = "<data>", base_dir: Path | None = None) -> Sweep:
    """Build a sweep from parsed TOML (see the module docstring)."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(_TOP_KEYS))})")
    if "base" not in data:
        raise ScenarioError(f"{source}: base (the scenario to vary) is required")
    base_name = str(data["base"])
    candidate = (base_dir / base_name) if base_dir and base_name.endswith(".toml") else None
    base = load_scenario(candidate if candidate and candidate.is_file() else base_name)
    if data.get("set"):
        base = base.with_overrides(list(data["set"]))
    controllers = [resolve_controller(c, source) for c in data.get("controllers", ["lqg"])]
    axes = _grid(data.get("grid", {}), source)
    samples = _random(data.get("random"), source)
    keys = sorted({k for k, _ in axes} | {k for s in samples for k in s})
    combos: list[dict[str, Any]] = []
    if axes:
        names = [k for k, _ in axes]
        for values in itertools.product(*(v for _, v in axes)):
            combos.append(dict(zip(names, values)))
    combos += samples
    if not combos:
        combos = [{}]
    points = []
    for controller in controllers:
        for combo in combos:
            point = Point(controller, tuple(sorted(combo.items())))
            try:
                base.with_overrides(point.assignments())
            except ScenarioError as exc:
                raise ScenarioError(f"{source}: point {dict(combo)}: {exc}") from None
            points.append(point)
    return Sweep(name=name, base=base, points=tuple(points), parameters=tuple(keys),
                 description=str(data.get("description", "")), source=source)


def _grid(grid: Any, source: str) -> list[tuple[str, list]]:
    if not isinstance(grid, dict):
        raise ScenarioError(f"{source}: [grid] must be a table of key = [values]")
    axes = []
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{source}: grid {key!r} must be a non-empty list of values")
        axes.append((key, values))
    return axes


def _random(spec: Any, source: str) -> list[dict[str, Any]]:
    if spec is None:
        return []
    if not isinstance(spec, dict) or set(spec) - {"n", "seed", "uniform", "loguniform"}:
        raise ScenarioError(f"{source}: [random] takes n, seed, uniform, loguniform")
    n = spec.get("n", 0)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ScenarioError(f"{source}: random.n must be a positive integer, got {n!r}")
    rng = np.random.default_rng(spec.get("seed", 0))
    draws: dict[str, np.ndarray] = {}
    for kind in ("uniform", "loguniform"):
        for key, bounds in spec.get(kind, {}).items():
            if (not isinstance(bounds, list) or len(bounds) != 2
                    or not all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds)):
                raise ScenarioError(f"{source}: random.{kind} {key!r} must be [low, high]")
            lo, hi = map(float, bounds)
            if kind == "loguniform":
                if lo <= 0 or hi <= 0:
                    raise ScenarioError(f"{source}: random.loguniform {key!r} bounds must be > 0")
                draws[key] = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
            else:
                draws[key] = rng.uniform(lo, hi, n)
    if not draws:
        raise ScenarioError(f"{source}: [random] needs a uniform or loguniform table")
    return [{k: float(v[i]) for k, v in draws.items()} for i in range(n)]


def run_point(base: Scenario, point: Point) -> dict[str, Any]:
    """Run one point (in a worker): a results row, never an exception."""
    import time

    import logging

    from .run import run_controller

    logging.getLogger("harness.fmu").setLevel(logging.CRITICAL)  # the row carries the FMU's error
    row: dict[str, Any] = {"task": point.task_id, "controller": point.controller, **dict(point.values)}
    start = time.perf_counter()
    try:
        scenario = base.with_overrides(point.assignments())
        outcome = run_controller(scenario, point.controller)
        row.update(outcome.metrics)
        row["status"] = "ok"
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - a failed point is a row, not the end of the sweep
        row["status"] = "failed"
        lines = [line.strip() for line in str(exc).splitlines() if line.strip() and line.strip() != "FMU log:"]
        row["error"] = f"{type(exc).__name__}: " + " | ".join(lines[:3])
    row["wall_time"] = time.perf_counter() - start
    return row


def finished_tasks(csv_path: Path) -> set[str]:
    """Task ids already in a results CSV (a torn last line is ignored)."""
    if not csv_path.is_file():
        return set()
    done = set()
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("status") in ("ok", "failed") and row.get("task"):
                done.add(row["task"])
    return done


@dataclass
class SweepReport:
    """What a sweep did."""

    csv: Path
    total: int
    skipped: int
    ok: int = 0
    failed: int = 0
    rows: list[dict[str, Any]] = field(default_factory=list)

    def __str__(self) -> str:
        return (f"{self.ok} ok, {self.failed} failed, {self.skipped} skipped (already done) "
                f"of {self.total} points -> {self.csv}")


class _CsvSink:
    """Appends rows to the results CSV, one durable line per finished point."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        new = not path.is_file() or path.stat().st_size == 0
        if not new:
            with open(path, newline="") as f:
                header = next(csv.reader(f), None)
            if header != columns:
                raise ScenarioError(f"{path}: exists with other columns; use another --out or delete it")
            _trim_torn_line(path)
        self.file = open(path, "a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=columns, extrasaction="ignore", restval="")
        if new:
            self.writer.writeheader()
            self._sync()

    def write(self, row: dict[str, Any]) -> None:
        self.writer.writerow({k: _cell(v) for k, v in row.items()})
        self._sync()

    def _sync(self) -> None:
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        self.file.close()


def _cell(v: Any) -> Any:
    return repr(v) if isinstance(v, float) else v


def _trim_torn_line(path: Path) -> None:
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def run_sweep(sweep: Sweep, out_csv: Path, *, scheduler: str | None = None, workers: int = 2,
              resume: bool = False, progress: bool = False,
              on_row: Callable[[dict], None] | None = None) -> SweepReport:
    """Run every point of ``sweep`` on Dask and append the rows to ``out_csv``.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``); default a
        ``LocalCluster`` of ``workers`` single-threaded worker processes.
    resume : bool
        Skip points already in ``out_csv``; without it an existing file is an error.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    from .run import ensure_fmus

    out_csv = Path(out_csv)
    if out_csv.exists() and not resume:
        raise ScenarioError(f"{out_csv} exists: pass --resume to continue it, or choose another --out")
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    ensure_fmus()  # once here, so workers never build concurrently
    done = finished_tasks(out_csv) if resume else set()
    todo = [p for p in sweep.points if p.task_id not in done]
    report = SweepReport(csv=out_csv, total=len(sweep.points), skipped=len(sweep.points) - len(todo))
    sink = _CsvSink(out_csv, sweep.columns())
    cluster = None
    try:
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        with client:
            futures = [client.submit(run_point, sweep.base, p, key=f"{sweep.name}-{p.task_id}", pure=False)
                       for p in todo]
            bar = _progress(len(futures), progress, sweep.name)
            try:
                for future in as_completed(futures):
                    row = _result_row(future, todo, futures)
                    sink.write(row)
                    report.rows.append(row)
                    if row["status"] == "ok":
                        report.ok += 1
                    else:
                        report.failed += 1
                    if on_row:
                        on_row(row)
                    bar.update(1)
            finally:
                bar.close()
                for f in futures:
                    f.cancel()
    finally:
        sink.close()
        if cluster is not None:
            cluster.close()
    return report


def _result_row(future, todo: list[Point], futures: list) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - e.g. a worker process that died (KilledWorker)
        point = todo[futures.index(future)]
        return {"task": point.task_id, "controller": point.controller, **dict(point.values),
                "status": "failed", "error": f"{type(exc).__name__}: {exc}", "wall_time": ""}


def _progress(total: int, enabled: bool, name: str):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=name, unit="run", disable=not (enabled and sys.stderr.isatty()))


def read_sweep_csv(path: Path) -> list[dict[str, Any]]:
    """Rows of a sweep results CSV with numbers parsed."""
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            rows.append({k: _parse(v) for k, v in row.items()})
    return rows


def _parse(v: str) -> Any:
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


def sweep_names() -> list[str]:
    """Shipped sweeps."""
    return sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))


__all__ = ["Point", "Sweep", "SweepReport", "finished_tasks", "load_sweep", "read_sweep_csv", "run_point",
           "run_sweep", "sweep_from_data", "sweep_names"]

