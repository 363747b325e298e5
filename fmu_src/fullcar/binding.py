"""Old home of the value check of an FMU set, now ``fullcar.fmi.values.coerce``."""
from .fmi.values import coerce as _coerce  # noqa: F401
