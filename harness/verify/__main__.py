import sys

from . import write_document

print(write_document(quick="--quick" in sys.argv))
