"""Realization of an improper controller, and the vehicle block.

A QFT controller such as eq. 20 (PIDD^2, relative degree -2) cannot run as
written; the ``realization`` block of a spec adds a roll-off, and every check
is then made on the realized controller ``C(s) R(s)``.

The ``vehicle`` block of a spec is a :class:`qft.vehicle.Vehicle` (one
description for the export and the flight simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .expr import Expression

__all__ = ["Realization", "ROLLOFFS"]

ROLLOFFS = ("double_pole", "butterworth2", "first_order", "none")


@dataclass(frozen=True)
class Realization:
    """Roll-off ``R(s)`` at ``wf_rad_s`` multiplying the ideal controller."""

    rolloff: str = "none"
    wf_rad_s: float | None = None

    def filter_text(self):
        w = repr(float(self.wf_rad_s)) if self.wf_rad_s is not None else None
        if self.rolloff == "double_pole":
            return f"1/((s/{w} + 1)^2)"
        if self.rolloff == "butterworth2":
            return f"{w}^2/(s^2 + {math.sqrt(2)!r}*{w}*s + {w}^2)"
        if self.rolloff == "first_order":
            return f"1/(s/{w} + 1)"
        return "1"

    def apply(self, controller):
        """The realized controller ``C(s) R(s)`` as an :class:`Expression`."""
        if self.rolloff == "none":
            return controller
        return Expression.parse(f"({controller.text})*({self.filter_text()})")

    def to_dict(self):
        return {"rolloff": self.rolloff, "wf_rad_s": self.wf_rad_s, "filter": self.filter_text()}
