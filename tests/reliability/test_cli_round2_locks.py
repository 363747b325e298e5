"""Round 2, data lost: one process at a time writes a sweep CSV or a run folder.

Source of truth: the specified behaviour (harness.results.ExclusiveLock, harness.sweep, harness.cli): a
second `fullcar sweep` on a CSV, or a second `fullcar run` into an ``--out`` folder, while the first
still writes, is refused with one error line naming the lock file and the first one's pid, and leaves
the first one's rows, results and markers as they were; the lock is the kernel's (``flock``), so the
util-linux ``flock`` tool, a peer, holds the same lock, and a holder killed outright leaves none.

Found before the fix: two `fullcar sweep --resume` at once ran and wrote every point twice; a second
run into one ``--out`` removed the first's markers and replaced its results without a word.
"""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.results import RunFolder, RunFolderError
from rel_helpers import ROOT, child_env, fullcar_command, run_python, write_scenario

SWEEP_BASE = """
    controllers = ["passive"]
    stop_time = 1.0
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
LONG = """
    controllers = ["passive"]
    stop_time = 300.0
    step = 1e-3
    [road]
    profile = "sine"
    sine_amplitude = 0.01
    sine_frequency = 1.5
    """


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(fullcar_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), cwd=ROOT, start_new_session=True)


def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(fullcar_command(*args), capture_output=True, text=True, env=child_env(), cwd=ROOT,
                          timeout=timeout)


def _wait_for(condition, proc: subprocess.Popen, timeout: float = 180.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert condition(), f"never happened; first process: {proc.poll()} {proc.communicate() if proc.poll() is not None else ''}"


def _holds(lock: Path, pid: int) -> bool:
    try:
        return lock.read_text().strip() == str(pid)
    except FileNotFoundError:
        return False


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_second_sweep_on_one_csv_is_refused_while_the_first_runs(fmus, tmp_path):
    """`fullcar sweep --resume` on the CSV another `fullcar sweep` is writing: exit code 1, one line naming
    the lock file and the first sweep's pid; the first then finishes alone: six rows, one per point."""
    write_scenario(tmp_path / "base.toml", SWEEP_BASE)
    sweep = write_scenario(tmp_path / "sweep.toml", SWEEP)
    out = tmp_path / "rows.csv"
    lock = Path(str(out) + ".lock")
    first = _start("sweep", str(sweep), "--workers", "1", "--out", str(out))
    try:
        _wait_for(lambda: _holds(lock, first.pid), first)
        # held still while the second tries, so that a slow start of the second cannot let the
        # first finish first (a stopped process keeps its flock)
        os.kill(first.pid, signal.SIGSTOP)
        try:
            second = _run("sweep", str(sweep), "--workers", "1", "--out", str(out), "--resume")
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert first.poll() is None, "the first sweep ended before the second one tried"
        assert second.returncode == 1, second.stdout + second.stderr
        message = [line for line in second.stderr.splitlines() if line.startswith("fullcar:")]
        assert len(message) == 1 and message[0].startswith("fullcar: error: "), second.stderr
        assert str(lock) in message[0] and f"pid {first.pid}" in message[0]
        _, err = first.communicate(timeout=600)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    rows = _rows(out)
    assert len(rows) == 6 and len({r["task"] for r in rows}) == 6
    assert all(r["status"] == "ok" for r in rows)
    assert not lock.exists()


def test_second_run_into_one_out_is_refused_while_the_first_runs(fmus, tmp_path):
    """`fullcar run --out DIR` while another `fullcar run` writes into DIR (even with --force): exit code 1
    naming the lock and the first run's pid; the first run's marker is untouched, and it still ends as
    its own (stopped by SIGTERM here: INCOMPLETE with its partial rows)."""
    scenario = write_scenario(tmp_path / "long.toml", LONG)
    out = tmp_path / "run"
    first = _start("run", str(scenario), "--controller", "passive", "--out", str(out))
    try:
        _wait_for(lambda: (out / "RUNNING").exists() and _holds(out / ".lock", first.pid), first)
        running = (out / "RUNNING").read_text()
        for extra in ([], ["--force"]):
            second = _run("run", str(scenario), "--controller", "passive", "--out", str(out), *extra)
            assert second.returncode == 1, second.stderr
            line = second.stderr.strip().splitlines()[-1]
            assert line.startswith("fullcar: error: ") and f"pid {first.pid}" in line and ".lock" in line, line
            assert (out / "RUNNING").read_text() == running
        assert first.poll() is None
        os.kill(first.pid, signal.SIGTERM)
        first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 143
    assert RunFolder.status_of(out) == "incomplete"
    assert f"started pid {first.pid}" not in (out / "INCOMPLETE").read_text()
    assert (out / "passive.partial.csv").exists()


def test_the_flock_tool_holds_the_same_lock(fmus, tmp_path):
    """Peer: util-linux ``flock -n FILE`` holding the CSV's lock file keeps `fullcar sweep` out (exit 1,
    the file named, no row written); once it lets go, the same sweep runs."""
    write_scenario(tmp_path / "base.toml", SWEEP_BASE)
    sweep = write_scenario(tmp_path / "sweep.toml", SWEEP.replace("0.01, 0.02, 0.03, 0.04, 0.05, 0.06", "0.01"))
    out = tmp_path / "rows.csv"
    lock = Path(str(out) + ".lock")
    # its own process group: the shell and its sleep hold the lock (and stdout) together
    holder = subprocess.Popen(["flock", "-n", str(lock), "-c", "echo held; exec sleep 120"], stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        refused = _run("sweep", str(sweep), "--workers", "1", "--out", str(out))
        assert refused.returncode == 1 and str(lock) in refused.stderr, refused.stderr
        assert not out.exists()
    finally:
        os.killpg(holder.pid, signal.SIGKILL)
        holder.communicate()
    done = _run("sweep", str(sweep), "--workers", "1", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert len(_rows(out)) == 1


def test_a_holder_killed_outright_leaves_no_stale_lock(tmp_path):
    """A process that holds a run folder's lock and is killed with SIGKILL (no cleanup at all) leaves the
    lock file but not the lock: the next RunFolder takes it (the kernel drops flock locks with the
    process) and, as the folder holds the killed run (RUNNING), needs replace=True."""
    out = tmp_path / "run"
    child = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom harness.results import RunFolder\nRunFolder(sys.argv[1])\n"
                         "print('held', flush=True)\ntime.sleep(120)\n", str(out)],
        stdout=subprocess.PIPE, text=True, env=child_env(), cwd=ROOT)
    try:
        assert child.stdout.readline().strip() == "held"
        child.kill()
        child.communicate()
    finally:
        if child.poll() is None:
            child.kill()
    assert (out / ".lock").exists() and RunFolder.status_of(out) == "running"
    with pytest.raises(RunFolderError, match="holds another run"):
        RunFolder(out)
    run = RunFolder(out, replace=True)
    run.complete({})
    assert sorted(p.name for p in out.iterdir()) == ["COMPLETE", "MANIFEST", "summary.json"]


def test_lock_error_names_the_holder_in_process(tmp_path):
    """Two RunFolders on one folder in one process: the second is refused naming this pid (flock
    locks belong to the open file, so even one process cannot take the same folder twice)."""
    child = run_python(f"""
        import os
        from harness.results import LockHeldError, RunFolder
        first = RunFolder({str(tmp_path / "run")!r})
        try:
            RunFolder({str(tmp_path / "run")!r})
        except LockHeldError as exc:
            print("REFUSED", f"pid {{os.getpid()}}" in str(exc))
        first.fail("stopped")
    """)
    assert child.returncode == 0, child.describe()
    assert "REFUSED True" in child.stdout
