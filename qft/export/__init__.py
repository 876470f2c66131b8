"""From a verified continuous design to what a flight stack runs.

- :mod:`.discretize`: the realized controller and the prefilter at the loop
  rate (python-control ``sample_system``), as transfer functions and
  second-order sections.
- :mod:`.loops`: the sampled-data loop and the firmware cascade loop, both
  :class:`qft.loop.Loop` forms that the checker judges like the continuous one.
- :mod:`.stacks`: the exact factorization of a PIDD^2 into angle P x rate PID
  and the stacks' documented parameter ranges.
- :mod:`.render`: the export YAML/JSON, C header, ArduPilot ``.param`` and
  PX4 QGroundControl ``.params`` texts.
- :mod:`.run`: :func:`run_export`, which does all of it and writes nothing.
"""

from ..errors import ExportError
from .discretize import METHODS, Discrete, discretize, verification
from .loops import CascadeLoop, SampledDataLoop, zoh
from .render import ardupilot_param_text, c_header, export_date, px4_params_text
from .run import TARGETS, ExportResult, regressions, run_export, summarize
from .stacks import ARDUPILOT_RANGES, PX4_RANGES, Cascade, pidd2_cascade, stack_parameters

__all__ = ["ExportError", "METHODS", "Discrete", "discretize", "verification", "CascadeLoop", "SampledDataLoop",
           "zoh", "ardupilot_param_text", "c_header", "export_date", "px4_params_text", "TARGETS", "ExportResult",
           "regressions", "run_export", "summarize", "ARDUPILOT_RANGES", "PX4_RANGES", "Cascade", "pidd2_cascade",
           "stack_parameters"]
