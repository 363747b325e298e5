"""The ``fullcar`` command line (also ``python -m harness``).

    fullcar build [--native [--scenario NAME] [--set key=value ...]]   build and validate the FMUs
    fullcar list                         shipped scenarios
    fullcar run SCENARIO [--controller passive|lqg] [--set key=value ...] [--fmus SET] [--out DIR [--force]]
    fullcar compare SCENARIO [--controllers passive,lqg] [--set key=value ...] [--fmus SET] [--out DIR [--force]]
    fullcar export-ssp [--system active|passive] [--scenario NAME] [--native] [-o FILE]

``--fmus`` picks the FMU set of a run: ``pythonfmu`` (default), ``native`` (FMI 2.0) or
``native3`` (FMI 3.0), built by ``fullcar build --native``; a scenario may name it (``fmus =``).
The native controllers carry their design: ``build --native --scenario S --set ...`` designs
them for that scenario, and a run asking other design values is refused, naming that command.
    fullcar sweep SWEEP [--workers N | --scheduler tcp://host:port] [--out CSV] [--resume]
    fullcar weights [--body-acc A --travel Z --tire T --force F]   q1..q4 from allowed RMS values
    fullcar verify [--only S,S] [--quick] [--out DIR | --write-docs]   artifacts/verify/verification.md
    fullcar bench [--only S ...] [--quick] [--out DIR | --write-docs]  artifacts/bench/performance.md

``verify`` and ``bench`` rewrite the committed docs/ only with ``--write-docs`` and only from a
full run; a refused request (unknown section, ``--write-docs`` with ``--quick``/``--only``/``--out``)
exits with 2 before anything runs. Outputs go under the artifacts folder (:mod:`harness.paths`).
Errors are one line on stderr (``--debug`` adds the traceback) and a non-zero exit code.
Every input is checked before anything is run or written. A run longer than ``max_steps``
(default 1e8 steps) needs ``--allow-long``. An ``--out`` folder that holds another run is
refused unless ``--force`` (which removes that run's files, as its MANIFEST lists them);
one folder, or one sweep CSV, takes one process at a time. SIGINT (Ctrl-C), SIGTERM and
SIGHUP stop a command alike: the run folder is marked INCOMPLETE with what was recorded,
sweep rows already written stay, and the exit code is 128 + the signal's number.
"""
from __future__ import annotations

import argparse
import logging
import sys
import traceback
from pathlib import Path

from . import paths
from .fmu_sets import FMU_SETS
from .errors import HarnessError


_ALLOW_LONG = "max_steps=inf"


def _scenario(args):
    from dataclasses import replace

    from .scenario import load_scenario

    scenario = load_scenario(args.scenario, ([_ALLOW_LONG] if args.allow_long else []) + list(args.set))
    fmus = getattr(args, "fmus", None)
    return replace(scenario, fmus=fmus) if fmus else scenario


def cmd_build(args) -> int:
    from .run import ensure_fmus
    from .scenario import load_scenario

    if not args.native and (args.scenario or args.set):
        print("fullcar: error: build --scenario/--set design the native controllers: add --native", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario or "paper", list(args.set)) if args.native else None
    ensure_fmus(quiet=False, native=args.native, scenario=scenario)
    return 0


def cmd_list(args) -> int:
    from .scenario import list_scenarios, load_scenario

    for name in list_scenarios():
        first = load_scenario(name).description.strip().splitlines()
        print(f"{name:28s} {first[0] if first else ''}")
    return 0


def _print_metrics(metrics: dict[str, dict[str, float]]) -> None:
    from .report import metrics_table_markdown

    print(metrics_table_markdown(metrics))


def cmd_run(args) -> int:
    from .run import compare, ensure_fmus

    scenario = _scenario(args)
    ensure_fmus()
    folder = compare(scenario, [args.controller], args.out, progress=True, replace=args.force)
    print(f"results: {folder}")
    return 0


def cmd_compare(args) -> int:
    import json

    from .run import compare, ensure_fmus

    scenario = _scenario(args)
    controllers = args.controllers.split(",") if args.controllers else None
    ensure_fmus()
    folder = compare(scenario, controllers, args.out, progress=True, replace=args.force)
    summary = json.loads((folder / "summary.json").read_text())
    _print_metrics(summary["metrics"])
    print(f"\nreport: {folder / 'report.md'}")
    return 0


def cmd_export_ssp(args) -> int:
    from .run import ensure_fmus, system_for
    from .scenario import load_scenario
    from .ssp import export_ssp, shipped_system

    from .fmu_sets import require_set

    ensure_fmus()
    fmus = "native" if args.native else "pythonfmu"
    if args.scenario:
        scenario = load_scenario(args.scenario)
        system = system_for(scenario, "passive" if args.system == "passive" else "lqg", fmus)
        system.name = args.system
    else:
        system = shipped_system(args.system, require_set(fmus))
    out = Path(args.output) if args.output else paths.artifacts_dir() / f"{args.system}.ssp"
    out.parent.mkdir(parents=True, exist_ok=True)
    print(export_ssp(system, out))
    return 0


def cmd_sweep(args) -> int:
    from .sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep, base_overrides=[_ALLOW_LONG] if args.allow_long else [])
    out = args.out or paths.artifacts_dir() / "sweeps" / f"{sweep.name}.csv"
    report = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                       progress=True)
    print(report)
    return 0 if report.failed == 0 else 3


def cmd_weights(args) -> int:
    from fullcar.weights import RmsLimits, rms_of_weights, weights_for_limits

    print("Table 3 weights (q1 = 0.1, q2 = 9, q3 = 3600, q4 = 2.25e-6) on the design road model give RMS:")
    print("  " + str(rms_of_weights()).replace("\n", "\n  "))
    if args.body_acc is None:
        return 0
    limits = RmsLimits(body_acceleration=args.body_acc, suspension_travel=args.travel,
                       tire_deflection=args.tire, actuator_force=args.force)
    result = weights_for_limits(limits, controller=args.controller)
    print()
    print(result)
    return 0 if result.feasible else 4


def _refused(exc: Exception) -> int:
    print(f"fullcar: error: {exc}", file=sys.stderr)
    return 2


def cmd_verify(args) -> int:
    from .verify import OutputRequestError, VerifySettings, run_verification

    only = tuple(args.only.split(",")) if args.only is not None else None
    settings = VerifySettings(quick=args.quick, only=only, out=args.out, write_docs=args.write_docs)
    try:
        settings.sections(), settings.folder()  # refused before anything runs
    except OutputRequestError as exc:
        return _refused(exc)
    print(f"verification written to {run_verification(settings)}")
    return 0


def cmd_bench(args) -> int:
    from benchmarks.suite import REPORT, BenchSettings, run_bench

    from .verify import OutputRequestError

    settings = BenchSettings(quick=args.quick, only=tuple(args.only) if args.only else None, out=args.out,
                             write_docs=args.write_docs)
    try:
        settings.sections()  # refused before anything runs
        folder = settings.folder()
    except OutputRequestError as exc:
        return _refused(exc)
    status = run_bench(settings)
    print(f"benchmark report written to {folder / REPORT}")
    return status


def _allow_long(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-long", action="store_true",
                   help="run scenarios longer than their max_steps (default 1e8 steps), as max_steps = inf does")


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``fullcar``."""
    p = argparse.ArgumentParser(prog="fullcar", description="Full-vehicle suspension co-simulation.")
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    bd = sub.add_parser("build", help="build and validate the FMUs")
    bd.add_argument("--native", action="store_true",
                    help="also build the native (C) set, FMI 2.0 and 3.0, into artifacts/fmus/native2/, native3/")
    bd.add_argument("--scenario", help="design the native controllers for this scenario (default: paper)")
    bd.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a value of that scenario, e.g. controller.q1=1")
    bd.set_defaults(func=cmd_build)
    sub.add_parser("list", help="list the shipped scenarios").set_defaults(func=cmd_list)
    for name, func, text in (("run", cmd_run, "run a scenario with one controller"),
                             ("compare", cmd_compare, "run a scenario with several controllers and report")):
        s = sub.add_parser(name, help=text)
        s.add_argument("scenario", help="shipped scenario name (fullcar list) or path to a .toml file")
        if name == "run":
            s.add_argument("--controller", default="lqg", help="passive or lqg (default lqg)")
        else:
            s.add_argument("--controllers", help="comma-separated, first is the baseline (default: the scenario's)")
        s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario value, e.g. road.speed=25 or controller.q1=1")
        s.add_argument("--fmus", choices=FMU_SETS, help="FMU set: pythonfmu (default), native (FMI 2.0) or "
                                                     "native3 (FMI 3.0); default: the scenario's")
        s.add_argument("--out", type=Path, help="output folder (default artifacts/runs/<scenario>-<time>/)")
        s.add_argument("--force", action="store_true",
                       help="replace the run an --out folder holds (its files, as its MANIFEST lists them)")
        _allow_long(s)
        s.set_defaults(func=func)
    e = sub.add_parser("export-ssp", help="write a self-contained .ssp with the FMUs inside")
    e.add_argument("--system", choices=["active", "passive"], default="active")
    e.add_argument("--scenario", help="bind this scenario's parameters into the system")
    e.add_argument("--native", action="store_true", help="the native FMI 2.0 FMUs (fullcar build --native)")
    e.add_argument("-o", "--output", help="output file (default artifacts/<system>.ssp)")
    e.set_defaults(func=cmd_export_ssp)
    w = sub.add_parser("sweep", help="run a sweep of scenarios on Dask (results CSV, resumable)")
    w.add_argument("sweep", help="shipped sweep name (harness/sweeps/) or path to a .toml file")
    w.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    w.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    w.add_argument("--out", type=Path, help="results CSV (default artifacts/sweeps/<name>.csv)")
    w.add_argument("--resume", action="store_true", help="continue an interrupted sweep, skipping finished points")
    _allow_long(w)
    w.set_defaults(func=cmd_sweep)
    q = sub.add_parser("weights", help="LQR weights q1..q4 from allowed RMS values (Bryson, then iterated)")
    q.add_argument("--body-acc", type=float, help="allowed RMS body heave acceleration [m/s2]")
    q.add_argument("--travel", type=float, help="allowed RMS suspension deflection, each corner [m]")
    q.add_argument("--tire", type=float, help="allowed RMS tire deflection, each corner [m]")
    q.add_argument("--force", type=float, help="allowed RMS actuator force, each corner [N]")
    q.add_argument("--controller", choices=["lqg", "lqr"], default="lqg", help="loop the RMS values are for")
    q.set_defaults(func=cmd_weights)
    v = sub.add_parser("verify", help="run the verification checks; writes artifacts/verify/ "
                                      "(docs/ with --write-docs)")
    v.add_argument("--quick", action="store_true", help="fewer points, shorter runs (not with --write-docs)")
    v.add_argument("--only", help="comma-separated sections: monolithic, peers, linear_theory, kalman, paper, "
                                  "c_host (not with --write-docs)")
    v.add_argument("--out", type=Path, help="output folder (default artifacts/verify/)")
    v.add_argument("--write-docs", action="store_true",
                   help="rewrite the committed docs/verification.md (full runs only)")
    v.set_defaults(func=cmd_verify)
    b = sub.add_parser("bench", help="run the benchmark suite; writes artifacts/bench/ (docs/ with --write-docs)")
    b.add_argument("--quick", action="store_true",
                   help="short runs (a smoke test, not a measurement; not with --write-docs)")
    b.add_argument("--only", action="append", metavar="SECTION",
                   help="run only this section (repeatable; not with --write-docs)")
    b.add_argument("--out", type=Path, help="output folder (default artifacts/bench/)")
    b.add_argument("--write-docs", action="store_true",
                   help="rewrite the committed docs/performance.md (full runs only)")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fullcar`` console script."""
    args = parser().parse_args(argv)
    if args.func is cmd_weights and args.body_acc is not None and None in (args.travel, args.tire, args.force):
        print("fullcar: error: weights needs all four limits: --body-acc --travel --tire --force", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not args.debug:
        # FMU log lines are in the error messages already; keep the terminal readable
        logging.getLogger("harness.fmu").setLevel(logging.CRITICAL)
    from .run import signal_name, stop_signal, stopping_on_signals

    try:
        with stopping_on_signals():
            return args.func(args)
    except KeyboardInterrupt as exc:
        signum = stop_signal(exc)
        _say(f"fullcar: interrupted by {signal_name(signum)} (a run folder is marked INCOMPLETE "
             f"with what was recorded; finished sweep rows are kept)")
        _keep_exit_quiet()
        return 128 + signum
    except Exception as exc:  # noqa: BLE001 - one clear line, not a traceback
        if args.debug:
            traceback.print_exc()
        known = isinstance(exc, (HarnessError, ValueError, OSError, RuntimeError))
        kind = "error" if known else f"internal error ({type(exc).__name__})"
        message = str(exc).strip().splitlines() or [type(exc).__name__]
        print(f"fullcar: {kind}: {message[0]}", file=sys.stderr)
        if len(message) > 1 and not args.debug:
            print("  " + "\n  ".join(message[1:6]), file=sys.stderr)
        return 1


def _say(line: str) -> None:
    """A line on stderr, unless the terminal is gone (SIGHUP)."""
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _keep_exit_quiet() -> None:
    """After a hang-up stdout may lead nowhere: flushing it at exit would fail and turn the
    exit code into 120, so send what is left to /dev/null instead."""
    import os

    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass


if __name__ == "__main__":
    sys.exit(main())
