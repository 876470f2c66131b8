"""Realization of an improper controller, and the vehicle block.

A QFT controller such as eq. 20 (PIDD^2, relative degree -2) cannot run as
written; the ``realization`` block of a spec adds a roll-off, and every check
is then made on the realized controller ``C(s) R(s)``.

The ``vehicle`` block of a spec is a :class:`qft.vehicle.Vehicle` (one
description for the export and the flight simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .expr import Expression

__all__ = ["Realization", "ROLLOFFS"]

ROLLOFFS = ("double_pole", "butterworth2", "first_order", "none")


@dataclass(frozen=True)
class Realization:
    """Roll-off ``R(s)`` at ``wf_rad_s`` multiplying the ideal controller.

    Parameters
    ----------
    rolloff : str
        One of :data:`ROLLOFFS`: ``double_pole`` ``1/(s/wf + 1)^2``,
        ``butterworth2`` ``wf^2/(s^2 + sqrt(2) wf s + wf^2)``, ``first_order``
        ``1/(s/wf + 1)`` or ``none`` (default: no roll-off).
    wf_rad_s : float, optional
        Roll-off frequency in rad/s (unused with ``none``).

    Example
    -------
    A first-order roll-off at 100 rad/s is -3.01 dB / -45 deg there:

    >>> r = Realization("first_order", 100.0)
    >>> r.filter_text()
    '1/(s/100.0 + 1)'
    >>> h = complex(Expression.parse(r.filter_text()).freqresp(100.0))
    >>> round(20 * math.log10(abs(h)), 2), round(math.degrees(math.atan2(h.imag, h.real)), 2)
    (-3.01, -45.0)
    """

    rolloff: str = "none"
    wf_rad_s: float | None = None

    def filter_text(self) -> str:
        """The roll-off ``R(s)`` as expression text in ``s`` (``"1"`` for ``none``).

        Returns
        -------
        str
            The filter, ``wf_rad_s`` (rad/s) written with :func:`repr`.

        Example
        -------
        >>> Realization("double_pole", 50.0).filter_text()
        '1/((s/50.0 + 1)^2)'
        """
        w = repr(float(self.wf_rad_s)) if self.wf_rad_s is not None else None
        if self.rolloff == "double_pole":
            return f"1/((s/{w} + 1)^2)"
        if self.rolloff == "butterworth2":
            return f"{w}^2/(s^2 + {math.sqrt(2)!r}*{w}*s + {w}^2)"
        if self.rolloff == "first_order":
            return f"1/(s/{w} + 1)"
        return "1"

    def apply(self, controller: Expression) -> Expression:
        """The realized controller ``C(s) R(s)`` as an :class:`Expression`.

        Parameters
        ----------
        controller : qft.expr.Expression
            The ideal controller ``C(s)``.

        Returns
        -------
        qft.expr.Expression
            ``controller`` itself with ``rolloff="none"``, else the product
            ``(C)*(R)``.

        Example
        -------
        >>> str(Realization("first_order", 10.0).apply(Expression.parse("2*s + 1")))
        '(2*s + 1)*(1/(s/10.0 + 1))'
        """
        if self.rolloff == "none":
            return controller
        return Expression.parse(f"({controller.text})*({self.filter_text()})")

    def to_dict(self) -> dict:
        """The realization as a plain mapping (for the report and export YAML).

        Returns
        -------
        dict
            ``rolloff`` (str), ``wf_rad_s`` (float in rad/s, or None) and
            ``filter`` (the text of :meth:`filter_text`).

        Example
        -------
        >>> Realization().to_dict()
        {'rolloff': 'none', 'wf_rad_s': None, 'filter': '1'}
        """
        return {"rolloff": self.rolloff, "wf_rad_s": self.wf_rad_s, "filter": self.filter_text()}
