"""Round 2, data lost: SIGTERM and SIGHUP stop `fullcar run`, `compare` and `sweep` as Ctrl-C does.

Source of truth: the specified behaviour (harness.cli and harness.run docstrings): SIGINT, SIGTERM and
SIGHUP stop a command alike; the run folder is marked INCOMPLETE (never left RUNNING) with the rows
recorded so far as ``<label>.partial.csv`` and a MANIFEST of its files; finished sweep rows stay whole;
the exit code is 128 + the signal's number; nothing is left in the temporary directory. The signals
are real (``kill`` from this process, or ``signal.raise_signal`` inside the child at a chosen point);
each child is a real ``fullcar`` (``python -m harness``) or ``harness.cli.main`` in its own process.

Found before the fix: the default action of SIGTERM and SIGHUP ended the process at once (return code
-15 / -1): the folder stayed RUNNING with no partial result, and the FMUs unpacked into the temporary
directory stayed there.
"""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from harness.results import RunFolder, read_results_csv
from rel_helpers import ROOT, child_env, fullcar_command, write_scenario

LONG = """
    controllers = ["passive", "lqg"]
    stop_time = {stop_time}
    step = 1e-3
    [road]
    profile = "sine"
    sine_amplitude = 0.01
    sine_frequency = 1.5
    """

SHORT = """
    controllers = ["passive", "lqg"]
    stop_time = 0.2
    step = 1e-3
    [road]
    profile = "bump"
    bump_position = 0.5
    speed = 10.0
    """


def _private_tmp(tmp_path: Path) -> Path:
    tmp = tmp_path / "tmpdir"
    tmp.mkdir()
    return tmp


def _wait(proc: subprocess.Popen, ready, timeout: float = 180.0) -> None:
    deadline = time.monotonic() + timeout
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, f"fullcar ended before the signal: {proc.communicate()}"
    assert ready(), "fullcar never got ready"


def _signalled(args: list[str], tmp: Path, ready, signum: int, delay: float, group: bool,
               timeout: float = 300.0) -> tuple[int, str]:
    """Start `fullcar ARGS` in its own session with TMPDIR=tmp, wait for ``ready()``, then send
    ``signum`` to it (``group``: to its process group, as a terminal's hang-up does)."""
    proc = subprocess.Popen(fullcar_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(TMPDIR=str(tmp)), cwd=ROOT, start_new_session=True)
    try:
        _wait(proc, ready)
        time.sleep(delay)
        if group:
            os.killpg(proc.pid, signum)
        else:
            os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err


def _assert_interrupted_folder(out: Path, signum: int) -> None:
    assert RunFolder.status_of(out) == "incomplete", sorted(p.name for p in out.iterdir())
    assert not (out / "RUNNING").exists() and not (out / "COMPLETE").exists()
    marker = (out / "INCOMPLETE").read_text()
    assert marker.startswith("KeyboardInterrupt") and signal.Signals(signum).name in marker, marker
    listed = set((out / "MANIFEST").read_text().split())
    present = {p.name for p in out.iterdir()} - {"MANIFEST"}
    assert present == listed, (present, listed)
    assert not (out / ".lock").exists()


@pytest.mark.parametrize("signum, group", [(signal.SIGTERM, False), (signal.SIGHUP, True), (signal.SIGHUP, False)],
                         ids=["SIGTERM-to-pid", "SIGHUP-to-group", "SIGHUP-to-pid"])
def test_stop_signal_during_run_keeps_the_partial_rows(fmus, tmp_path, signum, group):
    """While `fullcar run` steps (a 300 s run, signalled 2 s after RUNNING appears): exit code
    128 + signum, the folder INCOMPLETE naming the signal, the rows so far in passive.partial.csv on
    the output grid, nothing left in TMPDIR."""
    scenario = write_scenario(tmp_path / "long.toml", LONG.format(stop_time=300.0))
    out, tmp = tmp_path / "run", _private_tmp(tmp_path)
    code, err = _signalled(["run", str(scenario), "--controller", "passive", "--out", str(out)], tmp,
                           ready=lambda: (out / "RUNNING").exists(), signum=signum, delay=2.0, group=group)
    assert code == 128 + signum, err
    assert "interrupted" in err and signal.Signals(signum).name in err
    _assert_interrupted_folder(out, signum)
    rows = read_results_csv(out / "passive.partial.csv")
    assert 0 < len(rows) < 300_001
    assert rows["time"][-1] == pytest.approx((len(rows) - 1) * 1e-3, abs=1e-9)
    assert not (out / "passive.csv").exists()
    assert sorted(os.listdir(tmp)) == []


def test_sigterm_during_compare_keeps_the_finished_controller(fmus, tmp_path):
    """SIGTERM while the second controller of `fullcar compare` runs: passive.csv whole (every row),
    lqg.partial.csv the rows so far, exit code 143, INCOMPLETE, TMPDIR empty."""
    stop_time = 20.0
    scenario = write_scenario(tmp_path / "long.toml", LONG.format(stop_time=stop_time))
    out, tmp = tmp_path / "compare", _private_tmp(tmp_path)
    code, err = _signalled(["compare", str(scenario), "--out", str(out)], tmp,
                           ready=lambda: (out / "passive.csv").exists(), signum=signal.SIGTERM, delay=1.0,
                           group=False)
    assert code == 143, err
    assert not (out / "lqg.csv").exists(), "the signal came too late"
    assert len(read_results_csv(out / "passive.csv")) == round(stop_time / 1e-3) + 1
    assert 0 < len(read_results_csv(out / "lqg.partial.csv")) < round(stop_time / 1e-3) + 1
    _assert_interrupted_folder(out, signal.SIGTERM)
    assert sorted(os.listdir(tmp)) == []


# ------------------------------------------------------------- signals outside the step loop

CHILD = """
    import signal, sys
    import build_fmu
    from harness import plots, results, run, sweep
    from harness.cli import main

    where, signame, args = sys.argv[1], sys.argv[2], sys.argv[3:]
    signum = getattr(signal, signame)
    calls = {{"n": 0}}

    def raising(module, name, when=lambda *a, **k: True, then=None):
        real = getattr(module, name)
        def wrapper(*a, **k):
            if when(*a, **k):
                calls["n"] += 1
                if calls["n"] == 1:
                    signal.raise_signal(signum)
                elif then is not None:
                    signal.raise_signal(then)  # a second signal, during the cleanup
            return real(*a, **k)
        setattr(module, name, wrapper)

    if where == "build":
        raising(build_fmu, "build_all")
    elif where == "write":
        raising(run, "write_results", then=signal.SIGHUP)
    elif where == "plots":
        raising(plots, "plot_dofs")
    elif where == "summary":
        raising(results, "atomic_write_text", when=lambda path, text: str(path).endswith("summary.json"))
    elif where == "sweep-row":
        rows = {{"n": 0}}
        real_write = sweep._CsvSink.write
        def write(self, row):
            real_write(self, row)
            rows["n"] += 1
            if rows["n"] == 2:
                signal.raise_signal(signum)
        sweep._CsvSink.write = write
    sys.exit(main(args))
"""


def _child(where: str, signame: str, args: list[str], tmp: Path, timeout: float = 300.0):
    code = textwrap.dedent(CHILD.format())
    proc = subprocess.run([sys.executable, "-c", code, where, signame, *args], capture_output=True, text=True,
                          env=child_env(TMPDIR=str(tmp)), cwd=ROOT, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_stop_signal_while_the_fmus_are_built_creates_no_folder(fmus, tmp_path, signame):
    """A stop signal while `fullcar run` checks or builds the FMUs (before any folder exists): exit
    code 128 + signum, no run folder, TMPDIR empty."""
    scenario = write_scenario(tmp_path / "short.toml", SHORT)
    out, tmp = tmp_path / "run", _private_tmp(tmp_path)
    code, _, err = _child("build", signame, ["run", str(scenario), "--controller", "passive", "--out", str(out)], tmp)
    assert code == 128 + getattr(signal, signame), err
    assert not out.exists()
    assert sorted(os.listdir(tmp)) == []


def test_sigterm_while_results_are_written_and_sighup_during_cleanup(fmus, tmp_path):
    """SIGTERM as the finished run's files are written, then SIGHUP while the partial rows are saved:
    the second signal does not cut the cleanup short. Every row is kept (passive.partial.csv, all 201
    samples), INCOMPLETE names SIGTERM, the exit code is 143."""
    scenario = write_scenario(tmp_path / "short.toml", SHORT)
    out, tmp = tmp_path / "run", _private_tmp(tmp_path)
    code, _, err = _child("write", "SIGTERM", ["run", str(scenario), "--controller", "passive", "--out", str(out)],
                          tmp)
    assert code == 143, err
    _assert_interrupted_folder(out, signal.SIGTERM)
    kept = [n for n in ("passive.csv", "passive.partial.csv") if (out / n).exists()]
    assert kept and len(read_results_csv(out / kept[0])) == 201
    assert sorted(os.listdir(tmp)) == []


@pytest.mark.parametrize("where", ["plots", "summary"])
def test_sigterm_after_the_runs_marks_the_folder_incomplete(fmus, tmp_path, where):
    """SIGTERM while the figures are drawn, or while summary.json is written: both controllers'
    results are whole, the folder is INCOMPLETE (never COMPLETE, never left RUNNING), exit code 143."""
    scenario = write_scenario(tmp_path / "short.toml", SHORT)
    out, tmp = tmp_path / "compare", _private_tmp(tmp_path)
    code, _, err = _child(where, "SIGTERM", ["compare", str(scenario), "--out", str(out)], tmp)
    assert code == 143, err
    _assert_interrupted_folder(out, signal.SIGTERM)
    for label in ("passive", "lqg"):
        assert len(read_results_csv(out / f"{label}.csv")) == 201
    assert not (out / "summary.json").exists()
    assert sorted(os.listdir(tmp)) == []


SWEEP_BASE = """
    controllers = ["passive"]
    stop_time = 0.5
    step = 1e-3
    [road]
    profile = "bump"
    bump_position = 1.0
    speed = 10.0
    """
SWEEP = """
    base = "base.toml"
    controllers = ["passive"]
    [grid]
    "road.bump_height" = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    """


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _resume_completes(sweep: Path, out: Path, before: list[dict], text: str) -> None:
    proc = subprocess.run(fullcar_command("sweep", str(sweep), "--workers", "1", "--out", str(out), "--resume"),
                          capture_output=True, text=True, env=child_env(), cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().startswith(text)
    after = _rows(out)
    assert len(after) == 6 and len({r["task"] for r in after}) == 6
    assert all(r["status"] == "ok" for r in after), [r["error"] for r in after]
    assert f"{len(before)} skipped" in proc.stdout, proc.stdout


def test_sigterm_in_the_sweep_client_keeps_whole_rows(fmus, tmp_path):
    """SIGTERM in the sweep's client right after its second row is written: exit code 143, the CSV
    ends with a whole row, the lock is released, and --resume runs only the other points."""
    write_scenario(tmp_path / "base.toml", SWEEP_BASE)
    sweep = write_scenario(tmp_path / "sweep.toml", SWEEP)
    out, tmp = tmp_path / "rows.csv", _private_tmp(tmp_path)
    code, _, err = _child("sweep-row", "SIGTERM", ["sweep", str(sweep), "--workers", "1", "--out", str(out)], tmp)
    assert code == 143, err
    text = out.read_text()
    assert text.endswith("\n")
    before = _rows(out)
    assert len(before) == 2 and all(r["status"] == "ok" for r in before)
    assert not Path(str(out) + ".lock").exists()
    _resume_completes(sweep, out, before, text)


@pytest.mark.parametrize("signum, group", [(signal.SIGTERM, False), (signal.SIGHUP, True)],
                         ids=["SIGTERM-to-pid", "SIGHUP-to-group"])
def test_stop_signal_during_sweep_then_resume(fmus, tmp_path, signum, group):
    """A stop signal to `fullcar sweep` (to its pid, or to its process group with the Dask workers)
    once a row is written: exit code 128 + signum, whole rows only, every written row ok (a worker
    killed by the hang-up is not written as a failed point), the lock released, and --resume
    completes the other points."""
    write_scenario(tmp_path / "base.toml", SWEEP_BASE)
    sweep = write_scenario(tmp_path / "sweep.toml", SWEEP)
    out, tmp = tmp_path / "rows.csv", _private_tmp(tmp_path)

    def one_row() -> bool:
        return out.exists() and out.read_text().count("\n") >= 2

    code, err = _signalled(["sweep", str(sweep), "--workers", "1", "--out", str(out)], tmp, ready=one_row,
                           signum=signum, delay=0.0, group=group)
    assert code == 128 + signum, err
    text = out.read_text()
    assert text.endswith("\n")
    before = _rows(out)
    assert 1 <= len(before) < 6 and all(r["status"] == "ok" for r in before), before
    assert not Path(str(out) + ".lock").exists()
    _resume_completes(sweep, out, before, text)
