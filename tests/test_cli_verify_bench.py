"""``fullcar verify`` and ``fullcar bench``: what they refuse, before anything runs or is written.

Source of truth, the specified behaviour (harness.cli docstring, harness.verify.output): an unknown
section is refused naming the valid ones; the committed docs/ are rewritten only with
``--write-docs`` and only from a full run; a refused request exits with 2 and writes nothing.
"""
from __future__ import annotations

import hashlib

import pytest

from benchmarks.suite import SECTION_NAMES as BENCH_SECTIONS
from harness import paths
from harness.cli import main
from harness.verify import SECTION_NAMES as VERIFY_SECTIONS

ROOT = paths.checkout_root()
pytestmark = pytest.mark.skipif(ROOT is None, reason="needs a checkout (its committed docs/)")


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("argv", [["verify", "--only", "kalmn"], ["verify", "--only", "kalman,paperr"],
                                  ["verify", "--only", ","], ["verify", "--only", "kalmn", "--write-docs"]])
def test_verify_refuses_unknown_sections_and_leaves_the_docs(argv, capsys):
    doc = ROOT / "docs" / "verification.md"
    before = _digest(doc)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "valid sections" in err and all(name in err for name in VERIFY_SECTIONS), err
    assert _digest(doc) == before


@pytest.mark.parametrize("argv", [["verify", "--write-docs", "--quick"],
                                  ["verify", "--write-docs", "--only", "kalman"],
                                  ["verify", "--write-docs", "--out", "elsewhere"]])
def test_verify_write_docs_needs_a_full_run(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    doc = ROOT / "docs" / "verification.md"
    before = _digest(doc)
    assert main(argv) == 2
    assert "--write-docs" in capsys.readouterr().err
    assert _digest(doc) == before and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["bench", "--only", "nope"], ["bench", "--only", "peers", "--only", "scalin"]])
def test_bench_refuses_unknown_sections(argv, capsys):
    doc = ROOT / "docs" / "performance.md"
    before = _digest(doc)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "valid sections" in err and all(name in err for name in BENCH_SECTIONS), err
    assert _digest(doc) == before


@pytest.mark.parametrize("argv", [["bench", "--write-docs", "--quick"], ["bench", "--write-docs", "--only", "peers"]])
def test_bench_write_docs_needs_a_full_run(argv, capsys):
    doc = ROOT / "docs" / "performance.md"
    before = _digest(doc)
    assert main(argv) == 2
    assert "--write-docs" in capsys.readouterr().err
    assert _digest(doc) == before


def test_help_says_where_the_output_goes(capsys):
    for command in ("verify", "bench"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for flag in ("--out", "--write-docs", "--only", "--quick"):
        assert flag in out
    assert main_help_mentions_artifacts()


def main_help_mentions_artifacts() -> bool:
    from harness.cli import parser

    text = " ".join(parser().format_help().split())
    return "writes artifacts/verify/ (docs/ with --write-docs)" in text and \
        "writes artifacts/bench/ (docs/ with --write-docs)" in text
