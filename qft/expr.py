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
>>> abs(e.evaluate(1j * 1.0, {"tau": 1.0}))  # doctest: +ELLIPSIS
0.7071...
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .errors import ExpressionError

__all__ = ["Expression", "Rational"]

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^()]))"
)
_FUNCTIONS = {"exp"}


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
    op: str
    left: object
    right: object


@dataclass(frozen=True)
class _Exp:
    arg: object


def _tokenize(text):
    pos, tokens = 0, []
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            bad = text[pos:].lstrip()[:1]
            raise ExpressionError(f"unexpected character {bad!r} at position {pos + 1} in {text!r}")
        kind = m.lastgroup
        tokens.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    return tokens


class _Parser:
    def __init__(self, text):
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    def peek(self):
        return self.tokens[self.i] if self.i < len(self.tokens) else (None, None, len(self.text))

    def take(self):
        tok = self.peek()
        self.i += 1
        return tok

    def fail(self, what):
        kind, value, pos = self.peek()
        found = "end of expression" if kind is None else repr(value)
        raise ExpressionError(f"{what}, found {found} at position {pos + 1} in {self.text!r}")

    def parse(self):
        if not self.tokens:
            raise ExpressionError("empty expression")
        node = self.sum()
        if self.peek()[0] is not None:
            self.fail("expected an operator")
        return node

    def sum(self):
        node = self.product()
        while self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            node = _Bin(op, node, self.product())
        return node

    def product(self):
        node = self.unary()
        while self.peek()[1] in ("*", "/"):
            op = self.take()[1]
            node = _Bin(op, node, self.unary())
        return node

    def unary(self):
        if self.peek()[1] == "-":
            self.take()
            return _Neg(self.unary())
        if self.peek()[1] == "+":
            self.take()
            return self.unary()
        return self.power()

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
            return _Num(float(value))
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
                    f"unknown function {value!r} in {self.text!r}; the only function is exp"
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


def _names(node, out):
    if isinstance(node, _Name):
        out.add(node.name)
    elif isinstance(node, (_Neg, _Exp)):
        _names(node.arg, out)
    elif isinstance(node, _Bin):
        _names(node.left, out)
        _names(node.right, out)
    return out


# --- rational functions -----------------------------------------------------
def _trim(p):
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.zeros(1)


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
        num = np.polyadd(np.polymul(self.num, other.den), np.polymul(other.num, self.den))
        return Rational(_trim(num), _trim(np.polymul(self.den, other.den)), self.delay)

    def __neg__(self):
        return Rational(-self.num, self.den, self.delay)

    def __mul__(self, other):
        return Rational(_trim(np.polymul(self.num, other.num)),
                        _trim(np.polymul(self.den, other.den)), self.delay + other.delay)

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


def _rational(node, env):
    if isinstance(node, _Num):
        return Rational.const(node.value)
    if isinstance(node, _Name):
        if node.name == "s":
            return Rational(np.array([1.0, 0.0]), np.array([1.0]))
        return Rational.const(float(env[node.name]))
    if isinstance(node, _Neg):
        return -_rational(node.arg, env)
    if isinstance(node, _Exp):
        arg = _rational(node.arg, env)
        if arg.is_constant:
            return Rational.const(np.exp(arg.value))
        if arg.delay == 0 and arg.den.size == 1 and arg.num.size == 2 and arg.num[1] == 0:
            tau = -arg.num[0] / arg.den[0]
            if tau >= 0:
                return Rational(np.array([1.0]), np.array([1.0]), float(tau))
        raise ExpressionError("exp() must be a constant or a dead time exp(-tau*s) with tau >= 0")
    left, right = _rational(node.left, env), _rational(node.right, env)
    if node.op == "+":
        return left + right
    if node.op == "-":
        return left + (-right)
    if node.op == "*":
        return left * right
    if node.op == "/":
        return left * right.inverse()
    # power
    if not right.is_constant or right.value != round(right.value):
        raise ExpressionError("a power of an expression in s must have a constant integer exponent")
    n = int(round(right.value))
    if left.is_constant:
        return Rational.const(left.value ** n)
    out = Rational.const(1.0)
    for _ in range(abs(n)):
        out = out * left
    return out if n >= 0 else out.inverse()


def _evaluate(node, env):
    if isinstance(node, _Num):
        return node.value
    if isinstance(node, _Name):
        return env[node.name]
    if isinstance(node, _Neg):
        return -_evaluate(node.arg, env)
    if isinstance(node, _Exp):
        return np.exp(_evaluate(node.arg, env))
    left, right = _evaluate(node.left, env), _evaluate(node.right, env)
    if node.op == "+":
        return left + right
    if node.op == "-":
        return left - right
    if node.op == "*":
        return left * right
    if node.op == "/":
        return left / right
    if np.ndim(right) == 0 and float(np.real(right)) == round(float(np.real(right))) and np.imag(right) == 0:
        return left ** int(round(float(np.real(right))))
    return left ** right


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
        """
        if isinstance(text, bool) or not isinstance(text, (str, int, float)):
            raise ExpressionError(f"expected an expression string or a number, got {text!r}")
        text = str(text)
        tree = _Parser(text).parse()
        names = frozenset(_names(tree, set()))
        if allowed_names is not None:
            unknown = sorted(names - set(allowed_names) - {"s"})
            if unknown:
                valid = ", ".join(sorted(set(allowed_names) | {"s"}))
                raise ExpressionError(f"unknown name(s) {', '.join(unknown)} in {text!r}; valid names: {valid}")
        return cls(text, tree, names)

    def evaluate(self, s, env=None):
        """Evaluate at complex frequency ``s`` (array); ``env`` maps names to arrays.

        All arrays broadcast, so parameters shaped ``(n_plants, 1)`` against
        ``s`` shaped ``(n_freqs,)`` give a ``(n_plants, n_freqs)`` result.
        """
        full = dict(env or {})
        full["s"] = s
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = _evaluate(self.tree, full)
        return np.broadcast_to(np.asarray(out, dtype=complex), np.broadcast(s, *full.values()).shape)

    def freqresp(self, omega, env=None):
        """Frequency response at ``omega`` (rad/s)."""
        return self.evaluate(1j * np.asarray(omega, dtype=float), env)

    def rational(self, env=None):
        """The expression as a :class:`Rational` for scalar parameter values."""
        return _rational(self.tree, dict(env or {}))

    def __str__(self):
        return self.text
