"""qft: Quantitative Feedback Theory robust control design.

The data flows one way: spec text -> validated :class:`Problem` and
:class:`Design` -> templates -> exact bounds -> verdict on a :class:`Loop`
(continuous, realized, sampled-data or firmware cascade) and artefacts.

>>> import qft
>>> problem, design = qft.load("specs/pitch.yaml")             # doctest: +SKIP
>>> bounds = qft.compute_bounds(problem, phase_step_deg=1.0)   # doctest: +SKIP
>>> report = qft.check_design(problem, design)                 # doctest: +SKIP
"""

from ._version import __version__
from .bounds import Bounds, compute_bounds
from .check import check_design
from .errors import ExportError, ExpressionError, QFTError, SpecError
from .expr import Expression
from .loop import ContinuousLoop, Design, Loop
from .report import Report
from .spec import Problem, Spec, implied_margins, load, load_spec, parse, parse_spec
from .templates import TemplateSet, compute_templates

__all__ = ["Bounds", "compute_bounds", "Report", "check_design", "ExportError", "ExpressionError", "QFTError",
           "SpecError", "Expression", "ContinuousLoop", "Design", "Loop", "Problem", "Spec", "implied_margins",
           "load", "load_spec", "parse", "parse_spec", "TemplateSet", "compute_templates", "__version__"]
