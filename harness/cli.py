"""The ``fullcar`` command line (also ``python -m harness``).

    fullcar build                        build and validate the FMUs
    fullcar list                         shipped scenarios
    fullcar run SCENARIO [--controller passive|lqg] [--set key=value ...]
    fullcar compare SCENARIO [--controllers passive,lqg] [--set key=value ...]
    fullcar export-ssp [--system active|passive] [--scenario NAME] [-o FILE]
    fullcar sweep SWEEP [--workers N | --scheduler tcp://host:port] [--out CSV] [--resume]
    fullcar weights [--body-acc A --travel Z --tire T --force F]   q1..q4 from allowed RMS values
    fullcar verify [--quick]             regenerate docs/verification.md
    fullcar bench [--quick]              regenerate docs/performance.md

Errors are one line on stderr (``--debug`` adds the traceback) and a non-zero exit code.
"""
from __future__ import annotations

import argparse
import logging
import sys
import traceback
from pathlib import Path

from .errors import HarnessError


def _scenario(args):
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    return scenario.with_overrides(args.set) if args.set else scenario


def cmd_build(args) -> int:
    from .run import ensure_fmus

    ensure_fmus(quiet=False)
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
    folder = compare(scenario, [args.controller], args.out, progress=True)
    print(f"results: {folder}")
    return 0


def cmd_compare(args) -> int:
    import json

    from .run import compare, ensure_fmus

    scenario = _scenario(args)
    controllers = args.controllers.split(",") if args.controllers else None
    ensure_fmus()
    folder = compare(scenario, controllers, args.out, progress=True)
    summary = json.loads((folder / "summary.json").read_text())
    _print_metrics(summary["metrics"])
    print(f"\nreport: {folder / 'report.md'}")
    return 0


def cmd_export_ssp(args) -> int:
    from .run import ensure_fmus, system_for
    from .scenario import load_scenario
    from .ssp import export_ssp, shipped_system

    ensure_fmus()
    if args.scenario:
        scenario = load_scenario(args.scenario)
        system = system_for(scenario, "passive" if args.system == "passive" else "lqg")
        system.name = args.system
    else:
        system = shipped_system(args.system)
    out = Path(args.output or f"artifacts/{args.system}.ssp")
    out.parent.mkdir(parents=True, exist_ok=True)
    print(export_ssp(system, out))
    return 0


def cmd_sweep(args) -> int:
    from .run import RUNS_DIR
    from .sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep)
    out = args.out or RUNS_DIR.parent / "sweeps" / f"{sweep.name}.csv"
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


def cmd_verify(args) -> int:
    from .verify import write_document

    print(write_document(quick=args.quick, only=args.only.split(",") if args.only else None))
    return 0


def cmd_bench(args) -> int:
    from benchmarks.suite import main as bench_main

    return bench_main(["--quick"] if args.quick else [])


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``fullcar``."""
    p = argparse.ArgumentParser(prog="fullcar", description="Full-vehicle suspension co-simulation.")
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("build", help="build and validate the FMUs").set_defaults(func=cmd_build)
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
        s.add_argument("--out", type=Path, help="output folder (default artifacts/runs/<scenario>-<time>/)")
        s.set_defaults(func=func)
    e = sub.add_parser("export-ssp", help="write a self-contained .ssp with the FMUs inside")
    e.add_argument("--system", choices=["active", "passive"], default="active")
    e.add_argument("--scenario", help="bind this scenario's parameters into the system")
    e.add_argument("-o", "--output", help="output file (default artifacts/<system>.ssp)")
    e.set_defaults(func=cmd_export_ssp)
    w = sub.add_parser("sweep", help="run a sweep of scenarios on Dask (results CSV, resumable)")
    w.add_argument("sweep", help="shipped sweep name (harness/sweeps/) or path to a .toml file")
    w.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    w.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    w.add_argument("--out", type=Path, help="results CSV (default artifacts/sweeps/<name>.csv)")
    w.add_argument("--resume", action="store_true", help="continue an interrupted sweep, skipping finished points")
    w.set_defaults(func=cmd_sweep)
    q = sub.add_parser("weights", help="LQR weights q1..q4 from allowed RMS values (Bryson, then iterated)")
    q.add_argument("--body-acc", type=float, help="allowed RMS body heave acceleration [m/s2]")
    q.add_argument("--travel", type=float, help="allowed RMS suspension deflection, each corner [m]")
    q.add_argument("--tire", type=float, help="allowed RMS tire deflection, each corner [m]")
    q.add_argument("--force", type=float, help="allowed RMS actuator force, each corner [N]")
    q.add_argument("--controller", choices=["lqg", "lqr"], default="lqg", help="loop the RMS values are for")
    q.set_defaults(func=cmd_weights)
    v = sub.add_parser("verify", help="run the verification checks and write docs/verification.md")
    v.add_argument("--quick", action="store_true", help="fewer points, shorter runs")
    v.add_argument("--only", help="comma-separated sections (monolithic, peers, linear_theory, kalman, paper, c_host)")
    v.set_defaults(func=cmd_verify)
    b = sub.add_parser("bench", help="run the benchmark suite and write docs/performance.md")
    b.add_argument("--quick", action="store_true", help="short runs (a smoke test, not a measurement)")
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
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("fullcar: interrupted (the run folder is marked INCOMPLETE)", file=sys.stderr)
        return 130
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


if __name__ == "__main__":
    sys.exit(main())
