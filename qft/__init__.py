"""qft: Quantitative Feedback Theory robust control design.

The data flows one way: spec text -> validated :class:`Problem` and
:class:`Design` -> templates -> exact bounds -> verdict on a :class:`Loop`
(continuous, realized, sampled-data or firmware cascade) and artefacts.

The names below are imported on first use (PEP 562), so that ``import qft``
(and the CLI's start-up) stays fast: numpy and scipy load only when needed.

>>> import qft
>>> problem, design = qft.load("specs/pitch.yaml")             # doctest: +SKIP
>>> bounds = qft.compute_bounds(problem, phase_step_deg=1.0)   # doctest: +SKIP
>>> report = qft.check_design(problem, design)                 # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import ExportError, ExpressionError, QFTError, SpecError

if TYPE_CHECKING:
    from .bounds import Bounds, compute_bounds
    from .check import check_design
    from .expr import Expression
    from .loop import ContinuousLoop, Design, Loop
    from .report import Report
    from .spec import Problem, Spec, implied_margins, load, load_spec, parse, parse_spec
    from .templates import TemplateSet, compute_templates

_LAZY = {
    "Bounds": "bounds", "compute_bounds": "bounds", "check_design": "check", "Expression": "expr",
    "ContinuousLoop": "loop", "Design": "loop", "Loop": "loop", "Report": "report", "Problem": "spec",
    "Spec": "spec", "implied_margins": "spec", "load": "spec", "load_spec": "spec", "parse": "spec",
    "parse_spec": "spec", "TemplateSet": "templates", "compute_templates": "templates",
}

__all__ = ["Bounds", "compute_bounds", "Report", "check_design", "ExportError", "ExpressionError", "QFTError",
           "SpecError", "Expression", "ContinuousLoop", "Design", "Loop", "Problem", "Spec", "implied_margins",
           "load", "load_spec", "parse", "parse_spec", "TemplateSet", "compute_templates", "__version__"]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'qft' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
