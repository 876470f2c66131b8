"""The attitude cascade of a flight stack: angle P times a rate PID (one gains object for every consumer).

The export maps a PIDD^2 design onto it (:func:`qft.export.stacks.pidd2_cascade`),
and the stack's parameters take it (:func:`qft.export.stacks.stack_parameters`,
divided by the torque of a unit command of the stack's mixer).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Cascade"]


@dataclass(frozen=True)
class Cascade:
    """Angle P ``Ka`` (1/s) and rate PID gains ``Kp, Ki, Kd`` in torque units (N m per rad/s, per rad, per rad/s^2)."""

    Ka: float
    Kp: float
    Ki: float
    Kd: float

    def normalized(self, torque_full_scale_nm: float) -> dict:
        """The gains as a flight stack stores them: torque gains divided by the full-scale torque (N m)."""
        t = torque_full_scale_nm
        return {"Ka": self.Ka, "Kp": self.Kp / t, "Ki": self.Ki / t, "Kd": self.Kd / t}

    @classmethod
    def from_normalized(cls, Ka: float, Kp: float, Ki: float, Kd: float, torque_full_scale_nm: float) -> Cascade:
        """Gains from a stack's normalized values (``Kp, Ki, Kd`` times the full-scale torque, N m)."""
        t = torque_full_scale_nm
        return cls(float(Ka), float(Kp) * t, float(Ki) * t, float(Kd) * t)
