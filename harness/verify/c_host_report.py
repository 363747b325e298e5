"""Markdown of verification section 6 (a host that is not Python), from a :class:`CHostStudy`.

The prose is ``templates/c_host.md``. It shows the environment a C host needs generically
(``<LIBDIR>``, ``<sys.base_prefix>``, ``<site-packages>``): the document carries no path of
the machine it was generated on.
"""
from __future__ import annotations

import shlex
import shutil
import tempfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from .c_host import ROOT, compile_command, libpython, recipe
from .c_host_study import SCIPY_IMPORT, CHostStudy, run_study
from .output import scrub_machine_paths
from .templating import count_word, render_template

__all__ = ["make_section", "render"]

# (setup, label, the stderr lines that say what went wrong)
_SETUPS = (
    ("bare", "no libpython (plain run)", ("cannot load",)),
    ("plain link", "host linked with plain `-lpython` (as-needed)", ("cannot load",)),
    ("wrong home", "`PYTHONHOME` wrong", ("Fatal Python error", "ModuleNotFound")),
    ("system path", "no `PYTHONHOME`/`PYTHONPATH`, `PATH=/usr/bin:/bin`", ("ModuleNotFoundError", "Fatal", "Error")),
    ("venv", "no `PYTHONHOME`/`PYTHONPATH`, an empty venv first on `PATH`", ("ModuleNotFoundError", "Fatal", "Error")),
    ("venv fixed", "the same venv on `PATH`, with `PYTHONHOME` and `PYTHONPATH`", ()),
)
_ENDINGS = (("_exit", "`_exit()` after terminate/free (default)"), ("exit", "`exit()` (`host -e`)"),
            ("dlclose", "`dlclose()` then `exit()` (`host -c -e`)"))


def first_error(text: str, *needles: str) -> str:
    """The first line of ``text`` holding one of ``needles`` (in their order), else its last line."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    for needle in needles:
        for ln in lines:
            if needle in ln:
                return ln.strip()
    return lines[-1].strip() if lines else "(no output)"


def _package(name: str) -> str:
    try:
        return ".".join(version(name).split(".")[:2])
    except PackageNotFoundError:
        return "(not installed)"


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _assignments(items) -> list[str]:
    """``z01 = 0.01`` ... ``z04 = 0.01`` as one ``z01..z04 = 0.01``: runs of numbered names, same value."""
    out, run = [], []

    def flush():
        if run:
            names = [k for k, _ in run]
            out.append(f"`{names[0]}..{names[-1]} = {_value(run[0][1])}`" if len(run) > 1
                       else f"`{names[0]} = {_value(run[0][1])}`")
        run.clear()

    for key, value in items:
        stem, digits = key.rstrip("0123456789"), key[len(key.rstrip("0123456789")):]
        if run:
            prev_key, prev_value = run[-1]
            prev_stem, prev_digits = prev_key.rstrip("0123456789"), prev_key[len(prev_key.rstrip("0123456789")):]
            if not (digits and prev_digits and stem == prev_stem and value == prev_value
                    and int(digits) == int(prev_digits) + 1):
                flush()
        run.append((key, value))
    flush()
    return out


def _inputs(study: CHostStudy) -> str:
    """What each case sets, from the cases themselves."""
    parts = []
    for r in study.results:
        given = _assignments(r.case.params + r.case.inputs)
        parts.append(f"{r.case.label}: {', '.join(given) if given else 'defaults'}")
    return "; ".join(parts)


def _article(word: str) -> str:
    """``An eleven``, ``A ten``."""
    return f"{'An' if word[0] in 'aeiou' else 'A'} {word}"


def _ending(study: CHostStudy) -> str:
    trials, embed_atexit = study.trials, study.embed_atexit
    loaded = study.still_loaded
    return (
        f"After `dlclose()` the FMU library is {'still loaded' if loaded else 'unloaded'} (checked with `RTLD_NOLOAD`)"
        + (", so nothing is unloaded before exit and the finalization runs in the exit handlers either way"
           if loaded else "") + ". "
        "The crash, when it occurs, is a SIGSEGV (-11): heap corruption in the garbage collector "
        f"during `Py_Finalize` (seen with gdb). {_article(count_word(study.embed_lines))}-line C program without FMI "
        "(`EMBED_C` in `harness/verify/c_host.py`) that calls `Py_Initialize()`, registers "
        f"`atexit(Py_Finalize)` and runs `{SCIPY_IMPORT}` ended nonzero in {embed_atexit}/{trials} "
        f"runs, and in {study.embed_main}/{trials} when it calls `Py_Finalize()` before returning from "
        "`main`" + (": the problem is not specific to FMI or pythonfmu. That is consistent with "
                    "exit handlers registered by SciPy's extension modules at import running (exit handlers "
                    "run in reverse order) before a finalization registered earlier" if embed_atexit else
                    " (not reproduced without FMI in this run)") + ". A C host should therefore end with "
        "`_exit()` once its results are written. "
        "(Untried alternative: the host initializes Python itself before loading the FMU and never "
        "finalizes it; pythonfmu then finds `Py_IsInitialized()` true and leaves the interpreter "
        "alone.)")


def render(study: CHostStudy) -> str:
    """The section's markdown (``templates/c_host.md``), with this machine's paths replaced."""
    s = study.setups
    lib = f"<LIBDIR>/{libpython().name}"
    rows = []
    for key, label, needles in _SETUPS:
        if key not in s:
            continue
        run = s[key]
        text = first_error(run.stderr, *needles) if not run.ok else "runs (exit 0)"
        text = text.replace(str(study.work) + "/", "")
        for name, folder in study.unzipped.items():  # the cache's content hash means nothing to a reader
            text = text.replace(str(folder), f"unzipped/{name}")
        rows.append(f"| {label} | {run.returncode} | `{text.replace('|', '/')}` |")
    agreement = [f"| {r.case.label} | {int(round(r.case.stop / r.case.step))} ({r.case.step:g} s) | "
                 f"{', '.join(r.case.outputs)} | {r.diff:.3g} | {r.same}/{r.total} | "
                 f"{r.scale:.3g} | {r.run.seconds:.2f} s | {r.fmpy_seconds:.2f} s |" for r in study.results]
    exits = [f"| {label} | {study.exits[key][0]}/{study.trials} | {sorted(set(study.exits[key][1]))} |"
             for key, label in _ENDINGS]
    dlopen = s["dlopen"]
    values = {
        "host_lines": round(study.host_lines, -1), "build_seconds": f"{study.build_seconds:.1f}",
        "compile_command": shlex.join(compile_command(Path("host"))).replace(str(ROOT) + "/", ""),
        "libpython": lib,
        "dlopen_result": "works" if dlopen.ok else "FAILED: " + first_error(dlopen.stderr),
        "ld_version": study.ld_version, "linked_result": "works" if s["linked"].ok else "FAILED",
        "needed_linked": ", ".join(study.needed_linked) or "?", "needed_plain": ", ".join(study.needed_plain) or "?",
        "plain_link_note": "" if not s["plain link"].ok else " (here it did not fail!)",
        "pythonfmu": _package("pythonfmu"), "recipe": recipe("python3"), "error_rows": "\n".join(rows),
        "system_python": "present" if study.system_python else "absent", "agreement_rows": "\n".join(agreement),
        "case_inputs": _inputs(study), "exit_rows": "\n".join(exits), "ending": _ending(study),
    }
    return scrub_machine_paths(render_template("c_host.md", values), extra=[study.work])


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Compile the C host, run the four FMUs in it and against FMPy; return the markdown."""
    import build_fmu

    fmus = {p.stem: p for p in build_fmu.build_all()}
    work = Path(tempfile.mkdtemp(prefix="fullcar_c_host_"))
    try:
        return render(run_study(work, fmus, quick))
    finally:
        shutil.rmtree(work, ignore_errors=True)
