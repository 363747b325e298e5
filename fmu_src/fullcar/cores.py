"""Old name of ``fullcar.fmi.cores`` (every core, for code that looks them up by class name).

Importing this loads every core, the designs and python-control with them; an FMU imports
only its own core from ``fullcar.fmi.cores``.
"""
from .fmi.cores.base import Core  # noqa: F401
from .fmi.cores.lqg import LqgCore  # noqa: F401
from .fmi.cores.lqr import LqrCore  # noqa: F401
from .fmi.cores.output_feedback import OutputFeedbackCore  # noqa: F401
from .fmi.cores.plant import PlantCore  # noqa: F401
from .fmi.cores.road import RoadCore  # noqa: F401
from .fmi.cores.sampled import ControllerCore, PassiveCore, SampledControllerCore, SampledLawCore  # noqa: F401
from .fmi.cores.skyhook import SkyhookCore  # noqa: F401
