"""Section 5: the paper's trade-off claim, on co-simulated points of the LQG weight family."""
from __future__ import annotations

from harness.plots import tradeoff_point
from harness.sweep import read_sweep_csv, run_sweep, sweep_from_data


def test_comfort_and_road_holding_conflict(tmp_path):
    """Source of truth: the paper's introduction ("the conflict between the ride comfort and road
    holding still remains"). Weighting body acceleration (q1) far above tire deflection (q3) gives
    a more comfortable but worse road-holding car than the opposite weighting, on the same road."""
    sweep = sweep_from_data({"base": "paper", "controllers": ["lqg"], "set": ["stop_time=4.0", "settle_time=1.0"],
                             "grid": {"controller.q1": [10.0, 0.01], "controller.q3": [36.0, 36000.0]}}, "conflict")
    run_sweep(sweep, tmp_path / "rows.csv", workers=2)
    rows = {(r["controller.q1"], r["controller.q3"]): r for r in read_sweep_csv(tmp_path / "rows.csv")}
    assert all(r["status"] == "ok" for r in rows.values())
    comfort_first = tradeoff_point(rows[(10.0, 36.0)])
    holding_first = tradeoff_point(rows[(0.01, 36000.0)])
    assert comfort_first[0] < holding_first[0]  # better comfort (lower weighted acceleration)
    assert comfort_first[1] > holding_first[1]  # worse road holding (higher dynamic load ratio)
