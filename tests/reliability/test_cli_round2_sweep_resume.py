"""Round 2, data lost: `fullcar sweep --resume` counts a point as done only if its row is whole.

Source of truth: the specified row format (harness.sweep docstring): a results CSV has one line per
finished point, every field of the header, a 12-digit task id, a known controller, status ok or
failed, and, for ok rows, a number for wall_time and numbers in the metric columns; a torn last line
is cut before resume decides, so its point runs again. The CSVs cut here are real sweep results,
written by a real `fullcar sweep`.

Found before the fix: a row torn right after its status field counted as done (the reader only looked
at ``task`` and ``status``), then the writer trimmed the torn line: the point was lost for good
("10 skipped of 10", 9 rows).
"""
from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import pytest

from harness.sweep import finished_tasks
from rel_helpers import ROOT, child_env, fullcar_command, write_scenario

BASE = """
    controllers = ["passive"]
    stop_time = 0.05
    step = 1e-3
    [road]
    profile = "bump"
    bump_position = 0.1
    speed = 10.0
    """
SWEEP = """
    base = "base.toml"
    controllers = ["passive"]
    [grid]
    "road.bump_height" = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    """


def _sweep(folder: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(fullcar_command("sweep", str(folder / "sweep.toml"), "--workers", "1", "--out", str(out),
                                          *extra), capture_output=True, text=True, env=child_env(), cwd=ROOT,
                          timeout=600)


@pytest.fixture(scope="module")
def finished(tmp_path_factory, fmus) -> tuple[Path, bytes]:
    """A sweep of 10 points run to the end by `fullcar sweep`: (folder with the files, CSV bytes)."""
    folder = tmp_path_factory.mktemp("sweep")
    write_scenario(folder / "base.toml", BASE)
    write_scenario(folder / "sweep.toml", SWEEP)
    proc = _sweep(folder, folder / "rows.csv")
    assert proc.returncode == 0, proc.stderr
    data = (folder / "rows.csv").read_bytes()
    assert data.count(b"\n") == 11
    return folder, data


def _last_row(data: bytes) -> tuple[bytes, bytes]:
    """(everything before the last row, the last row with its line end)."""
    body = data[:-1]
    cut = body.rfind(b"\n") + 1
    return data[:cut], data[cut:]


def _tasks(data: bytes) -> list[str]:
    return [r["task"] for r in csv.DictReader(data.decode().splitlines())]


def _cuts(row: bytes) -> dict[str, int]:
    """Places to tear the row: after each of the first fields, inside a number, before its line end."""
    commas = [i for i, b in enumerate(row) if b == ord(",")]
    return {"after-task": commas[0] + 1, "after-controller": commas[1] + 1, "after-status": commas[2] + 1,
            "after-error": commas[3] + 1, "inside-wall-time": commas[3] + 4, "inside-a-metric": commas[8] + 5,
            "before-cr-lf": len(row) - 2, "after-cr": len(row) - 1}


@pytest.mark.parametrize("where", ["after-task", "after-controller", "after-status", "after-error",
                                   "inside-wall-time", "inside-a-metric", "before-cr-lf", "after-cr"])
def test_a_torn_last_row_is_not_done(finished, tmp_path, where):
    """Wherever the last row is torn (no line end yet), its point is not counted as done; the nine
    whole rows are."""
    _, data = finished
    head, row = _last_row(data)
    torn = head + row[:_cuts(row)[where]]
    path = tmp_path / "rows.csv"
    path.write_bytes(torn)
    assert finished_tasks(path) == set(_tasks(head))
    assert len(finished_tasks(path)) == 9


def test_resume_after_a_row_torn_after_its_status_runs_that_point_again(finished, tmp_path):
    """The campaign's case, end to end: the last row torn right after ``ok,``; `fullcar sweep --resume`
    skips 9, runs the torn point, and the CSV holds 10 whole rows, one per point, the first nine
    unchanged."""
    folder, data = finished
    head, row = _last_row(data)
    out = tmp_path / "rows.csv"
    out.write_bytes(head + row[:_cuts(row)["after-status"]])
    proc = _sweep(folder, out, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "9 skipped" in proc.stdout and "1 ok" in proc.stdout, proc.stdout
    text = out.read_bytes()
    assert text.startswith(head) and text.endswith(b"\n")
    tasks = _tasks(text)
    assert len(tasks) == 10 and set(tasks) == set(_tasks(data))


def test_a_torn_header_starts_the_file_again(finished, tmp_path):
    """A sweep stopped while writing the header (no line end): resume runs every point, under a
    whole header."""
    folder, data = finished
    out = tmp_path / "rows.csv"
    out.write_bytes(data[:data.index(b"\n") - 7])
    proc = _sweep(folder, out, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "10 ok" in proc.stdout and "0 skipped" in proc.stdout, proc.stdout
    assert out.read_bytes().split(b"\n")[0] == data.split(b"\n")[0]
    assert len(_tasks(out.read_bytes())) == 10


def test_a_broken_row_inside_the_file_is_kept_and_its_point_runs_again(finished, tmp_path):
    """A row cut short in the middle of the file (what two writers at once used to leave): it is not
    done, it stays where it is (nothing deleted), and resume writes a whole row for its point."""
    folder, data = finished
    lines = data.split(b"\n")[:-1]
    broken_task = _tasks(b"\n".join([lines[0], lines[4]]) + b"\n")[0]
    lines[4] = lines[4][:30]
    damaged = b"\n".join(lines) + b"\n"
    out = tmp_path / "rows.csv"
    out.write_bytes(damaged)
    assert broken_task not in finished_tasks(out) and len(finished_tasks(out)) == 9
    proc = _sweep(folder, out, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "9 skipped" in proc.stdout and "line(s) 5" in proc.stdout, proc.stdout
    text = out.read_bytes()
    assert text.startswith(damaged)
    header, *rows = list(csv.reader(text.decode().splitlines()))
    whole = [r[0] for r in rows if len(r) == len(header)]
    assert sorted(whole) == sorted(_tasks(data))


@pytest.mark.parametrize("change", ["status-unknown", "task-not-an-id", "ok-without-wall-time", "metric-not-a-number",
                                    "one-field-more"])
def test_a_row_that_does_not_validate_is_not_done(finished, tmp_path, change):
    """Whole lines whose fields do not validate (wrong status, task id, wall time, a metric that is not
    a number, one field too many) are not counted as done."""
    _, data = finished
    head, row = _last_row(data)
    fields = next(csv.reader([row.decode()]))
    if change == "status-unknown":
        fields[2] = "o"
    elif change == "task-not-an-id":
        fields[0] = fields[0][:6]
    elif change == "ok-without-wall-time":
        fields[4] = ""
    elif change == "metric-not-a-number":
        fields[8] = fields[8][:3] + "x"
    else:
        fields.append("1.0")
    line = (",".join(fields) + "\r\n").encode()
    path = tmp_path / "rows.csv"
    path.write_bytes(head + line)
    assert fields[0] not in finished_tasks(path) or change == "task-not-an-id"
    assert len(finished_tasks(path)) == 9
