"""Controller and prefilter elements: the spec language for loop shaping.

A controller (or prefilter) is written either as an expression in ``s`` or
as a list of elements, each a one-key mapping::

    - gain: 0.052                    # or gain: auto (solved exactly by qft design --auto),
                                     # or gain: {auto: [lo, hi]} (solved within [lo, hi]),
                                     # or gain: {auto: [lo, hi], of: high_frequency} (the range bounds
                                     # lim s^r C(s) of the controller, QFTbx's k, instead)
    - integrator: 1                  # s^-n
    - differentiator: 1              # s^n
    - real_zero: 4.25                # (s/w + 1), w in rad/s
    - real_pole: 300                 # 1/(s/w + 1)
    - complex_zero: {wn: 10, zeta: 0.5}    # s^2/wn^2 + 2 zeta s/wn + 1
    - complex_pole: {wn: 10, zeta: 0.5}
    - lead_lag: {zero: 1, pole: 10}  # (s/zero + 1)/(s/pole + 1)
    - notch: {wn: 50, zeta_zero: 0.05, zeta_pole: 0.5}
    - pid: {kp: 1, ki: 0.5, kd: 0.1}
    - pidd2: {k2: 0.05, k1: 1.3, k0: 5.2, ki: 2.6}

Any number may instead be ``{free: [lo, hi]}``: a parameter for automatic
design, searched on a log scale.  Every element but ``gain``, ``pid`` and
``pidd2`` has unit DC (or unit low-frequency) gain, so the ``gain`` element
alone sets the level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .expr import Expression
from .limits import MAX_ELEMENT_VALUE, MAX_EXPONENT, MAX_FREE, MIN_ELEMENT_VALUE, MIN_FREE
from .yamlsafe import short

if TYPE_CHECKING:
    from collections.abc import Sequence

    from .spec import _Collector

__all__ = ["Free", "AutoRange", "AUTO_RANGE_OF", "Element", "Structure", "ELEMENTS", "parse_elements", "is_auto"]

#: element -> (field names; a scalar element has one field, given without a mapping)
ELEMENTS = {
    "gain": ("k",), "integrator": ("n",), "differentiator": ("n",), "real_zero": ("w",), "real_pole": ("w",),
    "complex_zero": ("wn", "zeta"), "complex_pole": ("wn", "zeta"), "lead_lag": ("zero", "pole"),
    "notch": ("wn", "zeta_zero", "zeta_pole"), "pid": ("kp", "ki", "kd"), "pidd2": ("k2", "k1", "k0", "ki"),
}
_POSITIVE = {"w", "wn", "zero", "pole"}
_QUAD = "(s^2/{0}^2 + 2*{%d}*s/{0} + 1)"
#: element -> expression template over its fields
_TEXT = {
    "gain": "{0}", "integrator": "s^-{0}", "differentiator": "s^{0}",
    "real_zero": "(s/{0} + 1)", "real_pole": "1/(s/{0} + 1)",
    "complex_zero": _QUAD % 1, "complex_pole": "1/" + _QUAD % 1,
    "lead_lag": "(s/{0} + 1)/(s/{1} + 1)", "notch": _QUAD % 1 + "/" + _QUAD % 2,
    "pid": "({0} + {1}/s + {2}*s)", "pidd2": "({0}*s^2 + {1}*s + {2} + {3}/s)",
}
_INTEGER = {"n"}


@dataclass(frozen=True)
class Free:
    """A free parameter searched on a log scale in ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : float
        Ends of the search range, ``0 < lo < hi``, in the unit of the field
        it stands for (rad/s for ``w``, ``wn``, ``zero``, ``pole``; a ratio
        for ``zeta``; controller units for gains).

    Example
    -------
    >>> Free(1.0, 100.0)
    Free(lo=1.0, hi=100.0)
    """

    lo: float
    hi: float


AUTO = "auto"


#: What a ``gain: {auto: [lo, hi], of: ...}`` range bounds: the gain element's own value (the
#: DC-normalized gain, default) or the controller's high-frequency gain ``lim s^r C(s)`` (the ``k`` of
#: ``k prod(s + z)/prod(s + p)``, QFTbx's gain box).
AUTO_RANGE_OF = ("gain", "high_frequency")


@dataclass(frozen=True)
class AutoRange:
    """A gain solved by automatic design within ``[lo, hi]`` (``gain: {auto: [lo, hi]}``).

    Parameters
    ----------
    lo, hi : float
        The allowed range, ``0 < lo < hi``, finite (controller units).
    of : str
        What the range bounds (:data:`AUTO_RANGE_OF`): ``"gain"``, the gain
        element's value (the controller's DC-normalized gain, default), or
        ``"high_frequency"``, the magnitude of the controller's high-frequency
        gain ``lim s^r C(s)`` (``r`` its relative degree; the controller as
        written, without a realization roll-off): the ``k`` of the
        zero-pole-gain form ``k prod(s + z_i)/prod(s + p_j)``, which a search
        over the zeros and poles maps to a different gain-element range for
        every shape.

    Example
    -------
    >>> is_auto(AutoRange(0.1, 10.0)), is_auto("auto"), is_auto(2.0)
    (True, True, False)
    >>> AutoRange(1e7, 1e10, "high_frequency").of
    'high_frequency'
    """

    lo: float
    hi: float
    of: str = "gain"


def is_auto(value: Any) -> bool:
    """Whether a field value is a gain left to automatic design (``auto`` or ``{auto: [lo, hi]}``).

    Parameters
    ----------
    value : object
        A field value of an :class:`Element`.

    Returns
    -------
    bool
    """
    return isinstance(value, AutoRange) or (isinstance(value, str) and value == AUTO)


@dataclass(frozen=True)
class Element:
    """One controller element: its kind and its field values.

    Parameters
    ----------
    kind : str
        A key of :data:`ELEMENTS` (``gain``, ``real_zero``, ``lead_lag`` ...).
    values : tuple
        The field values in ``ELEMENTS[kind]`` order: numbers (frequencies
        ``w``, ``wn``, ``zero``, ``pole`` in rad/s, dampings ``zeta`` as
        ratios, integer orders ``n``), :class:`Free`, ``"auto"`` or
        :class:`AutoRange`.

    Example
    -------
    A real pole at 2 rad/s is -3.01 dB / -45 deg at omega = 2 rad/s:

    >>> e = Element("real_pole", (2.0,))
    >>> e.text()
    '1/(s/2.0 + 1)'
    >>> h = complex(Expression.parse(e.text()).freqresp(2.0))
    >>> round(20 * math.log10(abs(h)), 2), round(math.degrees(math.atan2(h.imag, h.real)), 2)
    (-3.01, -45.0)
    """

    kind: str
    values: tuple        # numbers, Free, AUTO or AutoRange, in ELEMENTS[kind] order

    def text(self, values: Sequence[Any] | None = None) -> str:
        """The element as expression text in ``s``.

        Parameters
        ----------
        values : sequence of numbers, optional
            Field values to write instead of :attr:`values` (same order and
            units); an empty or absent sequence uses :attr:`values`.

        Returns
        -------
        str
            Expression text; floats written with :func:`repr`, integers as is.

        Example
        -------
        >>> Element("lead_lag", (1.0, 10.0)).text()
        '(s/1.0 + 1)/(s/10.0 + 1)'
        >>> Element("integrator", (2,)).text()
        's^-2'
        """
        v = [repr(float(x)) if not isinstance(x, int) else str(x) for x in (values or self.values)]
        return _TEXT[self.kind].format(*v)

    def to_yaml(self, values: Sequence[Any] | None = None) -> dict:
        """The element as its spec mapping (the inverse of :func:`parse_elements` for one item).

        Parameters
        ----------
        values : sequence of numbers, optional
            Field values to write instead of :attr:`values`.

        Returns
        -------
        dict
            ``{kind: value}`` for a one-field element, else ``{kind: {field:
            value}}``; integer fields as ``int``, the others as ``float``.

        Example
        -------
        >>> Element("real_zero", (4.25,)).to_yaml()
        {'real_zero': 4.25}
        >>> Element("complex_pole", (10, 0.5)).to_yaml()
        {'complex_pole': {'wn': 10.0, 'zeta': 0.5}}
        """
        vals = values or self.values
        fields = ELEMENTS[self.kind]
        plain = [int(x) if f in _INTEGER else float(x) for f, x in zip(fields, vals)]
        return {self.kind: plain[0] if len(fields) == 1 else dict(zip(fields, plain))}


@dataclass(frozen=True)
class Structure:
    """A product of elements, possibly with free parameters and an ``auto`` gain.

    Parameters
    ----------
    elements : tuple of Element
        The factors, multiplied in order.

    Example
    -------
    >>> st = Structure((Element("gain", ("auto",)), Element("real_zero", (Free(1.0, 10.0),))))
    >>> st.auto_gain, st.is_fixed, len(st.free)
    (True, False, 1)
    >>> str(st.expression((2.0,), 3.0))
    '3.0*(s/2.0 + 1)'
    """

    elements: tuple

    @property
    def free(self) -> list[tuple[int, int, Free]]:
        """``[(element index, field index, Free)]`` in order.

        Returns
        -------
        list of (int, int, Free)
            Every free parameter, in element then field order (the order of
            ``free_values`` in :meth:`instantiate`).
        """
        return [(i, j, v) for i, e in enumerate(self.elements) for j, v in enumerate(e.values)
                if isinstance(v, Free)]

    @property
    def auto_gain(self) -> bool:
        """Whether some ``gain`` element is ``auto`` (solved by automatic design).

        Returns
        -------
        bool
        """
        return any(e.kind == "gain" and is_auto(e.values[0]) for e in self.elements)

    @property
    def gain_range(self) -> tuple[float, float]:
        """The range ``(lo, hi)`` allowed for the ``auto`` gain: the intersection of every ``{auto: [lo, hi]}``
        on the gain element itself (a range ``of: high_frequency`` is :attr:`hf_gain_range`).

        Returns
        -------
        tuple of float
            ``(0, inf)`` for a plain ``auto`` gain (or none); controller units.

        Example
        -------
        >>> Structure((Element("gain", (AutoRange(0.5, 20.0),)),)).gain_range
        (0.5, 20.0)
        >>> Structure((Element("gain", ("auto",)),)).gain_range
        (0.0, inf)
        """
        return self._range("gain")

    @property
    def hf_gain_range(self) -> tuple[float, float]:
        """The range ``(lo, hi)`` allowed for ``|lim s^r C(s)|`` (``gain: {auto: [lo, hi], of: high_frequency}``).

        Returns
        -------
        tuple of float
            ``(0, inf)`` when no range is on the high-frequency gain; controller units.

        Example
        -------
        >>> st = Structure((Element("gain", (AutoRange(1.0, 9.0, "high_frequency"),)),
        ...                 Element("real_zero", (Free(1.0, 10.0),))))
        >>> st.hf_gain_range, st.gain_range
        ((1.0, 9.0), (0.0, inf))
        """
        return self._range("high_frequency")

    def _range(self, of: str) -> tuple[float, float]:
        lo, hi = 0.0, math.inf
        for e in self.elements:
            if e.kind == "gain" and isinstance(e.values[0], AutoRange) and e.values[0].of == of:
                lo, hi = max(lo, e.values[0].lo), min(hi, e.values[0].hi)
        return lo, hi

    @property
    def is_fixed(self) -> bool:
        """Whether every value is a number (no :class:`Free` parameter, no ``auto`` gain).

        Returns
        -------
        bool
        """
        return not self.free and not self.auto_gain

    def instantiate(self, free_values: Sequence[float] = (), gain: float = 1.0) -> Structure:
        """Elements with numbers: ``free_values`` in :attr:`free` order, ``gain`` for an auto gain.

        Parameters
        ----------
        free_values : sequence of float
            One value per :class:`Free` parameter, in :attr:`free` order (in
            that field's unit: rad/s for frequencies, ratios for dampings).
        gain : float
            The value of every ``auto`` gain (controller units).

        Returns
        -------
        Structure
            A structure with numbers only.

        Example
        -------
        >>> st = Structure((Element("gain", ("auto",)), Element("real_pole", (Free(1.0, 100.0),))))
        >>> st.instantiate((20.0,), 0.5).to_yaml()
        [{'gain': 0.5}, {'real_pole': 20.0}]
        """
        it = iter(free_values)
        out = []
        for e in self.elements:
            vals = []
            for v in e.values:
                vals.append(next(it) if isinstance(v, Free) else (gain if is_auto(v) else v))
            out.append(Element(e.kind, tuple(vals)))
        return Structure(tuple(out))

    def expression(self, free_values: Sequence[float] = (), gain: float = 1.0) -> Expression:
        """The product of the elements as an :class:`qft.expr.Expression` in ``s``.

        Parameters
        ----------
        free_values : sequence of float
            Values of the :class:`Free` parameters, as in :meth:`instantiate`
            (ignored for a fixed structure).
        gain : float
            The value of an ``auto`` gain (ignored for a fixed structure).

        Returns
        -------
        qft.expr.Expression
            The elements' texts joined by ``*`` (``1`` for no element).

        Example
        -------
        >>> str(Structure((Element("gain", (2.0,)), Element("integrator", (1,)))).expression())
        '2.0*s^-1'
        >>> str(Structure(()).expression())
        '1'
        """
        s = self.instantiate(free_values, gain) if not self.is_fixed else self
        return Expression.parse("*".join(e.text() for e in s.elements) or "1")

    def to_yaml(self) -> list[dict]:
        """The structure as its spec list of one-key mappings (see :meth:`Element.to_yaml`).

        Returns
        -------
        list of dict
            One mapping per element, in order.
        """
        return [e.to_yaml() for e in self.elements]


def parse_elements(items: Sequence[Any], path: str, col: _Collector) -> Structure:
    """A list of element mappings -> :class:`Structure` (problems reported to ``col``).

    Parameters
    ----------
    items : sequence
        The spec's list, each item a one-key mapping such as
        ``{real_zero: 4.25}`` (frequencies in rad/s).
    path : str
        Key path of the list in the spec (``controller``), used in messages
        as ``controller[2].real_zero``.
    col : qft.spec._Collector
        Collects every problem found (nothing is raised here).

    Returns
    -------
    Structure
        The elements that parsed without a problem.

    Example
    -------
    >>> from qft.spec import _Collector
    >>> col = _Collector()
    >>> st = parse_elements([{"gain": "auto"}, {"lead_lag": {"zero": 1, "pole": 10}}, {"magic": 1}], "controller", col)
    >>> [e.kind for e in st.elements]
    ['gain', 'lead_lag']
    >>> col.problems[0].split(";")[0]
    "controller[2]: unknown element 'magic'"
    """
    elements = []
    for i, item in enumerate(items):
        where = f"{path}[{i}]"
        if not isinstance(item, dict) or len(item) != 1:
            col.add(where, f"expected a one-key mapping such as {{real_zero: 4.0}}; valid elements: "
                           f"{', '.join(ELEMENTS)}")
            continue
        kind, body = next(iter(item.items()))
        if not isinstance(kind, str) or kind not in ELEMENTS:
            col.add(where, f"unknown element {short(kind, 40)}; valid elements: {', '.join(ELEMENTS)}")
            continue
        fields = ELEMENTS[kind]
        if len(fields) == 1 and not (isinstance(body, dict) and "free" not in body and set(body) <= set(fields)):
            body = {fields[0]: body}
        if not isinstance(body, dict):
            col.add(f"{where}.{kind}", f"expected a mapping with {', '.join(fields)}, got {short(body)}")
            continue
        col.unknown(f"{where}.{kind}", body, set(fields))
        values, ok = [], True
        for f in fields:
            key = f"{where}.{kind}.{f}" if len(fields) > 1 else f"{where}.{kind}"
            if f not in body:
                col.add(key, "missing")
                ok = False
                continue
            v = _value(body[f], f, kind, key, col)
            ok &= v is not None
            values.append(v)
        if ok:
            elements.append(Element(kind, tuple(values)))
    return Structure(tuple(elements))


def _real(x):
    """``float(x)`` for a finite real number (not a bool), else None; never raises."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    try:
        v = float(x)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


#: The bounded auto gain's forms, for messages.
_AUTO_TEXT = ", {auto: [lo, hi]} (optionally with of: gain or of: high_frequency)"


def _value(raw, field, kind, key, col):
    if isinstance(raw, str) and raw == AUTO:
        if kind != "gain":
            col.add(key, "'auto' is for the gain element only")
            return None
        return AUTO
    if isinstance(raw, dict) and kind == "gain" and AUTO in raw and "free" not in raw:
        if True in raw:
            col.add(key, "a key 'on' (or yes/no) is read by YAML as a boolean: write 'of: high_frequency' "
                         "(what [lo, hi] bounds)")
            return None
        if set(raw) - {AUTO, "of"}:
            col.unknown(key, raw, {AUTO, "of"})
            return None
        of = raw.get("of", "gain")
        if not isinstance(of, str) or of not in AUTO_RANGE_OF:
            col.add(f"{key}.of", f"expected one of {', '.join(AUTO_RANGE_OF)} (what [lo, hi] bounds: the gain "
                                 f"element's value, or the controller's high-frequency gain lim s^r C(s), the k of "
                                 f"k*prod(s + z)/prod(s + p)), got {short(of)}")
            return None
        return _auto_range(raw[AUTO], f"{key}.{AUTO}", col, of)
    if isinstance(raw, dict):
        if set(raw) != {"free"} or not isinstance(raw["free"], list) or len(raw["free"]) != 2:
            col.add(key, f"expected a number{_AUTO_TEXT if kind == 'gain' else ''} or {{free: [lo, hi]}}, "
                         f"got {short(raw)}")
            return None
        lo, hi = (_real(x) for x in raw["free"])
        if lo is None or hi is None or not 0 < lo < hi:
            col.add(key, f"free range must be [lo, hi] of finite numbers with 0 < lo < hi, got {short(raw['free'])}")
            return None
        if lo < MIN_FREE or hi > MAX_FREE:
            col.add(key, f"free range must lie within [{MIN_FREE:g}, {MAX_FREE:g}] (the search is on a log scale; "
                         f"24 decades is already wider than any controller parameter), got {short(raw['free'])}")
            return None
        if field in _INTEGER:
            col.add(key, "an integer order cannot be free")
            return None
        return Free(lo, hi)
    value = _real(raw)
    if value is None:
        col.add(key, f"expected a finite number, 'auto'{_AUTO_TEXT if kind == 'gain' else ''} or "
                     f"{{free: [lo, hi]}}, got {short(raw)}")
        return None
    if field in _INTEGER:
        if value != int(value) or not 1 <= value <= MAX_EXPONENT:
            col.add(key, f"expected a whole number from 1 to {MAX_EXPONENT}, got {short(raw)}")
            return None
        return int(value)
    if field in _POSITIVE and value <= 0:
        col.add(key, f"must be > 0 rad/s, got {short(raw)}")
        return None
    if abs(value) > MAX_ELEMENT_VALUE or (field in _POSITIVE and value < MIN_ELEMENT_VALUE):
        col.add(key, f"must lie within [{MIN_ELEMENT_VALUE:g}, {MAX_ELEMENT_VALUE:g}] in magnitude, got {short(raw)}")
        return None
    return value


def _auto_range(rng, key, col, of="gain"):
    """``{auto: [lo, hi]}`` -> :class:`AutoRange` (``0 < lo < hi``, finite, within the free limits), else None."""
    if not isinstance(rng, list) or len(rng) != 2:
        col.add(key, f"expected [lo, hi] (the range of the solved gain; with 'of: high_frequency' of the "
                     f"controller's high-frequency gain lim s^r C(s)), got {short(rng)}")
        return None
    lo, hi = (_real(x) for x in rng)
    if lo is None or hi is None or not 0 < lo < hi:
        col.add(key, f"gain range must be [lo, hi] of finite numbers with 0 < lo < hi, got {short(rng)}")
        return None
    if lo < MIN_FREE or hi > MAX_FREE:
        col.add(key, f"gain range must lie within [{MIN_FREE:g}, {MAX_FREE:g}], got {short(rng)}")
        return None
    return AutoRange(lo, hi, of)
