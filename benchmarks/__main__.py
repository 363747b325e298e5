"""``python -m benchmarks [--quick]``: run the suite, write docs/performance.md."""
import sys

from .suite import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
