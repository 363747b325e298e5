"""Round 2, items 2 and 5: serialized FMU states that are not states, or hold what cannot be.

Source of truth: the specified behaviour. FMI 2.0 (2.1.8): fmi2DeSerializeFMUstate builds a
state from bytes the FMU itself serialized; anything else is a host's error, which must not
crash the host or corrupt the instance (DESIGN.md, Errors: refused with a message naming the
cause). pythonfmu 0.7 can return only OK or Fatal from fmi2DeSerializeFMUstate (Fatal frees the
instance), so the contract of ``fullcar.fmu_state`` is checked: deserialization returns OK,
fmi2SetFMUstate with the result logs an Error naming the cause, and the instance continues
from the state it had, bit for bit as an untouched instance does.

Found: random, truncated, non-UTF-8 or empty bytes made fmi2DeSerializeFMUstate return
fmi2Fatal (a UnicodeDecodeError or JSONDecodeError in pythonfmu's static
``_fmu_state_from_bytes``), pythonfmu freed the instance and the next doStep crashed the
host (SIGSEGV). A state edited to ``"time": NaN`` was restored, and then a doStep at any
time was taken (``abs(t - NaN) > tol`` is False), as was doStep(NaN, h).

Each FMU runs in a child process (``fmu_round2_child.py states``), so a crash is observed.
"""
from __future__ import annotations

import json
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

import build_fmu
from rel_helpers import HERE, run_command

ALL = [spec.name for spec in build_fmu.FMUS]


def _abuse(name: str, path) -> dict:
    child = run_command([sys.executable, str(HERE / "fmu_round2_child.py"), "states", name, str(path)],
                        timeout=300)
    line = next((x for x in child.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert child.returncode == 0 and line, child.describe()
    return json.loads(line[len("RESULT "):])


@pytest.fixture(scope="module")
def abused(fmus):
    with ThreadPoolExecutor(max_workers=2) as pool:  # two cores
        jobs = {name: pool.submit(_abuse, name, fmus[name]) for name in ALL}
        return {name: job for name, job in jobs.items()}


def _cases(abused, name: str, prefix: str) -> dict:
    result = abused[name].result()  # a crashed child fails here, with its output
    cases = {k: v for k, v in result["cases"].items() if k.startswith(prefix)}
    assert len(cases) >= 10, f"only {len(cases)} {prefix} cases ran"
    return cases, result


def _problems(cases: dict, names: dict) -> list[str]:
    problems = []
    for label, case in cases.items():
        if case.get("deserialize") != "ok" or case.get("set") != "ok":
            problems.append(f"{label}: deserialize {case.get('deserialize')!r}, set {case.get('set')!r} "
                            f"(an Error status is fine only if the instance survives; pythonfmu gives Fatal)")
        refusals = [e for e in case["errors"] if "setFMUstate refused" in e]
        if not refusals:
            problems.append(f"{label}: not refused (errors: {case['errors']})")
        elif label in names and not any(names[label] in e for e in refusals):
            problems.append(f"{label}: the refusal does not name {names[label]!r}: {refusals[0]}")
        if case["continued_same"] is not True:
            problems.append(f"{label}: the instance did not continue from its previous state: {case['continued_same']}")
    return problems


@pytest.mark.parametrize("name", ALL)
def test_bytes_that_are_not_a_state_are_refused_and_the_instance_lives_on(abused, name):
    """Random (1, 16, n bytes), truncated (1, n/2, n-1), not UTF-8, a BOM, Latin-1, zeros, empty,
    JSON that is not a state object, 100000 nested brackets, a 5000-digit integer, trailing bytes."""
    cases, result = _cases(abused, name, "bytes:")
    assert not (problems := _problems(cases, result["names"])), "\n".join(problems)


@pytest.mark.parametrize("name", ALL)
def test_states_edited_to_impossible_content_are_refused_by_name(abused, name):
    """time NaN/inf/-inf/a string/true/null/before start_time, start_time NaN or after time, an unknown
    phase, another format or FMU, a missing or unknown key, values NaN, of the wrong type, out of range
    or beyond int32, missing or unknown; in the core: NaN, wrong lengths and kinds, a plant state beyond
    its divergence limit, a sample clock or counters that do not fit the time, u beyond u_max."""
    cases, result = _cases(abused, name, "edit:")
    assert not (problems := _problems(cases, result["names"])), "\n".join(problems)


@pytest.mark.parametrize("name", ALL)
def test_an_unedited_state_still_restores(abused, name):
    """The control: the same bytes unedited restore without an Error, and the run continues exactly."""
    result = abused[name].result()
    control = result["cases"]["control:unchanged"]
    assert (control["deserialize"], control["set"], control["errors"]) == ("ok", "ok", [])
    assert control["continued_same"] is True


@pytest.mark.parametrize("name", ALL)
def test_do_step_at_a_time_that_is_not_the_instances_is_refused(abused, name):
    """FMI 2.0 (4.2.2): currentCommunicationPoint is the instance's time. NaN, 0.5 s ahead and back at
    0: Discard, with an Error naming both times."""
    wrong = abused[name].result()["wrong_time"]
    for label, outcome in wrong.items():
        assert "discard" in outcome["status"], (label, outcome)
        assert any("but the FMU is at t = " in e for e in outcome["errors"]), (label, outcome)
