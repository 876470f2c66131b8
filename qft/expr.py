"""Whitelist parser for transfer-function expressions.

An expression is made of numbers, names (parameters, and the Laplace
variable ``s``), ``+ - * /``, powers (``^`` or ``**``), parentheses and the
single function ``exp`` (for dead time, ``exp(-tau*s)``).  Nothing else is
accepted and user text is never handed to :func:`eval`.

Parsed expressions evaluate vectorized (names bound to broadcastable arrays)
and convert to rational functions (numerator, denominator, dead time) for
pole computations.

Example
-------
>>> e = Expression.parse("1/(tau*s + 1)")
>>> float(abs(e.evaluate(1j * 1.0, {"tau": 1.0})))  # doctest: +ELLIPSIS
0.7071...
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .errors import ExpressionError
from .limits import MAX_COEFFICIENT, MAX_DEGREE, MAX_EXPONENT, MAX_EXPRESSION_DEPTH, MAX_EXPRESSION_LENGTH

__all__ = ["Expression", "Rational"]

# ASCII only: ``\d`` would match Arabic-Indic and other Unicode digits, which
# float() accepts; every non-ASCII character is refused before tokenizing.
_TOKEN = re.compile(
    r"[ \t\r\n]*(?:(?P<num>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^()]))",
    re.ASCII,
)
_FUNCTIONS = {"exp"}


def _quote(text, limit=60):
    """``repr(text)``, cut to about ``limit`` characters (messages never quote a huge text)."""
    if len(text) <= limit:
        return repr(text)
    return repr(text[: limit - 5])[:-1] + f"...' ({len(text)} characters)"


def _char(c):
    return f"{c!r} (U+{ord(c):04X})" if not c.isprintable() or ord(c) > 127 else repr(c)


# --- abstract syntax tree -------------------------------------------------
@dataclass(frozen=True)
class _Num:
    value: float


@dataclass(frozen=True)
class _Name:
    name: str


@dataclass(frozen=True)
class _Neg:
    arg: object


@dataclass(frozen=True)
class _Bin:
    """A power ``left ^ right`` (the only binary node; sums and products are chains)."""

    op: str
    left: object
    right: object


@dataclass(frozen=True)
class _Chain:
    """A left-associative chain ``first op1 x1 op2 x2 ...`` of ``+ -`` or ``* /``.

    Chains keep the tree as deep as the nesting only (a sum of 5000 terms is
    one node, not 5000 levels), so the recursive evaluators stay shallow.
    """

    first: object
    rest: tuple      # ((op, node), ...)


@dataclass(frozen=True)
class _Exp:
    arg: object


def _tokenize(text):
    for pos, c in enumerate(text):
        if ord(c) > 127 or (not c.isprintable() and c not in " \t\r\n"):
            raise ExpressionError(f"unexpected character {_char(c)} at position {pos + 1} in {_quote(text)}; "
                                  "expressions are ASCII: digits 0-9, names, + - * / ^ ** ( ) and exp")
    pos, tokens = 0, []
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            bad = text[pos:].lstrip()[:1]
            raise ExpressionError(f"unexpected character {_char(bad)} at position {pos + 1} in {_quote(text)}")
        kind = m.lastgroup or "op"
        tokens.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    return tokens


class _Parser:
    def __init__(self, text):
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0
        self.depth = 0

    def peek(self):
        return self.tokens[self.i] if self.i < len(self.tokens) else (None, None, len(self.text))

    def take(self):
        tok = self.peek()
        self.i += 1
        return tok

    def fail(self, what):
        kind, value, pos = self.peek()
        found = "end of expression" if kind is None else _quote(value, 30)
        raise ExpressionError(f"{what}, found {found} at position {pos + 1} in {_quote(self.text)}")

    def parse(self):
        if not self.tokens:
            raise ExpressionError("empty expression")
        node = self.sum()
        if self.peek()[0] is not None:
            self.fail("expected an operator")
        return node

    def sum(self):
        first, rest = self.product(), []
        while self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            rest.append((op, self.product()))
        return _Chain(first, tuple(rest)) if rest else first

    def product(self):
        first, rest = self.unary(), []
        while self.peek()[1] in ("*", "/"):
            op = self.take()[1]
            rest.append((op, self.unary()))
        return _Chain(first, tuple(rest)) if rest else first

    def unary(self):
        # every level of nesting (parentheses, signs, power chains, exp) passes here
        self.depth += 1
        if self.depth > MAX_EXPRESSION_DEPTH:
            _, _, pos = self.peek()
            raise ExpressionError(f"nested more than {MAX_EXPRESSION_DEPTH} levels deep (parentheses, signs, "
                                  f"powers) at position {pos + 1} in {_quote(self.text)}")
        try:
            if self.peek()[1] == "-":
                self.take()
                return _Neg(self.unary())
            if self.peek()[1] == "+":
                self.take()
                return self.unary()
            return self.power()
        finally:
            self.depth -= 1

    def power(self):
        base = self.atom()
        if self.peek()[1] in ("^", "**"):
            self.take()
            return _Bin("^", base, self.unary())  # right-associative
        return base

    def atom(self):
        kind, value, _ = self.peek()
        if kind == "num":
            self.take()
            number = float(value)
            if not math.isfinite(number):
                raise ExpressionError(f"the number {_quote(value, 30)} is too large (the largest is about "
                                      f"1.8e308) in {_quote(self.text)}")
            return _Num(number)
        if kind == "name":
            self.take()
            if value in _FUNCTIONS:
                if self.peek()[1] != "(":
                    self.fail(f"expected '(' after {value}")
                self.take()
                arg = self.sum()
                if self.peek()[1] != ")":
                    self.fail("expected ')'")
                self.take()
                return _Exp(arg)
            if self.peek()[1] == "(":
                raise ExpressionError(
                    f"unknown function {_quote(value, 30)} in {_quote(self.text)}; the only function is exp"
                )
            return _Name(value)
        if value == "(":
            self.take()
            node = self.sum()
            if self.peek()[1] != ")":
                self.fail("expected ')'")
            self.take()
            return node
        self.fail("expected a number, a name or '('")


def _children(node):
    if isinstance(node, (_Neg, _Exp)):
        return (node.arg,)
    if isinstance(node, _Bin):
        return (node.left, node.right)
    if isinstance(node, _Chain):
        return (node.first,) + tuple(n for _, n in node.rest)
    return ()


def _names(node, out):
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, _Name):
            out.add(n.name)
        stack.extend(_children(n))
    return out


def _show(value):
    return f"{value:.6g}" if value >= 0 else f"({value:.6g})"


def _fold(node, text):
    """Fold name-free subtrees into numbers, refusing overflow, NaN and oversized powers.

    Returns ``(node, value)``; ``value`` is the folded float, or None when
    the subtree holds a name.  Folding uses the same operations in the same
    order as :func:`_evaluate`, so results are unchanged.
    """
    where = f" in {_quote(text)}"
    if isinstance(node, _Num):
        return node, node.value
    if isinstance(node, _Name):
        return node, None
    with np.errstate(all="ignore"):
        if isinstance(node, _Neg):
            arg, v = _fold(node.arg, text)
            return (_Num(-v), -v) if v is not None else (_Neg(arg), None)
        if isinstance(node, _Exp):
            arg, v = _fold(node.arg, text)
            if v is None:
                return _Exp(arg), None
            out = float(np.exp(v))
            if not math.isfinite(out):
                raise ExpressionError(f"exp({_show(v)}) overflows (above 1.8e308){where}")
            return _Num(out), out
        if isinstance(node, _Bin):
            left, a = _fold(node.left, text)
            right, b = _fold(node.right, text)
            if b is not None and a is None and b == round(b) and abs(b) > MAX_EXPONENT:
                raise ExpressionError(f"the power {_show(b)} is too large: integer powers of an expression "
                                      f"with names go up to {MAX_EXPONENT} in magnitude{where}")
            if a is None or b is None:
                return _Bin("^", left, right), None
            if a == 0 and b < 0:
                raise ExpressionError(f"0^{_show(b)} is a division by zero{where}")
            out = float(np.power(np.float64(a), np.float64(b)))
            if math.isnan(out):
                raise ExpressionError(f"{_show(a)}^{_show(b)} is not a real number{where}")
            if not math.isfinite(out):
                raise ExpressionError(f"{_show(a)}^{_show(b)} overflows (above 1.8e308){where}")
            return _Num(out), out
        # a chain: fold its leading constant run only (a later constant after a name
        # keeps its place, so left-to-right rounding is exactly as written)
        first, acc = _fold(node.first, text)
        rest, folded = [], []
        for op, sub in node.rest:
            n, v = _fold(sub, text)
            folded.append((op, n, v))
        i = 0
        if acc is not None:
            while i < len(folded) and folded[i][2] is not None:
                op, _, v = folded[i]
                if op == "/" and v == 0:
                    raise ExpressionError(f"division by zero{where}")
                acc = acc + v if op == "+" else acc - v if op == "-" else acc * v if op == "*" else acc / v
                if not math.isfinite(acc):
                    raise ExpressionError(f"a constant overflows (above 1.8e308){where}")
                i += 1
            first = _Num(acc)
        for op, n, v in folded[i:]:
            if op == "/" and v == 0:
                raise ExpressionError(f"division by zero{where}")
            rest.append((op, n))
        if not rest:
            return first, acc
        return _Chain(first, tuple(rest)), None


# --- rational functions -----------------------------------------------------
#: Rational forms already built, by (expression text, parameter values): the checker asks for every
#: plant's form in several tests (stability, each whole-axis spec, dead-time screening).  Oldest out first.
_RATIONAL_CACHE: dict = {}
_RATIONAL_CACHE_MAX = 20_000
def _trim(p):
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _pmul(a, b):
    """Product of two coefficient arrays (highest power first): ``np.polymul`` without its poly1d detour."""
    return np.convolve(a, b)


def _padd(a, b):
    """Sum of two coefficient arrays (highest power first), aligned at the constant term."""
    if a.size < b.size:
        a, b = b, a
    out = a.astype(float, copy=True)
    out[a.size - b.size:] += b
    return out


@dataclass(frozen=True)
class Rational:
    """``num(s) / den(s) * exp(-delay*s)``; coefficients highest power first."""

    num: np.ndarray
    den: np.ndarray
    delay: float = 0.0

    @classmethod
    def const(cls, value):
        return cls(np.array([float(value)]), np.array([1.0]))

    def __add__(self, other):
        if self.num.size == 1 and self.num[0] == 0:
            return other
        if other.num.size == 1 and other.num[0] == 0:
            return self
        if self.delay != other.delay:
            raise ExpressionError("a sum of terms with different dead times is not a rational function")
        num = _padd(_pmul(self.num, other.den), _pmul(other.num, self.den))
        return Rational(_trim(num), _trim(_pmul(self.den, other.den)), self.delay)

    def __neg__(self):
        return Rational(-self.num, self.den, self.delay)

    def __mul__(self, other):
        return Rational(_trim(_pmul(self.num, other.num)),
                        _trim(_pmul(self.den, other.den)), self.delay + other.delay)

    def inverse(self):
        if self.delay:
            raise ExpressionError("dividing by a dead time gives a non-causal system")
        if not np.any(self.num):
            raise ExpressionError("division by zero")
        return Rational(self.den, self.num)

    @property
    def is_constant(self):
        return self.num.size == 1 and self.den.size == 1 and self.delay == 0.0

    @property
    def value(self):
        return self.num[0] / self.den[0]

    @property
    def relative_degree(self):
        return (self.den.size - 1) - (self.num.size - 1)


def _finite_rational(r, what, text):
    if not (np.all(np.isfinite(r.num)) and np.all(np.isfinite(r.den)) and math.isfinite(r.delay)):
        raise ExpressionError(f"{what} overflows: a coefficient of the rational form is infinite or NaN "
                              f"in {_quote(text)}")
    degree = max(r.num.size, r.den.size) - 1
    if degree > MAX_DEGREE:
        raise ExpressionError(f"the rational form has degree {degree}, above the limit {MAX_DEGREE} "
                              f"(roots of polynomials of higher degree are meaningless in double precision) "
                              f"in {_quote(text)}")
    return r


def _lookup(env, name, text):
    try:
        return env[name]
    except KeyError:
        raise ExpressionError(f"no value for the name {_quote(name, 30)} in {_quote(text)}") from None


def _rational(node, env, text):
    if isinstance(node, _Num):
        return Rational.const(node.value)
    if isinstance(node, _Name):
        if node.name == "s":
            return Rational(np.array([1.0, 0.0]), np.array([1.0]))
        value = float(_lookup(env, node.name, text))
        if not math.isfinite(value):
            raise ExpressionError(f"{node.name} = {value} is not finite in {_quote(text)}")
        return Rational.const(value)
    if isinstance(node, _Neg):
        return -_rational(node.arg, env, text)
    if isinstance(node, _Exp):
        arg = _rational(node.arg, env, text)
        if arg.is_constant:
            value = float(np.exp(arg.value))
            if not math.isfinite(value):
                raise ExpressionError(f"exp({_show(arg.value)}) overflows (above 1.8e308) in {_quote(text)}")
            return Rational.const(value)
        if arg.delay == 0 and arg.den.size == 1 and arg.num.size == 2 and arg.num[1] == 0:
            tau = -arg.num[0] / arg.den[0]
            if tau >= 0:
                return Rational(np.array([1.0]), np.array([1.0]), float(tau))
            raise ExpressionError(f"exp(-tau*s) needs a dead time tau >= 0 s, got tau = {_show(tau)} "
                                  f"(a negative dead time is a prediction) in {_quote(text)}")
        raise ExpressionError("exp() must be a constant or a dead time exp(-tau*s) with tau >= 0"
                              f" in {_quote(text)}")
    if isinstance(node, _Chain):
        out = _rational(node.first, env, text)
        for op, sub in node.rest:
            right = _rational(sub, env, text)
            if op == "+":
                out = out + right
            elif op == "-":
                out = out + (-right)
            elif op == "*":
                out = out * right
            else:
                out = out * _inverse(right, text)
            _finite_rational(out, "the expression", text)
        return out
    # power
    left, right = _rational(node.left, env, text), _rational(node.right, env, text)
    if not right.is_constant:
        raise ExpressionError(f"a power must have a constant exponent in {_quote(text)}")
    b = float(right.value)
    if left.is_constant:
        a = float(left.value)
        if a == 0 and b < 0:
            raise ExpressionError(f"0^{_show(b)} is a division by zero in {_quote(text)}")
        value = float(np.power(a, b))
        if not math.isfinite(value):
            raise ExpressionError(f"{_show(a)}^{_show(b)} is not a finite real number in {_quote(text)}")
        return Rational.const(value)
    if b != round(b):
        raise ExpressionError(f"a power of an expression in s must have a constant integer exponent, got "
                              f"{_show(b)} in {_quote(text)}")
    if abs(b) > MAX_EXPONENT:
        raise ExpressionError(f"the power {_show(b)} is too large: integer powers of an expression in s go up "
                              f"to {MAX_EXPONENT} in magnitude in {_quote(text)}")
    n = int(b)
    out = Rational.const(1.0)
    for _ in range(abs(n)):
        out = _finite_rational(out * left, "the power", text)
    return out if n >= 0 else _inverse(out, text)


def _inverse(r, text):
    try:
        return r.inverse()
    except ExpressionError as exc:
        raise ExpressionError(f"{exc} in {_quote(text)}") from None


def _evaluate(node, env):
    if isinstance(node, _Num):
        return node.value
    if isinstance(node, _Name):
        return env[node.name]
    if isinstance(node, _Neg):
        return -_evaluate(node.arg, env)
    if isinstance(node, _Exp):
        return np.exp(_evaluate(node.arg, env))
    if isinstance(node, _Chain):
        out = _evaluate(node.first, env)
        for op, sub in node.rest:
            right = _evaluate(sub, env)
            if op == "+":
                out = out + right
            elif op == "-":
                out = out - right
            elif op == "*":
                out = out * right
            else:
                out = out / right
        return out
    left, right = _evaluate(node.left, env), _evaluate(node.right, env)
    if np.ndim(right) == 0 and np.imag(right) == 0:
        b = float(np.real(right))
        if math.isfinite(b) and b == round(b) and abs(b) <= 2 ** 62:
            return left ** int(b)
    return left ** right


def _as_array(value):
    a = np.asarray(value)
    if a.dtype.kind in "biu":
        a = a.astype(float)
    elif a.dtype.kind not in "fc":
        raise ExpressionError(f"expected numbers to evaluate an expression, got {a.dtype} values")
    return a


@dataclass(frozen=True)
class Expression:
    """A parsed expression; build with :meth:`parse`."""

    text: str
    tree: object
    names: frozenset

    @classmethod
    def parse(cls, text, allowed_names=None):
        """Parse ``text``; raise :class:`ExpressionError` on anything not whitelisted.

        ``allowed_names`` (besides ``s``), when given, restricts the free names.
        The text is at most :data:`~qft.limits.MAX_EXPRESSION_LENGTH`
        characters of ASCII, nested at most
        :data:`~qft.limits.MAX_EXPRESSION_DEPTH` levels; constants that
        overflow (``1e400``, ``10^10^10``, ``exp(1000)``) or are NaN, a
        division by a zero constant, and integer powers above
        :data:`~qft.limits.MAX_EXPONENT` of anything holding a name are
        refused here.
        """
        if isinstance(text, bool) or not isinstance(text, (str, int, float)):
            raise ExpressionError(f"expected an expression string or a number, got {type(text).__name__}")
        if isinstance(text, int):
            if abs(text) > 10 ** 300:
                raise ExpressionError("the number is too large (the largest is about 1.8e308)")
            text = str(text)
        elif isinstance(text, float):
            if not math.isfinite(text):
                raise ExpressionError(f"expected a finite number, got {text!r}")
            text = repr(text)
        if len(text) > MAX_EXPRESSION_LENGTH:
            raise ExpressionError(f"the expression has {len(text)} characters; the limit is "
                                  f"{MAX_EXPRESSION_LENGTH} (a transfer function is short)")
        try:
            tree = _Parser(text).parse()
            tree, _ = _fold(tree, text)
        except RecursionError:      # pragma: no cover - the depth limit keeps recursion shallow
            raise ExpressionError(f"nested too deeply in {_quote(text)}") from None
        names = frozenset(_names(tree, set()))
        if allowed_names is not None:
            unknown = sorted(names - set(allowed_names) - {"s"})
            if unknown:
                valid = ", ".join(sorted(set(allowed_names) | {"s"}))
                shown = ", ".join(_quote(u, 30)[1:-1] for u in unknown[:5]) + (" ..." if len(unknown) > 5 else "")
                raise ExpressionError(f"unknown name(s) {shown} in {_quote(text)}; valid names: {valid}")
        return cls(text, tree, names)

    def evaluate(self, s, env=None):
        """Evaluate at complex frequency ``s`` (array); ``env`` maps names to arrays.

        All arrays broadcast, so parameters shaped ``(n_plants, 1)`` against
        ``s`` shaped ``(n_freqs,)`` give a ``(n_plants, n_freqs)`` result.
        Overflow gives ``inf`` (or ``nan``), never an exception.
        """
        full = {k: _as_array(v) for k, v in (env or {}).items()}
        full["s"] = _as_array(s)
        missing = sorted(self.names - set(full))
        if missing:
            raise ExpressionError(f"no value for the name(s) {', '.join(missing)} in {_quote(self.text)}")
        with np.errstate(all="ignore"):
            out = _evaluate(self.tree, full)
            out = np.asarray(out, dtype=complex)
        return np.broadcast_to(out, np.broadcast(full["s"], *full.values()).shape)

    def freqresp(self, omega, env=None):
        """Frequency response at ``omega`` (rad/s)."""
        return self.evaluate(1j * np.asarray(omega, dtype=float), env)

    def rational(self, env=None):
        """The expression as a :class:`Rational` for scalar parameter values.

        Raises :class:`ExpressionError` when it is not a rational function
        (with at most a dead time), overflows, or exceeds
        :data:`~qft.limits.MAX_DEGREE` or :data:`~qft.limits.MAX_COEFFICIENT`;
        the coefficients are always finite.
        """
        env = dict(env or {})
        try:
            key = (self.text, tuple(sorted((k, float(v)) for k, v in env.items())))
        except (TypeError, ValueError):
            key = None                             # a value float() refuses: the error comes from _rational
        if key is not None and key in _RATIONAL_CACHE:
            return _RATIONAL_CACHE[key]
        with np.errstate(all="ignore"):
            out = _finite_rational(_rational(self.tree, env, self.text), "the expression", self.text)
        big = max(float(np.abs(out.num).max()), float(np.abs(out.den).max()))
        if big > MAX_COEFFICIENT:
            raise ExpressionError(f"a coefficient of the rational form is {big:.3g}, above {MAX_COEFFICIENT:g} "
                                  f"(products with it would overflow in the closed-loop pole test); rescale "
                                  f"the expression in {_quote(self.text)}")
        if key is not None:
            out.num.flags.writeable = False        # shared by every later caller: read-only
            out.den.flags.writeable = False
            if len(_RATIONAL_CACHE) >= _RATIONAL_CACHE_MAX:
                _RATIONAL_CACHE.pop(next(iter(_RATIONAL_CACHE)))
            _RATIONAL_CACHE[key] = out
        return out

    def __str__(self):
        return self.text
