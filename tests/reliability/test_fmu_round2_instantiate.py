"""Round 2, items 2 and 6: what fmi2Instantiate does with the resourceLocation, GUID and fmuType a host gives.

Source of truth: FMI 2.0, 2.1.5 (fmi2Instantiate): ``fmuResourceLocation`` is a URI (RFC 3986)
of the unzipped ``resources`` folder, "file:///C:/..." or "file:///home/..."; the FMU must
check ``fmuGUID`` against its own and may refuse an ``fmuType`` it does not support (these are
co-simulation only), returning NULL. pythonfmu 0.7's fmi2Instantiate (its C++ glue, compiled
into every pythonfmu FMU) runs before any of our Python code, so these tests record what it
does, in child processes (a raw ctypes fmi2Instantiate, ``fmu_round2_child.py instantiate``):

- it strips "file://" and turns "%20" into a space, and decodes nothing else; the rest is
  used as a path. A plain path or a URI with the raw characters works; a URI with any other
  percent escape (what ``pathlib.Path.as_uri`` and FMPy write for '%', '#', '?', ';', '+',
  non-ASCII ...) names a folder that does not exist, and so does a literal "%20" in a name;
- for a location that does not lead to the FMU's resources it reads no class, calls NULL and
  the host dies of SIGSEGV; for a NULL location it constructs a std::string from NULL and the
  host dies of SIGABRT (std::logic_error, uncaught): no Python code, ours included, runs;
- it passes neither the GUID nor the fmuType to the Python slave, so nothing in a pythonfmu
  FMU can check them (the native C FMUs do).

The tests of what FMI asks for are strict xfails: they pass while pythonfmu behaves as
recorded and fail (XPASS) the day it stops, so the documentation is revisited; the crashes
themselves are asserted as recorded, like test_bad_calls.py's double free.
"""
from __future__ import annotations

import json
import pathlib
import shutil
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

import pytest

from rel_helpers import HERE, run_command

# What pathlib.Path.as_uri leaves unescaped, with the space pythonfmu decodes from "%20".
_SAFE = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-~/ ")


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A folder whose own path pythonfmu can use both as a path and as FMPy's URI."""
    here = tmp_path_factory.mktemp("instantiate")
    if set(str(here)) <= _SAFE and "%20" not in str(here):
        yield here
        return
    # this machine's temporary folder has characters pythonfmu cannot take as a URI
    fallback = pathlib.Path(tempfile.mkdtemp(prefix="fullcar-instantiate-", dir="/tmp"))
    yield fallback
    shutil.rmtree(fallback, ignore_errors=True)


def _extract(fmu, folder: pathlib.Path) -> pathlib.Path:
    from fmpy import extract

    if not (folder / "resources").is_dir():
        extract(str(fmu), str(folder))
    return folder


def _instantiate(fmu, unzipdir, resource_location, **extra):
    arg = json.dumps({"path": str(fmu), "unzipdir": str(unzipdir), "resource_location": resource_location, **extra})
    child = run_command([sys.executable, str(HERE / "fmu_round2_child.py"), "instantiate", arg], timeout=120)
    line = next((x for x in child.stdout.splitlines() if x.startswith("RESULT ")), None)
    return child, (json.loads(line[len("RESULT "):]) if line else None)


@pytest.fixture(scope="module")
def road(fmus, base):
    return fmus["RoadInput"], _extract(fmus["RoadInput"], base / "road")


def _usable(child, result) -> None:
    assert child.returncode == 0 and result, child.describe()
    assert result["instance"] and result["stepped"] is True, result


@pytest.mark.parametrize("form", ["uri", "uri-trailing-slash", "path", "path-trailing-slash"])
def test_the_resource_location_as_a_file_uri_or_a_plain_path_works(road, form):
    fmu, folder = road
    resources = folder / "resources"
    location = {"uri": resources.as_uri(), "uri-trailing-slash": resources.as_uri() + "/",
                "path": str(resources), "path-trailing-slash": f"{resources}/"}[form]
    _usable(*_instantiate(fmu, folder, location))


@pytest.mark.parametrize("name", ["per%cent", "ha#sh", "que?ry", "\u00e9t\u00e9", "semi;colon", "plus+sign",
                                  "sp ace"])
def test_a_folder_with_special_characters_works_as_a_plain_path_or_a_raw_uri(fmus, base, name):
    """The same characters that kill FMPy's escaped URI (below) work unescaped."""
    folder = _extract(fmus["RoadInput"], base / "chars" / name)
    _usable(*_instantiate(fmus["RoadInput"], folder, str(folder / "resources")))
    _usable(*_instantiate(fmus["RoadInput"], folder, "file://" + str(folder / "resources")))


def test_a_folder_with_a_space_works_as_fmpys_uri(fmus, base):
    """'%20' is the one escape pythonfmu decodes."""
    folder = _extract(fmus["RoadInput"], base / "chars" / "sp ace")
    assert "%20" in (folder / "resources").as_uri()
    _usable(*_instantiate(fmus["RoadInput"], folder, (folder / "resources").as_uri()))


def _refused_cleanly(child, result, what: str) -> None:
    """The behaviour FMI asks for: NULL (no instance), the process alive."""
    assert child.returncode == 0 and result is not None, \
        f"{what}: the host {child.describe().splitlines()[0]} ({child.signal_name})"
    assert not result["instance"], f"{what}: an instance was returned"


@pytest.mark.xfail(strict=True, reason="pythonfmu 0.7 decodes only %20 in the resourceLocation: any other "
                   "escape names a folder that does not exist, and the host dies of SIGSEGV in fmi2Instantiate")
@pytest.mark.parametrize("name", ["per%cent", "ha#sh", "que?ry", "\u00e9t\u00e9", "semi;colon", "plus+sign"])
def test_fmpys_escaped_uri_of_a_folder_with_special_characters_instantiates(fmus, base, name):
    folder = _extract(fmus["RoadInput"], base / "chars" / name)
    uri = (folder / "resources").as_uri()
    child, result = _instantiate(fmus["RoadInput"], folder, uri)
    assert child.returncode == 0 and result, f"{uri}: the host died of {child.signal_name}"
    assert result["instance"] and result["stepped"] is True


@pytest.mark.xfail(strict=True, reason="pythonfmu 0.7 replaces every '%20' in the location by a space, "
                   "so a folder named with a literal '%20' is never found (SIGSEGV)")
def test_a_folder_with_a_literal_percent_20_instantiates(fmus, base):
    folder = _extract(fmus["RoadInput"], base / "chars" / "per%20cent")
    child, result = _instantiate(fmus["RoadInput"], folder, str(folder / "resources"))
    assert child.returncode == 0 and result, f"the host died of {child.signal_name}"


_BAD_LOCATIONS = {
    "NULL": lambda folder: None,
    "empty": lambda folder: "",
    "missing-folder-uri": lambda folder: (folder / "no-such-folder").as_uri(),
    "missing-folder-path": lambda folder: str(folder / "no-such-folder"),
    "fmu-root-not-resources": lambda folder: folder.as_uri(),
    "relative-path": lambda folder: "resources",
    "file-single-slash": lambda folder: "file:" + str(folder / "resources"),
    "file-localhost": lambda folder: "file://localhost" + str(folder / "resources"),
    "http-url": lambda folder: "http://127.0.0.1" + str(folder / "resources"),
}


def test_pythonfmu_dies_in_fmi2instantiate_on_a_location_without_the_resources(road):
    """Recorded (docs/reliability.md), never to be done in-process: no slave code runs, so no FMU
    built with pythonfmu 0.7 can refuse these. NULL: SIGABRT (std::string from NULL, uncaught
    std::logic_error); every other location that does not lead to the resources: SIGSEGV
    (PySlaveInstance calls the class it did not find, a NULL pointer). FMI asks for NULL."""
    fmu, folder = road
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = {case: pool.submit(_instantiate, fmu, folder, location(folder))
                for case, location in _BAD_LOCATIONS.items()}
        seen = {case: job.result()[0] for case, job in jobs.items()}
    for case, child in seen.items():
        assert "INSTANTIATING" in child.stdout, (case, child.describe())  # it died in the call, not before
    signals = {case: child.signal_name for case, child in seen.items()}
    assert signals.pop("NULL") == "SIGABRT", seen["NULL"].describe()
    assert set(signals.values()) == {"SIGSEGV"}, signals


@pytest.mark.xfail(strict=True, reason="pythonfmu 0.7 passes neither fmuGUID nor fmuType to the Python slave "
                   "(its fmu_data holds the instance name, resource location, logger and visible only): "
                   "a pythonfmu FMU cannot check them")
@pytest.mark.parametrize("extra", [{"guid": "{00000000-0000-0000-0000-000000000000}"}, {"guid": ""},
                                   {"fmu_type": 0}, {"guid": "not-a-guid", "fmu_type": 0}],
                         ids=["wrong-guid", "empty-guid", "model-exchange", "both"])
def test_a_wrong_guid_or_model_exchange_is_refused(fmus, base, extra):
    folder = _extract(fmus["LqgController"], base / "lqg")
    child, result = _instantiate(fmus["LqgController"], folder, (folder / "resources").as_uri(), **extra)
    _refused_cleanly(child, result, str(extra))
