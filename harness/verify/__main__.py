"""``python -m harness.verify [--quick] [--only A,B] [--out DIR] [--write-docs]``."""
import argparse
import sys
from pathlib import Path

from . import SECTION_NAMES, OutputRequestError, VerifySettings, run_verification


def main(argv: list[str] | None = None) -> int:
    """Run the verification; 2 with a message for a request that is refused."""
    p = argparse.ArgumentParser(prog="python -m harness.verify", description="Write the verification document.")
    p.add_argument("--quick", action="store_true", help="fewer points, shorter runs")
    p.add_argument("--only", help=f"comma-separated sections ({', '.join(SECTION_NAMES)})")
    p.add_argument("--out", type=Path, help="output folder (default artifacts/verify/)")
    p.add_argument("--write-docs", action="store_true", help="rewrite docs/verification.md (full runs only)")
    args = p.parse_args(argv)
    settings = VerifySettings(quick=args.quick, only=tuple(args.only.split(",")) if args.only is not None else None,
                              out=args.out, write_docs=args.write_docs)
    try:
        settings.sections(), settings.folder()
    except OutputRequestError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(run_verification(settings))
    return 0


if __name__ == "__main__":
    sys.exit(main())
