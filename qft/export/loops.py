"""The sampled-data and firmware-cascade loops of an exported design (:class:`qft.loop.Loop` forms)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ExportError
from ..loop import PADE_ORDER, Loop
from ..report import Stability, UnstablePlant

__all__ = ["SampledDataLoop", "CascadeLoop", "zoh", "SAMPLED_STABILITY_TOL"]

#: A sampled-data closed-loop pole counts as stable when |z| < 1 - this
#: (eigenvalue noise of the state-space loop is ~1e-12).
SAMPLED_STABILITY_TOL = 1e-9


def zoh(omega, dt):
    """Zero-order hold response (1 - e^{-j w T})/(j w T): sinc magnitude, half-sample delay."""
    x = np.asarray(omega, dtype=float) * dt
    return np.exp(-0.5j * x) * np.sinc(x / (2 * math.pi))


def _plant_ss(plant, i, with_rate=False):
    """Plant ``i`` as a state-space model; outputs ``[y]`` or ``[y, s y]`` (a dead time by Pade)."""
    import control

    r = plant.rational(i)
    num, den = r.num, r.den
    if r.delay:
        pn, pd = control.pade(r.delay, PADE_ORDER)
        num, den = np.polymul(num, pn), np.polymul(den, pd)
    sys = control.ss(control.tf(num, den))
    if not with_rate:
        return sys
    if np.any(sys.D != 0):
        raise ExportError("a plant with direct feedthrough has no measurable rate output")
    # s C (sI - A)^-1 B = C B + C A (sI - A)^-1 B
    return control.ss(sys.A, sys.B, np.vstack([sys.C, sys.C @ sys.A]), np.vstack([sys.D, sys.C @ sys.B]))


def _sampled_stability(plant, dt, K, with_rate=False, label=""):
    """Closed-loop poles of the sampled-data loop for every plant.

    ``K`` is the discrete controller in state space, acting on the sampled
    angle (and, ``with_rate``, on the sampled rate: inputs ``[y, s y]``); the
    plant is discretized with a zero-order hold and the loop closed in state
    space, so that no polynomial products blur the poles at z = 1.
    """
    import control

    unstable, nominal_stable, worst = [], True, 0.0
    for i in range(plant.n_plants):
        Pd = control.sample_system(_plant_ss(plant, i, with_rate=with_rate), dt, "zoh")
        poles = control.feedback(Pd, K).poles()
        mag = float(np.abs(poles).max()) if poles.size else 0.0
        worst = max(worst, mag)
        if not mag < 1.0 - SAMPLED_STABILITY_TOL:
            unstable.append(UnstablePlant(plant.parameters_of(i), math.log(max(mag, 1e-300)) / dt, mag))
            nominal_stable &= i != 0
    return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants,
                     math.log(max(worst, 1e-300)) / dt,
                     f"eigenvalues of the sampled-data loop {label}(plant by zero-order hold, |z| < 1)", worst)


def _lpf(fc_hz, dt):
    """Discrete first-order low-pass of the firmware, alpha = dt/(dt + 1/(2 pi fc))."""
    import control

    alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc_hz))
    return control.tf([alpha, 0.0], [1.0, alpha - 1.0], dt)


def _eval(tf, z):
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    return np.polyval(num, z) / np.polyval(den, z)


class SampledDataLoop(Loop):
    """The sampled-data loop of a discrete controller (and discrete prefilter).

    Frequency response ``C(e^{j w T}) H_zoh(j w)``; stability from the poles
    of the discrete loop with the zero-order-hold plant.
    """

    kind = "sampled-data"

    def __init__(self, controller, prefilter=None, label="discrete controller"):
        self.controller, self.prefilter, self.dt = controller, prefilter, controller.dt
        self.description = f"{label} at {1 / controller.dt:g} Hz (with zero-order hold)"
        self.prefilter_text = None if prefilter is None else f"discrete prefilter at {1 / prefilter.dt:g} Hz"

    def controller_response(self, omega):
        omega = np.asarray(omega, dtype=float)
        return self.controller.freqresp(omega) * zoh(omega, self.dt)

    def prefilter_response(self, omega):
        return None if self.prefilter is None else self.prefilter.freqresp(omega)

    def stability(self, plant):
        import control

        d = self.controller
        return _sampled_stability(plant, self.dt, control.ss(control.tf(d.num, d.den, d.dt)))


class CascadeLoop(Loop):
    """The loop the firmware runs: angle P x rate PID with its discrete I, filtered D and loop rate.

    ArduPilot (AC_PID): rate error ``e = LPF_T(Ka e_angle) - q``, output
    ``Kp e + Ki T/(1 - z^-1) e + Kd LPF_D (1 - z^-1)/T e`` (D on the rate error).
    PX4 (mc_rate_control): ``e = Ka e_angle - q``, output
    ``Kp e + Ki T z^-1/(1 - z^-1) e - Kd LPF_D (1 - z^-1)/T q`` (D on the measured rate).
    The gyro rate ``q`` is the measured ``s theta``; the output is torque
    ``torque_full_scale_nm`` times the normalized command, held by a ZOH.
    The reference path is taken to be the feedback path's (a 1-DOF view of
    the cascade with the prefilter in front), as the factorization assumes;
    ``prefilter`` is the continuous prefilter expression (the stacks have no
    prefilter parameter: it is applied to the setpoint as exported).
    """

    kind = "firmware cascade"

    def __init__(self, cascade, stack, dt, torque_full_scale_nm, d_filter_hz, target_filter_hz=None, prefilter=None):
        import control

        n = cascade.normalized(torque_full_scale_nm)
        zinv = control.tf([1.0], [1.0, 0.0], dt)
        integ = control.tf([n["Ki"] * dt, 0.0], [1.0, -1.0], dt)             # Ki T/(1 - z^-1)
        diff = control.tf([1.0, -1.0], [dt, 0.0], dt) * _lpf(d_filter_hz, dt)  # (1 - z^-1)/T LPF
        tau = torque_full_scale_nm
        total = control.ss([], [], [], [[1.0, 1.0]], dt)
        if stack == "ardupilot":
            pid = n["Kp"] + integ + n["Kd"] * diff
            target = _lpf(target_filter_hz, dt) if target_filter_hz else control.tf([1.0], [1.0], dt)
            theta_part = tau * n["Ka"] * target * pid
            rate_part = tau * pid
            # one integrator acting on the rate error: u = tau PID (Ka T theta + q)
            rate_error = total * control.append(control.ss(n["Ka"] * target), control.ss(control.tf([1.0], [1.0], dt)))
            K = tau * control.ss(pid) * rate_error
        elif stack == "px4":
            pi = n["Kp"] + integ * zinv
            theta_part = tau * n["Ka"] * pi
            rate_part = tau * (pi + n["Kd"] * diff)
            rate_error = control.ss([], [], [], [[n["Ka"], 1.0]], dt)
            only_rate = control.ss([], [], [], [[0.0, 1.0]], dt)
            K = tau * (control.ss(pi) * rate_error + control.ss(n["Kd"] * diff) * only_rate)
        else:
            raise ValueError(stack)

        self.stack, self.dt, self.K = stack, dt, K
        self.theta_part, self.rate_part = theta_part, rate_part
        self.prefilter = prefilter
        self.prefilter_text = None if prefilter is None else str(prefilter)
        self.kind = f"{stack} cascade"
        self.description = (f"{stack} cascade at {1 / dt:g} Hz (Ka={n['Ka']:.6g}, Kp={n['Kp']:.6g}, "
                            f"Ki={n['Ki']:.6g}, Kd={n['Kd']:.6g}, D filter {d_filter_hz:g} Hz)")

    def controller_response(self, omega):
        omega = np.asarray(omega, dtype=float)
        z = np.exp(1j * omega * self.dt)
        return (_eval(self.theta_part, z) + _eval(self.rate_part, z) * 1j * omega) * zoh(omega, self.dt)

    def prefilter_response(self, omega):
        return None if self.prefilter is None else self.prefilter.freqresp(omega)

    def stability(self, plant):
        return _sampled_stability(plant, self.dt, self.K, with_rate=True, label=f"with the {self.stack} cascade ")
