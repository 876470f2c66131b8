"""qft: Quantitative Feedback Theory robust control design.

The data flows one way: spec text -> validated :class:`Problem` ->
templates -> exact bounds -> verdict and artefacts.

>>> import qft
>>> problem = qft.load_spec("specs/pitch.yaml")          # doctest: +SKIP
>>> bounds = qft.compute_bounds(problem, phase_step_deg=1.0)  # doctest: +SKIP
>>> report = qft.check_design(problem)                   # doctest: +SKIP
"""

from .bounds import Bounds, compute_bounds
from .check import Report, check_design
from .errors import ExpressionError, QFTError, SpecError
from .expr import Expression
from .spec import Problem, Spec, implied_margins, load_spec, parse_spec
from .templates import TemplateSet, compute_templates

__version__ = "0.1.0"

__all__ = ["Bounds", "compute_bounds", "Report", "check_design", "ExpressionError", "QFTError",
           "SpecError", "Expression", "Problem", "Spec", "implied_margins", "load_spec", "parse_spec",
           "TemplateSet", "compute_templates", "__version__"]
