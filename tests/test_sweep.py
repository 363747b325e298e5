"""Sweeps on a Dask LocalCluster: rows land incrementally, failures are rows, --resume skips."""
from __future__ import annotations

import pytest

from harness.errors import ScenarioError
from harness.run import run_controller
from harness.sweep import finished_tasks, load_sweep, read_sweep_csv, run_sweep, sweep_from_data, sweep_names


def small_sweep():
    return sweep_from_data({"base": "bump", "controllers": ["passive", "lqg"], "set": ["stop_time=0.8"],
                            "grid": {"road.bump_height": [0.03, 0.06], "plant.max_substep": [1e-3, -1.0]}}, "smoke")


def test_shipped_sweeps_load():
    """Every shipped sweep expands to its points and validates each point's overrides."""
    assert "lqr-tradeoff" in sweep_names()
    for name in sweep_names():
        sweep = load_sweep(name)
        assert sweep.points and len({p.task_id for p in sweep.points}) == len(sweep.points)
    assert len(load_sweep("lqr-tradeoff").points) == 16


def test_bad_sweep_files_are_refused():
    """Unknown keys, bad grids and bad random specs raise ScenarioError naming the key."""
    with pytest.raises(ScenarioError, match="unknown key"):
        sweep_from_data({"base": "bump", "gird": {}}, "x", "file.toml")
    with pytest.raises(ScenarioError, match="grid"):
        sweep_from_data({"base": "bump", "grid": {"road.speed": 3}}, "x")
    with pytest.raises(ScenarioError, match="random.n"):
        sweep_from_data({"base": "bump", "random": {"n": 0, "uniform": {"road.speed": [1, 2]}}}, "x")
    with pytest.raises(ScenarioError, match="unknown key"):
        sweep_from_data({"base": "bump", "grid": {"nonsense": [1, 2]}}, "x")


def test_sweep_on_local_cluster_with_failures_and_resume(tmp_path):
    """Source of truth: the same points run one by one in this process (run_controller). A point
    with a parameter the FMU refuses (max_substep = -1) is a failed row with the FMU's reason; the others match the
    direct runs bit for bit (the CSV holds repr(float)); --resume runs nothing twice.

    Bit for bit although Dask's workers run with OPENBLAS_NUM_THREADS=1 and this process with one
    BLAS thread per core: the controller designs with one BLAS thread in every process
    (fullcar.threads), and nothing else in a run depends on the thread count."""
    sweep = small_sweep()
    out = tmp_path / "rows.csv"
    report = run_sweep(sweep, out, workers=2)
    assert (report.ok, report.failed) == (4, 4)
    rows = {r["task"]: r for r in read_sweep_csv(out)}
    assert len(rows) == 8
    for point in sweep.points:
        row = rows[point.task_id]
        if dict(point.values)["plant.max_substep"] < 0:
            assert row["status"] == "failed" and "max_substep = -1.0" in row["error"]
        else:
            direct = run_controller(sweep.base.with_overrides(point.assignments()), point.controller)
            assert row["status"] == "ok"
            assert row["rms_z5"] == direct.metrics["rms_z5"], (row["rms_z5"], direct.metrics["rms_z5"])
    again = run_sweep(sweep, out, workers=1, resume=True)
    assert (again.ok, again.failed, again.skipped) == (0, 0, 8)
    with pytest.raises(ScenarioError, match="--resume"):
        run_sweep(sweep, out, workers=1)


def test_resume_after_interruption_keeps_finished_rows(tmp_path):
    """A torn last line (a crash mid-write) is dropped; finished rows are kept and skipped."""
    sweep = small_sweep()
    out = tmp_path / "rows.csv"
    run_sweep(sweep, out, workers=1)
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:4]) + lines[4][:20])  # header + 3 rows + a torn row
    assert len(finished_tasks(out)) == 3
    report = run_sweep(sweep, out, workers=2, resume=True)
    assert report.skipped == 3 and report.ok + report.failed == 5
    assert len(read_sweep_csv(out)) == 8
