"""Engine, round 2: zip bombs, unsafe member names, and the private, verified unpacking cache.

Source of truth, the specified behaviour (harness.archives): limits on member count, total size and
compression ratio are checked from the zip's central directory before anything is decompressed, and
the first breach is refused naming the archive, the member and the limit; member data that do not
match their CRC-32 are refused; archives are unpacked into a per-user cache folder (mode 0700, owned
by the user) at ``<root>/<kind>/<sha256 of the archive>/``, and what is found there is used only when
it holds exactly the archive's files with the declared sizes and CRCs. The zip bytes are built by
hand (struct) where a real bomb or a lying directory is needed; deflate streams come from zlib.

Every test points the cache at its own tmp_path (FULLCAR_CACHE_DIR) so nothing touches a real cache.
"""
from __future__ import annotations

import copy
import logging
import os
import re
import shutil
import struct
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path

import pytest

from harness.cosim import cache as archives  # the module that holds the cache state
from harness.cosim import files as engine_files  # ... and the unpacked copies of this process
from harness.archives import ArchiveLimits, check_archive, private_cache_root, unpack
from harness.errors import ArchiveError, CacheError, SystemStructureError
from harness.master import Master, RunSettings, load_model_description
from harness.ssp import export_ssp, read_ssp, shipped_system

GIB = 2**30
MIB = 2**20


@pytest.fixture
def safe_tmp(tmp_path):
    """tmp_path, or a fresh folder under /tmp when tmp_path's own path is one pythonfmu cannot take
    (a TMPDIR with '%' ...), so that a cache root there is refused for nothing but what a test sets up."""
    if archives.pythonfmu_safe(tmp_path):
        yield tmp_path
        return
    folder = Path(tempfile.mkdtemp(prefix="fullcar-test-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(autouse=True)
def own_cache(safe_tmp, monkeypatch):
    cache = safe_tmp / "cache"
    monkeypatch.setenv("FULLCAR_CACHE_DIR", str(cache))
    monkeypatch.setattr(engine_files, "_extracted", {})
    monkeypatch.setattr(engine_files, "_model_descriptions", {})
    return cache


@pytest.fixture
def opened(monkeypatch):
    """``<archive file name>:<member>`` of each zip member opened (for reading: decompressed); the test
    clears it after its setup."""
    names: list[str] = []
    original = zipfile.ZipFile.open

    def spy(self, name, *args, **kwargs):
        member = name.filename if isinstance(name, zipfile.ZipInfo) else name
        names.append(f"{Path(str(self.filename)).name}:{member}")
        return original(self, name, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "open", spy)
    return names


# ----------------------------------------------------------------------------------------------
# Hand-built zips
# ----------------------------------------------------------------------------------------------


def deflated(data: bytes) -> bytes:
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    return c.compress(data) + c.flush()


def zeros_bomb(size: int) -> tuple[bytes, int]:
    """A raw deflate stream of ``size`` zero bytes (a multiple of 1 MiB) and its CRC-32: one 1 MiB
    block, fully flushed so it is independent of the ones before it, repeated, then an empty final block."""
    chunk = bytes(MIB)
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    crc = 0
    for _ in range(size // MIB):
        crc = zlib.crc32(chunk, crc)
    return block * (size // MIB) + b"\x03\x00", crc


def raw_zip(path: Path, members: list[tuple]) -> Path:
    """Write a zip from ``(name, payload, method, crc, size)`` tuples exactly as given (no checks),
    or ``(name, offset_of, method, crc, size, csize)`` to point a directory entry at another one's data."""
    out = bytearray()
    central = bytearray()
    offsets: dict[str, int] = {}
    for member in members:
        name, payload, method, crc, size = member[:5]
        n = name.encode()
        if isinstance(payload, bytes):
            offset = len(out)
            offsets[name] = offset
            csize = len(payload)
            out += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, csize, size, len(n), 0)
            out += n + payload
        else:  # an entry sharing the data of an earlier one (an overlapping "flat" bomb)
            offset, csize = offsets[payload], member[5]
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21, crc, csize, size,
                               len(n), 0, 0, 0, 0, 0, offset) + n
    start = len(out)
    out += central
    out += struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central), start, 0)
    path.write_bytes(bytes(out))
    return path


def members_of(archive: Path) -> list[tuple]:
    """The members of a real zip as raw_zip tuples (deflated again)."""
    result = []
    with zipfile.ZipFile(archive) as z:
        for info in z.infolist():
            data = z.read(info)
            result.append((info.filename, deflated(data), zipfile.ZIP_DEFLATED, zlib.crc32(data), len(data)))
    return result


def passive_system():
    system = copy.deepcopy(shipped_system("passive"))
    system.component("road").parameters.update(profile="bump", speed=12.0)
    return system


@pytest.fixture
def exported(fmus, tmp_path) -> Path:
    return export_ssp(passive_system(), tmp_path / "passive.ssp")


# ----------------------------------------------------------------------------------------------
# Zip bombs
# ----------------------------------------------------------------------------------------------


def test_ssp_bomb_of_the_finding_is_refused_undecompressed(exported, tmp_path, opened, own_cache):
    """The finding: an .ssp of about 1.8 MB (the passive system plus a 1 GiB member of zeros). Refused
    with ArchiveError naming the archive, the member and the ratio limit; the member is never opened
    and nothing is unpacked. Before: unpacked in full (1 GiB written to the temp directory)."""
    data, crc = zeros_bomb(GIB)
    bomb = raw_zip(tmp_path / "bomb.ssp", members_of(exported) + [
        ("resources/padding.bin", data, zipfile.ZIP_DEFLATED, crc, GIB)])
    assert 1.5e6 < bomb.stat().st_size < 2.2e6
    opened.clear()
    with pytest.raises(ArchiveError) as info:
        read_ssp(bomb)
    message = str(info.value)
    assert str(bomb) in message and "'resources/padding.bin'" in message
    assert "compression ratio" in message and "limit of 100" in message
    assert not [m for m in opened if m.startswith("bomb.ssp:")]
    assert not list(own_cache.rglob("padding.bin"))


def test_fmu_with_a_bomb_member_is_refused_by_the_master(fmus, tmp_path, opened):
    """A PassiveController FMU with an extra 1 GiB member: Master refuses the system with a
    SystemStructureError naming the component, the member and the limit, without opening the member.
    Before: testzip() decompressed it in full, then it was unpacked in full."""
    data, crc = zeros_bomb(GIB)
    bomb = raw_zip(tmp_path / "bomb.fmu", members_of(fmus["PassiveController"]) + [
        ("resources/padding.bin", data, zipfile.ZIP_DEFLATED, crc, GIB)])
    system = shipped_system("passive")
    system.component("controller").fmu = bomb
    opened.clear()
    with pytest.raises(SystemStructureError) as info:
        Master(system, RunSettings(stop_time=0.01, step=1e-3))
    message = str(info.value)
    assert "component 'controller'" in message and "'resources/padding.bin'" in message
    assert "limit of 100" in message and str(bomb) in message
    assert not [m for m in opened if m.startswith("bomb.fmu:")]


def test_bomb_of_a_model_description_is_refused_before_fmpy_reads_it(fmus, tmp_path, opened):
    """modelDescription.xml itself a 600 MiB bomb (as an FMU in a system, and for write_ssd): refused
    from the directory; neither the master nor the SSP writer lets FMPy decompress it."""
    from harness.ssp import write_ssd

    members = [m for m in members_of(fmus["PassiveController"]) if m[0] != "modelDescription.xml"]
    data, crc = zeros_bomb(600 * MIB)
    bomb = raw_zip(tmp_path / "md_bomb.fmu", [("modelDescription.xml", data, zipfile.ZIP_DEFLATED, crc,
                                                600 * MIB)] + members)
    opened.clear()
    with pytest.raises(ArchiveError, match="modelDescription.xml"):
        load_model_description(bomb)
    system = shipped_system("passive")
    system.component("controller").fmu = bomb
    with pytest.raises(SystemStructureError, match="component 'controller'.*modelDescription.xml"):
        Master(system, RunSettings(stop_time=0.01, step=1e-3))
    with pytest.raises(ArchiveError, match="component 'controller'.*modelDescription.xml.*limit"):
        write_ssd(system, tmp_path / "out.ssd")
    assert not [m for m in opened if m.startswith("md_bomb.fmu:")]


def test_overlapping_entries_are_refused_by_the_total_size(tmp_path, opened):
    """A "flat" bomb: 600 directory entries all pointing at the same 1 MiB of stored data (each entry's
    ratio is 1): the declared total, 600 MiB, is over the 512 MiB limit; refused naming the member where
    the sum crossed it and the limit, nothing opened."""
    payload = os.urandom(MIB)
    crc = zlib.crc32(payload)
    members = [("d/0.bin", payload, zipfile.ZIP_STORED, crc, MIB)]
    members += [(f"d/{i}.bin", "d/0.bin", zipfile.ZIP_STORED, crc, MIB, MIB) for i in range(1, 600)]
    bomb = raw_zip(tmp_path / "flat.ssp", members)
    opened.clear()
    with pytest.raises(ArchiveError) as info:
        check_archive(bomb)
    assert "'d/512.bin'" in str(info.value) and f"limit of {512 * MIB} bytes" in str(info.value)
    assert opened == []


def test_member_count_limit(tmp_path, opened):
    """10 001 empty members (a 1 MB archive): refused from the end-of-directory record, naming the count
    and the limit of 10 000."""
    many = tmp_path / "many.ssp"
    with zipfile.ZipFile(many, "w") as z:
        for i in range(10_001):
            z.writestr(f"m/{i}", b"")
    opened.clear()
    with pytest.raises(ArchiveError, match=r"10001 members, more than the limit of 10000"):
        read_ssp(many)
    assert opened == []


@pytest.mark.parametrize("limits, words", [
    (ArchiveLimits(max_total_size=100_000), "over the limit of 100000 bytes"),
    (ArchiveLimits(max_members=5), "more than the limit of 5"),
    (ArchiveLimits(max_ratio=1.5, ratio_floor=1000), "over the limit of 1.5"),
])
def test_limits_are_settings_and_are_named(fmus, limits, words):
    """An ordinary FMU (about 830 kB unpacked, 34 members, ratios up to about 8) against tighter limits:
    refused, the limit named; with the default limits it passes."""
    with pytest.raises(ArchiveError, match=words):
        check_archive(fmus["PassiveController"], limits)
    assert len(check_archive(fmus["PassiveController"])) > 5


# ----------------------------------------------------------------------------------------------
# Corrupt members and lying directories: detected while unpacking, never past the declared size
# ----------------------------------------------------------------------------------------------


def _flip(src: Path, dest: Path, suffix: str) -> Path:
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as z:
        info = next(i for i in z.infolist() if i.filename.endswith(suffix))
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(16):
        data[start + info.compress_size // 2 + k] ^= 0xFF
    dest.write_bytes(bytes(data))
    return dest


def test_corrupt_member_of_an_ssp(exported, tmp_path, own_cache):
    """16 bytes flipped inside resources/VehiclePlant.fmu of an .ssp: ArchiveError naming the member and
    the CRC check; no cache entry is left (only complete, checked unpacks are renamed into place)."""
    bad = _flip(exported, tmp_path / "crc.ssp", "VehiclePlant.fmu")
    with pytest.raises(ArchiveError, match=r"crc\.ssp: member 'resources/VehiclePlant\.fmu' fails its CRC check"):
        read_ssp(bad)
    assert not [p for p in (own_cache / "ssp").iterdir() if not p.name.startswith(".")]


@pytest.mark.parametrize("declared", [100, 20_000])
def test_lying_directory_sizes(tmp_path, declared, own_cache):
    """A member of 10 000 bytes whose directory says ``declared`` bytes (CRC of the real data): refused
    (CRC or size mismatch); the unpacked copy never held more than the declared size."""
    data = os.urandom(10_000)
    liar = raw_zip(tmp_path / "liar.ssp", [("SystemStructure.ssd", deflated(b"<x/>"), zipfile.ZIP_DEFLATED,
                                            zlib.crc32(b"<x/>"), 4),
                                           ("resources/x.bin", deflated(data), zipfile.ZIP_DEFLATED,
                                            zlib.crc32(data), declared)])
    with pytest.raises(ArchiveError, match=r"member 'resources/x\.bin'"):
        unpack(liar, "ssp")
    assert not list(own_cache.rglob("x.bin"))


# ----------------------------------------------------------------------------------------------
# Member names
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, words", [
    ("../evil.txt", "'..' part"),
    ("resources/../../evil.txt", "'..' part"),
    ("/etc/evil.txt", "is absolute"),
    ("resources\\evil.txt", "backslash"),
    ("C:evil.txt", "drive"),
    ("resources//evil.txt", "empty"),
    ("resources/./evil.txt", "'.'"),
])
def test_unsafe_member_names_are_refused(exported, tmp_path, name, words):
    """An .ssp with one more member called ``name``: ArchiveError naming it. Before: zipfile dropped the
    dangerous parts without a word and unpacked the member somewhere else than it says."""
    data = b"planted"
    bad = raw_zip(tmp_path / "names.ssp", members_of(exported) + [
        (name, deflated(data), zipfile.ZIP_DEFLATED, zlib.crc32(data), len(data))])
    with pytest.raises(ArchiveError) as info:
        read_ssp(bad)
    assert repr(name) in str(info.value) and words in str(info.value)


def test_repeated_and_clashing_member_names(exported, fmus, tmp_path):
    """The same member twice (which copy wins is up to the unpacker), and a member that is a file and a
    folder at once: refused naming the member, for an .ssp and for an FMU in a system."""
    one = (b"first", b"second")
    twice = raw_zip(tmp_path / "twice.ssp", members_of(exported) + [
        ("resources/x.txt", deflated(d), zipfile.ZIP_DEFLATED, zlib.crc32(d), len(d)) for d in one])
    with pytest.raises(ArchiveError, match=r"member 'resources/x\.txt': appears twice"):
        read_ssp(twice)
    clash = raw_zip(tmp_path / "clash.fmu", members_of(fmus["PassiveController"]) + [
        ("resources/a", deflated(b"x"), zipfile.ZIP_DEFLATED, zlib.crc32(b"x"), 1),
        ("resources/a/b", deflated(b"y"), zipfile.ZIP_DEFLATED, zlib.crc32(b"y"), 1)])
    system = shipped_system("passive")
    system.component("controller").fmu = clash
    refused = r"component 'controller'.*'resources/a' is both a file and a folder"
    with pytest.raises(SystemStructureError, match=refused):
        Master(system, RunSettings(stop_time=0.01, step=1e-3))


# ----------------------------------------------------------------------------------------------
# The private cache
# ----------------------------------------------------------------------------------------------


def _mode(path: Path) -> int:
    return path.stat().st_mode & 0o777


def test_cache_is_private_and_content_addressed(exported, fmus, own_cache):
    """read_ssp and the master unpack into <root>/ssp/<sha256>/ and <root>/fmu/<sha256>/ (sha256 of the
    archive file, computed here with hashlib), every folder mode 0700 and owned by this user."""
    import hashlib

    back = read_ssp(exported)
    entry = Path(back.component("plant").fmu).parents[1]
    assert entry == own_cache / "ssp" / hashlib.sha256(exported.read_bytes()).hexdigest()
    unzipdir = Path(engine_files.extract(fmus["VehiclePlant"]))
    assert unzipdir == own_cache / "fmu" / hashlib.sha256(fmus["VehiclePlant"].read_bytes()).hexdigest()
    for folder in (own_cache, own_cache / "ssp", own_cache / "fmu", entry, unzipdir,
                   *[p for p in unzipdir.rglob("*") if p.is_dir()]):
        assert _mode(folder) == 0o700, folder
        assert folder.stat().st_uid == os.geteuid()
    assert all(_mode(p) == 0o600 for p in unzipdir.rglob("*") if p.is_file())


def test_folder_planted_at_the_old_shared_place_is_not_used(exported, tmp_path, monkeypatch):
    """The finding: another user creates <temp dir>/fullcar-ssp/<stem>-<sha256[:16]>/ (the old,
    predictable place) with an edited SystemStructure.ssd and a foreign FMU. read_ssp must return the
    archive's own system (speed 12) with FMU paths outside the planted folder. Before: it returned the
    planted system (speed 99, the foreign FMU)."""
    import hashlib

    shared = tmp_path / "shared-tmp"
    shared.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(shared))
    planted = shared / "fullcar-ssp" / f"passive-{hashlib.sha256(exported.read_bytes()).hexdigest()[:16]}"
    with zipfile.ZipFile(exported) as z:
        z.extractall(planted)
    ssd = planted / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('value="12.0"', 'value="99.0"'))
    (planted / "resources" / "VehiclePlant.fmu").write_bytes(b"foreign binary")
    back = read_ssp(exported)
    assert back.component("road").parameters["speed"] == 12.0
    assert not any(Path(c.fmu).is_relative_to(shared) for c in back.components)


def test_tampered_ssp_entry_is_unpacked_again(exported, own_cache, caplog):
    """An entry of the cache edited after unpacking (a parameter changed, a file added): the next
    read_ssp notices (a warning names the file), unpacks again and returns the archive's values."""
    back = read_ssp(exported)
    entry = Path(back.component("plant").fmu).parents[1]
    ssd = entry / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('value="12.0"', 'value="99.0"'))
    (entry / "resources" / "extra.py").write_text("import os\n")
    with caplog.at_level(logging.WARNING, logger="harness.archives"):
        again = read_ssp(exported)
    assert again.component("road").parameters["speed"] == 12.0
    assert not (entry / "resources" / "extra.py").exists()
    assert "does not match the archive" in caplog.text


@pytest.mark.parametrize("tamper", ["edit", "add", "remove", "link"])
def test_tampered_fmu_entry_is_unpacked_again(fmus, tamper):
    """The FMU cache: a resources file edited, a file added, one removed, or a file replaced by a symbolic
    link: a process that has not used the entry yet (an empty memo) unpacks it again; afterwards every
    file is byte-identical to the archive's member and nothing else is there."""
    path = fmus["PassiveController"]
    unzipdir = Path(engine_files.extract(path))
    with zipfile.ZipFile(path) as z:
        members = {i.filename: z.read(i) for i in z.infolist() if not i.is_dir()}
    victim = unzipdir / next(n for n in members if n.startswith("resources/") and n.endswith(".py"))
    if tamper == "edit":
        victim.write_text("raise SystemExit('planted')\n")
    elif tamper == "add":
        (unzipdir / "resources" / "sitecustomize.py").write_text("planted = True\n")
    elif tamper == "remove":
        victim.unlink()
    else:
        victim.unlink()
        victim.symlink_to(path)
    engine_files._extracted.clear()
    assert Path(engine_files.extract(path)) == unzipdir
    found = {p.relative_to(unzipdir).as_posix(): p for p in unzipdir.rglob("*") if not p.is_dir()}
    assert set(found) == set(members)
    assert all(not p.is_symlink() and p.read_bytes() == members[n] for n, p in found.items())


def test_foreign_root_is_refused(safe_tmp, monkeypatch):
    """A root that exists but belongs to another user (simulated: this process claims another uid), one
    with mode 0755, and one under a folder every user may write to (no sticky bit): each refused with
    its reason; FULLCAR_CACHE_DIR set to such a folder gives CacheError naming it."""
    mine = safe_tmp / "mine"
    mine.mkdir(mode=0o700)
    real = os.geteuid()
    monkeypatch.setattr(archives, "_euid", lambda: real + 1)
    with pytest.raises(CacheError, match=r"belongs to another user"):
        private_cache_root([mine])
    monkeypatch.setattr(archives, "_euid", lambda: real)
    loose = safe_tmp / "loose"
    loose.mkdir()
    loose.chmod(0o755)
    open_parent = safe_tmp / "open"
    open_parent.mkdir()
    open_parent.chmod(0o777)
    with pytest.raises(CacheError) as info:
        private_cache_root([loose, open_parent / "cache"])
    assert "0o755" in str(info.value) and "writable by every user and not sticky" in str(info.value)
    assert private_cache_root([loose, safe_tmp / "fresh"]) == safe_tmp / "fresh"  # falls back
    monkeypatch.setenv("FULLCAR_CACHE_DIR", str(loose))
    with pytest.raises(CacheError, match=re.escape(repr(str(loose)))):
        private_cache_root()


def test_explicit_ssp_cache_dir_must_be_private(exported, tmp_path):
    """read_ssp(cache_dir=...) on a folder others may write to: CacheError naming it and its mode."""
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    with pytest.raises(CacheError, match=r"shared.*0o777"):
        read_ssp(exported, cache_dir=shared)


def test_concurrent_unpacks_of_one_archive(exported, own_cache):
    """Eight threads unpack the same archive at once into an empty cache: all get the same entry, which
    holds exactly the archive's files; no staging folder is left."""
    results: list[Path] = []
    errors: list[BaseException] = []

    def work():
        try:
            results.append(unpack(exported, "ssp"))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(results)) == 1
    assert archives._mismatch(results[0], check_archive(exported)) is None
    assert [p.name for p in (own_cache / "ssp").iterdir()] == [results[0].name]


def test_cache_is_pruned_to_its_size(tmp_path, monkeypatch, own_cache):
    """With room for 2 entries and no grace period, unpacking 5 different archives (none held by this
    process) leaves the 2 most recent."""
    monkeypatch.setattr(archives, "MAX_ENTRIES", 2)
    monkeypatch.setattr(archives, "_KEEP_RECENT_S", -1.0)
    monkeypatch.setattr(archives, "_in_use", set())
    made = []
    for i in range(5):
        z = tmp_path / f"a{i}.zip"
        with zipfile.ZipFile(z, "w") as out:
            out.writestr("x.txt", f"archive {i}")
        made.append(unpack(z, "misc"))
        archives._in_use.clear()
        os.utime(made[-1], (1000.0 + i, 1000.0 + i))  # a strict order of last use
    left = sorted(p.name for p in (own_cache / "misc").iterdir())
    assert left == sorted(p.name for p in made[-2:])


def test_bytecode_python_writes_into_an_entry_keeps_it_valid(fmus, safe_tmp):
    """Two processes in turn run the passive controller from one cache with bytecode writing on (Python's
    default): the first leaves resources/**/__pycache__/*.pyc in the entry, the second uses that entry
    as it is (no "does not match" warning, the same folder, the .pyc files still there)."""
    import subprocess
    import sys

    from rel_helpers import EXIT_NOW, KEEP_LIBRARIES, ROOT, child_env

    env = child_env(FULLCAR_CACHE_DIR=str(safe_tmp / "pyc-cache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    code = KEEP_LIBRARIES + f"""
import logging
logging.basicConfig(level=logging.WARNING)
from harness.master import RunSettings, simulate, _extracted
from harness.system import Component, System
system = System("x", [Component("c", {str(fmus["PassiveController"])!r})])
print(simulate(system, RunSettings(stop_time=0.01, step=1e-3)).summary.status, *_extracted.values())
""" + EXIT_NOW
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                           timeout=180) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr[-1500:] for r in runs]
    first, second = (r.stdout.split() for r in runs)
    assert first[0] == second[0] == "completed" and first[1] == second[1]
    assert "does not match" not in runs[1].stderr
    assert list(Path(first[1]).rglob("__pycache__/*.pyc"))


def test_bytecode_of_a_module_the_archive_does_not_hold_is_not_accepted(fmus):
    """A .pyc in a __pycache__ folder for a source the archive does not hold (a planted module) makes the
    entry not match: it is unpacked again and the file is gone."""
    path = fmus["PassiveController"]
    unzipdir = Path(engine_files.extract(path))
    planted = unzipdir / "resources" / "__pycache__" / "sitecustomize.cpython-311.pyc"
    planted.parent.mkdir(exist_ok=True)
    planted.write_bytes(b"\x00" * 16)
    engine_files._extracted.clear()
    assert Path(engine_files.extract(path)) == unzipdir and not planted.exists()
