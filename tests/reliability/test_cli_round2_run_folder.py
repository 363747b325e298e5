"""Round 2, data lost: a run folder holds one run, and its MANIFEST says which files are the run's.

Source of truth: the specified behaviour (harness.results.RunFolder, harness.cli): ``--out`` on a folder
that holds another run is refused with one error line naming the folder and ``--force``, leaving that
run as it was; ``--force`` removes that run's files (those its MANIFEST lists, or for a folder from
before manifests the files the harness names) and nothing else; a non-empty folder that holds no run
is refused even with ``--force``; MANIFEST lists exactly the files the run wrote. The runs are real
`fullcar run`/`compare` commands (``harness.cli.main``), the folders' contents read from disk.

Found before the fix: `fullcar run --out DIR` after `fullcar compare --out DIR` kept the compare's
lqg.csv, lqg.mat and metrics_bars.png next to the new passive run and marked the folder COMPLETE.
"""
from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from harness.cli import main
from harness.results import RunFolder
from rel_helpers import ROOT, child_env, fullcar_command, write_scenario

SHORT = """
    controllers = ["passive", "lqg"]
    stop_time = 0.2
    step = 1e-3
    [road]
    profile = "bump"
    bump_position = 0.5
    speed = 10.0
    """
LONG = SHORT.replace("stop_time = 0.2", "stop_time = 300.0")


def _cli(capsys, *argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def _snapshot(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _manifest(folder: Path) -> set[str]:
    return set((folder / "MANIFEST").read_text().split())


def _assert_one_run(folder: Path, foreign: set[str] = frozenset()) -> None:
    """Every file but MANIFEST and ``foreign`` is listed in MANIFEST, and every listed file exists."""
    present = {p.name for p in folder.iterdir()} - {"MANIFEST"} - set(foreign)
    assert present == _manifest(folder), (present, _manifest(folder))


@pytest.fixture
def compared(capsys, tmp_path, fmus) -> tuple[Path, Path]:
    """(scenario file, folder of a finished `fullcar compare` of passive and lqg)."""
    scenario = write_scenario(tmp_path / "short.toml", SHORT)
    out = tmp_path / "out"
    code, err = _cli(capsys, "compare", scenario, "--out", out)
    assert code == 0, err
    assert (out / "lqg.csv").exists() and RunFolder.status_of(out) == "complete"
    return scenario, out


def test_a_folder_holding_a_run_is_refused_and_left_as_it_was(capsys, compared):
    """`fullcar run --out DIR` on the compare's folder: exit code 1, one line naming DIR and --force;
    every file of the compare byte for byte as it was."""
    scenario, out = compared
    before = _snapshot(out)
    code, err = _cli(capsys, "run", scenario, "--controller", "passive", "--out", out)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fullcar: error: ")
    assert str(out) in lines[0] and "--force" in lines[0] and "another run" in lines[0]
    assert _snapshot(out) == before


def test_force_replaces_the_previous_run_and_only_it(capsys, compared):
    """With --force: the compare's files are gone (lqg.csv, lqg.mat, metrics_bars.png ...), a file the
    user put into the folder stays and is not the run's, the folder is COMPLETE with the passive run
    only, and MANIFEST lists exactly its files."""
    scenario, out = compared
    (out / "notes.txt").write_text("my notes\n")
    code, err = _cli(capsys, "run", scenario, "--controller", "passive", "--out", out, "--force")
    assert code == 0, err
    names = {p.name for p in out.iterdir()}
    assert not {"lqg.csv", "lqg.mat", "metrics_bars.png"} & names
    assert (out / "notes.txt").read_text() == "my notes\n" and "notes.txt" not in _manifest(out)
    assert json.loads((out / "summary.json").read_text())["controllers"] == ["passive"]
    assert RunFolder.status_of(out) == "complete" and not (out / "RUNNING").exists()
    _assert_one_run(out, foreign={"notes.txt"})
    assert {"passive.csv", "passive.mat", "report.md", "summary.json", "COMPLETE"} <= _manifest(out)


def test_a_folder_from_before_manifests_is_replaced_by_the_names_the_harness_writes(capsys, compared):
    """A run folder without MANIFEST (written before manifests existed): --force removes the markers,
    summary, report, result and figure files, and keeps a file of another kind."""
    scenario, out = compared
    (out / "MANIFEST").unlink()
    (out / "calibration.txt").write_text("keep\n")
    code, err = _cli(capsys, "run", scenario, "--controller", "passive", "--out", out, "--force")
    assert code == 0, err
    assert not (out / "lqg.csv").exists() and (out / "calibration.txt").exists()
    _assert_one_run(out, foreign={"calibration.txt"})


@pytest.mark.parametrize("force", [False, True])
def test_a_non_empty_folder_that_holds_no_run_is_refused(capsys, tmp_path, fmus, force):
    """A folder with the user's files and no run: refused with and without --force (its files are not
    the harness's to delete); nothing in it changes and no marker is written."""
    scenario = write_scenario(tmp_path / "short.toml", SHORT)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "data.csv").write_text("t,x\n0,1\n")
    before = _snapshot(out)
    code, err = _cli(capsys, "run", scenario, "--controller", "passive", "--out", out, *(["--force"] if force else []))
    assert code == 1
    assert err.startswith("fullcar: error: ") and "holds no fullcar run" in err and str(out) in err
    assert _snapshot(out) == before


def test_a_killed_run_is_a_run_to_replace(capsys, tmp_path, fmus):
    """A `fullcar run` killed with SIGKILL (no cleanup) leaves RUNNING, its MANIFEST and its lock file:
    the next run into that folder is refused without --force, and with --force it replaces it."""
    scenario = write_scenario(tmp_path / "long.toml", LONG)
    out = tmp_path / "killed"
    proc = subprocess.Popen(fullcar_command("run", str(scenario), "--controller", "passive", "--out", str(out)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=child_env(), cwd=ROOT)
    try:
        deadline = time.monotonic() + 180
        while not (out / "RUNNING").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "RUNNING").exists(), proc.communicate()
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert RunFolder.status_of(out) == "running" and "RUNNING" in _manifest(out)
    short = write_scenario(tmp_path / "short.toml", SHORT)
    code, err = _cli(capsys, "run", short, "--controller", "passive", "--out", out)
    assert code == 1 and "another run (running" in err, err
    code, err = _cli(capsys, "run", short, "--controller", "passive", "--out", out, "--force")
    assert code == 0, err
    assert RunFolder.status_of(out) == "complete" and not (out / "RUNNING").exists()
    _assert_one_run(out)
