"""Uncertain plant: an expression in ``s`` and a sampled parameter set.

The plant set is the Cartesian grid of every parameter's sample points plus
the nominal plant, which is always row 0 (and not repeated if the grid holds
it already).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import readonly
from .expr import Expression

__all__ = ["Parameter", "Plant"]


@dataclass(frozen=True)
class Parameter:
    """One uncertain parameter: its nominal value and sample points."""

    name: str
    nominal: float
    lo: float
    hi: float
    points: int = 1
    spacing: str = "linear"

    def samples(self):
        """The sample points, both ends included (``points`` of them)."""
        if self.points == 1 or self.lo == self.hi:
            return np.array([self.nominal]) if self.lo == self.hi else np.array([self.lo])
        if self.spacing == "log":
            return np.geomspace(self.lo, self.hi, self.points)
        return np.linspace(self.lo, self.hi, self.points)


@dataclass(frozen=True)
class Plant:
    """An uncertain plant ``expression`` over the parameter grid ``values``.

    ``values`` has shape ``(n_plants, n_parameters)``; row 0 is the nominal.
    """

    expression: Expression
    parameters: tuple
    values: np.ndarray

    @classmethod
    def from_parameters(cls, expression, parameters):
        """Build the plant set from an expression and :class:`Parameter` list."""
        parameters = tuple(parameters)
        nominal = np.array([p.nominal for p in parameters], dtype=float)
        if parameters:
            grids = np.meshgrid(*[p.samples() for p in parameters], indexing="ij")
            grid = np.stack([g.ravel() for g in grids], axis=1)
            keep = ~np.all(np.isclose(grid, nominal, rtol=1e-12, atol=0.0), axis=1)
            values = np.vstack([nominal[None, :], grid[keep]])
        else:
            values = np.zeros((1, 0))
        return cls(expression, parameters, readonly(values))

    @property
    def names(self):
        return tuple(p.name for p in self.parameters)

    @property
    def n_plants(self):
        return self.values.shape[0]

    def env(self, rows=slice(None)):
        """Parameter arrays shaped ``(n, 1)`` for broadcasting against frequencies."""
        return {p.name: self.values[rows, i][:, None] for i, p in enumerate(self.parameters)}

    def freqresp(self, omega):
        """All plants at ``omega`` (rad/s): complex array ``(n_plants, n_freqs)``."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        out = self.expression.freqresp(omega[None, :], self.env())
        return np.broadcast_to(out, (self.n_plants, omega.size)).copy()

    def parameters_of(self, index):
        """Parameter values of plant ``index`` as a dict."""
        return {n: float(v) for n, v in zip(self.names, self.values[index])}

    def rational(self, index):
        """Plant ``index`` as a :class:`qft.expr.Rational`."""
        return self.expression.rational(self.parameters_of(index))
