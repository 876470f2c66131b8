"""Nonlinear quadrotor model (thesis chapter 3): rigid body, motors, mixer, RK4, the family arrays.

- Rigid body, eq. 1-3 (Z-X-Y Euler angles, body rates to Euler rates), rotor
  thrust and torque eq. 4, first-order motors with time constant ``km``
  (``dOmega/dt = (Omega_d - Omega)/km``, as eq. 14a uses ``km``), the mixer of
  eq. 9.
- Every case of the uncertainty family is one row of the arrays (axis order
  ``(n_cases, ...)``), so the whole family is integrated at once.

Sign conventions (the thesis's equations disagree in places, see README):
torques are eq. 2b's, ``[l (T2 - T4), l (T3 - T1), -Q1 + Q2 - Q3 + Q4]``, and
the mixer is eq. 9 with its yaw row matched to eq. 2b.

State vector per case (16): position (m, world), velocity (m/s, world), Euler
angles roll, pitch, yaw (rad), body rates p, q, r (rad/s), rotor speeds (rad/s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..vehicle import Vehicle

__all__ = ["G", "Vehicle6DOF", "family", "sample_family", "rotation", "derivatives", "rk4", "as_vehicle"]

#: Gravity (m/s^2).
G = 9.81


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Vehicle6DOF:
    """Per-case parameters of the nonlinear model: read-only arrays with the case on axis 0.

    Attributes
    ----------
    m : ndarray, shape (n,)
        Mass (kg).
    l : ndarray, shape (n,)
        Arm length (m).
    kT, kQ : ndarray, shape (n,)
        Thrust and drag-torque coefficients.
    I : ndarray, shape (n, 3)
        Principal inertias Ixx, Iyy, Izz (kg m^2).
    km : ndarray, shape (n,)
        Motor time constant (s).
    omega_max : float
        Largest motor speed (rad/s), the same for every case.
    """

    m: np.ndarray
    l: np.ndarray
    kT: np.ndarray
    kQ: np.ndarray
    I: np.ndarray
    km: np.ndarray
    omega_max: float

    def __post_init__(self):
        for f in fields(self):
            if f.name != "omega_max":
                object.__setattr__(self, f.name, _frozen(getattr(self, f.name)))

    @property
    def n(self) -> int:
        """Number of cases."""
        return self.m.size

    def repeat(self, times: int) -> Vehicle6DOF:
        """The family ``times`` over, one block after the other (case ``k`` of block ``j`` is row ``j n + k``)."""
        arrays = (self.m, self.l, self.kT, self.kQ, self.I, self.km)
        tiled: list[Any] = [np.tile(a, (times,) + (1,) * (a.ndim - 1)) for a in arrays]
        return Vehicle6DOF(tiled[0], tiled[1], tiled[2], tiled[3], tiled[4], tiled[5], self.omega_max)

    def select(self, index) -> Vehicle6DOF:
        """The cases ``index`` (an int keeps one case as a family of one; a slice or index array several)."""
        idx = np.atleast_1d(np.arange(self.n)[index])
        return Vehicle6DOF(self.m[idx], self.l[idx], self.kT[idx], self.kQ[idx], self.I[idx], self.km[idx],
                           self.omega_max)

    def mixer(self) -> np.ndarray:
        """``(n, 4, 4)``: ``[U1, U2, U3, U4] = M @ Omega^2`` (eq. 9, yaw row as eq. 2b).

        U1 is the total thrust (N), U2..U4 the roll, pitch, yaw torques (N m).
        """
        kT, kQ, l = self.kT, self.kQ, self.l
        z = np.zeros_like(kT)
        return np.stack([np.stack([kT, kT, kT, kT], -1),
                         np.stack([z, kT * l, z, -kT * l], -1),
                         np.stack([-kT * l, z, kT * l, z], -1),
                         np.stack([-kQ, kQ, -kQ, kQ], -1)], -2)


def as_vehicle(vehicle: Vehicle | Mapping) -> Vehicle:
    """A :class:`~qft.vehicle.Vehicle` with its flight fields, from itself or a flight spec's vehicle mapping."""
    if isinstance(vehicle, Vehicle):
        if not vehicle.has_flight_fields:
            raise ValueError("vehicle: the flight model needs mass_kg, Ixx, Iyy, Izz, km, max_motor_speed_rad_s")
        return vehicle
    v = vehicle
    return Vehicle.for_flight(v["mass_kg"], v["arm_length_m"], v["kT"], v["kQ"], v["Ixx"], v["Iyy"], v["Izz"],
                              v["km"], v["max_motor_speed_rad_s"], v.get("frame", "plus"))


def family(vehicle: Vehicle | Mapping, inertia_points: int = 6, km_points: int = 6,
           spread: float = 0.25) -> tuple[Vehicle6DOF, list[dict]]:
    """The cases of Table 2: inertias (scaled together) and km over ``1 -+ spread``.

    Parameters
    ----------
    vehicle : Vehicle or mapping
        Nominal vehicle (a mapping with the flight spec's vehicle keys is accepted).
    inertia_points, km_points : int
        Grid points of the inertia scale and of km (default 6 each: 36 cases).
    spread : float
        Relative half-width of both grids (default 0.25, i.e. +-25 %).

    Returns
    -------
    Vehicle6DOF
        The per-case arrays, inertia scale major, km minor.
    list of dict
        One ``{"inertia_scale", "km"}`` per case (km in s).
    """
    v = as_vehicle(vehicle)
    # the flight fields are given (as_vehicle checked them); Any: the values are used as written
    Ixx, Iyy, Izz, km, mass, w_max = (getattr(v, k) for k in ("Ixx", "Iyy", "Izz", "km", "mass_kg",
                                                               "max_motor_speed_rad_s"))
    km_: Any = km
    si = np.linspace(1 - spread, 1 + spread, inertia_points)
    sk = np.linspace(1 - spread, 1 + spread, km_points)
    S2, K2 = np.meshgrid(si, sk, indexing="ij")
    S, K = S2.ravel(), K2.ravel()
    n = S.size
    I = np.stack([Ixx * S, Iyy * S, Izz * S], -1)
    arrays = Vehicle6DOF(np.full(n, mass), np.full(n, v.arm_length_m), np.full(n, v.kT), np.full(n, v.kQ), I,
                         km_ * K, float(w_max))
    return arrays, [{"inertia_scale": float(a), "km": float(km_ * b)} for a, b in zip(S, K)]


def sample_family(vehicle: Vehicle | Mapping, n: int, rng: np.random.Generator,
                  spread: float = 0.25) -> tuple[Vehicle6DOF, list[dict]]:
    """``n`` cases drawn uniformly from the parameter box of :func:`family` (Monte-Carlo).

    The inertia scale (Ixx, Iyy, Izz together) and km are independent and uniform over
    ``1 -+ spread`` of nominal: the box the grid of :func:`family` spans.

    Parameters
    ----------
    vehicle : Vehicle or mapping
        Nominal vehicle.
    n : int
        Number of cases (>= 1).
    rng : numpy.random.Generator
        The source of the samples (e.g. ``numpy.random.default_rng(seed)``).
    spread : float
        Relative half-width of both parameters' ranges.

    Returns
    -------
    Vehicle6DOF, list of dict
        As :func:`family` (``{"inertia_scale", "km"}`` per case, km in s).

    Example
    -------
    >>> v = {"mass_kg": 1.26, "arm_length_m": 0.26, "kT": 1.5e-6, "kQ": 2.5e-8, "Ixx": 0.0123,
    ...      "Iyy": 0.0123, "Izz": 0.023, "km": 0.1, "max_motor_speed_rad_s": 2030}
    >>> arrays, cases = sample_family(v, 3, np.random.default_rng(1))
    >>> arrays.n, all(0.075 <= c["km"] <= 0.125 for c in cases)
    (3, True)
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n: expected a positive whole number of cases, got {n!r}")
    v = as_vehicle(vehicle)
    Ixx, Iyy, Izz, km, mass, w_max = (getattr(v, k) for k in ("Ixx", "Iyy", "Izz", "km", "mass_kg",
                                                               "max_motor_speed_rad_s"))
    km_: Any = km
    S = rng.uniform(1 - spread, 1 + spread, int(n))
    K = rng.uniform(1 - spread, 1 + spread, int(n))
    I = np.stack([Ixx * S, Iyy * S, Izz * S], -1)
    m = int(n)
    arrays = Vehicle6DOF(np.full(m, mass), np.full(m, v.arm_length_m), np.full(m, v.kT), np.full(m, v.kQ), I,
                         km_ * K, float(w_max))
    return arrays, [{"inertia_scale": float(a), "km": float(km_ * b)} for a, b in zip(S, K)]


def rotation(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Body-to-world rotation ``R(z, psi) R(x, phi) R(y, theta)``, eq. 1.

    Parameters
    ----------
    phi, theta, psi : ndarray, shape (n,)
        Roll, pitch, yaw (rad).

    Returns
    -------
    ndarray, shape (n, 3, 3)
    """
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([
        np.stack([cp * ct - sf * sp * st, -cf * sp, cp * st + ct * sf * sp], -1),
        np.stack([ct * sp + cp * sf * st, cf * cp, sp * st - cp * ct * sf], -1),
        np.stack([-cf * st, sf, cf * ct], -1)], -2)


def derivatives(v: Vehicle6DOF, x: np.ndarray, omega_d: np.ndarray, torque_dist: np.ndarray,
                force_dist: np.ndarray | None = None) -> np.ndarray:
    """State derivative of every case.

    Parameters
    ----------
    v : Vehicle6DOF
        The per-case parameters.
    x : ndarray, shape (n, 16)
        State: position, velocity, Euler angles, body rates, rotor speeds (SI, rad).
    omega_d : ndarray, shape (n, 4)
        Commanded rotor speeds (rad/s).
    torque_dist : ndarray, shape (n, 3)
        Body torque disturbance (N m).
    force_dist : ndarray, shape (n, 3), optional
        World-frame force disturbance (N), e.g. wind.

    Returns
    -------
    ndarray, shape (n, 16)
        ``dx/dt``.
    """
    vel = x[:, 3:6]
    phi, theta, psi = x[:, 6], x[:, 7], x[:, 8]
    w = x[:, 9:12]
    Om = x[:, 12:16]
    T = v.kT[:, None] * Om ** 2
    Q = v.kQ[:, None] * Om ** 2
    R = rotation(phi, theta, psi)
    acc = R[:, :, 2] * (T.sum(axis=1) / v.m)[:, None]
    acc[:, 2] -= G
    if force_dist is not None:
        acc = acc + force_dist / v.m[:, None]
    tau = np.stack([v.l * (T[:, 1] - T[:, 3]), v.l * (T[:, 2] - T[:, 0]),
                    -Q[:, 0] + Q[:, 1] - Q[:, 2] + Q[:, 3]], -1) + torque_dist
    Iw = v.I * w
    wdot = (tau - np.cross(w, Iw)) / v.I
    # eq. 3: [p, q, r] = E [phi', theta', psi']  ->  Euler rates
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    E = np.stack([np.stack([ct, np.zeros_like(ct), -cf * st], -1),
                  np.stack([np.zeros_like(ct), np.ones_like(ct), sf], -1),
                  np.stack([st, np.zeros_like(ct), cf * ct], -1)], -2)
    eul = np.linalg.solve(E, w[:, :, None])[:, :, 0]
    Omdot = (omega_d - Om) / v.km[:, None]
    return np.concatenate([vel, acc, eul, wdot, Omdot], axis=1)


def rk4(v: Vehicle6DOF, x: np.ndarray, dt: float, omega_d: np.ndarray, dist: np.ndarray,
        force: np.ndarray | None = None) -> np.ndarray:
    """One classical Runge-Kutta step of ``dt`` seconds, inputs held over the step (see :func:`derivatives`)."""
    k1 = derivatives(v, x, omega_d, dist, force)
    k2 = derivatives(v, x + 0.5 * dt * k1, omega_d, dist, force)
    k3 = derivatives(v, x + 0.5 * dt * k2, omega_d, dist, force)
    k4 = derivatives(v, x + dt * k3, omega_d, dist, force)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
