"""Plant templates: every plant of the set at every design frequency."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import readonly

__all__ = ["TemplateSet", "compute_templates"]


@dataclass(frozen=True)
class TemplateSet:
    """Plant responses ``values[plant, frequency]`` (complex), nominal at row 0."""

    omega: np.ndarray
    values: np.ndarray
    parameter_names: tuple
    parameter_values: np.ndarray
    nominal_index: int = 0

    @property
    def nominal(self):
        return self.values[self.nominal_index]

    @property
    def mag_db(self):
        return 20.0 * np.log10(np.abs(self.values))

    @property
    def phase_deg(self):
        """Phases unwrapped continuously from the nominal.

        The nominal's phase is unwrapped along frequency and shifted by a
        multiple of 360 deg so that it starts in (-360, 0]; every other plant
        is placed within +-180 deg of the nominal at the same frequency.
        """
        nominal = np.unwrap(np.angle(self.nominal))
        nominal = nominal - 2 * np.pi * np.ceil(nominal[0] / (2 * np.pi))
        rel = np.angle(self.values / self.nominal[None, :])
        return np.degrees(nominal[None, :] + rel)

    def table(self):
        """Rows for ``templates.csv``: omega, parameters, is_nominal, mag_db, phase_deg."""
        mag, ph = self.mag_db, self.phase_deg
        rows = []
        for j, w in enumerate(self.omega):
            for i in range(self.values.shape[0]):
                rows.append([w, *self.parameter_values[i], int(i == self.nominal_index), mag[i, j], ph[i, j]])
        header = ["omega", *self.parameter_names, "is_nominal", "mag_db", "phase_deg"]
        return header, rows


def compute_templates(problem, omega=None):
    """Templates of ``problem``'s plant set at ``omega`` (default: design frequencies).

    One vectorized evaluation: parameters ``(n_plants, 1)`` broadcast against
    frequencies ``(n_freqs,)``.
    """
    omega = problem.frequencies if omega is None else np.asarray(omega, dtype=float)
    plant = problem.plant
    return TemplateSet(readonly(omega), readonly(plant.freqresp(omega)),
                       plant.names, plant.values, 0)
