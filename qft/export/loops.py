"""The sampled-data loop of an exported design (a :class:`qft.loop.Loop` form); firmware loops: :mod:`qft.stack`."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ExportError
from ..loop import PADE_ORDER, Loop
from ..report import PlantStability, Stability, UnstablePlant

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..plant import Plant
    from .discretize import Discrete

__all__ = ["SampledDataLoop", "zoh", "SAMPLED_STABILITY_TOL"]

#: A sampled-data closed-loop pole counts as stable when |z| < 1 - this
#: (eigenvalue noise of the state-space loop is ~1e-12).
SAMPLED_STABILITY_TOL = 1e-9


def zoh(omega: ArrayLike, dt: float) -> np.ndarray:
    """Zero-order hold response (1 - e^{-j w T})/(j w T): sinc magnitude, half-sample delay.

    Parameters
    ----------
    omega : array_like of float
        Frequencies in rad/s.
    dt : float
        Sample period ``T`` in s.

    Returns
    -------
    np.ndarray
        Complex response (unit DC gain), the shape of ``omega``.

    Example
    -------
    At the Nyquist frequency ``pi / T`` the hold is ``2/pi`` (-3.92 dB) and
    -90 deg (half a sample):

    >>> h = complex(zoh(np.pi / 0.01, 0.01))
    >>> round(20 * math.log10(abs(h)), 2), round(math.degrees(math.atan2(h.imag, h.real)), 6)
    (-3.92, -90.0)
    """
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

    unstable, nominal_stable, worst, records = [], True, 0.0, []
    for i in range(plant.n_plants):
        Pd = control.sample_system(_plant_ss(plant, i, with_rate=with_rate), dt, "zoh")
        poles = control.feedback(Pd, K).poles()
        mag = float(np.abs(poles).max()) if poles.size else 0.0
        worst = max(worst, mag)
        stable = mag < 1.0 - SAMPLED_STABILITY_TOL
        if not stable:
            unstable.append(UnstablePlant(plant.parameters_of(i), math.log(max(mag, 1e-300)) / dt, mag))
            nominal_stable &= i != 0
        records.append(PlantStability(plant.parameters_of(i), stable, "eigenvalues of the sampled-data loop",
                                      f"max |z| = {mag:.6g}", math.log(max(mag, 1e-300)) / dt))
    return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants,
                     math.log(max(worst, 1e-300)) / dt,
                     f"eigenvalues of the sampled-data loop {label}(plant by zero-order hold, |z| < 1)", worst,
                     plants=tuple(records))


class SampledDataLoop(Loop):
    """The sampled-data loop of a discrete controller (and discrete prefilter).

    Frequency response ``C(e^{j w T}) H_zoh(j w)``; stability from the poles
    of the discrete loop with the zero-order-hold plant.

    Parameters
    ----------
    controller : qft.export.discretize.Discrete
        The discrete controller; its ``dt`` (s) is the loop's sample period.
    prefilter : qft.export.discretize.Discrete, optional
        The discrete prefilter (on the reference, no hold in its response).
    label : str
        Name of the controller in :attr:`description`.

    Example
    -------
    A unit discrete gain at 10 Hz: the loop's controller response is the
    hold alone, and ``1/(s + 1)`` under it is stable (closed-loop pole
    ``z = 2 e^{-0.1} - 1``):

    >>> from qft.expr import Expression
    >>> from qft.export.discretize import Discrete
    >>> from qft.plant import Plant
    >>> loop = SampledDataLoop(Discrete(np.array([1.0]), np.array([1.0]), np.array([[1.0, 0, 0, 1, 0, 0]]), 0.1))
    >>> loop.description
    'discrete controller at 10 Hz (with zero-order hold)'
    >>> bool(np.allclose(loop.controller_response([1.0]), zoh([1.0], 0.1)))
    True
    >>> st = loop.stability(Plant.from_parameters(Expression.parse("1/(s + 1)"), []))
    >>> st.passed, round(st.max_pole_abs, 6), round(2 * math.exp(-0.1) - 1, 6)
    (True, 0.809675, 0.809675)
    """

    kind = "sampled-data"

    def __init__(self, controller: Discrete, prefilter: Discrete | None = None,
                 label: str = "discrete controller") -> None:
        self.controller, self.prefilter, self.dt = controller, prefilter, controller.dt
        self.description = f"{label} at {1 / controller.dt:g} Hz (with zero-order hold)"
        self.prefilter_text = None if prefilter is None else f"discrete prefilter at {1 / prefilter.dt:g} Hz"

    def controller_response(self, omega: np.ndarray) -> np.ndarray:
        """``C(e^{j omega T}) H_zoh(j omega)``: the controller as the plant sees it.

        Parameters
        ----------
        omega : np.ndarray
            Frequencies in rad/s.

        Returns
        -------
        np.ndarray
            Complex response, the shape of ``omega``.
        """
        omega = np.asarray(omega, dtype=float)
        return self.controller.freqresp(omega) * zoh(omega, self.dt)

    def prefilter_response(self, omega: np.ndarray) -> np.ndarray | None:
        """``F(e^{j omega T})`` of the discrete prefilter, or None without one.

        Parameters
        ----------
        omega : np.ndarray
            Frequencies in rad/s.

        Returns
        -------
        np.ndarray or None
            Complex response, the shape of ``omega``.
        """
        return None if self.prefilter is None else self.prefilter.freqresp(omega)

    def stability(self, plant: Plant) -> Stability:
        """Closed-loop poles of the sampled-data loop of every plant (``|z| < 1 - 1e-9``).

        Parameters
        ----------
        plant : qft.plant.Plant
            The plant set; each plant is discretized with a zero-order hold
            (a dead time by a Pade approximant).

        Returns
        -------
        qft.report.Stability
            The verdict; ``max_pole_abs`` the largest ``|z|``, ``max_pole_real``
            its equivalent ``ln|z| / T`` in 1/s.
        """
        import control

        d = self.controller
        return _sampled_stability(plant, self.dt, control.ss(control.tf(d.num, d.den, d.dt)))
