"""Batched flight: every case of every configuration of a scenario in one run, the per-step work compiled.

:func:`run_batched` flies several *groups* (one controller configuration each: an attitude
loop, a position controller, a scenario instance) over one row-stacked state array
``(n_rows, 16)``.  Every attitude loop the simulator knows is brought to one structure,
:class:`AttitudeArrays` (the firmware loop's blocks: gyro-rate filters, setpoint, shaper,
target and error filters, feed-forwards, delay line; the exported QFT prefilter and
controller are its shaper and error path with unit ``ka``), so that rows of different
configurations step in the same compiled loop.  Between two position ticks (100 Hz) the
compiled :func:`advance` runs every RK4 step (0.5 ms, inputs held over the step), every raw
gyro sample and every attitude tick of every row, in the order of the reference loop
:func:`qft.flight.run.run_scenario`; the position controllers and the scenario's set point
(which keeps state: the square waits for every case of its group) run in Python at the
position rate, the fuzzy controller's centre of area compiled too (:func:`fuzzy_eval`).

Why numba: the work per step is a few hundred scalar operations per case (RK4 of the
6-DOF model, second-order sections), far too little for numpy's per-call overhead
(~1 us a call, ~200 calls a step) and naturally written as scalar loops; numba compiles
exactly those loops to machine code with IEEE semantics kept (no ``fastmath``), installs
from PyPI as a wheel (llvmlite bundles its LLVM), and leaves the numpy code path as the
same function's fallback.  Cython or a C extension would need a compiler on every
machine; JAX's tracing recompiles per shape and does not run plain scalar loops well.
Without numba (``pip install qft-toolkit[fast]`` adds it) :func:`advance` and
:func:`fuzzy_eval` are their pure-numpy forms, vectorized over rows (tested equal).

Not batched: the chirp experiment (its sensor noise and injection run in the reference
loop), and any scenario whose disturbance or wind differs between cases.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SpecError
from .mixer import ardupilot_mix, ardupilot_mix_rows, mixer_parameters
from .model import G, Vehicle6DOF

_numba: Any
try:                                   # the optional ``fast`` extra
    import numba as _numba
except ImportError:                    # pragma: no cover - exercised by forcing the fallback in tests
    _numba = None

__all__ = ["AttitudeArrays", "attitude_arrays", "active_sections", "advance", "advance_numpy", "fuzzy_eval",
           "fuzzy_eval_numpy", "CompiledFuzzy", "run_batched", "HAVE_NUMBA", "use_numba", "default_threads", "Group"]

#: Whether numba is installed (the compiled kernels are used when :func:`use_numba` says so).
HAVE_NUMBA = _numba is not None
_USE = {"numba": HAVE_NUMBA}

#: Filter slots of :class:`AttitudeArrays`, per axis.
RATE, ACCEL, SETPOINT, SHAPER, TARGET, ERROR, REST = range(7)
_SLOTS = 7
#: Recorded signals (the reference loop's history keys after ``t``), rows of the record array.
REC_KEYS = ("x", "y", "z", "xd", "yd", "zd", "roll", "pitch", "yaw", "roll_d", "pitch_d", "U1", "U2", "U3", "U4")
#: Yaw PD (as :mod:`qft.flight.run`).
YAW_KP, YAW_KD = 25.0, 10.0


def use_numba(flag: bool | None = None) -> bool:
    """Whether the compiled kernels run; ``flag`` sets it (``True`` needs numba installed). Returns the setting."""
    if flag is not None:
        if flag and not HAVE_NUMBA:
            raise RuntimeError("numba is not installed (pip install qft-toolkit[fast])")
        _USE["numba"] = bool(flag)
    return _USE["numba"]


# ---------------------------------------------------------------- one structure for every attitude loop

@dataclass(frozen=True)
class AttitudeArrays:
    """Attitude loops of ``n`` rows in one structure (roll axis 0, pitch axis 1).

    Each of the seven filter slots (:data:`RATE`, :data:`ACCEL`, :data:`SETPOINT`, :data:`SHAPER`,
    :data:`TARGET`, :data:`ERROR`, :data:`REST`) is a cascade of ``S`` transposed-direct-form-II
    sections of order ``M`` (padded: an identity section is ``b = [1, 0, ...]``, an absent output
    ``b = 0``).  A tick is ``r = SHAPER(SETPOINT(ref)) - ka theta; t = TARGET(r); e = ERROR(t - q_f);``
    ``I = windup(I, e); u = (REST(e) + I) + ff t + kacc a_f``, delayed ``delay`` ticks, times
    ``tpu``; the raw gyro samples run ``q_f = RATE(rate)``, ``a_f = ACCEL(rate)``.  A loop without a
    :class:`~qft.stack.firmware.Windup` has its whole error path in ERROR, REST the identity and
    ``integ`` 0 (so ``I`` stays 0); with one, ERROR is its error filter, REST the P and D chain,
    ``I`` the clamped, freezing integrator (:func:`qft.stack.stepper.windup_step`).

    Attributes
    ----------
    b, a : ndarray, shape (n, 2, 7, S, M + 1)
        Numerators and denominators (``a[..., 0]`` is 1 and not used).
    gains : ndarray, shape (n, 2, 4)
        ``ka`` (1), ``ff`` (1), ``kacc`` (s), ``tpu`` (N m per unit).
    delay : ndarray of int, shape (n,)
        Ticks of delay.
    att_every, gyro_every : ndarray of int, shape (n,)
        Attitude tick and raw gyro sample periods in RK4 steps (``gyro_every`` 0: no gyro filters).
    integ : ndarray, shape (n, 2, 2)
        The integrator's ``ki dt`` and IMAX per axis (0, 0: none).
    shaping : ndarray, shape (n, 2, 6)
        Per axis ``[on, tc, accel_max, angle_p, angle_accel, dt]`` of a
        :class:`~qft.stack.firmware.Shaping` (``on`` 0: the SHAPER slot and ``ka``, linear); with one the
        rate command is its square-root laws and SHAPER is not run.
    mixer : ndarray of int, shape (n,)
        1: ArduCopter's mixer (:mod:`qft.flight.mixer`, its limit flag read by the integrator);
        0: the vehicle's matrix, each motor clamped.
    """

    b: np.ndarray
    a: np.ndarray
    gains: np.ndarray
    delay: np.ndarray
    att_every: np.ndarray
    gyro_every: np.ndarray
    integ: np.ndarray
    mixer: np.ndarray
    shaping: np.ndarray

    @property
    def n(self) -> int:
        return self.b.shape[0]

    @staticmethod
    def concatenate(parts: Sequence[AttitudeArrays]) -> AttitudeArrays:
        """Rows of ``parts`` one after the other, padded to the largest ``S`` and ``M``."""
        S = max(p.b.shape[3] for p in parts)
        M1 = max(p.b.shape[4] for p in parts)

        def pad(c, ident):
            out = np.zeros(c.shape[:3] + (S, M1))
            if ident:
                out[..., 0] = 1.0           # padded sections pass their input through
            out[:, :, :, : c.shape[3], : c.shape[4]] = c
            return out
        return AttitudeArrays(np.concatenate([pad(p.b, True) for p in parts]),
                              np.concatenate([pad(p.a, True) for p in parts]),
                              np.concatenate([p.gains for p in parts]), np.concatenate([p.delay for p in parts]),
                              np.concatenate([p.att_every for p in parts]),
                              np.concatenate([p.gyro_every for p in parts]),
                              np.concatenate([p.integ for p in parts]), np.concatenate([p.mixer for p in parts]),
                              np.concatenate([p.shaping for p in parts]))


def _sections(sections: Sequence[tuple[np.ndarray, np.ndarray]]):
    """``(S, M1)`` b and a of a cascade given as ``[(b, a), ...]`` (each already normalized)."""
    S = max(len(sections), 1)
    M1 = max([max(len(b), len(a)) for b, a in sections] + [1])
    B, A = np.zeros((S, M1)), np.zeros((S, M1))
    B[:, 0] = A[:, 0] = 1.0
    for i, (b, a) in enumerate(sections):
        B[i] = 0.0
        A[i] = 0.0
        B[i, : len(b)] = b
        A[i, : len(a)] = a
    return B, A


def _every(hz: float, dt: float, what: str) -> int:
    every = int(round(1 / (hz * dt)))
    if abs(every * hz * dt - 1) > 1e-9:
        raise SpecError(f"the {what} rate {hz:g} Hz is not a whole number of simulation steps of {dt:g} s "
                        "(the loops run on the steps)")
    return every


def attitude_arrays(att, n: int, dt: float) -> AttitudeArrays:
    """The :class:`AttitudeArrays` of an attitude step of :mod:`qft.flight.controllers` (fresh states).

    Parameters
    ----------
    att : RatedAttitude or FirmwareAttitude
        The exported QFT filters (``att.step.controller_sos``, ``att.step.prefilter_sos``) or a firmware loop.
    n : int
        Rows (cases).
    dt : float
        RK4 step (s).
    """
    from .controllers import FirmwareAttitude

    axes = []
    integ = np.zeros((2, 2))
    shaping = np.zeros((2, 6))
    mixer = 0
    identity = (np.array([1.0]), np.array([1.0]))
    zero = (np.array([0.0]), np.array([1.0]))
    if isinstance(att, FirmwareAttitude):
        gyro_every = _every(att.gyro_hz, dt, "gyro")
        mixer = 1 if att.mixer == "ardupilot" else 0
        for i_ax, ax in enumerate(("roll", "pitch")):
            s = att.axes[ax]
            c = s.loop.controller
            slots = [[(s.rate.b, s.rate.a)], [zero if s.accel is None else (s.accel.b, s.accel.a)],
                     [identity if s.setpoint is None else (s.setpoint.b, s.setpoint.a)],
                     [(s.shaper.b, s.shaper.a)], [(s.target.b, s.target.a)], [(s.error.b, s.error.a)],
                     [identity if s.rest is None else (s.rest.b, s.rest.a)]]
            if c.windup is not None:
                integ[i_ax] = c.windup.ki * s.loop.dt, c.windup.imax
            sh = c.shaping
            if sh is not None:
                shaping[i_ax] = 1.0, sh.tc, sh.accel_max, sh.angle_p, sh.angle_accel, s.loop.dt
            axes.append((slots, (float(c.ka), float(c.ff), float(c.accel), float(s.loop.torque_per_unit_nm))))
        delay = int(att.axes["pitch"].loop.delay_samples)
        if int(att.axes["roll"].loop.delay_samples) != delay:
            raise SpecError("batched flight: the roll and pitch loops' delays differ")
    else:
        step = getattr(att, "step", None)
        csos = getattr(step, "controller_sos", None)
        if csos is None:
            raise TypeError(f"batched flight: unknown attitude step {att!r}")
        fsos = step.prefilter_sos  # type: ignore[union-attr]
        gyro_every, delay = 0, 0
        ctrl = [(np.asarray(r[:3], dtype=float), np.r_[1.0, np.asarray(r[4:6], dtype=float)]) for r in csos]
        pre = [identity] if fsos is None else [(np.asarray(r[:3], dtype=float),
                                                np.r_[1.0, np.asarray(r[4:6], dtype=float)]) for r in fsos]
        for _ in range(2):
            axes.append(([[identity], [zero], [identity], pre, [identity], ctrl, [identity]], (1.0, 0.0, 0.0, 1.0)))
    att_every = _every(float(att.rate_hz), dt, "attitude loop")
    per_slot = [[_sections(sl) for sl in slots] for slots, _ in axes]
    S = max(b.shape[0] for axis_slots in per_slot for b, _ in axis_slots)
    M1 = max(b.shape[1] for axis_slots in per_slot for b, _ in axis_slots)
    B = np.zeros((2, _SLOTS, S, M1))
    A = np.zeros((2, _SLOTS, S, M1))
    B[..., 0] = A[..., 0] = 1.0
    for i, axis_slots in enumerate(per_slot):
        for j, (b, a) in enumerate(axis_slots):
            B[i, j, : b.shape[0]] = 0.0
            A[i, j, : b.shape[0]] = 0.0
            B[i, j, : b.shape[0], 0] = 1.0
            A[i, j, : b.shape[0], 0] = 1.0
            B[i, j, : b.shape[0], : b.shape[1]] = b
            A[i, j, : a.shape[0], : a.shape[1]] = a
    gains = np.array([g for _, g in axes])
    return AttitudeArrays(np.broadcast_to(B, (n,) + B.shape).copy(), np.broadcast_to(A, (n,) + A.shape).copy(),
                          np.broadcast_to(gains, (n, 2, 4)).copy(), np.full(n, delay, dtype=np.int64),
                          np.full(n, att_every, dtype=np.int64), np.full(n, gyro_every, dtype=np.int64),
                          np.broadcast_to(integ, (n, 2, 2)).copy(), np.full(n, mixer, dtype=np.int64),
                          np.broadcast_to(shaping, (n, 2, 6)).copy())


# ---------------------------------------------------------------- the kernel, scalar form (compiled by numba)

def _filt(b, a, z, r, ax, slot, x, nsec, S, M):
    """One sample through row ``r``'s cascade ``(ax, slot)`` of TDF2 sections (flat per-row layout, see below).

    ``b, a: (n, 2 * 7 * S * (M + 1))`` and ``z: (n, 2 * 7 * S * M)`` hold section ``s`` of
    ``(ax, slot)`` at ``((ax * 7 + slot) * S + s) * (M + 1)`` (states ``* M``); only the first
    ``nsec[r, ax, slot]`` sections run (the rest are identities, which pass their input exactly),
    and ``nsec`` -1 marks a cascade whose output is 0 (a zero section).  Indexed in place (no
    array views: a view per call cost as much as the filter).
    """
    ns = nsec[r, ax, slot]
    if ns < 0:
        return 0.0
    for s in range(ns):
        cb = ((ax * 7 + slot) * S + s) * (M + 1)
        cz = ((ax * 7 + slot) * S + s) * M
        y = b[r, cb] * x + (z[r, cz] if M > 0 else 0.0)
        for i in range(M - 1):
            z[r, cz + i] = b[r, cb + i + 1] * x - a[r, cb + i + 1] * y + z[r, cz + i + 1]
        if M > 0:
            z[r, cz + M - 1] = b[r, cb + M] * x - a[r, cb + M] * y
        x = y
    return x


def _sincos_step(s0, c0, d, angle):
    """``sin`` and ``cos`` of ``angle = a + d`` from those of ``a`` (angle addition, ``d`` by its Taylor series).

    Within 2.5e-19 of the series' limit for ``|d| <= 0.1`` (an RK4 stage moves an angle by far less);
    larger steps call ``sin`` and ``cos``.  Three of the four derivative evaluations of a step use it.
    """
    if abs(d) > 0.1:
        return math.sin(angle), math.cos(angle)
    d2 = d * d
    sd = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0)
                                                                    * (1.0 - d2 * (1.0 / 72.0)))))
    cd = 1.0 - d2 * 0.5 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0) * (1.0 - d2 * (1.0 / 56.0)
                                                                                   * (1.0 - d2 * (1.0 / 90.0)))))
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


def _deriv(p, x, omd, tx, ty, tz, fx, fy, fz, has_force, out, trig):
    """dx/dt of one row (as :func:`qft.flight.model.derivatives`); ``p`` = m, l, kT, kQ, Ixx, Iyy, Izz, km.

    ``trig`` holds sin and cos of roll, pitch, yaw: ``[sf, cf, st, ct, sp, cp]``.
    """
    m, l, kT, kQ, Ix, Iy, Iz, km = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    wp, wq, wr = x[9], x[10], x[11]
    T0, T1, T2, T3 = kT * x[12] ** 2, kT * x[13] ** 2, kT * x[14] ** 2, kT * x[15] ** 2
    Q0, Q1, Q2, Q3 = kQ * x[12] ** 2, kQ * x[13] ** 2, kQ * x[14] ** 2, kQ * x[15] ** 2
    sf, cf, st, ct, sp, cp = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    thrust = (((T0 + T1) + T2) + T3) / m
    ax = (cp * st + ct * sf * sp) * thrust
    ay = (sp * st - cp * ct * sf) * thrust
    az = (cf * ct) * thrust - G
    if has_force:
        ax = ax + fx / m
        ay = ay + fy / m
        az = az + fz / m
    taux = l * (T1 - T3) + tx
    tauy = l * (T2 - T0) + ty
    tauz = -Q0 + Q1 - Q2 + Q3 + tz
    Iwx, Iwy, Iwz = Ix * wp, Iy * wq, Iz * wr
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3], out[4], out[5] = ax, ay, az
    # eq. 3, E [phi', theta', psi'] = [p, q, r], solved in closed form (det E = cos(phi))
    det = cf * (ct * ct + st * st)
    phid = (cf * ct * wp + cf * st * wr) / det
    psid = (ct * wr - st * wp) / det
    out[6] = phid
    out[7] = wq - sf * psid
    out[8] = psid
    out[9] = (taux - (wq * Iwz - wr * Iwy)) / Ix
    out[10] = (tauy - (wr * Iwx - wp * Iwz)) / Iy
    out[11] = (tauz - (wp * Iwy - wq * Iwx)) / Iz
    for i in range(4):
        out[12 + i] = (omd[i] - x[12 + i]) / km


def _advance_scalar(k0, k1, dt, x, par, Minv, wmax2, U, omd, roll_d, pitch_d, refp, b, a, z, gains, lat,
                    dline, dpos, delay, att_every, gyro_every, dist, force, has_force, rec_every, rec, state_every,
                    states, scratch, integ, istate, limit, mixk, mixp, mixf, shp, tht, wt, nsec, S, M):
    n = x.shape[0]
    h = 0.5 * dt
    d6 = dt / 6.0
    for r in range(n):               # rows are independent between two position ticks
        xr = x[r]
        pr = par[r]
        k1_ = scratch[r, 0]
        k2_ = scratch[r, 1]
        k3_ = scratch[r, 2]
        k4_ = scratch[r, 3]
        xt = scratch[r, 4]
        trig0 = scratch[r, 5, :6]
        trig = scratch[r, 5, 6:12]
        # the next step of each periodic event (a counter, not a division per step)
        ge, ae = gyro_every[r], att_every[r]
        next_gyro = -(-k0 // ge) * ge if ge > 0 else k1
        next_att = -(-k0 // ae) * ae
        next_rec = -(-k0 // rec_every) * rec_every
        next_state = -(-k0 // state_every) * state_every if state_every > 0 else k1
        for k in range(k0, k1):
            if k == next_gyro:
                next_gyro += ge
                for ax in range(2):
                    rate = xr[9 + ax]
                    lat[r, ax, 0] = _filt(b, a, z, r, ax, 0, rate, nsec, S, M)
                    lat[r, ax, 1] = _filt(b, a, z, r, ax, 1, rate, nsec, S, M)
            if k == next_att:
                next_att += ae
                for ax in range(2):
                    ref = roll_d[r] if ax == 0 else pitch_d[r]
                    g = gains[r, ax]
                    sp_ = _filt(b, a, z, r, ax, 2, ref, nsec, S, M)
                    if shp[r, ax, 0] > 0.5:
                        rr = _shaped_scalar(sp_, xr[6 + ax], shp[r, ax], tht[r], wt[r], ax)
                    else:
                        rr = _filt(b, a, z, r, ax, 3, sp_, nsec, S, M) - g[0] * xr[6 + ax]
                    tf = _filt(b, a, z, r, ax, 4, rr, nsec, S, M)
                    e = _filt(b, a, z, r, ax, 5, tf - lat[r, ax, 0], nsec, S, M)
                    I = istate[r, ax]
                    if limit[r] < 0.5 or (I > 0.0 and e < 0.0) or (I < 0.0 and e > 0.0):
                        im = integ[r, ax, 1]
                        I = min(max(I + e * integ[r, ax, 0], -im), im)
                        istate[r, ax] = I
                    u = (_filt(b, a, z, r, ax, 6, e, nsec, S, M) + I) + g[1] * tf + g[2] * lat[r, ax, 1]
                    D = delay[r]
                    if D > 0:
                        j = dpos[r]
                        out = dline[r, ax, j]
                        dline[r, ax, j] = u
                        u = out
                    U[r, 1 + ax] = g[3] * u
                if delay[r] > 0:
                    dpos[r] = (dpos[r] + 1) % delay[r]
                U[r, 3] = pr[6] * (YAW_KP * (0.0 - xr[8]) - YAW_KD * xr[11])
                if mixk[r] == 1:
                    limit[r] = _ap_mix(U[r, 0], U[r, 1], U[r, 2], U[r, 3], mixp[r], mixf[r], omd[r])
                    for i in range(4):
                        omd[r, i] = math.sqrt(omd[r, i])
                else:
                    for i in range(4):
                        v = ((Minv[r, i, 0] * U[r, 0] + Minv[r, i, 1] * U[r, 1]) + Minv[r, i, 2] * U[r, 2]) \
                            + Minv[r, i, 3] * U[r, 3]
                        omd[r, i] = math.sqrt(min(max(v, 0.0), wmax2))
            om = omd[r]
            tx, ty, tz = dist[k, 0], dist[k, 1], dist[k, 2]
            fx, fy, fz = force[k, 0], force[k, 1], force[k, 2]
            for j in range(3):
                trig0[2 * j] = math.sin(xr[6 + j])
                trig0[2 * j + 1] = math.cos(xr[6 + j])
            _deriv(pr, xr, om, tx, ty, tz, fx, fy, fz, has_force, k1_, trig0)
            for i in range(16):
                xt[i] = xr[i] + h * k1_[i]
            for j in range(3):
                trig[2 * j], trig[2 * j + 1] = _sincos_step(trig0[2 * j], trig0[2 * j + 1], h * k1_[6 + j], xt[6 + j])
            _deriv(pr, xt, om, tx, ty, tz, fx, fy, fz, has_force, k2_, trig)
            for i in range(16):
                xt[i] = xr[i] + h * k2_[i]
            for j in range(3):
                trig[2 * j], trig[2 * j + 1] = _sincos_step(trig0[2 * j], trig0[2 * j + 1], h * k2_[6 + j], xt[6 + j])
            _deriv(pr, xt, om, tx, ty, tz, fx, fy, fz, has_force, k3_, trig)
            for i in range(16):
                xt[i] = xr[i] + dt * k3_[i]
            for j in range(3):
                trig[2 * j], trig[2 * j + 1] = _sincos_step(trig0[2 * j], trig0[2 * j + 1], dt * k3_[6 + j], xt[6 + j])
            _deriv(pr, xt, om, tx, ty, tz, fx, fy, fz, has_force, k4_, trig)
            for i in range(16):
                xr[i] = xr[i] + d6 * (((k1_[i] + 2 * k2_[i]) + 2 * k3_[i]) + k4_[i])
            if k == next_rec:
                next_rec += rec_every
                j = k // rec_every
                rec[0, r, j], rec[1, r, j], rec[2, r, j] = xr[0], xr[1], xr[2]
                rec[3, r, j], rec[4, r, j], rec[5, r, j] = refp[r, 0], refp[r, 1], refp[r, 2]
                rec[6, r, j], rec[7, r, j], rec[8, r, j] = xr[6], xr[7], xr[8]
                rec[9, r, j], rec[10, r, j] = roll_d[r], pitch_d[r]
                for i in range(4):
                    rec[11 + i, r, j] = U[r, i]
            if k == next_state:
                next_state += state_every
                j = k // state_every
                for i in range(16):
                    states[r, j, i] = xr[i]


# ---------------------------------------------------------------- the same kernel, vectorized over rows (numpy)

def _sqrt_ctrl(error, p, limit, dt):
    """:func:`qft.stack.stepper.sqrt_controller` for one value (the same operations)."""
    if limit > 0.0:
        ld = limit / (p * p)
        if error > ld:
            rate = math.sqrt(max(2.0 * limit * (error - ld / 2.0), 0.0))
        elif error < -ld:
            rate = -math.sqrt(max(2.0 * limit * (-error - ld / 2.0), 0.0))
        else:
            rate = error * p
    else:
        rate = error * p
    if dt > 0.0:
        bound = abs(error) / dt
        rate = min(max(rate, -bound), bound)
    return rate


def _shaped_scalar(sp_, theta, sh, tht, wt, ax):
    """The shaping's rate command for one row and axis (``tht``, ``wt`` the row's targets, updated).

    Both kernels run it (compiled in the scalar one); :meth:`qft.stack.stepper.FirmwareStepper._shaped`
    is the reference loop's form of the same laws.
    """
    tc, acc, dtl = sh[1], sh[2], sh[5]
    if tc > 0.0:
        w = _sqrt_ctrl(sp_ - tht[ax], 1.0 / max(tc, 0.01), acc, dtl)
        if acc > 0.0:
            dv = acc * dtl
            w = min(max(w, wt[ax] - dv), wt[ax] + dv)
        wt[ax] = w
        tgt = tht[ax]
        tht[ax] = tgt + w * dtl
    else:
        tgt, w = sp_, 0.0
    return _sqrt_ctrl(tgt - theta, sh[3], sh[4], dtl) + w


def _filt_rows(b, a, z, x):
    """:func:`_filt` for rows at once: ``b, a: (n, S, M + 1)``, ``z: (n, S, M)``, ``x: (n,)``."""
    M = z.shape[2]
    for s in range(b.shape[1]):
        y = b[:, s, 0] * x + (z[:, s, 0] if M > 0 else 0.0)
        for i in range(M - 1):
            z[:, s, i] = b[:, s, i + 1] * x - a[:, s, i + 1] * y + z[:, s, i + 1]
        if M > 0:
            z[:, s, M - 1] = b[:, s, M] * x - a[:, s, M] * y
        x = y
    return x


def _deriv_rows(p, x, omd, d, f, has_force):
    m, l, kT, kQ, Ix, Iy, Iz, km = (p[:, i] for i in range(8))
    phi, theta, psi = x[:, 6], x[:, 7], x[:, 8]
    wp, wq, wr = x[:, 9], x[:, 10], x[:, 11]
    T = kT[:, None] * x[:, 12:16] ** 2
    Q = kQ[:, None] * x[:, 12:16] ** 2
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    thrust = (((T[:, 0] + T[:, 1]) + T[:, 2]) + T[:, 3]) / m
    out = np.empty_like(x)
    out[:, 0:3] = x[:, 3:6]
    out[:, 3] = (cp * st + ct * sf * sp) * thrust
    out[:, 4] = (sp * st - cp * ct * sf) * thrust
    out[:, 5] = (cf * ct) * thrust - G
    if has_force:
        out[:, 3:6] += f[None, :] / m[:, None]
    taux = l * (T[:, 1] - T[:, 3]) + d[0]
    tauy = l * (T[:, 2] - T[:, 0]) + d[1]
    tauz = -Q[:, 0] + Q[:, 1] - Q[:, 2] + Q[:, 3] + d[2]
    Iwx, Iwy, Iwz = Ix * wp, Iy * wq, Iz * wr
    det = cf * (ct * ct + st * st)
    psid = (ct * wr - st * wp) / det
    out[:, 6] = (cf * ct * wp + cf * st * wr) / det
    out[:, 7] = wq - sf * psid
    out[:, 8] = psid
    out[:, 9] = (taux - (wq * Iwz - wr * Iwy)) / Ix
    out[:, 10] = (tauy - (wr * Iwx - wp * Iwz)) / Iy
    out[:, 11] = (tauz - (wp * Iwy - wq * Iwx)) / Iz
    out[:, 12:16] = (omd - x[:, 12:16]) / km[:, None]
    return out


def advance_numpy(k0, k1, dt, x, par, Minv, wmax2, U, omd, roll_d, pitch_d, refp, b, a, z, gains, lat,
                  dline, dpos, delay, att_every, gyro_every, dist, force, has_force, rec_every, rec, state_every,
                  states, scratch, integ, istate, limit, mixk, mixp, mixf, shp, tht, wt):
    """:func:`advance` in numpy, vectorized over rows (the fallback without numba; same arguments)."""
    h, d6 = 0.5 * dt, dt / 6.0
    for k in range(k0, k1):
        gy = np.flatnonzero((gyro_every > 0) & (k % np.maximum(gyro_every, 1) == 0))
        if gy.size:
            for ax in range(2):
                rate = x[gy, 9 + ax]
                for slot in (RATE, ACCEL):
                    zz = z[gy, ax, slot]
                    lat[gy, ax, slot] = _filt_rows(b[gy, ax, slot], a[gy, ax, slot], zz, rate)
                    z[gy, ax, slot] = zz
        tk = np.flatnonzero(k % att_every == 0)
        if tk.size:
            for ax in range(2):
                ref = (roll_d if ax == 0 else pitch_d)[tk]
                g = gains[tk, ax]

                def run(slot, sig, tk=tk, ax=ax):
                    zz = z[tk, ax, slot]
                    y = _filt_rows(b[tk, ax, slot], a[tk, ax, slot], zz, sig)
                    z[tk, ax, slot] = zz
                    return y
                sp_ = run(SETPOINT, ref)
                rr = run(SHAPER, sp_) - g[:, 0] * x[tk, 6 + ax]
                on = shp[tk, ax, 0] > 0.5
                if on.any():
                    rr = rr.copy()
                    for j in np.flatnonzero(on):       # the square-root laws, row by row (as the compiled kernel)
                        r_ = tk[j]
                        rr[j] = _shaped_scalar(sp_[j], x[r_, 6 + ax], shp[r_, ax], tht[r_], wt[r_], ax)
                tf = run(TARGET, rr)
                e = run(ERROR, tf - lat[tk, ax, 0])
                I0 = istate[tk, ax]
                grow = (limit[tk] < 0.5) | ((I0 > 0.0) & (e < 0.0)) | ((I0 < 0.0) & (e > 0.0))
                im = integ[tk, ax, 1]
                I = np.where(grow, np.minimum(np.maximum(I0 + e * integ[tk, ax, 0], -im), im), I0)
                istate[tk, ax] = I
                u = (run(REST, e) + I) + g[:, 1] * tf + g[:, 2] * lat[tk, ax, 1]
                dl = tk[delay[tk] > 0]
                if dl.size:
                    sel = delay[tk] > 0
                    out = dline[dl, ax, dpos[dl]].copy()
                    dline[dl, ax, dpos[dl]] = u[sel]
                    u = u.copy()
                    u[sel] = out
                U[tk, 1 + ax] = g[:, 3] * u
            dl = tk[delay[tk] > 0]
            dpos[dl] = (dpos[dl] + 1) % delay[dl]
            U[tk, 3] = par[tk, 6] * (YAW_KP * (0.0 - x[tk, 8]) - YAW_KD * x[tk, 11])
            Mi, Ut = Minv[tk], U[tk]
            v = ((Mi[:, :, 0] * Ut[:, 0, None] + Mi[:, :, 1] * Ut[:, 1, None]) + Mi[:, :, 2] * Ut[:, 2, None]) \
                + Mi[:, :, 3] * Ut[:, 3, None]
            omd[tk] = np.sqrt(np.minimum(np.maximum(v, 0.0), wmax2))
            ap = tk[mixk[tk] == 1]
            if ap.size:
                omd[ap], lim = ardupilot_mix_rows(U, mixp, mixf, ap)
                limit[ap] = lim.astype(float)
        d, f = dist[k], force[k]
        k1_ = _deriv_rows(par, x, omd, d, f, has_force)
        k2_ = _deriv_rows(par, x + h * k1_, omd, d, f, has_force)
        k3_ = _deriv_rows(par, x + h * k2_, omd, d, f, has_force)
        k4_ = _deriv_rows(par, x + dt * k3_, omd, d, f, has_force)
        x[:] = x + d6 * (((k1_ + 2 * k2_) + 2 * k3_) + k4_)
        if k % rec_every == 0:
            j = k // rec_every
            rec[0:3, :, j] = x[:, 0:3].T
            rec[3:6, :, j] = refp.T
            rec[6:9, :, j] = x[:, 6:9].T
            rec[9, :, j], rec[10, :, j] = roll_d, pitch_d
            rec[11:15, :, j] = U.T
        if state_every > 0 and k % state_every == 0:
            states[:, k // state_every] = x


# ---------------------------------------------------------------- the fuzzy controller's centre of area

def _fuzzy_scalar(error, rate, es, rs, y, sets, shapes, span, rules, out):
    n_e, n_r = 5, 3
    ce = np.empty(n_e)
    me = np.empty(n_e)
    mr = np.empty(n_r)
    per = np.empty(5)
    for j in range(error.shape[0]):
        e, d = error[j], rate[j]
        for i in range(n_e):
            c = es * (i - (n_e - 1) / 2)
            ce[i] = c
            me[i] = min(max(1.0 - abs(e - c) / es, 0.0), 1.0)
        if e <= ce[0]:
            me[0] = 1.0
        if e >= ce[n_e - 1]:
            me[n_e - 1] = 1.0
        c0 = rs * (0 - (n_r - 1) / 2)
        c2 = rs * (n_r - 1 - (n_r - 1) / 2)
        for i in range(n_r):
            c = rs * (i - (n_r - 1) / 2)
            mr[i] = min(max(1.0 - abs(d - c) / rs, 0.0), 1.0)
        if d <= c0:
            mr[0] = 1.0
        if d >= c2:
            mr[n_r - 1] = 1.0
        for s in range(5):
            per[s] = 0.0
        for i in range(n_r):
            for q in range(n_e):
                w = min(mr[i], me[q])
                s = rules[i, q]
                if w > per[s]:
                    per[s] = w
        # only the grid points where a firing output set is nonzero: elsewhere every term is 0
        # (adding +-0.0 changes neither sum, so the result is the same bit for bit)
        lo = y.shape[0]
        hi = 0
        for s in range(5):
            if per[s] > 0.0:
                lo = min(lo, span[s, 0])
                hi = max(hi, span[s, 1])
        area = 0.0
        mom = 0.0
        for t in range(lo, hi):
            v = 0.0
            for c in range(sets.shape[1]):     # the (at most two) output sets nonzero at y[t]
                w = min(per[sets[t, c]], shapes[t, c])
                if w > v:
                    v = w
            area += v
            mom += v * y[t]
        out[j] = mom / area if area > 0 else 0.0


def _rules_int():
    from .fuzzy import RULES

    return np.ascontiguousarray(RULES, dtype=np.int64)


_RULES_INT = _rules_int()


def fuzzy_eval_numpy(f, error, rate) -> np.ndarray:
    """The fuzzy controller's crisp output (:meth:`qft.flight.fuzzy.FuzzyPD.__call__`, numpy)."""
    return np.asarray(f(error, rate), dtype=float)


def _fuzzy_tables(f):
    y = np.linspace(-3 * f.output_step, 3 * f.output_step, f.resolution)
    centres = f.output_step * (np.arange(5) - 2)
    shapes = np.clip(1.0 - np.abs(y[:, None] - centres) / f.output_step, 0.0, 1.0)
    # per grid point the output sets whose shape is nonzero there (padded with a zero shape, which
    # cannot raise the max): the same max as over all five sets
    width = max(int((shapes > 0).sum(axis=1).max()), 1)
    sets = np.zeros((y.size, width), dtype=np.int64)
    vals = np.zeros((y.size, width))
    for t in range(y.size):
        nz = np.flatnonzero(shapes[t] > 0)
        sets[t, : nz.size] = nz
        vals[t, : nz.size] = shapes[t, nz]
    # each output set's support on the grid, [first, last + 1) (an empty set: (0, 0))
    span = np.zeros((5, 2), dtype=np.int64)
    for k in range(5):
        nz = np.flatnonzero(shapes[:, k] > 0)
        if nz.size:
            span[k] = nz[0], nz[-1] + 1
    return y, sets, vals, span


_ap_mix = ardupilot_mix

if _numba is not None:
    # the scalar helpers are rebound to their compiled forms, which the compiled kernel then calls
    _ap_mix = _numba.njit(cache=True, nogil=True, inline="always")(ardupilot_mix)
    _sqrt_ctrl = _numba.njit(cache=True, nogil=True, inline="always")(_sqrt_ctrl)
    _shaped_scalar = _numba.njit(cache=True, nogil=True, inline="always")(_shaped_scalar)
    _filt = _numba.njit(cache=True, nogil=True, inline="always")(_filt)
    _deriv = _numba.njit(cache=True, nogil=True, inline="always")(_deriv)
    _sincos_step = _numba.njit(cache=True, nogil=True, inline="always")(_sincos_step)
    _advance_c = _numba.njit(cache=True, nogil=True)(_advance_scalar)
    _fuzzy_c = _numba.njit(cache=True, nogil=True)(_fuzzy_scalar)
else:                                  # pragma: no cover
    _advance_c = _fuzzy_c = None


def fuzzy_eval(f, error, rate, tables=None) -> np.ndarray:
    """Crisp output of the fuzzy controller ``f`` (a :class:`~qft.flight.fuzzy.FuzzyPD`) for arrays ``(n,)``.

    Compiled when numba runs, else :func:`fuzzy_eval_numpy`; the two agree to rounding (the
    centre of area's sums are taken in another order), 1e-12 of the output step in the tests.

    Example
    -------
    >>> from qft.flight.fuzzy import FuzzyPD
    >>> f = FuzzyPD(2.0, 1.0, 10.0)
    >>> out = fuzzy_eval(f, np.array([0.0, 1.0]), np.array([0.5, 0.0]))
    >>> bool(np.allclose(out, f(np.array([0.0, 1.0]), np.array([0.5, 0.0])), atol=1e-12))
    True
    """
    if not _USE["numba"]:
        return fuzzy_eval_numpy(f, error, rate)
    tabs = _fuzzy_tables(f) if tables is None else tables
    e = np.ascontiguousarray(error, dtype=float).reshape(-1)
    d = np.ascontiguousarray(rate, dtype=float).reshape(-1)
    out = np.empty(e.size)
    args = (float(f.error_step), float(f.rate_step), tabs[0], tabs[1], tabs[2], tabs[3], _RULES_INT)
    threads = default_threads()
    if e.size < 512 or threads <= 1:
        _fuzzy_c(e, d, *args, out)
    else:                                  # the rows between threads, as advance does
        edges = np.linspace(0, e.size, threads + 1).astype(int)
        futures = [_pool(threads).submit(_fuzzy_c, e[lo:hi], d[lo:hi], *args, out[lo:hi])
                   for lo, hi in zip(edges[:-1], edges[1:])]
        for fut in futures:
            fut.result()
    return out.reshape(np.shape(error))


class CompiledFuzzy:
    """A :class:`~qft.flight.fuzzy.FuzzyPD` called through :func:`fuzzy_eval` (same results, compiled)."""

    def __init__(self, f):
        self.f = f
        self.tables = _fuzzy_tables(f)

    def __call__(self, error, rate):
        return fuzzy_eval(self.f, error, rate, self.tables)


#: Arguments of the compiled kernel with the row on axis 0 (``rec`` has it on axis 1); the rest are shared.
_ROW_ARGS = frozenset({3, 4, 5, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 28, 29, 30, 31, 32, 33,
                       34, 35, 36, 37, 38, 39})
_REC_ARG = 26


def active_sections(b, a) -> np.ndarray:
    """Per row, axis and filter slot the sections that act, for the compiled kernel; reorders ``b, a`` in place.

    An identity section (``b = a = [1, 0, ...]``) passes its input exactly and keeps zero states, so
    it is moved behind the others and not run; a cascade with a zero section (``b = 0``) outputs 0.

    Parameters
    ----------
    b, a : ndarray, shape (n, 2, 7, S, M + 1)
        As :class:`AttitudeArrays` (rewritten: the acting sections first, in their order).

    Returns
    -------
    ndarray of int, shape (n, 2, 7)
        How many sections to run (-1: the output is 0).
    """
    unit = np.zeros(b.shape[-1])
    unit[0] = 1.0
    ident = np.all(b == unit, axis=-1) & np.all(a == unit, axis=-1)          # (n, 2, 7, S)
    zero = np.all(b == 0.0, axis=-1).any(axis=-1)
    order = np.argsort(ident, axis=-1, kind="stable")                       # acting sections first
    b[...] = np.take_along_axis(b, order[..., None], axis=-2)
    a[...] = np.take_along_axis(a, order[..., None], axis=-2)
    ns = (~ident).sum(axis=-1).astype(np.int64)
    ns[zero] = -1
    return ns


def advance(*args, threads: int = 1, nsec: np.ndarray | None = None) -> None:
    """Advance every row from step ``k0`` to ``k1`` (exclusive): gyro samples, attitude ticks, RK4, records.

    Arguments (in place where they are state): ``k0, k1, dt, x (n, 16), par (n, 8), Minv (n, 4, 4),
    wmax2, U (n, 4), omd (n, 4), roll_d (n,), pitch_d (n,), refp (n, 3), b, a (n, 2, 7, S, M + 1),
    z (n, 2, 7, S, M), gains (n, 2, 4), lat (n, 2, 2), dline (n, 2, D), dpos (n,), delay (n,),
    att_every (n,), gyro_every (n,), dist (steps, 3), force (steps, 3), has_force, rec_every,
    rec (15, n, n_rec), state_every, states (n, n_states, 16)`` (the whole state after every
    ``state_every``-th step; 0: none), ``scratch (n, 6, 16)`` (work space), ``integ (n, 2, 2)``,
    ``istate (n, 2)`` (the integrators), ``limit (n,)`` (the mixer's flag), ``mixk (n,)``, ``mixp (n, 8)``,
    ``mixf (n, 4, 3)`` (:func:`qft.flight.mixer.mixer_parameters`), ``shp (n, 2, 6)``, ``tht, wt (n, 2)``
    (:attr:`AttitudeArrays.shaping` and its targets).  The compiled scalar
    loops when numba runs, else :func:`advance_numpy`.  ``threads > 1`` splits the rows between
    that many threads (the compiled kernel releases the GIL; every row's arithmetic is unchanged).
    ``nsec``: :func:`active_sections` of ``b, a`` (computed, reordering them, when not given; a run
    computes it once).
    """
    if not _USE["numba"]:
        advance_numpy(*args)
        return
    b, a, z = args[12], args[13], args[14]
    if nsec is None:
        nsec = active_sections(b, a)
    n, S, M1 = b.shape[0], b.shape[3], b.shape[4]
    args = args[:12] + (b.reshape(n, -1), a.reshape(n, -1), z.reshape(n, -1)) + args[15:] + (nsec, S, M1 - 1)
    if threads <= 1 or n < 2 * threads:
        _advance_c(*args)
        return
    edges = np.linspace(0, n, threads + 1).astype(int)
    parts = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        parts.append(tuple(v[lo:hi] if i in _ROW_ARGS else v[:, lo:hi] if i == _REC_ARG else v
                           for i, v in enumerate(args)))
    futures = [_pool(threads).submit(_advance_c, *p) for p in parts]
    for f in futures:
        f.result()


_POOLS: dict = {}


def _pool(threads: int):
    from concurrent.futures import ThreadPoolExecutor

    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="qft-flight")
    return _POOLS[threads]


def default_threads() -> int:
    """Threads of a batched run: the processors this process may use (``QFT_THREADS`` overrides)."""
    import os

    env = os.environ.get("QFT_THREADS", "")
    if env.strip():
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"QFT_THREADS: expected a whole number of threads, got {env!r}") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                 # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------- the run

@dataclass(frozen=True)
class Group:
    """One configuration of a batched run: its vehicle rows, attitude step, position controller, scenario."""

    vehicle: Vehicle6DOF
    attitude: object
    position: Callable
    scenario: Mapping


def _per_step(fn, steps: int, dt: float) -> np.ndarray:
    out = np.zeros((steps, 3))
    if fn is not None:
        for k in range(steps):
            v = np.asarray(fn(k * dt, 1), dtype=float)
            out[k] = v.reshape(-1, 3)[0]
    return out


def run_batched(groups: Sequence[Group], progress: Callable[[float], None] | None = None,
                dt: float | None = None, progress_every: int = 2000,
                state_every: int = 0, threads: int | None = None) -> list[dict[str, np.ndarray]]:
    """Fly every group's cases in one run; histories as :func:`qft.flight.run.run_scenario` returns them.

    Parameters
    ----------
    groups : sequence of Group
        Configurations flown together (each with its own scenario instance: set points keep state).
        Their scenarios share duration, step, altitude, disturbance and wind (the first group's are used).
    progress : callable, optional
        Called with the fraction done, in [0, 1].
    dt : float, optional
        RK4 step (s); default the scenario's ``dt_s`` or :data:`qft.flight.run.RK4_STEP_S`.
    progress_every : int
        Steps between progress reports.
    state_every : int
        Also record the whole state (``"state"``, ``(n_cases, n_states, 16)``) after every this many steps
        (0: not), as :func:`qft.flight.run.run_scenario` does.
    threads : int, optional
        Threads the rows are split between (default :func:`default_threads`; results do not depend on it).

    Returns
    -------
    list of dict
        One history dict per group (arrays ``(n_cases, n_samples)``).
    """
    from .run import POSITION_RATE_HZ, RECORD_PERIOD_S, RK4_STEP_S

    sc0 = groups[0].scenario
    for g in groups:
        if any(k in g.scenario for k in ("sensor", "injection", "log_chirp")):
            raise ValueError("batched flight: the chirp experiment runs in the reference loop (batched=False)")
    dt = float(sc0.get("dt_s", RK4_STEP_S) if dt is None else dt)
    steps = int(round(sc0["duration_s"] / dt))
    pos_every = int(round(1 / (POSITION_RATE_HZ * dt)))
    rec_every = int(round(RECORD_PERIOD_S / dt))
    sizes = [g.vehicle.n for g in groups]
    bounds = np.cumsum([0] + sizes)
    sl = [slice(int(bounds[i]), int(bounds[i + 1])) for i in range(len(groups))]
    n = int(bounds[-1])
    atts = AttitudeArrays.concatenate([attitude_arrays(g.attitude, g.vehicle.n, dt) for g in groups])
    par = np.concatenate([np.column_stack([g.vehicle.m, g.vehicle.l, g.vehicle.kT, g.vehicle.kQ, g.vehicle.I,
                                           g.vehicle.km]) for g in groups])
    wmax = {g.vehicle.omega_max for g in groups}
    if len(wmax) != 1:
        raise ValueError("batched flight: the groups' largest motor speeds differ")
    wmax2 = float(next(iter(wmax))) ** 2
    Minv = np.ascontiguousarray(np.concatenate([np.linalg.inv(g.vehicle.mixer()) for g in groups]))
    mixp, mixf = mixer_parameters(Minv, par[:, 2], par[:, 0], float(next(iter(wmax))), G)
    mixp, mixf = np.ascontiguousarray(mixp), np.ascontiguousarray(mixf)
    istate = np.zeros((n, 2))
    limit = np.zeros(n)
    tht, wt = np.zeros((n, 2)), np.zeros((n, 2))
    x = np.zeros((n, 16))
    x[:, 2] = sc0.get("altitude_m", 5.0)
    x[:, 12:16] = np.sqrt(par[:, 0] * G / (4 * par[:, 2]))[:, None]
    U = np.zeros((n, 4))
    U[:, 0] = par[:, 0] * G
    omd = np.zeros((n, 4))
    roll_d, pitch_d, refp = np.zeros(n), np.zeros(n), np.zeros((n, 3))
    S, M1 = atts.b.shape[3], atts.b.shape[4]
    z = np.zeros((n, 2, _SLOTS, S, M1 - 1))
    lat = np.zeros((n, 2, 2))
    D = max(int(atts.delay.max()), 1)
    dline = np.zeros((n, 2, D))
    dpos = np.zeros(n, dtype=np.int64)
    dist = _per_step(sc0.get("disturbance"), steps, dt)
    wind = sc0.get("wind")
    force = _per_step(wind, steps, dt)
    n_rec = (steps - 1) // rec_every + 1 if steps else 0
    rec = np.zeros((len(REC_KEYS), n, n_rec))
    scratch = np.zeros((n, 6, 16))
    states = np.zeros((n, (steps - 1) // state_every + 1 if state_every > 0 and steps else 1, 16))
    targets = [g.scenario["target"] for g in groups]
    refs = [t(0.0, x[s]) for t, s in zip(targets, sl)]
    args_fixed = (par, Minv, wmax2)
    b_att, a_att = atts.b.copy(), atts.a.copy()
    nsec = active_sections(b_att, a_att)
    threads = default_threads() if threads is None else int(threads)
    next_progress = 0
    for k0 in range(0, steps, pos_every):
        t = k0 * dt
        for i, (g, s) in enumerate(zip(groups, sl)):
            ref = refs[i] = targets[i](t, x[s])
            if ref["mode"] == "position":
                rd, pd, U1 = g.position(x[s], ref)
            else:
                rd, pd = ref["roll_ref"], ref["pitch_ref"]
                U1 = g.position(x[s], ref, altitude_only=True)[2]
            roll_d[s], pitch_d[s], U[s, 0] = rd, pd, U1
            refp[s, 0], refp[s, 1], refp[s, 2] = ref["xd"], ref["yd"], ref["zd"]
        k1 = min(k0 + pos_every, steps)
        advance(k0, k1, dt, x, *args_fixed, U, omd, roll_d, pitch_d, refp, b_att, a_att, z, atts.gains, lat,
                dline, dpos, atts.delay, atts.att_every, atts.gyro_every, dist, force, wind is not None, rec_every,
                rec, int(state_every), states, scratch, atts.integ, istate, limit, atts.mixer, mixp, mixf,
                atts.shaping, tht, wt, threads=threads, nsec=nsec)
        if progress and k1 > next_progress:
            progress(k0 / steps)
            next_progress = (k1 // progress_every + 1) * progress_every
    if progress:
        progress(1.0)
    t_rec = np.arange(n_rec) * rec_every * dt
    out = []
    for s in sl:
        h = {"t": np.broadcast_to(t_rec, (s.stop - s.start, n_rec)).copy()}
        for i, key in enumerate(REC_KEYS):
            h[key] = rec[i, s]
        if state_every > 0:
            h["state"] = states[s]
        out.append(h)
    return out
