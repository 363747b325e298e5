"""Campaign item 3: the harness under bad systems and bad scenario files.

Source of truth: DESIGN.md (Errors: one exception type per failure kind, naming component,
variable and time), harness.errors (every deliberate error is a HarnessError), the scenario
module's contract ("Unknown keys anywhere are refused with the key and the file named") and
the CLI's ("Errors are one line on stderr and a non-zero exit code").
"""
from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from harness.cli import main
from harness.errors import AlgebraicLoopError, HarnessError, ScenarioError, SystemStructureError
from harness.master import Master, RunSettings
from harness.scenario import load_scenario
from harness.ssp import shipped_system
from harness.system import Connection
from rel_helpers import fullcar_command, run_command, run_python, write_scenario

SETTINGS = RunSettings(stop_time=0.01, step=1e-3)


def rewrite(fmu: Path, dest: Path, edit) -> Path:
    """Copy ``fmu`` to ``dest`` with its modelDescription.xml root passed through ``edit``."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        root = ET.fromstring(zin.read("modelDescription.xml"))
        edit(root)
        xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
        for item in zin.infolist():
            zout.writestr(item, xml if item.filename == "modelDescription.xml" else zin.read(item.filename))
    return dest


def model_exchange_only(root) -> None:
    cs = root.find("CoSimulation")
    root.remove(cs)
    root.insert(0, ET.Element("ModelExchange", {"modelIdentifier": cs.get("modelIdentifier")}))


def system_with_plant(fmu: Path):
    system = copy.deepcopy(shipped_system("passive"))
    system.component("plant").fmu = fmu
    return system


def corrupt_member(src: Path, dest: Path, suffix: str) -> Path:
    """A copy of ``src`` with 16 bytes flipped inside the compressed data of the member ending in ``suffix``."""
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as z:
        info = next(i for i in z.infolist() if i.filename.endswith(suffix))
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(16):
        data[start + info.compress_size // 2 + k] ^= 0xFF
    dest.write_bytes(bytes(data))
    return dest


def _broken_fmus(fmus, tmp: Path) -> dict[str, tuple[Path, str]]:
    plant = fmus["VehiclePlant"]
    not_zip = tmp / "not_a_zip.fmu"
    not_zip.write_text("this is not an FMU")
    truncated = tmp / "truncated.fmu"
    truncated.write_bytes(plant.read_bytes()[: plant.stat().st_size // 2])
    no_md = tmp / "no_md.fmu"
    with zipfile.ZipFile(plant) as zin, zipfile.ZipFile(no_md, "w") as zout:
        for item in zin.infolist():
            if item.filename != "modelDescription.xml":
                zout.writestr(item, zin.read(item.filename))
    bad_xml = tmp / "bad_xml.fmu"
    with zipfile.ZipFile(plant) as zin, zipfile.ZipFile(bad_xml, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, b"<fmiModelDescription" if item.filename == "modelDescription.xml"
                          else zin.read(item.filename))
    return {
        "missing file": (tmp / "missing.fmu", "does not exist"),
        "not a zip": (not_zip, "not a zip archive"),
        "truncated zip": (truncated, "not a zip archive"),
        "no modelDescription": (no_md, "has no modelDescription.xml"),
        "modelDescription not XML": (bad_xml, "is not XML with an fmiVersion"),
        "FMI 1.0": (rewrite(plant, tmp / "fmi1.fmu", lambda r: r.set("fmiVersion", "1.0")),
                    "is FMI 1.0, the master supports FMI 2.0 and 3.0 only"),
        "model exchange only": (rewrite(plant, tmp / "me.fmu", model_exchange_only),
                                "does not support co-simulation"),
    }


def test_broken_fmu_files_are_structure_errors_naming_component_and_file(fmus, tmp_path):
    """Missing file, not a zip, truncated zip, no or unreadable modelDescription, FMI 1.0, model
    exchange only: SystemStructureError at setup naming the component and the file, before any FMU runs."""
    for case, (fmu, words) in _broken_fmus(fmus, tmp_path).items():
        with pytest.raises(SystemStructureError) as info:
            Master(system_with_plant(fmu), SETTINGS)
        message = str(info.value)
        assert "component 'plant':" in message and repr(str(fmu)) in message, f"{case}: {message}"
        assert words in message, f"{case}: {message}"


def test_found_corrupt_member_escapes_as_bad_zip_file(fmus, tmp_path):
    """An FMU whose zip directory is intact but whose binary is corrupt (CRC mismatch) must be refused
    with a HarnessError naming the component and the file (at setup, or when it is extracted).

    Found: validation reads only modelDescription.xml, and extraction in _Instance.load is outside any
    handler, so ``zipfile.BadZipFile: Bad CRC-32 for file 'binaries/linux64/VehiclePlant.so'`` escapes
    Master.run (the CLI would print "internal error (BadZipFile)").
    """
    bad = corrupt_member(fmus["VehiclePlant"], tmp_path / "crc.fmu", ".so")
    with pytest.raises(HarnessError) as info:
        Master(system_with_plant(bad), SETTINGS).run()
    assert "plant" in str(info.value) and str(bad) in str(info.value)


@pytest.mark.parametrize("connection, words", [
    (Connection("plant", "z9", "controller", "zr1"), "component 'plant' has no variable 'z9'"),
    (Connection("plant", "zr1", "controller", "nope"), "component 'controller' has no variable 'nope'"),
    (Connection("plant", "m", "controller", "zr1"), "plant.m is a parameter, a connection source must be an output"),
    (Connection("controller", "zr1", "plant", "u1"),
     "controller.zr1 is a input, a connection source must be an output"),
    (Connection("plant", "z1", "controller", "sample_period"),
     "controller.sample_period is a parameter, a connection target must be an input"),
    (Connection("controller", "saturated_samples", "plant", "u1"),
     "type mismatch, controller.saturated_samples is Integer but plant.u1 is Real"),
    (Connection("road", "z01", "ghost", "u"), "target component 'ghost' is not in the system"),
])
def test_bad_connection_is_a_structure_error_naming_it(fmus, connection, words):
    """A connection to a variable that does not exist, with the wrong causality or the wrong type."""
    system = copy.deepcopy(shipped_system("passive"))
    system.connections = [c for c in system.connections
                          if (c.target, c.target_variable) != (connection.target, connection.target_variable)]
    system.connections.append(connection)
    with pytest.raises(SystemStructureError, match=words.replace(".", r"\.")):
        Master(system, SETTINGS)


def test_algebraic_loop_is_refused_with_its_variables(fmus, tmp_path):
    """A controller declaring direct feedthrough acc5 -> u1 closes a loop with the plant's acc5 <- u1:
    AlgebraicLoopError listing the loop's variables, at setup."""
    def feedthrough(root):
        index = {v.get("name"): str(i) for i, v in enumerate(root.iter("ScalarVariable"), start=1)}
        for unknown in root.find("ModelStructure/Outputs"):
            if unknown.get("index") == index["u1"]:
                unknown.set("dependencies", index["acc5"])

    patched = rewrite(fmus["LqgController"], tmp_path / "feedthrough.fmu", feedthrough)
    system = copy.deepcopy(shipped_system("active"))
    system.component("controller").fmu = patched
    with pytest.raises(AlgebraicLoopError) as info:
        Master(system, SETTINGS)
    loop = str(info.value)
    for name in ("plant.acc5", "controller.acc5", "controller.u1", "plant.u1"):
        assert name in loop, loop


# ---- scenario files: ScenarioError naming the key and the file; the CLI prints one line, exits 1 ----

GOOD = """
controllers = ["passive"]
stop_time = 0.1
step = 1e-3
"""

BAD_SCENARIOS = {
    "unknown top-level key": (GOOD + "stop_tme = 1.0\n", ["stop_tme"]),
    "unknown vehicle parameter": (GOOD + "[vehicle]\nmass = 1500.0\n", ["mass"]),
    "unknown design-vehicle parameter": (GOOD + "[controller.vehicle]\nmasss = 1.0\n", ["masss"]),
    "event with a wrong key": (GOOD + "[[events]]\ntime = 0.0\ncomponent = 'controller'\nvariable = 'active'\n"
                               "valu = true\n", ["events[0]"]),
    "step not a divisor of the run": (GOOD.replace("step = 1e-3", "step = 0.03"), ["step = 0.03"]),
    "output interval not a multiple of the step": (GOOD + "output_interval = 0.0015\n", ["output_interval"]),
    "settle time beyond the run": (GOOD + "settle_time = 5.0\n", ["settle_time"]),
    "stop time missing": ("controllers = ['passive']\nstep = 1e-3\n", ["stop_time"]),
    "stop time not a number": (GOOD.replace("stop_time = 0.1", "stop_time = 'ten'"), ["stop_time"]),
    "not TOML": ("stop_time = = 1\n", ["not valid TOML"]),
    "unknown controller": (GOOD.replace('["passive"]', '["fuzzy"]'), ["fuzzy"]),
    "invalid vehicle value": (GOOD + "[vehicle]\nm = -1460.0\n", ["m = -1460.0"]),
}


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_scenario_file_is_refused_with_key_and_file(tmp_path, case):
    text, words = BAD_SCENARIOS[case]
    path = write_scenario(tmp_path / "bad.toml", text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message, message
    for word in words:
        assert word in message, message


@pytest.mark.parametrize("case", ["unknown top-level key", "step not a divisor of the run",
                                  "output interval not a multiple of the step", "not TOML"])
def test_cli_prints_one_line_and_exits_1(tmp_path, capsys, case):
    text, words = BAD_SCENARIOS[case]
    path = write_scenario(tmp_path / "bad.toml", text)
    assert main(["run", str(path), "--controller", "passive", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fullcar: error: ") and str(path) in err[0], err
    assert not (tmp_path / "out").exists()  # refused before any run folder is made


def test_cli_entry_point_exit_code(tmp_path):
    """The real console entry (python -m harness), once: one line on stderr, exit code 1."""
    path = write_scenario(tmp_path / "bad.toml", BAD_SCENARIOS["unknown top-level key"][0])
    child = run_command(fullcar_command("run", str(path)), timeout=120)
    assert child.returncode == 1, child.describe()
    lines = child.stderr.strip().splitlines()
    assert len(lines) == 1 and "stop_tme" in lines[0] and str(path) in lines[0], child.stderr


@pytest.mark.parametrize("section, line, key", [
    ("road", "spead = 20.0", "spead"),
    ("plant", "lineer = true", "lineer"),
    ("controller", "q5 = 1.0", "q5"),
])
def test_found_unknown_key_in_a_component_section_is_not_refused_at_load(tmp_path, capsys, section, line, key):
    """An unknown key in [road], [plant] or [controller] must be refused when the file is read, with the
    key and the file named (harness/scenario.py: "Unknown keys anywhere are refused with the key and
    the file named"), and the CLI must print one line.

    Found: from_data passes these sections through unchecked; the typo surfaces only when the master is
    built, after the FMUs were built and a run folder was created, as a two-line SystemStructureError
    ("system 'bad-passive' is invalid:" / "component 'road', parameter 'spead': the FMU has no
    variable 'spead'") that does not name the file.
    """
    path = write_scenario(tmp_path / "bad.toml", GOOD + f"[{section}]\n{line}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert key in str(info.value) and str(path) in str(info.value)


def test_found_event_on_unknown_variable_is_not_refused_at_load(tmp_path):
    """An event on a variable that does not exist must be refused when the file is read, naming it and
    the file. Found: it is refused only when the Master is built, without the file."""
    path = write_scenario(tmp_path / "bad.toml", GOOD + "[[events]]\ntime = 0.05\ncomponent = 'controller'\n"
                                                        "variable = 'activ'\nvalue = true\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert "activ" in str(info.value) and str(path) in str(info.value)


def test_found_percent_in_a_scenario_string_crashes_fullcar_run(fmus, tmp_path):
    """A scenario string with printf conversions must be refused like any bad value: `fullcar run`
    exits 1 with one error line, and (inputs being checked before a run folder is made) no
    folder is left behind.

    Found: the refusal message quotes the value and reaches the FMI logger as a printf format
    (see test_bad_calls.test_found_percent_in_a_refused_value_is_a_format_string): the process dies
    of SIGSEGV and the run folder stays RUNNING.
    """
    path = write_scenario(tmp_path / "percent.toml", GOOD + '[road]\nprofile = "%s%s%s%s%n"\n')
    out = tmp_path / "run"
    child = run_command(fullcar_command("run", str(path), "--controller", "passive", "--out", str(out)),
                        timeout=120)
    assert child.returncode == 1, child.describe()
    assert "profile" in child.stderr and "Traceback" not in child.stderr, child.describe()
    assert not out.exists()


def test_found_oversized_recording_is_a_memory_error(tmp_path):
    """A scenario whose recording cannot fit in memory (step 1e-9 s over 100 s: 1e11 rows) must be
    refused with a ScenarioError saying so, before the run. Found: numpy's MemoryError ("Unable to
    allocate 20.0 TiB") escapes from Recorder.start; the CLI prints "internal error (MemoryError)".
    Run in a child with an 8 GiB address-space limit, so no allocation can hurt this machine."""
    path = write_scenario(tmp_path / "tiny_step.toml", "controllers = ['passive']\nstop_time = 100.0\nstep = 1e-9\n")
    child = run_python(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))
        from harness.errors import HarnessError
        from harness.run import run_controller
        from harness.scenario import load_scenario
        try:
            run_controller(load_scenario({str(path)!r}), "passive")
            print("RAN")
        except HarnessError as exc:
            print("HARNESS", type(exc).__name__, str(exc).splitlines()[0])
        except BaseException as exc:
            print("OTHER", type(exc).__name__, str(exc)[:200])
    """, timeout=120)
    assert child.returncode == 0, child.describe()
    assert "HARNESS ScenarioError" in child.stdout, child.stdout
