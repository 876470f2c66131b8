"""Plant templates: every plant of the set at every design frequency."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._arrays import readonly

if TYPE_CHECKING:
    from .spec import Problem

__all__ = ["TemplateSet", "compute_templates"]


@dataclass(frozen=True)
class TemplateSet:
    """Plant responses ``values[plant, frequency]`` (complex), nominal at row 0.

    Parameters
    ----------
    omega : np.ndarray
        Frequencies in rad/s, shape ``(n_freqs,)``.
    values : np.ndarray
        Complex plant responses ``P(j omega)``, shape ``(n_plants, n_freqs)``.
    parameter_names : tuple of str
        Names of the uncertain parameters.
    parameter_values : np.ndarray
        Parameter values of each plant, shape ``(n_plants, n_parameters)``.
    nominal_index : int
        Row of the nominal plant (default 0).
    labels : tuple of str, optional
        Names of the rows for a family with explicit members (measured FRD
        files, listed systems); ``templates.csv`` then has a ``member`` column.

    Example
    -------
    A first-order lag ``1/(s + 1)`` at omega = 1/tau = 1 rad/s:

    >>> t = TemplateSet(np.array([1.0]), np.array([[1 / (1j + 1)]]), (), np.zeros((1, 0)))
    >>> round(float(t.mag_db[0, 0]), 2), round(float(t.phase_deg[0, 0]), 2)
    (-3.01, -45.0)
    """

    omega: np.ndarray
    values: np.ndarray
    parameter_names: tuple
    parameter_values: np.ndarray
    nominal_index: int = 0
    labels: tuple[str, ...] | None = None

    @property
    def nominal(self) -> np.ndarray:
        """The nominal plant's responses, complex ``(n_freqs,)``.

        Returns
        -------
        np.ndarray
            ``values[nominal_index]`` (complex, one value per frequency).
        """
        return self.values[self.nominal_index]

    @property
    def mag_db(self) -> np.ndarray:
        """Magnitudes ``20 log10 |P|`` in dB, shape ``(n_plants, n_freqs)``.

        Returns
        -------
        np.ndarray
            Float array of magnitudes in dB.
        """
        return 20.0 * np.log10(np.abs(self.values))

    @property
    def phase_deg(self) -> np.ndarray:
        """Phases unwrapped continuously from the nominal.

        The nominal's phase is unwrapped along frequency and shifted by a
        multiple of 360 deg so that it starts in (-360, 0]; every other plant
        is placed within +-180 deg of the nominal at the same frequency.

        Returns
        -------
        np.ndarray
            Float array of phases in degrees, shape ``(n_plants, n_freqs)``.

        Example
        -------
        An integrator ``1/s`` (-90 deg) and a double integrator at 1 rad/s:

        >>> t = TemplateSet(np.array([1.0]), np.array([[-1j], [-1.0 + 0j]]), (), np.zeros((2, 0)))
        >>> t.phase_deg[:, 0].tolist()
        [-90.0, -180.0]
        """
        nominal = np.unwrap(np.angle(self.nominal))
        nominal = nominal - 2 * np.pi * np.ceil(nominal[0] / (2 * np.pi))
        rel = np.angle(self.values / self.nominal[None, :])
        return np.degrees(nominal[None, :] + rel)

    def table(self) -> tuple[list[str], list[list]]:
        """Rows for ``templates.csv``: omega, parameters, is_nominal, mag_db, phase_deg.

        Returns
        -------
        header : list of str
            ``["omega", <parameter names>, "is_nominal", "mag_db", "phase_deg"]``
            (``member`` after the parameter names when :attr:`labels` is given).
        rows : list of list
            One row per (frequency, plant), frequency major: omega in rad/s,
            the parameter values, 1 for the nominal else 0, the magnitude in
            dB and the phase in degrees.

        Example
        -------
        >>> t = TemplateSet(np.array([1.0]), np.array([[1 / (1j + 1)]]), ("tau",), np.array([[1.0]]))
        >>> header, rows = t.table()
        >>> header
        ['omega', 'tau', 'is_nominal', 'mag_db', 'phase_deg']
        >>> [round(float(x), 2) for x in rows[0]]
        [1.0, 1.0, 1.0, -3.01, -45.0]
        """
        mag, ph = self.mag_db, self.phase_deg
        rows = []
        labels = self.labels
        tag = (lambda i: [labels[i]]) if labels is not None else (lambda i: [])
        for j, w in enumerate(self.omega):
            for i in range(self.values.shape[0]):
                rows.append([w, *self.parameter_values[i], *tag(i), int(i == self.nominal_index), mag[i, j],
                             ph[i, j]])
        header = ["omega", *self.parameter_names, *(["member"] if self.labels is not None else []),
                  "is_nominal", "mag_db", "phase_deg"]
        return header, rows


def compute_templates(problem: Problem, omega: np.ndarray | None = None) -> TemplateSet:
    """Templates of ``problem``'s plant set at ``omega`` (default: design frequencies).

    One vectorized evaluation: parameters ``(n_plants, 1)`` broadcast against
    frequencies ``(n_freqs,)``; explicit members each by their own model, measured
    members (FRD) by interpolation in log omega of dB and unwrapped phase
    (:mod:`qft.frd`; a frequency outside a measured band raises
    :class:`qft.frd.FrdBandError`).

    Parameters
    ----------
    problem : qft.spec.Problem
        The problem whose plant set is evaluated.
    omega : np.ndarray, optional
        Frequencies in rad/s; default ``problem.frequencies``.

    Returns
    -------
    TemplateSet
        Complex responses ``(n_plants, n_freqs)``, nominal at row 0.

    Example
    -------
    >>> from qft.spec import load_spec
    >>> t = compute_templates(load_spec("specs/pitch.yaml"))
    >>> t.values.shape                     # 37 plants, 10 design frequencies
    (37, 10)
    """
    omega = problem.frequencies if omega is None else np.asarray(omega, dtype=float)
    plant = problem.plant
    labels = tuple(plant.label_of(i) for i in range(plant.n_plants)) if plant.members else None
    return TemplateSet(readonly(omega), readonly(plant.freqresp(omega)),
                       plant.names, plant.values, 0, labels)
