"""Recordings of every shipped scenario, to check that a refactoring changes no bit.

Not a test with stored expectations: it compares two live runs of two trees. Record from
the tree before a change (a ``git worktree`` of the base commit, with that tree first on
``PYTHONPATH``) and from the tree after it, then compare::

    git worktree add /tmp/base HEAD
    PYTHONPATH=/tmp/base:/tmp/base/fmu_src python tests/regression/recordings.py record /tmp/before.npz
    python tests/regression/recordings.py record /tmp/after.npz
    python tests/regression/recordings.py compare /tmp/before.npz /tmp/after.npz

Each shipped scenario runs with each of its own controllers, and ``paper`` with every
controller; every recorded variable of every run must be bit-identical.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

ALL_CONTROLLERS = ("passive", "lqr", "lqg", "output", "skyhook")


def runs() -> list[tuple[str, str]]:
    """``(scenario, controller)`` pairs to record."""
    from harness.scenario import list_scenarios, load_scenario

    pairs = []
    for name in list_scenarios():
        controllers = ALL_CONTROLLERS if name == "paper" else load_scenario(name).controllers
        pairs += [(name, c) for c in controllers]
    return pairs


def record(path: str) -> None:
    """Run every pair of :func:`runs` and save its recording as ``<scenario>/<controller>/<var>``."""
    import harness
    from harness.run import ensure_fmus, run_controller
    from harness.scenario import load_scenario

    print(f"recording with {harness.__file__}", file=sys.stderr)
    ensure_fmus()
    arrays = {}
    for scenario, controller in runs():
        data = run_controller(load_scenario(scenario), controller).data
        for name in data.dtype.names:
            arrays[f"{scenario}/{controller}/{name}"] = np.ascontiguousarray(data[name])
        print(f"{scenario} [{controller}]: {len(data)} rows", file=sys.stderr)
    np.savez(path, **arrays)


def compare(before: str, after: str) -> int:
    """Print every key whose array differs in any bit, or that one side lacks; 0 when none."""
    a, b = np.load(before), np.load(after)
    problems = [f"only in {before}: {k}" for k in sorted(set(a.files) - set(b.files))]
    problems += [f"only in {after}: {k}" for k in sorted(set(b.files) - set(a.files))]
    for key in sorted(set(a.files) & set(b.files)):
        x, y = a[key], b[key]
        if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
            diff = (np.max(np.abs(x.astype(float) - y.astype(float)))
                    if x.shape == y.shape and x.dtype.kind in "fiub" else "n/a")
            problems.append(f"differs: {key} (max abs {diff})")
    for line in problems:
        print(line)
    print(f"{len(set(a.files) & set(b.files))} arrays compared, {len(problems)} problems")
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("record").add_argument("path")
    cmp_ = sub.add_parser("compare")
    cmp_.add_argument("before")
    cmp_.add_argument("after")
    args = parser.parse_args(argv)
    if args.command == "record":
        record(args.path)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
