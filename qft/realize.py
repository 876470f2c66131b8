"""Realization of an improper controller, and the vehicle block.

A QFT controller such as eq. 20 (PIDD^2, relative degree -2) cannot run as
written; the ``realization`` block of a spec adds a roll-off, and every check
is then made on the realized controller ``C(s) R(s)``.

The ``vehicle`` block holds what a flight stack needs to turn a torque
command (N m) into its normalized output: thrust coefficient, arm length,
frame and the largest motor speed (or thrust).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .expr import Expression

__all__ = ["Realization", "Vehicle", "ROLLOFFS", "FRAMES"]

ROLLOFFS = ("double_pole", "butterworth2", "first_order", "none")
FRAMES = ("x", "plus")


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


@dataclass(frozen=True)
class Vehicle:
    """Actuation of one attitude axis of a multirotor (thesis eq. 4 and 9).

    ``T = kT Omega^2`` per rotor; the full-scale normalized torque of the
    flight stack is taken to be the torque of the mixer's largest command:
    the motors of one side at ``+T_max/2`` and the other side at ``-T_max/2``
    around the hover point, i.e. ``sqrt(2) T_max l`` for an X frame (four
    motors at lever ``l/sqrt(2)``) and ``T_max l`` for a plus frame (two
    motors at lever ``l``), with thrust linear in the motor command.
    """

    axis: str
    frame: str
    arm_length_m: float
    kT: float
    kQ: float
    max_thrust_n: float
    imax: float = 0.5

    @property
    def torque_full_scale_nm(self):
        """Torque (N m) of a normalized rate-controller output of 1."""
        if self.frame == "x":
            return math.sqrt(2.0) * self.max_thrust_n * self.arm_length_m
        return self.max_thrust_n * self.arm_length_m

    def to_dict(self):
        return {"axis": self.axis, "frame": self.frame, "arm_length_m": self.arm_length_m, "kT": self.kT,
                "kQ": self.kQ, "max_thrust_n": self.max_thrust_n, "imax": self.imax,
                "torque_full_scale_nm": self.torque_full_scale_nm}
