"""The fuzzy PD-type position controller of the thesis (section 4.2, Table 3).

Inputs: the position error ``e = X - X_d`` and its rate; five error sets
(NB, NS, ZR, PS, PB), three rate sets (NB, ZR, PB), five output sets.
Premise and implication by ``min``, aggregation by ``max``, centre-of-area
(mean-area) defuzzification on a dense output axis.  Everything is
vectorized over simulation cases.

The membership functions exist only in the thesis's figures; here they are
triangles with shoulders, set by three numbers per controller (error step,
rate step, output step) that a spec chooses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FuzzyPD", "RULES", "memberships"]

#: Table 3: rows rate (NB, ZR, PB), columns error (NB, NS, ZR, PS, PB); values output set
#: index (0 = NB ... 4 = PB).
RULES = np.array([[0, 0, 1, 2, 3],
                  [0, 1, 2, 3, 4],
                  [1, 2, 3, 4, 4]])


def memberships(x, step, n):
    """Degrees of ``x`` (any shape) in ``n`` triangle sets centred at ``step * (k - (n-1)/2)``.

    Neighbouring triangles cross at 0.5; the outer sets are shoulders (1 beyond their centre).
    Returns an array ``x.shape + (n,)``.
    """
    x = np.asarray(x, dtype=float)[..., None]
    centres = step * (np.arange(n) - (n - 1) / 2)
    mu = np.clip(1.0 - np.abs(x - centres) / step, 0.0, 1.0)
    mu[..., 0] = np.where(x[..., 0] <= centres[0], 1.0, mu[..., 0])
    mu[..., -1] = np.where(x[..., 0] >= centres[-1], 1.0, mu[..., -1])
    return mu


@dataclass(frozen=True)
class FuzzyPD:
    """One axis: ``error_step`` (m), ``rate_step`` (m/s), ``output_step`` (output units)."""

    error_step: float
    rate_step: float
    output_step: float
    resolution: int = 241

    def rule_strengths(self, error, rate):
        """``(n, 3, 5)`` firing strengths (min of the premises) of every rule."""
        me = memberships(error, self.error_step, 5)
        mr = memberships(rate, self.rate_step, 3)
        return np.minimum(mr[..., :, None], me[..., None, :])

    def __call__(self, error, rate):
        """Crisp output for arrays of errors and rates (centre of area)."""
        w = self.rule_strengths(error, rate)                       # (..., 3, 5)
        # strength per output set: max over the rules concluding it
        per_set = np.zeros(w.shape[:-2] + (5,))
        for k in range(5):
            per_set[..., k] = np.where(RULES == k, w, 0.0).max(axis=(-2, -1))
        # output sets are plain triangles (no shoulders): the output saturates at +-2 steps
        y = np.linspace(-3 * self.output_step, 3 * self.output_step, self.resolution)
        centres = self.output_step * (np.arange(5) - 2)
        shapes = np.clip(1.0 - np.abs(y[:, None] - centres) / self.output_step, 0.0, 1.0)   # (res, 5)
        implied = np.minimum(per_set[..., None, :], shapes).max(axis=-1)   # (..., res)
        area = implied.sum(axis=-1)
        return np.where(area > 0, (implied * y).sum(axis=-1) / np.where(area > 0, area, 1.0), 0.0)
