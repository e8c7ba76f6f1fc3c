"""Truncated Taylor arithmetic: a value with its first two time derivatives.

A :class:`Jet` ``(v, d1, d2)`` stands for ``x(t), ẋ(t), ẍ(t)``; its operators apply the product,
quotient and chain rules, so a function written with ``+ - * /`` and :func:`jet_sqrt` returns its
own two time derivatives when fed jets, and its value when fed numbers.  The components are
numbers or CasADi symbols (:mod:`.backend`), so the derivatives are traced like the value.

The value component of a result is computed by the same operations, in the same order, as the
function on plain numbers: feeding jets changes no bit of the value.  Constants (numbers or
parameter symbols) go on the right of an operator (``jet * k``, not ``k * jet``): a CasADi
symbol on the left does not defer to :class:`Jet`.
"""

from __future__ import annotations

from .backend import select, sqrt


class Jet:
    """``(value, first derivative, second derivative)`` with the rules of differentiation."""

    __slots__ = ("v", "d1", "d2")

    def __init__(self, v, d1=0.0, d2=0.0):
        self.v, self.d1, self.d2 = v, d1, d2

    def __add__(self, o):
        if isinstance(o, Jet):
            return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)
        return Jet(self.v + o, self.d1, self.d2)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Jet):
            return Jet(self.v - o.v, self.d1 - o.d1, self.d2 - o.d2)
        return Jet(self.v - o, self.d1, self.d2)

    def __rsub__(self, o):
        return Jet(o - self.v, -self.d1, -self.d2)

    def __neg__(self):
        return Jet(-self.v, -self.d1, -self.d2)

    def __mul__(self, o):
        if isinstance(o, Jet):
            return Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1,
                       self.d2 * o.v + 2.0 * (self.d1 * o.d1) + self.v * o.d2)
        return Jet(self.v * o, self.d1 * o, self.d2 * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.v / o, self.d1 / o, self.d2 / o)
        q = self.v / o.v
        q1 = (self.d1 - q * o.d1) / o.v
        q2 = (self.d2 - 2.0 * (q1 * o.d1) - q * o.d2) / o.v
        return Jet(q, q1, q2)

    def __rtruediv__(self, o):
        return Jet(o) / self


def value(x):
    """The value of a jet, or the number itself."""
    return x.v if isinstance(x, Jet) else x


def jet_sqrt(x):
    """``sqrt`` of a jet (``s' = x'/(2s)``, ``s'' = (x'' - 2 s'²)/(2s)``) or of a number."""
    if not isinstance(x, Jet):
        return sqrt(x)
    s = sqrt(x.v)
    s1 = x.d1 / (2.0 * s)
    return Jet(s, s1, (x.d2 - 2.0 * (s1 * s1)) / (2.0 * s))


def jet_select(cond, a, b):
    """:func:`.backend.select` of two (nested tuples of) jets or numbers, componentwise."""
    if isinstance(a, (tuple, list)):
        return type(a)(jet_select(cond, x, y) for x, y in zip(a, b, strict=True))
    if not (isinstance(a, Jet) or isinstance(b, Jet)):
        return select(cond, a, b)
    a = a if isinstance(a, Jet) else Jet(a)
    b = b if isinstance(b, Jet) else Jet(b)
    return Jet(select(cond, a.v, b.v), select(cond, a.d1, b.d1), select(cond, a.d2, b.d2))
