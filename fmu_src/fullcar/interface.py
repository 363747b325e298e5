"""Old name of ``fullcar.fmi.variables`` (the FMU variable tables)."""
from .fmi.variables import *  # noqa: F401,F403
from .fmi.variables import DISPLAY_UNITS, Var  # noqa: F401
