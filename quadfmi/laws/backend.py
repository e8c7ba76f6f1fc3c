"""The arithmetic of the laws: plain floats through :mod:`math`, CasADi ``SX`` symbols for code generation.

Every law takes its functions and its branches from here, so one function is evaluated on
floats (tests, analysis, the pythonfmu FMUs, which run with the standard library only) and
traced to C by :mod:`quadfmi.fmu.codegen`.  CasADi is imported on the first symbolic call, never at
import time.

What a traceable law may contain: arithmetic operators and comparisons on its arguments, the
functions below, Python ``if``/``for`` on values that are Python constants at trace time
(sizes, slot numbers, literal zeros), and :func:`select` for every decision on a value.  What it
may not: any ``math`` function on an argument (CasADi 3.8 quietly turns ``math.sin(SX)`` into
``nan``), a Python ``if``, ``and``, ``or``, ``not``, ``min``, ``max`` or ``sort`` on an argument
(use :func:`select`, :func:`both`, :func:`either`, :func:`negation`, :func:`fmin`,
:func:`farthest_first`), and ``float()`` or ``int()`` of an argument.

With floats, :func:`select` returns one of its (already computed) arguments unchanged, so a law
that selects between a pass-through value and a computed one passes it through bitwise.  In
generated C it is ``(!c ? b : 0) - (c ? -a : 0)``: ``b - 0`` is ``b`` for every double
(``-0.0``, ``inf`` and ``nan`` included) and the branch not taken contributes an exact zero even
when it is ``nan`` (a neighbour at distance 0, an unused path), so the pass-through (put it in
``b``) stays bitwise in C too; ``0 - (-a)`` is ``a`` except that ``-0.0`` comes out ``+0.0``.
CasADi's own ``if_else`` on ``SX`` is ``(c ? a : 0) + (!c ? b : 0)``, which loses the sign of a
zero ``b``.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

_NUMBER = (float, int)          # int covers bool
_casadi = None


def _ca():
    global _casadi
    if _casadi is None:
        import casadi
        _casadi = casadi
    return _casadi


def known_false(cond) -> bool:
    """True only for a condition that is a Python value and false (lets a float path exit early)."""
    return cond is False or (isinstance(cond, _NUMBER) and not cond)


def as_float(x):
    """``float(x)`` for a number; a symbol unchanged."""
    return float(x) if isinstance(x, _NUMBER) else x


def as_int(x):
    """``int(x)`` for a number; a symbol unchanged."""
    return int(x) if isinstance(x, _NUMBER) else x


def _unary(name: str):
    """``math.<name>`` on a number (floats first, the fast path), ``casadi.<name>`` on a symbol."""
    on_number = getattr(math, name)

    def function(x):
        if x.__class__ is float or isinstance(x, _NUMBER):
            return on_number(x)
        return getattr(_ca(), name)(x)

    function.__name__ = function.__qualname__ = name
    function.__doc__ = f"``{name}`` of a number (:mod:`math`) or of a symbol (CasADi)."
    return function


sin, cos, tan, tanh, sqrt, fabs = (_unary(n) for n in ("sin", "cos", "tan", "tanh", "sqrt", "fabs"))


def _binary(name: str, on_numbers, doc: str, on_symbols: str | None = None):
    """``on_numbers(a, b)`` on two numbers, ``casadi.<on_symbols or name>(a, b)`` otherwise."""
    def function(a, b):
        if isinstance(a, _NUMBER) and isinstance(b, _NUMBER):
            return on_numbers(a, b)
        return getattr(_ca(), on_symbols or name)(a, b)

    function.__name__ = function.__qualname__ = name
    function.__doc__ = doc
    return function


atan2 = _binary("atan2", math.atan2, "``atan2(y, x)``.")
fmin = _binary("fmin", lambda a, b: b if b < a else a, "``b if b < a else a`` (C's ``fmin`` when neither is nan).")
fmax = _binary("fmax", lambda a, b: b if b > a else a, "``b if b > a else a`` (C's ``fmax`` when neither is nan).")


_logic_and = _binary("both", lambda a, b: bool(a and b), "", "logic_and")
_logic_or = _binary("either", lambda a, b: bool(a or b), "", "logic_or")


def both(a, b):
    """Logical and of two conditions; ``False`` when either is a known false (a slot fixed off
    at trace time then drops out of the traced law)."""
    if known_false(a) or known_false(b):
        return False
    return _logic_and(a, b)


def either(a, b):
    """Logical or of two conditions; a known false one leaves the other as it is."""
    if known_false(a) and not isinstance(b, _NUMBER):
        return b
    if known_false(b) and not isinstance(a, _NUMBER):
        return a
    return _logic_or(a, b)


def negation(a):
    """Logical not of a condition."""
    return not a if isinstance(a, _NUMBER) else _ca().logic_not(a)


def select(cond, a, b):
    """``a`` where ``cond`` holds, else ``b``; elementwise over (nested) tuples and lists.

    Floats: the chosen argument itself.  Symbols: ``(!c ? b : 0) - (c ? -a : 0)`` (exact for
    ``b``, ``nan`` in the other branch masked; see the module docstring).
    """
    if cond is True:
        return a
    if cond is False or isinstance(cond, _NUMBER):
        return a if cond else b
    if isinstance(a, (tuple, list)):
        return type(a)(select(cond, x, y) for x, y in zip(a, b, strict=True))
    ca = _ca()
    return ca.if_else(ca.logic_not(cond), b, 0.0) - ca.if_else(cond, -a, 0.0)


_deferred = None    # the code generator's branch recorder while it traces (deferred_branches)


@contextmanager
def deferred_branches(recorder):
    """Within the block a symbolic :func:`branch` returns ``recorder(cond, then, otherwise, args)``
    instead of computing both sides: :mod:`quadfmi.fmu.codegen` traces each side as a function of
    its own and makes the choice an ``if`` in the generated C."""
    global _deferred
    outer, _deferred = _deferred, recorder
    try:
        yield recorder
    finally:
        _deferred = outer


def branch(cond, then, otherwise, *args):
    """``then(*args)`` if ``cond`` else ``otherwise(*args)``: one evaluated for a Python
    ``cond``; for a symbolic one a run-time branch while the code generator traces
    (:func:`deferred_branches`), otherwise both evaluated and selected (:func:`select`).

    ``then`` and ``otherwise`` must return the same (nested tuple) structure; ``args`` are
    numbers, symbols and (nested) tuples and lists of them.
    """
    if isinstance(cond, _NUMBER):
        return then(*args) if cond else otherwise(*args)
    if _deferred is not None:
        return _deferred(cond, then, otherwise, args)
    return select(cond, then(*args), otherwise(*args))


def choose(code, cases: dict, unknown, *args):
    """``cases[code](*args)`` for an integer ``code`` (a switch).

    Floats: only that case is evaluated; ``unknown(code)`` is called (and should raise) for a
    code not in ``cases``.  Symbols: every case is evaluated and the results are selected by
    ``code`` (the last case stands for any code not listed; the parameter rules reject those).
    """
    if isinstance(code, _NUMBER):
        case = cases.get(code)
        return unknown(code) if case is None else case(*args)
    items = list(cases.items())
    out = items[-1][1](*args)
    for value, case in reversed(items[:-1]):
        out = select(code == value, case(*args), out)
    return out


def farthest_first(entries):
    """Order neighbour entries ``(valid, s, i, *payload)`` farthest first, the valid ones first.

    Floats: the valid entries only, in the order of ``sort(reverse=True)`` on ``(s, i)``.
    Symbols: all entries, through a sorting network of compare-and-swap selections on the key
    ``(s if valid else -1, i)`` (descending), so the invalid ones come last and ties in ``s``
    resolve as the float path's (higher slot index first).
    """
    if not entries:
        return []
    if all(isinstance(e[0], _NUMBER) for e in entries):    # a symbolic s or slot flag makes e[0] one
        valid = [e for e in entries if e[0]]
        valid.sort(key=lambda e: (e[1], e[2]), reverse=True)
        return valid
    out = [tuple(e) for e in entries]
    n = len(out)
    for sweep in range(n - 1):            # bubble network: n(n-1)/2 comparators
        for j in range(n - 1 - sweep):
            a, b = out[j], out[j + 1]
            ka = select(a[0], a[1], -1.0)
            kb = select(b[0], b[1], -1.0)
            keep = either(ka > kb, both(ka == kb, a[2] > b[2]))
            out[j] = select(keep, a, b)
            out[j + 1] = select(keep, b, a)
    return out
