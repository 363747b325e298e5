"""Engine, round 2: SIGTERM and SIGHUP end a run like Ctrl-C does, through its cleanup.

Source of truth, the specified behaviour (harness.master, Master.run): SIGINT, SIGTERM and SIGHUP
during a run set a flag; the run stops between two macro steps with RunInterrupted (a
KeyboardInterrupt carrying the signal number, exit code 128 + signum), every instance is freed,
observers are told ``finish`` (a Recorder keeps the rows so far), the handlers the run replaced are
restored, and nothing unpacked is left in the temporary directory. The signal comes from a tiny
slave that signals its own process inside its do_step (tests/reliability/fmus/), so the step it
comes in is known: the run must stop after that step, never inside it.

Everything runs in child processes: before the fix a SIGTERM ended the interpreter on the spot.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rel_helpers import EXIT_NOW, KEEP_LIBRARIES, ROOT, child_env

SIGNALS = {"SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP, "SIGINT": signal.SIGINT}


@pytest.fixture(scope="module")
def signaller(tmp_path_factory):
    from pythonfmu import FmuBuilder

    return Path(FmuBuilder.build_FMU(Path(__file__).parent / "fmus" / "reliability_signaller.py",
                                     dest=tmp_path_factory.mktemp("signaller")))


def _run_child(code: str, tmp: Path, timeout: float = 180.0) -> tuple[int, dict, str]:
    """Run ``code`` with its own TMPDIR and cache; (return code, RESULT json or {}, stderr)."""
    temp = tmp / "tmp"
    temp.mkdir(exist_ok=True)
    env = child_env(TMPDIR=str(temp), XDG_CACHE_HOME=str(tmp / "cache"))
    env.pop("FULLCAR_CACHE_DIR", None)
    script = KEEP_LIBRARIES + code + EXIT_NOW
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=timeout)
    result = json.loads(proc.stdout.split("RESULT ", 1)[1]) if "RESULT " in proc.stdout else {}
    return proc.returncode, result, proc.stderr


HANDLER = "signal.signal({signum}, previous)"
IGNORED = "previous = signal.SIG_IGN\nsignal.signal({signum}, previous)"


def script(fmu: Path, when: float, signum: int, setup: str = HANDLER, stop: float = 1.0) -> str:
    return RUN_SCRIPT.format(fmu=str(fmu), when=when, signum=signum, setup=setup.format(signum=signum),
                             stop=stop)


def _unpacked_under(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("modelDescription.xml")]


RUN_SCRIPT = """
import json, signal
from harness.errors import RunInterrupted
from harness.master import Master, RunSettings, _extracted
from harness.observers import Recorder
from harness.system import Component, System

hits = []
def previous(signum, frame):
    hits.append(signum)
{setup}

system = System("signalled", [Component("x", {fmu!r}, {{"signal_time": {when}, "signal_number": {signum}}})])
recorder = Recorder(["x.y"])
master = Master(system, RunSettings(stop_time={stop}, step=0.125), observers=[recorder])
outcome = {{"raised": None}}
try:
    master.run()
except RunInterrupted as exc:
    outcome.update(raised="RunInterrupted", signum=exc.signum, exit_code=exc.exit_code, message=str(exc),
                   keyboard_interrupt=isinstance(exc, KeyboardInterrupt))
except BaseException as exc:
    outcome.update(raised=type(exc).__name__, message=str(exc))
rows = recorder.result()
outcome.update(status=master.summary.status, steps=master.summary.steps_taken, rows=len(rows),
               last=float(rows["time"][-1]), restored=signal.getsignal({signum}) is previous, hits=hits,
               complete=recorder.complete, extracted=list(_extracted.values()))
print("RESULT", json.dumps(outcome))
"""


@pytest.mark.parametrize("name", list(SIGNALS))
def test_signal_during_a_run_ends_it_between_steps_with_its_number(signaller, tmp_path, name):
    """The signal comes during the step from t = 0.5 (k = 4): that step completes, the run stops before
    the next one with RunInterrupted(signum) (exit code 128 + signum), status "interrupted", the rows
    t = 0, 0.125, ..., 0.625 kept, the previous handler back and not called, nothing unpacked in TMPDIR.
    Before: SIGTERM and SIGHUP killed the child (return code -15, -1), SIGINT gave a plain
    KeyboardInterrupt."""
    signum = int(SIGNALS[name])
    code, result, err = _run_child(script(signaller, 0.5, signum), tmp_path)
    assert code == 0, f"child ended with {code}: {err[-2000:]}"
    assert result["raised"] == "RunInterrupted", result
    assert result["signum"] == signum and result["exit_code"] == 128 + signum
    assert result["keyboard_interrupt"] and name in result["message"]
    assert result["status"] == "interrupted" and result["steps"] == 5
    assert result["rows"] == 6 and result["last"] == 0.625 and result["complete"] is False
    assert result["restored"] and result["hits"] == []
    assert _unpacked_under(tmp_path / "tmp") == []
    assert result["extracted"] and not any(Path(d).is_relative_to(tmp_path / "tmp") for d in result["extracted"])


@pytest.mark.parametrize("stop, name", [(1.0, "SIGTERM"), (1.0, "SIGHUP"), (0.125, "SIGINT")])
def test_signal_in_the_last_step_is_not_lost(signaller, tmp_path, stop, name):
    """A signal during the last step (from t = stop - 0.125; with stop = 0.125 the only step) comes
    after the loop's last check: the run must still end with RunInterrupted(signum), status
    "interrupted", every row recorded (the last step completed) but the Recorder not complete, and
    the previous handler back and not called. Before: the run was reported "completed"."""
    signum = int(SIGNALS[name])
    code, result, err = _run_child(script(signaller, stop - 0.125, signum, stop=stop), tmp_path)
    assert code == 0, err[-2000:]
    n = round(stop / 0.125)
    assert result["raised"] == "RunInterrupted" and result["signum"] == signum, result
    assert result["status"] == "interrupted" and result["steps"] == n
    assert result["rows"] == n + 1 and result["last"] == stop and result["complete"] is False
    assert result["restored"] and result["hits"] == []


def test_an_ignored_signal_stays_ignored(signaller, tmp_path):
    """Under ``nohup`` SIGHUP is ignored on purpose: a SIGHUP during the run neither stops it nor is
    handled; the run completes (9 rows) and SIGHUP is still ignored afterwards."""
    signum = int(signal.SIGHUP)
    code, result, err = _run_child(script(signaller, 0.5, signum, IGNORED), tmp_path)
    assert code == 0, f"child ended with {code}: {err[-2000:]}"
    assert result["raised"] is None and result["status"] == "completed" and result["rows"] == 9, result
    assert result["restored"] and result["hits"] == []


COMPARE_SCRIPT = """
import json, os, signal
from pathlib import Path
from harness.errors import RunInterrupted
from harness.observers import Recorder
from harness.run import compare
from harness.scenario import from_data

original = Recorder.step
def step(self, k, t):
    original(self, k, t)
    if k == 100:  # after the step to t = 0.1 was recorded
        os.kill(os.getpid(), signal.SIGTERM)
Recorder.step = step

scenario = from_data({{"stop_time": 0.5, "step": 1e-3, "output_interval": 1e-3, "settle_time": 0.0,
                       "controllers": ["passive"], "road": {{"profile": "bump", "bump_position": 1.0,
                       "speed": 10.0}}}}, "terminated")
outcome = {{}}
try:
    compare(scenario, ["passive"], Path({out!r}))
    outcome["raised"] = None
except RunInterrupted as exc:
    outcome.update(raised=True, signum=exc.signum)
print("RESULT", json.dumps(outcome))
"""


def test_sigterm_during_compare_keeps_the_partial_result(fmus, tmp_path):
    """SIGTERM while `compare` runs the passive car: RunInterrupted(15) reaches the caller after
    harness.run saved what was recorded (the folder INCOMPLETE, a partial CSV whose last row is t = 0.1,
    the step the signal came after), and nothing unpacked stays in TMPDIR. Before: the process died of
    SIGTERM with the folder RUNNING and no partial file."""
    from harness.results import RunFolder, read_results_csv

    out = tmp_path / "out"
    code, result, err = _run_child(COMPARE_SCRIPT.format(out=str(out)), tmp_path)
    assert code == 0, f"child ended with {code}: {err[-2000:]}"
    assert result == {"raised": True, "signum": 15}
    assert RunFolder.status_of(out) == "incomplete"
    partial = sorted(out.glob("*partial*.csv"))
    assert partial, sorted(p.name for p in out.iterdir())
    rows = read_results_csv(partial[0])
    assert rows["time"][-1] == pytest.approx(0.1, abs=1e-12) and len(rows) == 101
    assert _unpacked_under(tmp_path / "tmp") == []
