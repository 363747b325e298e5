"""Engine, round 2: temporary folders, FMU files, SSPs and output folders with any characters.

Source of truth: pythonfmu 0.7's resource-location handling, measured here on the real library (it
strips ``file://`` and decodes ``%20`` only, so a folder whose ``file:`` URI FMPy percent-escapes in
any other way is not found and the instance crashes), and the specified behaviour (harness.archives):
FMUs are unpacked into a private cache whose path pythonfmu can take, whatever TMPDIR, HOME, the FMU
file's or the output folder's name, and a clear CacheError when no such place exists.

Every run that could crash pythonfmu runs in a child process.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.archives import pythonfmu_safe
from rel_helpers import EXIT_NOW, KEEP_LIBRARIES, ROOT, child_env, fullcar_command

NAMED = ["%", "#", "?", "ü"]  # the characters of the finding
WIDER = ["+", "@", ",", "=", "'", "&", "€", "[x]"]  # other bytes FMPy's file: URI percent-escapes
NO_CORE = "import resource\nresource.setrlimit(resource.RLIMIT_CORE, (0, 0))\n"


def _env(**values: str | None) -> dict[str, str]:
    env = child_env()
    for key in ("FULLCAR_CACHE_DIR", "XDG_CACHE_HOME"):
        env.pop(key, None)
    for key, value in values.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _child(code: str, env: dict[str, str], timeout: float = 180.0) -> tuple[int, dict, str]:
    script = NO_CORE + KEEP_LIBRARIES + code + EXIT_NOW
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=timeout)
    result = json.loads(proc.stdout.split("RESULT ", 1)[1]) if "RESULT " in proc.stdout else {}
    return proc.returncode, result, proc.stderr


def _unpacked_under(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("modelDescription.xml")]


# ----------------------------------------------------------------------------------------------
# The rule, against the real pythonfmu
# ----------------------------------------------------------------------------------------------

INSTANTIATE = """
import json
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = {fmu!r}
folder = Path({folder!r})
folder.mkdir(parents=True)
unzipdir = extract(fmu, folder)
md = read_model_description(fmu)
slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="probe")
slave.instantiate()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(0.0, 1e-3)
print("RESULT", json.dumps({{"ok": True}}))
"""


@pytest.mark.parametrize("char", [" ", "-", "~", "%", "+", "ü"])
def test_pythonfmu_safe_predicts_what_pythonfmu_survives(fmus, tmp_path, char):
    """FMPy's own extract + FMU2Slave into a folder whose name holds ``char``, with no harness code in
    between: the instance works exactly when harness.archives.pythonfmu_safe says the path is safe
    (space, '-', '~' work; '%', '+', 'ü' crash the child)."""
    folder = tmp_path / f"x{char}y" / "fmu"
    code, result, err = _child(INSTANTIATE.format(fmu=str(fmus["PassiveController"]), folder=str(folder)),
                               _env())
    worked = code == 0 and result == {"ok": True}
    assert worked == pythonfmu_safe(folder), f"return code {code}, safe={pythonfmu_safe(folder)}: {err[-1500:]}"


# ----------------------------------------------------------------------------------------------
# The finding: fullcar run with such a TMPDIR and --out folder
# ----------------------------------------------------------------------------------------------


def test_fullcar_run_bump_with_such_a_temp_dir_and_out_folder(fmus, tmp_path):
    """`fullcar run bump --controller passive` with TMPDIR and --out holding '%', '#', '?' and 'ü':
    exit 0, the folder COMPLETE with passive.csv, nothing unpacked under TMPDIR. Before: exit 139
    (SIGSEGV inside pythonfmu), the folder RUNNING."""
    from harness.results import RunFolder

    temp = tmp_path / "t%#?ü"
    temp.mkdir()
    out = tmp_path / "o%#?ü" / "bump run"
    env = _env(TMPDIR=str(temp), XDG_CACHE_HOME=str(tmp_path / "cache"))
    proc = subprocess.run(fullcar_command("run", "bump", "--controller", "passive", "--out", str(out)),
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    assert RunFolder.status_of(out) == "complete"
    assert (out / "passive.csv").is_file()
    assert _unpacked_under(temp) == []


RUN_TWICE = """
import json
import numpy as np
from harness.master import RunSettings, simulate, _extracted
from harness.ssp import shipped_system

def run(renamed):
    system = shipped_system("passive")
    for c in system.components:
        c.fmu = renamed.get(c.fmu.name, c.fmu)
    system.component("road").parameters.update(profile="bump", bump_position=0.5, speed=10.0)
    return simulate(system, RunSettings(stop_time=0.1, step=1e-3), variables=["plant.z5", "plant.acc5"]).data

odd = run({renamed!r})  # first, so that these files are the ones unpacked
plain = run({{}})
print("RESULT", json.dumps({{"equal": bool(np.array_equal(odd, plain)), "rows": len(odd),
                            "extracted": sorted(set(_extracted.values()))}}))
"""


@pytest.mark.parametrize("char", NAMED + WIDER)
def test_fmu_files_and_every_cache_candidate_with_such_names(fmus, tmp_path, char):
    """The three FMUs copied to a folder and file names holding ``char`` (``Vehicle<c>Plant.fmu``), with
    TMPDIR, HOME and XDG_CACHE_HOME all holding it too, so every default cache candidate but the system's
    /tmp or /var/tmp is unusable: the run completes with results bit-identical to the same FMUs at plain
    paths, and what was unpacked lies at a path pythonfmu can take, outside that TMPDIR. Before: the
    FMUs were unpacked to TMPDIR/fmu_<file stem>_*/ and the child died of SIGSEGV."""
    import shutil

    odd_dir = tmp_path / f"fmus {char}"
    odd_dir.mkdir()
    renamed = {}
    for name in ("RoadInput", "VehiclePlant", "PassiveController"):
        target = odd_dir / f"{name[:4]}{char}{name[4:]}.fmu"
        shutil.copy(fmus[name], target)
        renamed[f"{name}.fmu"] = target
    env = _env(TMPDIR=str(tmp_path / f"tmp{char}"), HOME=str(tmp_path / f"home{char}"),
               XDG_CACHE_HOME=str(tmp_path / f"xdg{char}"))
    (tmp_path / f"tmp{char}").mkdir()
    code, result, err = _child(RUN_TWICE.format(renamed={k: str(v) for k, v in renamed.items()}), env)
    assert code == 0, f"child ended with {code}: {err[-2000:]}"
    assert result["equal"] and result["rows"] == 101
    for folder in result["extracted"]:
        assert pythonfmu_safe(folder), folder
        assert not Path(folder).is_relative_to(tmp_path), folder  # none of the unusable candidates
    assert _unpacked_under(tmp_path / f"tmp{char}") == []


SSP_RUN = """
import json
from pathlib import Path
from harness.master import RunSettings, simulate
from harness.ssp import export_ssp, read_ssp, shipped_system

system = shipped_system("passive")
system.component("road").parameters.update(profile="bump", bump_position=0.5, speed=10.0)
archive = export_ssp(system, Path({archive!r}))
back = read_ssp(archive)
data = simulate(back, RunSettings(stop_time=0.05, step=1e-3), variables=["plant.z5"]).data
plain = simulate(system, RunSettings(stop_time=0.05, step=1e-3), variables=["plant.z5"]).data
print("RESULT", json.dumps({{"rows": len(data), "equal": bool((data == plain).all()),
                            "profile": back.component("road").parameters["profile"]}}))
"""


def test_ssp_at_a_path_with_such_characters(fmus, tmp_path):
    """An SSP exported to, and read from, ``s%#?ü+/sys %#?ü+.ssp`` with TMPDIR holding the same
    characters runs and gives the results of the system it was exported from, bit for bit."""
    temp = tmp_path / "t%#?ü+"
    temp.mkdir()
    archive = tmp_path / "s%#?ü+" / "sys %#?ü+.ssp"
    code, result, err = _child(SSP_RUN.format(archive=str(archive)),
                               _env(TMPDIR=str(temp), XDG_CACHE_HOME=str(tmp_path / "cache")))
    assert code == 0, f"child ended with {code}: {err[-2000:]}"
    assert result == {"rows": 51, "equal": True, "profile": "bump"}
    assert _unpacked_under(temp) == []


# ----------------------------------------------------------------------------------------------
# No usable place: a clear error, never a crash
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def safe_tmp(tmp_path):
    """tmp_path, or a fresh folder under /tmp when tmp_path's own path is one pythonfmu cannot take."""
    if pythonfmu_safe(tmp_path):
        yield tmp_path
        return
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="fullcar-test-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def test_no_usable_cache_folder_is_a_clear_error(safe_tmp):
    """Every candidate unusable, each for another reason: CacheError listing each path with its reason."""
    from harness.archives import private_cache_root
    from harness.errors import CacheError, HarnessError

    tmp_path = safe_tmp
    odd = tmp_path / "50%"
    loose = tmp_path / "loose"
    loose.mkdir(mode=0o755)
    loose.chmod(0o755)
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    (tmp_path / "elsewhere").mkdir(mode=0o700)
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    with pytest.raises(CacheError) as info:
        private_cache_root([odd, loose, link, blocked / "cache"])
    message = str(info.value)
    assert isinstance(info.value, HarnessError) and isinstance(info.value, OSError)
    assert repr(str(odd)) in message and "'%'" in message and "pythonfmu" in message
    assert repr(str(loose)) in message and "0o755" in message
    assert repr(str(link)) in message and "symbolic link" in message
    assert repr(str(blocked / "cache")) in message and "cannot be created" in message
    assert not odd.exists()  # an unusable path is not even created


def test_explicit_cache_folder_that_pythonfmu_cannot_take(fmus, tmp_path):
    """FULLCAR_CACHE_DIR with a '#': the run is refused with CacheError naming the folder and why, in a
    child that exits 1 (no crash); `fullcar run` says so on one line and exits 1."""
    bad = tmp_path / "cache#1"
    env = _env(FULLCAR_CACHE_DIR=str(bad), TMPDIR=str(tmp_path))
    code, result, err = _child("""
import json
from harness.errors import CacheError
from harness.master import Master, RunSettings
from harness.ssp import shipped_system
try:
    Master(shipped_system("passive"), RunSettings(stop_time=0.01, step=1e-3))
    print("RESULT", json.dumps({"raised": None}))
except CacheError as exc:
    print("RESULT", json.dumps({"raised": str(exc)}))
""", env)
    assert code == 0, err[-2000:]
    assert repr(str(bad)) in result["raised"] and "pythonfmu" in result["raised"], result
    proc = subprocess.run(fullcar_command("run", "bump", "--controller", "passive", "--out", str(tmp_path / "o")),
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert proc.stderr.startswith("fullcar: error: no private folder to unpack FMUs into")
    assert str(bad) in proc.stderr
