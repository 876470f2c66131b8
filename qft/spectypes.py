"""The one table of spec types: adding a spec type touches this module only.

Every standard spec is ``|(A + B L0) / (C + D L0)| <= W`` at one frequency
(``r = P / P0``, so a plant's loop is ``r L0``); :mod:`qft.bounds` turns the
coefficients into exact bounds, :mod:`qft.check` evaluates the closed-loop
quantity on dense grids.  Tracking is the one spec on plant *pairs* and is
handled by the bound engine itself (``W = |TU| / |TL|``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["SpecType", "SPEC_TABLE", "SPEC_TYPES", "TRACKING"]

TRACKING = "tracking"


@dataclass(frozen=True)
class SpecType:
    """One spec type: its quantity, bound coefficients and dense evaluation.

    ``coefficients(P, P0, r)`` returns ``(A, B, C, D)`` arrays (``P`` the
    plants at one frequency, ``P0`` the nominal, ``r = P/P0``);
    ``value(P, C)`` returns ``|quantity|`` for plants ``P`` and controller
    ``C`` responses (broadcasting complex arrays).  Tracking has neither.
    """

    name: str
    quantity: str
    coefficients: Callable[[np.ndarray, complex, np.ndarray], tuple] | None
    value: Callable[[np.ndarray, np.ndarray], np.ndarray] | None


def _ratio(num, den):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(num / den)


SPEC_TABLE: dict[str, SpecType] = {t.name: t for t in (
    SpecType("stability", "|L/(1+L)|",
             lambda P, P0, r: (np.zeros_like(r), r, np.ones_like(r), r),
             lambda P, C: _ratio(C * P, 1 + C * P)),
    SpecType("output_disturbance", "|1/(1+L)|",
             lambda P, P0, r: (np.ones_like(r), np.zeros_like(r), np.ones_like(r), r),
             lambda P, C: _ratio(np.ones_like(C * P), 1 + C * P)),
    SpecType("input_disturbance", "|P/(1+L)|",
             lambda P, P0, r: (P, np.zeros_like(r), np.ones_like(r), r),
             lambda P, C: _ratio(P * np.ones_like(C), 1 + C * P)),
    SpecType("control_effort", "|C/(1+L)|",
             lambda P, P0, r: (np.zeros_like(r), np.ones_like(r) / P0, np.ones_like(r), r),
             lambda P, C: _ratio(C * np.ones_like(P), 1 + C * P)),
    SpecType(TRACKING, "TL <= |F L/(1+L)| <= TU", None, None),
)}

#: Spec type names in the order the spec format documents them.
SPEC_TYPES = tuple(SPEC_TABLE)
