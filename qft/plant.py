"""Uncertain plant: an expression in ``s`` and a sampled parameter set, plus explicit members.

The plant set is the Cartesian grid of every parameter's sample points plus
the nominal plant, which is always row 0 (and not repeated if the grid holds
it already).  A family may also hold explicit :class:`Member` rows after the
grid: models (a python-control system, :meth:`Plant.from_systems`,
:meth:`Plant.from_callable`) or measured frequency responses
(:class:`qft.frd.MeasuredResponse`), which have no model: asking a measured
member for its rational form raises :class:`MeasuredPlantError` (bad input,
exit 2), so every consumer that needs a model refuses it by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._arrays import readonly
from .errors import SpecError
from .expr import Expression

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from .expr import Rational
    from .frd import MeasuredResponse

__all__ = ["Parameter", "Plant", "Member", "MeasuredPlantError", "FAST_FREQRESP_MIN"]

#: The expression of a family without a parameter grid (every row an explicit member): never evaluated.
NO_GRID = Expression.parse("1")


class MeasuredPlantError(SpecError):
    """A measured member (FRD) was asked for a model it does not have (its rational form, a time response)."""


@dataclass(frozen=True)
class Member:
    """An explicit member of a plant family, after the parameter grid's rows.

    Parameters
    ----------
    label : str
        How reports name it (``system[2]``, a file name).
    model : qft.expr.Expression or None
        A parameter-free expression in ``s`` (a rational function, at most a
        dead time), or None for a measured member.
    data : qft.frd.MeasuredResponse or None
        The measured response of a measured member (None for a model).
    """

    label: str
    model: Expression | None = None
    data: MeasuredResponse | None = None

    @property
    def measured(self) -> bool:
        return self.data is not None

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
    members: tuple[Member, ...] = ()

    def __post_init__(self):
        if len(self.members) > self.values.shape[0]:
            raise ValueError(f"{len(self.members)} explicit members but only {self.values.shape[0]} rows of values")
        if (self.expression is NO_GRID and len(self.members) < self.values.shape[0]) or \
                (self.values.size and np.isnan(self.values[:self.values.shape[0] - len(self.members)]).any()):
            # a copy that kept the rows but lost the members (Plant(p.expression, p.parameters, p.values))
            raise SpecError("this plant family is a list of explicit members (measured FRD, python-control "
                            "systems, or an implementation: block's sampled-data plants); this command copies the "
                            "family without them and cannot use it")
        for m in self.members:
            if (m.model is None) == (m.data is None):
                raise ValueError(f"member {m.label}: give exactly one of a model and measured data")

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

    @classmethod
    def from_systems(cls, systems: Sequence, io_delay: float | Sequence[float] | None = None, nominal: int = 0,
                     labels: Sequence[str] | None = None) -> Plant:
        """A family from a list of python-control objects, one member each (no parameter grid).

        Parameters
        ----------
        systems : sequence
            Continuous SISO ``control.TransferFunction`` or ``StateSpace``
            objects (models), ``control.FrequencyResponseData`` or
            :class:`qft.frd.MeasuredResponse` objects (measured members).
        io_delay : float or sequence of float, optional
            A dead time in s for every model (one value) or per system; a dead
            time enters only where given (python-control objects carry none).
        nominal : int
            The index of the nominal member (it becomes row 0).
        labels : sequence of str, optional
            Names of the members in reports (default ``system[i]``).

        Returns
        -------
        Plant
            Every member an explicit row; models are exact (coefficients
            written with 17 digits), measured ones interpolated
            (:mod:`qft.frd`).

        Example
        -------
        >>> import control
        >>> p = Plant.from_systems([control.tf([1.0], [1.0, 1.0]), control.tf([1.0], [2.0, 1.0])])
        >>> p.n_plants, p.label_of(1)
        (2, 'system[1]')
        >>> complex(p.freqresp(1.0)[0, 0])          # 1/(j + 1)
        (0.5-0.5j)
        """
        items = list(systems)
        if not items:
            raise SpecError("systems: expected at least one python-control system")
        if labels is not None and len(labels) != len(items):
            raise SpecError(f"labels: {len(labels)} labels for {len(items)} systems")
        delays = _delays(io_delay, len(items))
        if not 0 <= nominal < len(items):
            raise SpecError(f"nominal: expected an index 0 .. {len(items) - 1}, got {nominal}")
        members = [_member(sys, labels[i] if labels is not None else f"system[{i}]", delays[i], f"systems[{i}]")
                   for i, sys in enumerate(items)]
        members.insert(0, members.pop(nominal))
        return cls(NO_GRID, (), readonly(np.zeros((len(members), 0))), tuple(members))

    @classmethod
    def from_callable(cls, f: Callable[..., object], parameters: Iterable[Parameter] | Mapping[str, Sequence[float]],
                      io_delay: float | None = None) -> Plant:
        """A family from a callable of the parameters returning a python-control system, over a parameter grid.

        Parameters
        ----------
        f : callable
            ``f(**values)`` (keyword arguments, one per parameter name, floats)
            returns a continuous SISO ``control.TransferFunction`` or ``StateSpace``.
        parameters : iterable of Parameter, or mapping of name to sample values
            :class:`Parameter` objects give the grid of the YAML path (the
            Cartesian grid of the samples, the nominal first); a mapping
            ``{name: [v0, v1, ...]}`` gives the Cartesian grid of the listed
            values with the nominal at each list's first value.
        io_delay : float, optional
            A dead time in s multiplying every member.

        Returns
        -------
        Plant
            The same rows (parameter values, nominal first) as
            :meth:`from_parameters` with the same parameters; each member is
            ``f``'s system at its row.

        Example
        -------
        >>> import control
        >>> p = Plant.from_callable(lambda k: control.tf([k], [1.0, 0.0]), [Parameter("k", 2.0, 1.0, 3.0, points=3)])
        >>> p.values[:, 0].tolist(), complex(p.freqresp(2.0)[0, 0])
        ([2.0, 1.0, 3.0], -1j)
        """
        from collections.abc import Mapping as _Mapping

        if isinstance(parameters, _Mapping):
            params = []
            for name, vals in parameters.items():
                v = np.asarray(vals, dtype=float).ravel()
                if v.size == 0 or not np.all(np.isfinite(v)):
                    raise SpecError(f"parameters.{name}: expected finite sample values")
                params.append((name, v))
            nominal = np.array([v[0] for _, v in params])
            grids = np.meshgrid(*[v for _, v in params], indexing="ij") if params else []
            grid = np.stack([g.ravel() for g in grids], axis=1) if params else np.zeros((1, 0))
            keep = ~np.all(np.isclose(grid, nominal, rtol=1e-12, atol=0.0), axis=1)
            values = np.vstack([nominal[None, :], grid[keep]])
            plist = tuple(Parameter(n, float(v[0]), float(v.min()), float(v.max()), int(np.unique(v).size))
                          for n, v in params)
        else:
            base = cls.from_parameters(Expression.parse("1"), parameters)     # the grid rows only
            values, plist = np.asarray(base.values), base.parameters
        names = [p.name for p in plist]
        members = []
        for row in values:
            kw = {n: float(x) for n, x in zip(names, row)}
            try:
                sys = f(**kw)
            except Exception as exc:       # the user's function: say where it failed
                raise SpecError(f"f({', '.join(f'{k}={v:.6g}' for k, v in kw.items())}) raised "
                                f"{type(exc).__name__}: {exc}") from exc
            label = "f(" + ", ".join(f"{k}={v:.6g}" for k, v in kw.items()) + ")"
            members.append(_member(sys, label, io_delay, label, allow_measured=False))
        return cls(NO_GRID, plist, readonly(np.asarray(values, dtype=float)), tuple(members))

    def with_measured(self, measured: Sequence) -> Plant:
        """This family plus measured members after its rows (NaN parameter values on their rows).

        ``measured``: :class:`qft.frd.MeasuredResponse` or
        ``control.FrequencyResponseData`` objects.  The nominal stays row 0.
        """
        extra = [_member(m, getattr(m, "name", f"frd[{i}]"), None, f"frd[{i}]") for i, m in enumerate(measured)]
        if any(not m.measured for m in extra):
            raise SpecError("measured: expected measured responses (FRD), not models")
        nan_rows = np.full((len(extra), self.values.shape[1]), np.nan)
        return Plant(self.expression, self.parameters, readonly(np.vstack([self.values, nan_rows])),
                     self.members + tuple(extra))

    @property
    def n_grid(self) -> int:
        """Rows evaluated from :attr:`expression` over the parameter grid (the rest are :attr:`members`)."""
        return self.values.shape[0] - len(self.members)

    def member_of(self, index: int) -> Member | None:
        """The explicit member at row ``index``, or None for a grid row."""
        k = index - self.n_grid
        return self.members[k] if k >= 0 else None

    @property
    def measured_rows(self) -> tuple[int, ...]:
        """Rows of the measured members (FRD)."""
        n = self.n_grid
        return tuple(n + k for k, m in enumerate(self.members) if m.measured)

    @property
    def has_measured(self) -> bool:
        return any(m.measured for m in self.members)

    def measured_members(self) -> list[tuple[int, MeasuredResponse]]:
        """``(row, data)`` of every measured member."""
        out = []
        for i in self.measured_rows:
            m = self.member_of(i)
            assert m is not None and m.data is not None
            out.append((i, m.data))
        return out

    def select(self, rows) -> Plant:
        """The family of rows ``rows`` (ascending row indices), grid rows and members alike."""
        rows = np.asarray(rows, dtype=np.intp)
        n = self.n_grid
        members = tuple(self.members[i - n] for i in rows if i >= n)
        return Plant(self.expression, self.parameters, readonly(self.values[rows]), members)

    def model_part(self) -> tuple[Plant, np.ndarray] | None:
        """The family without its measured members and the rows it keeps (None when nothing is left)."""
        if not self.has_measured:
            return self, np.arange(self.n_plants)
        gone = set(self.measured_rows)
        keep = np.array([i for i in range(self.n_plants) if i not in gone], dtype=np.intp)
        if keep.size == 0:
            return None
        return self.select(keep), keep

    def nominal_only(self) -> Plant:
        """The nominal plant (row 0) alone, e.g. to draw the nominal loop without evaluating the family."""
        return self.select([0])

    def band_of(self, index: int) -> tuple[float, float]:
        """The frequencies (rad/s) where row ``index`` is defined: a measured member's band, else ``(0, inf)``."""
        m = self.member_of(index)
        return m.data.band if m is not None and m.data is not None else (0.0, float("inf"))

    def covering(self, omega) -> Plant:
        """The members whose response is defined at every frequency of ``omega`` (models, and measured
        members whose band holds them): the family there."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        rows = [i for i in range(self.n_plants)
                if not ((m := self.member_of(i)) is not None and m.data is not None and m.data.outside(w).any())]
        return self.select(rows)

    def label_of(self, index: int) -> str:
        """How reports name row ``index``: the member's label, or its parameter values."""
        m = self.member_of(index)
        if m is not None and (m.measured or not self.parameters):
            return m.label
        return ", ".join(f"{k}={v:.6g}" for k, v in self.parameters_of(index).items()) or "the plant"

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
        if self.members:
            return self._freqresp_members(omega)
        if self.n_plants * omega.size >= FAST_FREQRESP_MIN:
            fast = self._freqresp_rational(omega)
            if fast is not None:
                return fast
        out = self.expression.freqresp(omega[None, :], self.env())
        return np.broadcast_to(out, (self.n_plants, omega.size)).copy()

    def _freqresp_members(self, omega: np.ndarray) -> np.ndarray:
        """Grid rows from the expression, then each member: its model, or its data by the FRD interpolation rule."""
        out = np.empty((self.n_plants, omega.size), dtype=complex)
        n = self.n_grid
        if n:
            g = self.expression.freqresp(omega[None, :], self.env(slice(0, n)))
            out[:n] = np.broadcast_to(g, (n, omega.size))
        for k, m in enumerate(self.members):
            if m.data is not None:
                out[n + k] = m.data.response(omega, f"plant member {m.label}")
            else:
                assert m.model is not None
                out[n + k] = np.broadcast_to(np.asarray(m.model.freqresp(omega)), (omega.size,))
        return out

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
        if self.members:
            return None            # explicit members: each by its own rational form (measured ones have none)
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
        row = self.values[index]
        if np.any(np.isnan(row)):
            return {}              # a measured member of a parametric family: no parameter values
        return {n: float(v) for n, v in zip(self.names, row)}

    def rows_to_validate(self) -> np.ndarray:
        """The rows whose :meth:`rational` might raise (ascending): the others are proven not to.

        Grid rows by :func:`qft.batchrational.rows_to_validate` (every grid row when it declines),
        and every explicit member.  A spec's validation calls :meth:`rational` on these rows only:
        the first error in row order is the one the walk over every row would meet first.
        """
        n = self.n_grid
        grid = None
        if n and self.expression is not NO_GRID:
            from .batchrational import rows_to_validate

            grid = rows_to_validate(self.expression, self.values[:n], self.names)
        if grid is None:
            grid = np.arange(n)
        return np.r_[grid, np.arange(n, self.n_plants)].astype(np.intp)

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
        m = self.member_of(index)
        if m is None:
            return self.expression.rational(self.parameters_of(index))
        if m.model is None:
            raise MeasuredPlantError(f"plant member {m.label} is a measured frequency response (FRD): it has no "
                                     "model (rational form), which this needs; measured members support "
                                     "templates, bounds and `qft check` (at their measured frequencies)")
        return m.model.rational()


def _delays(io_delay, n: int) -> list[float | None]:
    if io_delay is None:
        return [None] * n
    if np.ndim(io_delay) == 0:
        d = [float(io_delay)] * n
    else:
        d = [float(x) for x in io_delay]
        if len(d) != n:
            raise SpecError(f"io_delay: {len(d)} dead times for {n} systems")
    for x in d:
        if not (np.isfinite(x) and x >= 0):
            raise SpecError(f"io_delay: expected finite dead times >= 0 s, got {x!r}")
    return list(d)


def _member(sys, label: str, delay: float | None, where: str, allow_measured: bool = True) -> Member:
    """One python-control system (or measured response) as a :class:`Member`."""
    from .frd import MeasuredResponse

    if isinstance(sys, MeasuredResponse):
        if not allow_measured:
            raise SpecError(f"{where}: expected a model, got a measured response")
        return Member(sys.name, data=sys)
    import control

    if isinstance(sys, control.FrequencyResponseData):
        if not allow_measured:
            raise SpecError(f"{where}: expected a model, got a control.FrequencyResponseData")
        if delay:
            raise SpecError(f"{where}: a measured response carries its dead time in its phase; give no io_delay")
        return Member(label, data=MeasuredResponse.from_control(sys, label))
    from .interop import expression_of

    e = expression_of(sys, where)
    if delay:
        e = Expression.parse(f"({e})*exp(-{delay:.17g}*s)", allowed_names=())
    return Member(label, model=e)
