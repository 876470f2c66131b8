"""Uncertain plant: an expression in ``s`` and a sampled parameter set.

The plant set is the Cartesian grid of every parameter's sample points plus
the nominal plant, which is always row 0 (and not repeated if the grid holds
it already).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._arrays import readonly
from .expr import Expression

if TYPE_CHECKING:
    from collections.abc import Iterable

    from .expr import Rational

__all__ = ["Parameter", "Plant", "FAST_FREQRESP_MIN"]

#: Plant sets evaluated at this many (plant, frequency) values or more use the
#: batched rational form (:meth:`Plant.freqresp`); smaller ones the expression
#: evaluator (the two agree to rounding).
FAST_FREQRESP_MIN = 200_000


@dataclass(frozen=True)
class Parameter:
    """One uncertain parameter: its nominal value and sample points.

    Parameters
    ----------
    name : str
        The parameter's name in the plant expression.
    nominal : float
        Nominal value (in the parameter's own unit, as the expression uses it).
    lo, hi : float
        Ends of the sampled range (same unit as ``nominal``).
    points : int
        Number of sample points, both ends included (default 1).
    spacing : str
        ``"linear"`` (default) or ``"log"`` (geometric spacing).

    Example
    -------
    >>> Parameter("k", 2.0, 1.0, 4.0, points=3, spacing="log").samples().tolist()
    [1.0, 2.0, 4.0]
    """

    name: str
    nominal: float
    lo: float
    hi: float
    points: int = 1
    spacing: str = "linear"

    def samples(self) -> np.ndarray:
        """The sample points, both ends included (``points`` of them).

        Returns
        -------
        np.ndarray
            Float array ``(points,)`` from ``lo`` to ``hi``, linearly or
            geometrically spaced; ``[nominal]`` when ``lo == hi``, ``[lo]``
            when ``points == 1``.

        Example
        -------
        >>> Parameter("k", 1.0, 0.5, 1.5, points=3).samples().tolist()
        [0.5, 1.0, 1.5]
        """
        if self.points == 1 or self.lo == self.hi:
            return np.array([self.nominal]) if self.lo == self.hi else np.array([self.lo])
        if self.spacing == "log":
            return np.geomspace(self.lo, self.hi, self.points)
        return np.linspace(self.lo, self.hi, self.points)


@dataclass(frozen=True)
class Plant:
    """An uncertain plant ``expression`` over the parameter grid ``values``.

    ``values`` has shape ``(n_plants, n_parameters)``; row 0 is the nominal.

    Parameters
    ----------
    expression : qft.expr.Expression
        The plant as an expression in ``s`` and the parameter names.
    parameters : tuple of Parameter
        The uncertain parameters, in column order of ``values``.
    values : np.ndarray
        Float array ``(n_plants, n_parameters)`` of parameter values; row 0
        is the nominal plant.

    Example
    -------
    A first-order lag ``1/(tau s + 1)`` with ``tau`` = 1 or 2 s:

    >>> p = Plant.from_parameters(Expression.parse("1/(tau*s + 1)"), [Parameter("tau", 1.0, 1.0, 2.0, points=2)])
    >>> p.n_plants
    2
    >>> h = p.freqresp(1.0)[0, 0]        # nominal at omega = 1/tau
    >>> round(float(20 * np.log10(abs(h))), 2), round(float(np.degrees(np.angle(h))), 2)
    (-3.01, -45.0)
    """

    expression: Expression
    parameters: tuple[Parameter, ...]
    values: np.ndarray

    @classmethod
    def from_parameters(cls, expression: Expression, parameters: Iterable[Parameter]) -> Plant:
        """Build the plant set from an expression and :class:`Parameter` list.

        Parameters
        ----------
        expression : qft.expr.Expression
            The plant in ``s`` and the parameter names.
        parameters : iterable of Parameter
            The uncertain parameters.

        Returns
        -------
        Plant
            Values on the Cartesian grid of every parameter's samples, the
            nominal first (not repeated when the grid holds it); one row of
            zero columns without parameters.

        Example
        -------
        >>> p = Plant.from_parameters(Expression.parse("k/s"), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> p.values[:, 0].tolist()
        [2.0, 1.0, 3.0]
        """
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
    def names(self) -> tuple[str, ...]:
        """Parameter names, in column order of :attr:`values`.

        Returns
        -------
        tuple of str
        """
        return tuple(p.name for p in self.parameters)

    @property
    def n_plants(self) -> int:
        """Number of plants in the set (rows of :attr:`values`, the nominal included).

        Returns
        -------
        int
        """
        return self.values.shape[0]

    def env(self, rows: slice | np.ndarray | int = slice(None)) -> dict[str, np.ndarray]:
        """Parameter arrays shaped ``(n, 1)`` for broadcasting against frequencies.

        Parameters
        ----------
        rows : slice, int array or int
            The plants (rows of :attr:`values`) to take; default all.

        Returns
        -------
        dict of str to np.ndarray
            Parameter name -> float array ``(n, 1)`` (``n`` selected plants).

        Example
        -------
        >>> p = Plant.from_parameters(Expression.parse("k/s"), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> p.env()["k"].shape
        (3, 1)
        """
        return {p.name: self.values[rows, i][:, None] for i, p in enumerate(self.parameters)}

    def freqresp(self, omega: float | np.ndarray) -> np.ndarray:
        """All plants at ``omega`` (rad/s): complex array ``(n_plants, n_freqs)``.

        Parameters
        ----------
        omega : float or np.ndarray
            Frequencies in rad/s (a scalar counts as one frequency).

        Returns
        -------
        np.ndarray
            Complex responses ``P(j omega)``, shape ``(n_plants, n_freqs)``,
            a writable copy; row 0 is the nominal.

        Example
        -------
        >>> p = Plant.from_parameters(Expression.parse("k/s"), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> p.freqresp([1.0, 2.0]).shape
        (3, 2)
        >>> complex(p.freqresp(2.0)[0, 0])     # 2/(2j)
        -1j
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.n_plants * omega.size >= FAST_FREQRESP_MIN:
            fast = self._freqresp_rational(omega)
            if fast is not None:
                return fast
        out = self.expression.freqresp(omega[None, :], self.env())
        return np.broadcast_to(out, (self.n_plants, omega.size)).copy()

    def _freqresp_rational(self, omega: np.ndarray) -> np.ndarray | None:
        """``N(jw)/D(jw) e^{-jw tau}`` from the batched rational form (two real matrix products).

        Used for large sets (:data:`FAST_FREQRESP_MIN` values and more): the
        coefficients are those of :meth:`rational`, the powers ``(jw)^k`` are
        formed once for all plants.  None (the expression evaluator is used)
        when there is no batched rational form or a power overflows.
        """
        br = self.batch_rational()
        if br is None:
            return None
        s = 1j * omega
        deg = max(br.num.shape[1], br.den.shape[1]) - 1
        with np.errstate(all="ignore"):
            powers = s[None, :] ** np.arange(deg, -1, -1)[:, None]          # (deg + 1, m)
            if not np.all(np.isfinite(powers)):
                return None

            def poly(c):
                v = powers[deg + 1 - c.shape[1]:]
                c = np.ascontiguousarray(c)              # BLAS products need contiguous operands
                return (c @ np.ascontiguousarray(v.real)) + 1j * (c @ np.ascontiguousarray(v.imag))

            out = poly(br.num) / poly(br.den)
            if np.any(br.delay):
                out *= np.exp(-br.delay[:, None] * s[None, :])
        return out

    def batch_rational(self):
        """Every plant's rational form at once (:func:`qft.batchrational.batch_rational`), or None.

        Returns
        -------
        qft.batchrational.BatchRational or None
            Coefficient arrays ``(n_plants, degree + 1)`` and dead times (s);
            None when the expression needs the per-plant :meth:`rational`.
            Computed once per plant set.
        """
        cache = self.__dict__.get("_batch_rational", False)
        if cache is False:
            from .batchrational import BatchUnsupportedError, batch_rational

            try:
                cache = batch_rational(self.expression, self.values, self.names)
            except BatchUnsupportedError:
                cache = None
            object.__setattr__(self, "_batch_rational", cache)
        return cache

    def parameters_of(self, index: int) -> dict[str, float]:
        """Parameter values of plant ``index`` as a dict.

        Parameters
        ----------
        index : int
            Plant (row) index; 0 is the nominal.

        Returns
        -------
        dict of str to float
            Parameter name -> value (in the parameter's own unit).

        Example
        -------
        >>> p = Plant.from_parameters(Expression.parse("k/s"), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> p.parameters_of(2)
        {'k': 3.0}
        """
        return {n: float(v) for n, v in zip(self.names, self.values[index])}

    def rational(self, index: int) -> Rational:
        """Plant ``index`` as a :class:`qft.expr.Rational`.

        Parameters
        ----------
        index : int
            Plant (row) index; 0 is the nominal.

        Returns
        -------
        qft.expr.Rational
            Numerator and denominator coefficients in ``s`` (highest power
            first) and the dead time in s.

        Example
        -------
        >>> p = Plant.from_parameters(Expression.parse("k/s"), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> r = p.rational(0)
        >>> r.num.tolist(), r.den.tolist()
        ([2.0], [1.0, 0.0])
        """
        return self.expression.rational(self.parameters_of(index))
