"""``python -m benchmarks [--quick] [--out DIR] [--write-docs] ...``: run the suite, write the report."""
import sys

from .suite import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
