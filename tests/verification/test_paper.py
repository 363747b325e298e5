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


def test_the_tradeoff_prose_counts_what_ran():
    """Source of truth: the specified behaviour (a claim about the grid is computed from the points
    that ran). The shipped sweep is q1 x q3 = 4 x 4; a quick run keeps every 5th point, 4 of 16,
    which is not a 4 x 4 grid and must not be called one."""
    from types import SimpleNamespace

    from harness.sweep import Sweep, load_sweep
    from harness.verify.paper import QUICK_EVERY, SweepShape
    from harness.verify.paper_report import _grid

    sweep = load_sweep("lqr-tradeoff")
    full = SweepShape.of(sweep)
    assert full.points == 16 and [len(v) for v in full.values.values()] == [4, 4]
    assert _grid(SimpleNamespace(sweep=full)) == "q1 x q3 = 4 x 4 weights around Table 3"
    quick = SweepShape.of(Sweep(sweep.name, sweep.base, sweep.points[::QUICK_EVERY], sweep.parameters))
    assert quick.points == 4
    assert _grid(SimpleNamespace(sweep=quick)).startswith("4 of the q1 x q3 = 4 x 4")
