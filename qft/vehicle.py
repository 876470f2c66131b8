"""One vehicle description for the design (firmware export) and the flight simulation.

The realization side (:mod:`qft.realize`, :mod:`qft.export`) needs what a
flight stack needs to turn a torque command (N m) into its normalized output:
thrust coefficient, arm length, frame and the largest motor speed (or thrust).
The flight side (:mod:`qft.flight`) needs, besides, the mass, inertias and the
motor time constant; those fields are ``None`` when a spec does not give them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Vehicle", "FRAMES", "AXES"]

FRAMES = ("x", "plus")
AXES = ("pitch", "roll")

_FLIGHT_FIELDS = ("mass_kg", "Ixx", "Iyy", "Izz", "km", "max_motor_speed_rad_s")


@dataclass(frozen=True)
class Vehicle:
    """Actuation of one attitude axis of a multirotor (thesis eq. 4 and 9), and its rigid body.

    ``T = kT Omega^2`` per rotor; the full-scale normalized torque of the
    flight stack is taken to be the torque of the mixer's largest command:
    the motors of one side at ``+T_max/2`` and the other side at ``-T_max/2``
    around the hover point, i.e. ``sqrt(2) T_max l`` for an X frame (four
    motors at lever ``l/sqrt(2)``) and ``T_max l`` for a plus frame (two
    motors at lever ``l``), with thrust linear in the motor command.

    Attributes
    ----------
    axis : str
        ``'pitch'`` or ``'roll'``: the axis the attitude design controls.
    frame : str
        One of :data:`FRAMES`, ``'x'`` or ``'plus'``.
    arm_length_m : float
        Rotor lever ``l`` (m).
    kT, kQ : float
        Thrust (N s^2/rad^2) and drag-torque (N m s^2/rad^2) coefficients.
    max_thrust_n : float
        Largest thrust of one rotor (N).
    imax : float
        Integrator limit as a fraction of full-scale output, in (0, 1].
    thrust_curve_expo, hover_thrust_fraction : float or None
        The motors' own thrust curve ``(1 - e) x + e x^2`` and the hover thrust per motor as a
        fraction of its maximum (:mod:`qft.stack.thrust`); None: the motors match the stack's curve.
    mass_kg, Ixx, Iyy, Izz, km, max_motor_speed_rad_s : float or None
        Flight fields: mass (kg), inertias (kg m^2), motor time constant (s),
        largest motor speed (rad/s); ``None`` when not given.

    Example
    -------
    >>> v = Vehicle("pitch", "plus", 0.26, 1.5e-6, 2.5e-8, 6.0)
    >>> round(v.torque_full_scale_nm, 6)
    1.56
    """

    axis: str
    frame: str
    arm_length_m: float
    kT: float
    kQ: float
    max_thrust_n: float
    imax: float = 0.5
    mass_kg: float | None = None
    Ixx: float | None = None
    Iyy: float | None = None
    Izz: float | None = None
    km: float | None = None
    max_motor_speed_rad_s: float | None = None
    thrust_curve_expo: float | None = None
    hover_thrust_fraction: float | None = None

    @classmethod
    def for_flight(cls, mass_kg: float, arm_length_m: float, kT: float, kQ: float, Ixx: float, Iyy: float,
                   Izz: float, km: float, max_motor_speed_rad_s: float, frame: str = "plus",
                   axis: str = "pitch") -> Vehicle:
        """A vehicle with every flight field; ``max_thrust_n = kT * max_motor_speed_rad_s ** 2``.

        Parameters
        ----------
        mass_kg : float
            Mass (kg).
        arm_length_m : float
            Rotor lever (m).
        kT, kQ : float
            Thrust and drag-torque coefficients (N s^2/rad^2, N m s^2/rad^2).
        Ixx, Iyy, Izz : float
            Principal inertias (kg m^2).
        km : float
            Motor time constant (s).
        max_motor_speed_rad_s : float
            Largest motor speed (rad/s).
        frame : str
            ``'x'`` or ``'plus'`` (the thesis's eq. 2b puts the rotors on the body axes: plus).
        axis : str
            The axis the attitude design was made for (the flight flies it on roll and pitch).

        Returns
        -------
        Vehicle
        """
        if frame not in FRAMES:
            raise ValueError(f"frame: expected one of {', '.join(FRAMES)}; got {frame!r}")
        return cls(axis, frame, arm_length_m, kT, kQ, kT * max_motor_speed_rad_s ** 2, mass_kg=mass_kg, Ixx=Ixx,
                   Iyy=Iyy, Izz=Izz, km=km, max_motor_speed_rad_s=max_motor_speed_rad_s)

    @property
    def has_flight_fields(self) -> bool:
        """True when every field the flight model needs is given."""
        return all(getattr(self, k) is not None for k in _FLIGHT_FIELDS)

    @property
    def torque_full_scale_nm(self) -> float:
        """Torque (N m) of a normalized rate-controller output of 1."""
        if self.frame == "x":
            return math.sqrt(2.0) * self.max_thrust_n * self.arm_length_m
        return self.max_thrust_n * self.arm_length_m

    def to_dict(self) -> dict:
        """The realization fields (as :mod:`qft.realize` writes them), then the flight fields that are given."""
        out = {"axis": self.axis, "frame": self.frame, "arm_length_m": self.arm_length_m, "kT": self.kT,
               "kQ": self.kQ, "max_thrust_n": self.max_thrust_n, "imax": self.imax,
               "torque_full_scale_nm": self.torque_full_scale_nm}
        out.update({k: getattr(self, k) for k in _FLIGHT_FIELDS if getattr(self, k) is not None})
        return out
