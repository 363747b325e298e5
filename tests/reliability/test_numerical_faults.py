"""Campaign item 2: numerical faults stop a run with a clear error at the time they happen.

Source of truth: DESIGN.md (Errors: the harness raises one exception type per failure kind with
component, variable and time), harness.run.compare's run-folder contract (COMPLETE only when every
file is written; INCOMPLETE with the error and ``<label>.partial.csv`` otherwise) and the
controller's saturation count (LqgRuntime: one per sample at which u_max clipped the force).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness.errors import FmuError
from harness.results import RunFolder, read_results_csv
from harness.run import compare
from harness.scenario import from_data, load_scenario
from rel_helpers import fullcar_command, run_command, write_scenario

BUMP_START = 0.2  # [s] the bump below starts 2 m ahead at 10 m/s


def _all_finite(data: np.ndarray) -> bool:
    return all(np.all(np.isfinite(data[name])) for name in data.dtype.names)


def test_huge_road_bump_stops_the_cli_run_at_the_time_of_divergence(fmus, tmp_path):
    """A 1000 m road bump drives the plant beyond any physical meaning: `fullcar run` stops with one
    error naming the plant, fmi2DoStep and the time (just after the bump starts), exits 1, marks the
    folder INCOMPLETE and keeps the rows before that as passive.partial.csv, all finite."""
    scenario = write_scenario(tmp_path / "huge_bump.toml", f"""
        controllers = ["passive"]
        stop_time = 1.0
        step = 1e-3
        [road]
        profile = "bump"
        bump_height = 1000.0
        bump_length = 1.0
        bump_position = {BUMP_START * 10.0}
        speed = 10.0
        """)
    out = tmp_path / "run"
    child = run_command(fullcar_command("run", str(scenario), "--controller", "passive", "--out", str(out)),
                        timeout=180)
    assert child.returncode == 1, child.describe()
    first = child.stderr.strip().splitlines()[0]
    assert first.startswith("fullcar: error: component 'plant': fmi2DoStep failed"), child.stderr
    t_error = float(first.rsplit("at t=", 1)[1])
    assert BUMP_START < t_error < BUMP_START + 0.05
    assert "diverged" in child.stderr
    assert RunFolder.status_of(out) == "incomplete"
    assert "FmuError" in (out / "INCOMPLETE").read_text()
    assert not (out / "passive.csv").exists()
    rows = read_results_csv(out / "passive.partial.csv")
    assert _all_finite(rows)
    assert rows["time"][-1] == pytest.approx(t_error, abs=1e-12)  # every step before the failing one
    assert len(rows) == round(t_error / 1e-3) + 1


def test_destabilizing_gains_stop_the_run_with_fmu_error_and_time(fmus, tmp_path):
    """Near-free control (q4 = 1e-14) with no actuator limit gives gains that drive the nonlinear plant
    unstable within milliseconds: FmuError naming the plant and the time, INCOMPLETE, finite partial rows."""
    scenario = from_data({"stop_time": 0.5, "step": 1e-3, "controllers": ["lqg"],
                          "road": {"profile": "iso8608", "iso_class": "C"},
                          "controller": {"q4": 1e-14, "u_max": 1e9}}, "unstable")
    out = tmp_path / "unstable"
    with pytest.raises(FmuError, match=r"component 'plant': fmi2DoStep failed .* at t=\d") as info:
        compare(scenario, ["lqg"], out)
    t_error = float(str(info.value).splitlines()[0].rsplit("at t=", 1)[1])
    assert 0.0 < t_error < 0.5
    assert "diverged" in str(info.value)
    assert RunFolder.status_of(out) == "incomplete"
    rows = read_results_csv(out / "lqg.partial.csv")
    assert _all_finite(rows) and rows["time"][-1] == pytest.approx(t_error, abs=1e-12)


def test_saturating_actuator_limit_is_reported(fmus, tmp_path):
    """u_max = 1 N is far below what the LQG law asks for on a 50 mm bump: every sample that clips is
    counted (saturated_samples), and the count reaches summary.json, report.md and the result file.
    Closed form: with one recorded row per sample, the rows where max|u_i| == u_max are the clipped
    samples, and no |u_i| exceeds u_max."""
    scenario = load_scenario("bump").with_overrides(["stop_time=1.0", "controller.u_max=1.0"])
    out = compare(scenario, ["lqg"], tmp_path / "saturated")
    assert RunFolder.status_of(out) == "complete"
    summary = json.loads((out / "summary.json").read_text())
    count = summary["metrics"]["lqg"]["saturated_samples"]
    rows = read_results_csv(out / "lqg.csv")
    u = np.abs(np.column_stack([rows[f"controller.u{i}"] for i in range(1, 5)]))
    assert u.max() <= 1.0
    assert count > 100
    assert count == rows["controller.saturated_samples"][-1] == int(np.sum(u.max(axis=1) == 1.0))
    assert f"clipped the force at {int(count)} samples" in (out / "report.md").read_text()


def test_unsaturated_run_reports_zero(fmus, tmp_path):
    """The default limit (5000 N) is not reached on the same bump: saturated_samples is 0, no note."""
    scenario = load_scenario("bump").with_overrides(["stop_time=1.0"])
    from harness.run import run_controller

    outcome = run_controller(scenario, "lqg")
    assert outcome.metrics["saturated_samples"] == 0.0
    assert math.isfinite(outcome.metrics["rms_acc5"])
