"""The benchmark suite (benchmarks/) runs end to end in its quick configuration and writes its report.

Source of truth: the suite's own contract (every section produces its table, the raw results
are complete). No timing is asserted: the machine is shared and noisy ("No timed tests").
"""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # benchmarks/ is a folder of the repository, not an installed package
    sys.path.insert(0, str(ROOT))

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("libcosimpy") is None or importlib.util.find_spec("fmu_manipulation_toolbox") is None,
    reason="the benchmark suite compares with libcosimpy and fmu-manipulation-toolbox")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, fmus):
    from benchmarks.suite import main

    folder = tmp_path_factory.mktemp("bench")
    report, raw = folder / "performance.md", folder / "results.json"
    code = main(["--quick", "--quiet", "--output", str(report), "--json", str(raw)])
    return code, report.read_text(), json.loads(raw.read_text())


def test_every_section_runs(quick_run):
    code, _, results = quick_run
    failed = {name: results[name]["error"] for name in ("peers", "monolithic", "breakdown", "scaling", "sweep")
              if "error" in results.get(name, {})}
    assert code == 0 and not failed, failed
    assert not results["peers"]["errors"], results["peers"]["errors"]
    assert {"harness", "libcosim", "fmpy_ssp", "container"} <= {k for k, v in results["peers"]["runs"].items() if v}


def test_report_has_the_tables(quick_run):
    _, text, _ = quick_run
    for heading in ("## Targets", "## Before and after", "## 1. Our harness against the peer tools",
                    "## 2. The cost of the FMI boundary", "## 3. Where the time goes", "### Per-call cost",
                    "### The model code alone", "### Profile", "## 4. Real-time factor", "### Cost against stop time",
                    "### Cost against recorded variables", "### Cost against output interval",
                    "### Memory against stop time", "## 6. Sweep throughput"):
        assert heading in text, heading
    for row in ("| our harness (`harness.master`) |", "| OSP libcosim (libcosimpy) |", "| FMPy `simulate_ssp` |",
                "| container FMU in `fmpy.simulate_fmu` |", "| **total (instrumentation overhead removed)** |",
                "| passive |", "| lqg |"):
        assert row in text, row
    assert "quick" in text and "failed:" not in text


def test_monolithic_loop_reproduces_the_harness(quick_run):
    """Source of truth: the harness's own recording. The monolithic loop calls the same model code
    in the master's Gauss-Seidel data flow (and on the road FMU's clock), so every recorded value is
    the same, bit for bit: the comparison of section 2 compares like with like."""
    _, _, results = quick_run
    assert results["monolithic"]["max_abs_difference"] == 0.0, results["monolithic"]["worst_column"]
