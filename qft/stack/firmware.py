"""A flight stack's attitude loop as its processor runs it: the :class:`FirmwareLoop` (a :class:`qft.loop.Loop`).

The loop has three rates' worth of parts, each a difference equation at its
own period (:mod:`qft.stack.filters`):

- the **gyro path** at the raw IMU rate ``1/T_g``: the body rate ``q = s theta`` is
  sampled every ``T_g``, filtered (``q_f``), and, for stacks that take D on the
  measurement, differenced and filtered again (``a_f``, the angular
  acceleration);
- the **controller** at the loop rate ``1/T_r`` (``T_r = N T_g``, ``N`` an
  integer): a linear map of the reference ``theta_r``, the angle ``theta``
  (the attitude estimate, taken as exact), ``q_f`` and ``a_f`` to the
  normalized rate-controller output ``u``, given as four channels
  ``u = K_r theta_r + K_theta theta + K_q q_f + K_a a_f`` (each a
  :class:`~qft.stack.filters.Filter`);
- the **output**: ``d`` samples of computation delay, a zero-order hold at
  ``T_r``, and the torque per unit command ``k_tau`` (N m; the mixer and the
  thrust model at hover).

Frequency response (the loop's fundamental, as the sampled-data check of
:class:`qft.export.loops.SampledDataLoop` uses it, aliases ignored):
``C_y(w) = -k_tau (K_theta + K_q j w G_q + K_a j w G_a) H_zoh(j w) e^{-j w d T_r}``
with ``K`` at ``z = e^{j w T_r}`` and the gyro filters ``G`` at
``e^{j w T_g}``; the loop is ``L = C_y P`` under negative feedback.  The
reference path ``C_r = k_tau K_r H e^{..}`` differs from ``C_y`` (a stack puts
neither D nor the angle-P zero on the setpoint the way the feedback path has
them), so the tracking transfer function is ``T_r = (C_r/C_y) L/(1 + L)``:
:meth:`FirmwareLoop.prefilter_response` returns ``F_extra C_r/C_y`` (the
setpoint path, times an optional extra prefilter applied to the setpoint),
and the checker's ``|F T|`` is then the tracking response the stack really
implements.

Stability is exact for rational plants: the plant is discretized with a
zero-order hold at ``T_g``, and one loop period is the composition of the
controller tick and ``N`` gyro sub-steps (the multirate system lifted to
``T_r``); the eigenvalues of that map are the closed-loop poles in ``z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ExportError
from ..export.loops import zoh
from ..loop import Loop
from ..report import PlantStability, Stability, UnstablePlant
from .filters import Filter, gain, series

if TYPE_CHECKING:
    from ..expr import Expression
    from ..plant import Plant

__all__ = ["GyroPath", "RateController", "Windup", "Shaping", "FirmwareLoop", "STABILITY_TOL"]

#: a closed-loop pole counts as stable when ``|z| < 1 - STABILITY_TOL`` (eigenvalue noise ~1e-12)
STABILITY_TOL = 1e-9


@dataclass(frozen=True)
class GyroPath:
    """The gyro at its raw rate: ``q_f = G_q q`` and (optional) ``a_f = G_a q``, filters at ``1/dt``.

    ``rate_filters`` act on the sampled rate; ``accel_filters`` (None: no
    acceleration output) on the backward difference of the *filtered* rate.
    """

    dt: float
    rate_filters: tuple[Filter, ...] = ()
    accel_filters: tuple[Filter, ...] | None = None

    def _rate(self) -> Filter:
        return series(*(self.rate_filters or (gain(1.0, self.dt),)))

    def _accel(self) -> Filter | None:
        if self.accel_filters is None:
            return None
        diff = Filter((1.0 / self.dt, -1.0 / self.dt), (1.0,), self.dt, "difference")
        return series(self._rate(), diff, *self.accel_filters)

    def responses(self, omega) -> tuple[np.ndarray, np.ndarray]:
        """``(G_q, G_a)`` at ``omega`` (rad/s); ``G_a`` is 0 without an acceleration output."""
        gq = self._rate().freqresp(omega)
        acc = self._accel()
        ga = acc.freqresp(omega) if acc is not None else np.zeros_like(gq)
        return gq, ga

    def ss(self):
        """State space with input ``q`` and outputs ``[q_f, a_f]`` (``a_f`` row 0 without one)."""
        parts = [self._rate()]
        acc = self._accel()
        parts.append(acc if acc is not None else gain(0.0, self.dt))
        return _stack_outputs([p.ss() for p in parts])


@dataclass(frozen=True)
class Windup:
    """The rate PID's integrator as the firmware runs it in flight: clamped, and frozen while the mixer saturates.

    ArduPilot's ``AC_PID::update_i`` (libraries/AC_PID/AC_PID.cpp): with the
    mixer's limit flag of the previous output set, the integrator may only
    shrink; otherwise ``I += (e_f ki) dt``; then ``I = constrain(I, -IMAX, IMAX)``.
    In the linear model (every frequency-domain analysis) it is the plain
    ``ki dt/(1 - z^-1)`` of :attr:`RateController.error_path`; the flight
    simulation steps it as written here, so that::

        error_path == series(parallel(rest, ki dt/(1 - z^-1)), error_filter)

    while no limit acts.

    Attributes
    ----------
    error_filter : Filter
        ``e -> e_f`` (FLTE; the identity when off), ahead of P, I and D.
    rest : Filter
        The error path without its integrator, on ``e_f`` (P and the D chain).
    ki : float
        Integrator gain (1/rad; the increment per tick is ``(e_f ki) dt``).
    imax : float
        The clamp, in units of the normalized command.
    """

    error_filter: Filter
    rest: Filter
    ki: float
    imax: float


@dataclass(frozen=True)
class Shaping:
    """ArduCopter's setpoint path and angle P as it runs them in flight: square-root laws, acceleration limits.

    ``AC_AttitudeControl::input_shaping_angle`` and ``update_ang_vel_target_from_att_error``
    (libraries/AC_AttitudeControl/AC_AttitudeControl.cpp; ``sqrt_controller`` in
    libraries/AP_Math/control.cpp), per tick of period ``dt``, with ``theta_t``, ``w_t`` the
    attitude and rate targets::

        w_t     = clamp(sqrt_controller(theta_r - theta_t, 1/max(tc, 0.01), accel_max, dt),
                        w_t - accel_max dt, w_t + accel_max dt)
        command = sqrt_controller(theta_t - theta, angle_p, angle_accel, dt) + w_t
        theta_t = theta_t + w_t dt

    (``tc`` 0: no shaping, ``theta_t = theta_r`` and ``w_t = 0``; ``accel_max`` 0: no limits.)  In its
    linear region it is :attr:`RateController.shaper` and ``ka`` exactly (to rounding): errors below
    ``accel_max tc^2`` and ``2 angle_accel/angle_p^2``, and a rate target that changes by less than
    ``accel_max dt`` a tick (with the defaults at 400 Hz a set-point step above 0.0072 rad is already
    slew-limited: the firmware ramps what the linear model steps).  Not modelled:
    the conversion of the body-axis limits to Euler axes (``euler_accel_limit``, which lowers the
    pitch limit at large roll).

    Attributes
    ----------
    tc : float
        ATC_INPUT_TC (s).
    accel_max : float
        ATC_ACCEL_{P,R}_MAX (rad/s^2).
    angle_p : float
        ATC_ANG_{PIT,RLL}_P (1/s).
    angle_accel : float
        The angle P's limit ``constrain(accel_max/2, 40 deg/s^2, 720 deg/s^2)`` (rad/s^2; 0 without limits).
    """

    tc: float
    accel_max: float
    angle_p: float
    angle_accel: float


@dataclass(frozen=True)
class RateController:
    """The cascade at period ``dt``: rate command, rate-target path, error path, feed-forwards.

    As the firmware computes it, per tick::

        r   = shaper(theta_r) - ka theta          # the attitude controller's rate command
        t_f = target(r)                           # e.g. a loop of delay and the target low-pass
        e   = t_f - q_f                           # the rate error
        u   = error_path(e) + ff t_f + accel a_f  # P, I, D on the error; FF; D on the measurement

    ``shaper`` acts on the setpoint only (input shaping); every block is a
    :class:`~qft.stack.filters.Filter` at ``dt``.  One realization holds each
    block's states once (so the firmware's single integrator is one state).
    ``windup`` (optional) splits the integrator out of ``error_path`` for the
    flight simulation, which clamps and freezes it as the firmware does
    (:class:`Windup`), and ``shaping`` (optional) gives the setpoint path and the angle P's
    non-linear laws (:class:`Shaping`); the frequency-domain analyses use ``error_path``,
    ``shaper`` and ``ka``.
    """

    dt: float
    ka: float
    shaper: Filter
    target: Filter
    error_path: Filter
    ff: float = 0.0
    accel: float = 0.0
    windup: Windup | None = None
    shaping: Shaping | None = None

    def channels(self, omega) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(K_r, K_theta, K_q, K_a)`` at ``omega``: ``u = K_r theta_r + K_theta theta + K_q q_f + K_a a_f``."""
        w = np.asarray(omega, dtype=float)
        s, t, e = (f.freqresp(w) for f in (self.shaper, self.target, self.error_path))
        on_target = (e + self.ff) * t
        return on_target * s, -self.ka * on_target, -e, np.full_like(e, self.accel)

    def ss(self):
        """State space with inputs ``[theta, q_f, a_f]`` (setpoint 0) and output ``u``."""
        At, Bt, Ct, Dt = self.target.ss()
        Ae, Be, Ce, De = self.error_path.ss()
        nt, ne = At.shape[0], Ae.shape[0]
        ka, dt_, de = self.ka, float(Dt[0, 0]), float(De[0, 0])
        A = np.zeros((nt + ne, nt + ne))
        B = np.zeros((nt + ne, 3))
        C = np.zeros((1, nt + ne))
        D = np.zeros((1, 3))
        # x_t' = At x_t + Bt (-ka theta)
        A[:nt, :nt] = At
        B[:nt, 0] = -ka * Bt[:, 0]
        # e = Ct x_t - Dt ka theta - q_f ; x_e' = Ae x_e + Be e
        A[nt:, :nt] = Be @ Ct
        A[nt:, nt:] = Ae
        B[nt:, 0] = -ka * dt_ * Be[:, 0]
        B[nt:, 1] = -Be[:, 0]
        # u = Ce x_e + De e + ff t_f + accel a_f
        C[0, :nt] = (de + self.ff) * Ct[0]
        C[0, nt:] = Ce[0]
        D[0, 0] = -(de + self.ff) * dt_ * ka
        D[0, 1] = -de
        D[0, 2] = self.accel
        return A, B, C, D


def _stack_outputs(systems):
    """Single-input systems side by side: one input, one output each."""
    n = sum(s[0].shape[0] for s in systems)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((len(systems), n))
    D = np.zeros((len(systems), 1))
    i = 0
    for k, (a, b, c, d) in enumerate(systems):
        m = a.shape[0]
        A[i:i + m, i:i + m] = a
        B[i:i + m, :] = b
        C[k, i:i + m] = c
        D[k, 0] = d[0, 0]
        i += m
    return A, B, C, D


@dataclass(frozen=True)
class FirmwareLoop(Loop):
    """A stack's attitude loop: gyro path, rate controller, delay, hold and torque scale.

    Parameters
    ----------
    stack : str
        ``ardupilot`` or ``px4`` (names the loop form).
    gyro : GyroPath
        The gyro filters at the raw IMU rate.
    controller : RateController
        The cascade at the loop rate (``controller.dt`` an integer multiple of ``gyro.dt``).
    torque_per_unit_nm : float
        Torque (N m) about the axis per unit of the normalized command.
    delay_samples : int
        Loop periods between reading the sensors and the motors taking the output.
    prefilter : qft.expr.Expression, optional
        An extra filter applied to the setpoint before the stack (e.g. the C header on a companion computer).
    parameters : dict
        The firmware parameters the model was built from (recorded in reports and exports).
    assumptions : tuple of str
        What the model assumes, each citing the firmware file it models.
    """

    stack: str
    gyro: GyroPath
    controller: RateController
    torque_per_unit_nm: float
    delay_samples: int = 0
    prefilter: Expression | None = None
    parameters: dict = field(default_factory=dict)
    assumptions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.schedule()         # refuses loop and gyro periods without a common hyperperiod

    def schedule(self) -> tuple[int, int, tuple[float, ...]]:
        """``(p, q, staleness)``: ``q`` loop periods equal ``p`` gyro periods; each tick's gyro age (s).

        A tick reads the latest filtered gyro output, computed at the last gyro
        sample at or before the tick (a sample at the tick's instant comes first).
        """
        from fractions import Fraction

        ratio = Fraction(self.controller.dt / self.gyro.dt).limit_denominator(1000)
        if ratio <= 0 or abs(float(ratio) - self.controller.dt / self.gyro.dt) > 1e-9 * float(ratio):
            raise ExportError(f"{self.stack}: the loop period {self.controller.dt:g} s and the gyro period "
                              f"{self.gyro.dt:g} s have no common period of at most 1000 gyro samples")
        p, q = ratio.numerator, ratio.denominator
        stale = []
        for j in range(q):
            k = math.floor(j * p / q + 1e-9)          # the last gyro sample index at or before tick j
            stale.append(max(j * self.controller.dt - k * self.gyro.dt, 0.0))
        return p, q, tuple(stale)

    # --- the Loop interface -------------------------------------------------------------
    @property
    def kind(self) -> str:          # type: ignore[override]
        return f"{self.stack} firmware"

    @property
    def description(self) -> str:   # type: ignore[override]
        p = ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.parameters.items())
        return f"{self.stack} firmware loop at {1 / self.controller.dt:g} Hz ({p})"

    @property
    def prefilter_text(self) -> str:  # type: ignore[override]
        extra = f" after {self.prefilter}" if self.prefilter is not None else ""
        return f"the {self.stack} setpoint path{extra}"

    @property
    def dt(self) -> float:
        return self.controller.dt

    def _feedback(self, omega):
        w = np.asarray(omega, dtype=float)
        with np.errstate(all="ignore"):
            return self._feedback_at(w)

    def _feedback_at(self, w):
        kr, kt, kq, ka = self.controller.channels(w)
        gq, ga = self.gyro.responses(w)
        _, _, stale = self.schedule()
        # the fundamental of reading the latest gyro output: the mean phase lag of the ticks' gyro ages
        age = np.mean([np.exp(-1j * w * a) for a in stale], axis=0)
        gq, ga = gq * age, ga * age
        jw = 1j * w
        return kr, -(kt + kq * jw * gq + ka * jw * ga)

    def _output(self, omega):
        w = np.asarray(omega, dtype=float)
        return self.torque_per_unit_nm * zoh(w, self.dt) * np.exp(-1j * w * self.delay_samples * self.dt)

    def controller_response(self, omega) -> np.ndarray:
        """``C_y(j w)``, N m per rad of angle, with the hold, delay and torque scale."""
        _, fb = self._feedback(omega)
        return fb * self._output(omega)

    def reference_response(self, omega) -> np.ndarray:
        """``C_r(j w)``: torque per rad of the setpoint (the stack's setpoint path)."""
        kr, _ = self._feedback(omega)
        return kr * self._output(omega)

    def prefilter_response(self, omega) -> np.ndarray:
        """``F_extra C_r/C_y``: the effective prefilter of the checker's ``|F T|``."""
        kr, fb = self._feedback(omega)
        with np.errstate(all="ignore"):
            eff = kr / fb
        if self.prefilter is not None:
            eff = eff * self.prefilter.freqresp(np.asarray(omega, dtype=float))
        return eff

    def prefilter_dc_gain(self) -> float | None:
        """The setpoint path's DC gain, as its limit ``w -> 0`` (both paths hold the integrator)."""
        w = np.array([1e-9 / self.dt])
        with np.errstate(all="ignore"):
            v = complex(self.prefilter_response(w)[0])
        return float(abs(v)) if np.isfinite(v) else None

    def stability(self, plant: Plant) -> Stability:
        """Closed-loop poles of the multirate loop (lifted to the loop period) for every plant."""
        unstable, nominal_stable, worst, records = [], True, 0.0, []
        _, q, _ = self.schedule()
        for i in range(plant.n_plants):
            mag = float(np.abs(np.linalg.eigvals(self.lifted(plant, i))).max()) ** (1.0 / q)
            worst = max(worst, mag)
            stable = mag < 1.0 - STABILITY_TOL
            re = math.log(max(mag, 1e-300)) / self.dt
            if not stable:
                unstable.append(UnstablePlant(plant.parameters_of(i), re, mag))
                nominal_stable &= i != 0
            records.append(PlantStability(plant.parameters_of(i), stable, "eigenvalues of the lifted multirate loop",
                                          f"max |z| = {mag:.6g}", re))
        return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants,
                         math.log(max(worst, 1e-300)) / self.dt,
                         f"eigenvalues of the {self.stack} firmware loop lifted to its {1 / self.dt:g} Hz period "
                         f"(plant by zero-order hold at the {1 / self.gyro.dt:g} Hz gyro rate, gyro filters "
                         f"sub-stepped, |z| < 1)", worst, plants=tuple(records))

    # --- the lifted multirate model ------------------------------------------------------
    def lifted(self, plant: Plant, i: int) -> np.ndarray:
        """The state-transition matrix over one hyperperiod of plant ``i`` in closed loop (reference 0).

        Events in time order over ``q`` loop periods (= ``p`` gyro periods):
        a gyro sample latches ``[q_f, a_f]`` and advances the gyro filters; a
        loop tick reads the latch and the angle, runs the controller and
        (after ``delay_samples`` ticks) changes the held command; between
        events the plant evolves under the held command (exact matrix
        exponential).  Its eigenvalues are the closed-loop poles over the
        hyperperiod (``|z|^(1/q)`` per loop period).
        """
        from scipy.linalg import expm

        from ..export.loops import _plant_ss

        sys = _plant_ss(plant, i, with_rate=True)
        Ap, Bp, Cp = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
        n_p = Ap.shape[0]
        p, q, _ = self.schedule()
        Tg, Tr = self.gyro.dt, self.controller.dt
        Ag, Bg, Cg, Dg = self.gyro.ss()
        Ac, Bc, Cc, Dc = self.controller.ss()
        n_g, n_c, d = Ag.shape[0], Ac.shape[0], self.delay_samples
        # X = [x_p, x_g, x_y (latched q_f, a_f), x_c, x_u (d delayed commands), x_h (the held command)]
        o_g = n_p
        o_y = o_g + n_g
        o_c = o_y + 2
        o_u = o_c + n_c
        o_h = o_u + d
        dim = o_h + 1

        def rows(block, offset):
            r = np.zeros((block.shape[0], dim))
            r[:, offset:offset + block.shape[1]] = block
            return r

        qrow = rows(Cp[1:2, :], 0)
        gyro = np.eye(dim)
        gyro[o_y:o_c, :] = rows(Cg, o_g) + Dg @ qrow
        gyro[o_g:o_y, :] = rows(Ag, o_g) + Bg @ qrow
        v = np.vstack([rows(Cp[0:1, :], 0), rows(np.eye(2), o_y)])       # theta, q_f, a_f
        u_new = rows(Cc, o_c) + Dc @ v                                     # theta_r = 0
        tick = np.eye(dim)
        tick[o_c:o_u, :] = rows(Ac, o_c) + Bc @ v
        if d == 0:
            tick[o_h, :] = u_new[0]
        else:
            tick[o_h, :] = 0.0
            tick[o_h, o_u] = 1.0                                           # the oldest delayed command goes out
            for k in range(d - 1):
                tick[o_u + k, :] = 0.0
                tick[o_u + k, o_u + k + 1] = 1.0
            tick[o_u + d - 1, :] = u_new[0]
        k_tau = self.torque_per_unit_nm
        cache: dict[float, np.ndarray] = {}

        def flow(h):
            key = round(h, 15)
            if key not in cache:
                M = expm(np.block([[Ap, Bp * k_tau], [np.zeros((1, n_p + 1))]]) * h)
                F = np.eye(dim)
                F[:n_p, :] = 0.0
                F[:n_p, :n_p] = M[:n_p, :n_p]
                F[:n_p, o_h] = M[:n_p, n_p]
                cache[key] = F
            return cache[key]

        events = sorted([(k * Tg, 0) for k in range(p)] + [(j * Tr, 1) for j in range(q)])
        out = np.eye(dim)
        t = 0.0
        for time_, kind in events:
            if time_ > t:
                out = flow(time_ - t) @ out
                t = time_
            out = (gyro if kind == 0 else tick) @ out
        return flow(q * Tr - t) @ out
