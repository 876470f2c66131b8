"""Firmware parameters: names, shipped defaults, documented ranges and the source each is read from.

One :class:`Param` per firmware parameter the loop model depends on.  Names
are the firmware's own, for one attitude axis (``{A}`` is ``PIT``/``RLL``, ``{A1}`` ``P``/``R`` in
ArduPilot, ``{P}`` is ``PITCH``/``ROLL`` in PX4, ``{PR}`` is ``PR``/``RR``).
Sources are the files the values were read from, listed with the commits in
``docs/flight_stacks.md`` (the stored copies are not tagged: which release
commit each copy is was not verified; the tables say so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SpecError

__all__ = ["Param", "resolve", "validate"]


@dataclass(frozen=True)
class Param:
    """One firmware parameter: ``default`` (the stack's shipped value), ``[lo, hi]`` (its @Range) or ``values``."""

    name: str
    default: float
    lo: float
    hi: float
    unit: str
    source: str
    role: str
    values: tuple[float, ...] | None = None
    designable: bool = False

    def named(self, axis: str) -> str:
        return resolve(self.name, axis)

    def check(self, name: str, value) -> str | None:
        """None when ``value`` is allowed, else the reason (naming the parameter and its range)."""
        try:
            finite = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
        except OverflowError:           # an integer too large for a float
            finite = False
        if not finite:
            return f"{name}: expected a finite number, got {str(value)[:40]}"
        if self.values is not None:
            if not any(abs(value - v) <= 1e-12 * max(1.0, abs(v)) for v in self.values):
                return (f"{name} = {value:g} is not one of its documented values "
                        f"{', '.join(f'{v:g}' for v in self.values)} ({self.source})")
            return None
        if not self.lo <= value <= self.hi:
            return f"{name} = {value:.6g} outside its documented range [{self.lo:g}, {self.hi:g}] ({self.source})"
        return None


def resolve(template: str, axis: str) -> str:
    """A parameter name for ``axis`` (``pitch`` or ``roll``)."""
    pitch = axis == "pitch"
    return (template.replace("{A}", "PIT" if pitch else "RLL").replace("{PR}", "PR" if pitch else "RR")
            .replace("{P}", "PITCH" if pitch else "ROLL").replace("{A1}", "P" if pitch else "R"))


def validate(table: tuple[Param, ...], axis: str, overrides: dict, where: str) -> dict:
    """The complete parameter values for ``axis``: the defaults with ``overrides`` (validated).

    Raises :class:`qft.errors.SpecError` naming each unknown parameter (with
    the closest names) and each value outside its documented range.
    """
    import difflib

    known = {p.named(axis): p for p in table}
    problems = []
    values = {name: p.default for name, p in known.items()}
    for key, value in overrides.items():
        if key not in known:
            close = difflib.get_close_matches(str(key), list(known), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            problems.append(f"{where}.{key}: not a parameter of this model{hint} (known: {', '.join(known)})")
            continue
        bad = known[key].check(f"{where}.{key}", value)
        if bad:
            problems.append(bad)
        else:
            values[key] = float(value)
    if problems:
        raise SpecError(problems)
    return values
