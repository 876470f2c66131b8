"""From a verified continuous design to what a flight stack runs.

- :mod:`.discretize`: the realized controller and the prefilter at the loop
  rate (python-control ``sample_system``), as transfer functions and
  second-order sections.
- :mod:`.loops`: the sampled-data loop, a :class:`qft.loop.Loop` form that
  the checker judges like the continuous one (the firmware loops are
  :mod:`qft.stack`'s).
- :mod:`.stacks`: the exact factorization of a PIDD^2 into angle P x rate PID,
  as a stack cascade with the stack's parameters.
- :mod:`.render`: the export YAML/JSON, C header, ArduPilot ``.param`` and
  PX4 QGroundControl ``.params`` texts.
- :mod:`.run`: :func:`run_export`, which does all of it and writes nothing.
"""

from ..errors import ExportError
from .discretize import METHODS, Discrete, discretize, verification
from .loops import SampledDataLoop, zoh
from .render import ardupilot_param_text, c_header, export_date, px4_params_text
from .run import TARGETS, ExportResult, regressions, run_export, summarize
from .stacks import Cascade, pidd2_cascade, stack_parameters

__all__ = ["ExportError", "METHODS", "Discrete", "discretize", "verification", "SampledDataLoop",
           "zoh", "ardupilot_param_text", "c_header", "export_date", "px4_params_text", "TARGETS", "ExportResult",
           "regressions", "run_export", "summarize", "Cascade", "pidd2_cascade", "stack_parameters"]
