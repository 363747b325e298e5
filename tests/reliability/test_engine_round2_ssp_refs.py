"""Engine, round 2: an .ssp that calls itself self-contained but refers to files outside itself.

Source of truth: SSP 1.0 (component ``source`` and parameter-binding ``source`` are URI references,
relative ones resolved against the SSD inside the archive) and the specified behaviour of
harness.ssp.read_ssp: a reference that leaves the archive (a ``file:`` URI, an absolute path, ``..``
out of it) is logged as a warning naming the component and the reference, and refused
(SystemStructureError naming both) with ``self_contained=True``. The archives are the ones
export_ssp writes, with SystemStructure.ssd edited.
"""
from __future__ import annotations

import logging
import shutil
import tempfile
import os
import zipfile
from pathlib import Path
from urllib.parse import quote

import pytest

from harness.archives import pythonfmu_safe
from harness.errors import SystemStructureError
from harness.ssp import export_ssp, read_ssp, shipped_system


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """A cache of this test's own, at a path pythonfmu can take even when tmp_path cannot be one."""
    if pythonfmu_safe(tmp_path):
        monkeypatch.setenv("FULLCAR_CACHE_DIR", str(tmp_path / "cache"))
        yield
        return
    folder = Path(tempfile.mkdtemp(prefix="fullcar-test-", dir="/tmp"))
    monkeypatch.setenv("FULLCAR_CACHE_DIR", str(folder / "cache"))
    yield
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def exported(fmus, tmp_path) -> Path:
    system = shipped_system("passive")
    system.component("road").parameters["speed"] = 12.0
    return export_ssp(system, tmp_path / "export" / "passive.ssp")


def edited(archive: Path, dest: Path, edit, extra: dict[str, bytes] | None = None) -> Path:
    """A copy of ``archive`` with SystemStructure.ssd's text passed through ``edit``."""
    with zipfile.ZipFile(archive) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return dest


def _references(fmus, tmp_path: Path) -> dict[str, str]:
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(fmus["VehiclePlant"], outside / "VehiclePlant.fmu")
    return {
        "absolute path": quote(str(outside / "VehiclePlant.fmu")),  # a URI reference: percent-encoded
        "file URI": (outside / "VehiclePlant.fmu").as_uri(),
        "dot-dot": "../outside/VehiclePlant.fmu",
        "dot-dot inside then out": "resources/../../outside/VehiclePlant.fmu",
    }


@pytest.mark.parametrize("kind", ["absolute path", "file URI", "dot-dot", "dot-dot inside then out"])
def test_component_outside_the_archive(exported, fmus, tmp_path, caplog, kind):
    """The plant's source replaced by a reference of each kind: read_ssp warns naming the component and
    the reference; with self_contained=True it refuses, naming both. Before: read silently, and the
    system ran an FMU from outside the archive."""
    reference = _references(fmus, tmp_path)[kind]
    bad = edited(exported, tmp_path / "bad.ssp",
                 lambda text: text.replace('source="resources/VehiclePlant.fmu"', f'source="{reference}"'))
    with caplog.at_level(logging.WARNING, logger="harness.ssp"):
        system = read_ssp(bad)
    assert "component 'plant'" in caplog.text and repr(reference) in caplog.text
    assert "not self-contained" in caplog.text
    assert system.component("plant").fmu.name == "VehiclePlant.fmu"
    with pytest.raises(SystemStructureError) as info:
        read_ssp(bad, self_contained=True)
    assert "component 'plant'" in str(info.value) and repr(reference) in str(info.value)


def test_parameter_file_outside_the_archive(exported, tmp_path, caplog):
    """A parameter binding whose .ssv lies outside the archive (``../road.ssv``): warned about, refused
    with self_contained=True naming the component's binding and the reference; the file is not read
    then. Inside the archive (``resources/road.ssv``) it is fine."""
    ssv = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv='
           '"http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="road">'
           '<ssv:Parameters><ssv:Parameter name="speed"><ssv:Real value="7.0"/></ssv:Parameter>'
           '</ssv:Parameters></ssv:ParameterSet>\n')

    def binding(source: str):
        def edit(text: str) -> str:
            start = text.index("<ssd:ParameterBindings>", text.index('name="road"'))
            end = text.index("</ssd:ParameterBindings>", start) + len("</ssd:ParameterBindings>")
            return (text[:start] + f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}"/>'
                    f'</ssd:ParameterBindings>' + text[end:])
        return edit

    # the archive unpacks to <cache>/ssp/<sha256>/, so ../../../ is the folder holding the cache
    (Path(os.environ["FULLCAR_CACHE_DIR"]).parent / "road.ssv").write_text(ssv)
    outside = edited(exported, tmp_path / "ssv_out.ssp", binding("../../../road.ssv"))
    with caplog.at_level(logging.WARNING, logger="harness.ssp"):
        read_ssp(outside)
    assert "parameter binding of component 'road'" in caplog.text and "'../../../road.ssv'" in caplog.text
    refused = r"parameter binding of component 'road' refers to '\.\./\.\./\.\./road\.ssv'"
    with pytest.raises(SystemStructureError, match=refused):
        read_ssp(outside, self_contained=True)
    inside = edited(exported, tmp_path / "ssv_in.ssp", binding("resources/road.ssv"),
                    extra={"resources/road.ssv": ssv.encode()})
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="harness.ssp"):
        system = read_ssp(inside, self_contained=True)
    assert system.component("road").parameters["speed"] == 7.0
    assert "not self-contained" not in caplog.text


def test_exported_archive_is_self_contained(exported, caplog):
    """What export_ssp writes passes self_contained=True without a warning, and every FMU path of the
    system read back lies inside the unpacked archive."""
    with caplog.at_level(logging.WARNING, logger="harness.ssp"):
        system = read_ssp(exported, self_contained=True)
    assert "not self-contained" not in caplog.text
    root = Path(system.component("plant").fmu).parents[1]
    assert all(Path(c.fmu).is_relative_to(root) for c in system.components)
