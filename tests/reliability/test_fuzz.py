"""Campaign item 6: Hypothesis fuzzing of FMU parameter sets and scenario files (fuzz.py, in children).

Source of truth: DESIGN.md (Errors): an FMU refuses bad values with an Error line and never
crashes or hangs; the harness either runs or refuses with one of its own exceptions (HarnessError
subclasses; fullcar's ParameterError/DesignError reach it as FmuError). The default run uses 50
derandomized examples per target (the same every run); the slow run 400 random ones.
"""
from __future__ import annotations

import json
import sys

import pytest

import build_fmu
from rel_helpers import HERE, run_command

HEAVY = {"LqrController", "OutputFeedbackController"}
NAMES = [s.name for s in build_fmu.FMUS]


def _fuzz(args: list[str], timeout: float) -> dict:
    child = run_command([sys.executable, str(HERE / "fuzz.py"), *args], timeout=timeout)
    assert child.returncode == 0, child.describe()
    return json.loads(child.stdout.split("RESULT ", 1)[1])


@pytest.mark.parametrize("name", [n for n in NAMES if n not in HEAVY])
def test_fuzzed_parameter_sets(fmus, name):
    """Random subsets of an FMU's parameters with random values (NaN, inf, subnormals, 1e300, any
    integer, any text without '%'): refused with an Error line, or initialized and stepping with
    finite outputs; never an FMPy exception other than a Discarded step, a crash or a hang."""
    result = _fuzz(["params", name, str(fmus[name]), "50"], timeout=300)
    assert result["examples"] == 50
    outcomes = result["outcomes"]
    assert outcomes.get("stepped", 0) > 0 and outcomes.get("refused at set", 0) > 0, outcomes


def test_fuzzed_scenario_files(fmus, tmp_path):
    """Random scenario files (valid and invalid keys, values of every type, events, records): loaded
    and run (runs of at most 100 steps) or refused with a HarnessError -- a refusal at load names the
    file; never another exception, a crash or a hang."""
    result = _fuzz(["scenarios", str(tmp_path), "50"], timeout=600)
    assert result["examples"] == 50
    outcomes = result["outcomes"]
    assert outcomes.get("ran", 0) > 0 and any(k.startswith("refused") for k in outcomes), outcomes


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_fuzzed_parameter_sets_big_budget(fmus, name):
    result = _fuzz(["params", name, str(fmus[name]), "400", "random"], timeout=3600)
    assert result["examples"] == 400


@pytest.mark.slow
def test_fuzzed_scenario_files_big_budget(fmus, tmp_path):
    result = _fuzz(["scenarios", str(tmp_path), "400", "random"], timeout=3600)
    assert result["examples"] == 400
