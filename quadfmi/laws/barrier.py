"""The barrier-function safety filter: the supervisor's ``method = 1`` (beside the paper's rule).

Per watched neighbour ``j`` (own position ``p``, relative position ``d = p - p_j``, relative
velocity ``e = ḋ``) the barrier on the distance ``h = ‖d‖² - d_s²`` must obey the second-order
(exponential) condition ``ḧ + k1 ḣ + k0 h >= 0`` (Nguyen & Sreenath's exponential CBF; with
``k1² >= 4 k0`` its poles are real and negative, so ``h`` stays positive from a safe start).
With ``ḣ = 2 dᵀe`` and ``ḧ = 2 eᵀe + 2 dᵀ(a - a_j)`` this is a half-space on the relative
acceleration, ``dᵀ(a - a_j) >= B = -eᵀe - (k1 ḣ + k0 h)/2``.  Shared between the two quads
(reciprocal, after Wang, Ames & Egerstedt, IEEE T-RO 2017), each corrects its own commanded
acceleration by half of the deficit of that condition at the nominal accelerations, its own
tracking law's ``a_d`` and the neighbour's ``a_d,j`` (an input, with its two derivatives)::

    dᵀ (a - a_d) >= (B - dᵀ(a_d - a_d,j))/2,   i.e.   dᵀ a >= b = (B + dᵀ(a_d + a_d,j))/2

so that the two corrections together cover the whole deficit.  Splitting around the nominal
accelerations rather than around zero keeps a formation that turns together (a common
acceleration, ``dᵀ(a_d - a_d,j) = -eᵀe`` for a rigid motion) free of corrections; splitting
around the neighbour's *measured* acceleration instead would count its correction twice (the
two would then cover only 2/3 of the deficit).

The filtered acceleration is the one closest to the tracking law's ``a_d`` under all the
half-spaces, ``min ‖a - a_d‖²`` (a quadratic programme), solved exactly by enumerating the active
sets (at most 3 of the ``K`` constraints in 3-D): for a set ``S``, ``a = a_d + C_Sᵀ λ`` with
``(C_S C_Sᵀ) λ = b_S - C_S a_d``; the optimum is the first set, in order of size then slot
numbers, whose multipliers are ``>= 0`` and whose solution satisfies every other constraint
(the KKT conditions).  If no set does (the half-spaces have no common point), the solution of
the nearest neighbour's constraint alone is taken.  An optional bound ``a_max > 0`` then scales
the correction ``a - a_d`` down to that length (the condition may then be violated: that is
what the bound measures).

On numbers the sets are tried in order and the first optimal one is kept; on symbols every set
is computed and the decisions are selections, so generated C takes the same branch.  Fed
:class:`.jets.Jet` inputs the same function returns ``ȧ``, ``ä`` exactly (the active set is
fixed between switching instants).  Realised like the paper's rule (:mod:`.supervisor`).
"""

from __future__ import annotations

from itertools import combinations
from typing import NamedTuple

from .backend import both, either, fabs, known_false, negation, select
from .jets import jet_select, jet_sqrt, value


class BarrierParameters(NamedTuple):
    """``d_s`` (m), ``k0`` (1/s²), ``k1`` (1/s) of ``ḧ + k1 ḣ + k0 h >= 0``; ``a_max`` (m/s², 0: none)."""
    d_s: float = 1.2
    k0: float = 1.0
    k1: float = 2.0
    a_max: float = 0.0


_NUMBER = (bool, int, float)

#: relative tolerance of the KKT checks and of a singular Gram matrix
_TOL = 1e-10


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def half_space(d, e, ad, an, barrier: BarrierParameters):
    """``b`` of ``dᵀ a >= b`` for one neighbour (jets or numbers; 3-tuples ``d``, ``e``, own
    ``a_d``, the neighbour's nominal acceleration ``an``)."""
    h = _dot(d, d) - barrier.d_s * barrier.d_s
    B = -_dot(e, e) - (_dot(d, e) * (2.0 * barrier.k1) + h * barrier.k0) * 0.5
    return (B + _dot(d, (ad[0] + an[0], ad[1] + an[1], ad[2] + an[2]))) * 0.5


def _solve(S, c, r, ad):
    """``a = a_d + C_Sᵀ λ`` on the set ``S`` (residuals ``r = b - C a_d``), ``λ`` and ``det``."""
    if len(S) == 0:
        return tuple(ad), (), 1.0
    if len(S) == 1:
        i, = S
        lam = (r[i] / _dot(c[i], c[i]),)
        det = _dot(c[i], c[i])
    elif len(S) == 2:
        i, j = S
        g11, g12, g22 = _dot(c[i], c[i]), _dot(c[i], c[j]), _dot(c[j], c[j])
        det = g11 * g22 - g12 * g12
        lam = ((r[i] * g22 - r[j] * g12) / det, (r[j] * g11 - r[i] * g12) / det)
    else:
        i, j, k = S
        g11, g12, g13 = _dot(c[i], c[i]), _dot(c[i], c[j]), _dot(c[i], c[k])
        g22, g23, g33 = _dot(c[j], c[j]), _dot(c[j], c[k]), _dot(c[k], c[k])
        m11, m12, m13 = g22 * g33 - g23 * g23, g13 * g23 - g12 * g33, g12 * g23 - g13 * g22
        m22, m23, m33 = g11 * g33 - g13 * g13, g12 * g13 - g11 * g23, g11 * g22 - g12 * g12
        det = g11 * m11 + g12 * m12 + g13 * m13
        lam = ((r[i] * m11 + r[j] * m12 + r[k] * m13) / det,
               (r[i] * m12 + r[j] * m22 + r[k] * m23) / det,
               (r[i] * m13 + r[j] * m23 + r[k] * m33) / det)
    a = [ad[0], ad[1], ad[2]]
    for slot, l in zip(S, lam):
        a = [a[0] + c[slot][0] * l, a[1] + c[slot][1] * l, a[2] + c[slot][2] * l]
    return tuple(a), lam, det


def _regular(S, c):
    """The Gram matrix of ``S`` is not singular (its determinant against its diagonal)."""
    if len(S) < 2:
        return True
    _, _, det = _solve(S, c, [0.0] * len(c), (0.0, 0.0, 0.0))
    scale = 1.0
    for i in S:
        scale = scale * _dot(c[i], c[i])
    return det > scale * _TOL


def _optimal(S, a, lam, c, b, valid):
    """KKT of ``S`` at ``a``: ``λ >= 0``, every other valid constraint holds (to a tolerance)."""
    ok = True
    for l in lam:
        ok = both(ok, l >= 0.0)
    for k in range(len(c)):
        if k in S:
            continue
        slack = _dot(c[k], a) - b[k]
        tol = 0.0 if not S else (fabs(b[k]) + fabs(_dot(c[k], a)) + 1.0) * _TOL
        ok = both(ok, either(negation(valid[k]), slack >= -tol))
    return ok


def choose_active_set(c, b, ad, valid):
    """The optimal active set of ``min ‖a - a_d‖²`` under ``c_kᵀ a >= b_k`` (value level).

    Returns ``(sets, found)``: a list of ``(S, chosen)``, ``chosen`` the condition that ``S`` is
    the first optimal set (with numbers: only that set, ``chosen`` True), and whether any is.
    """
    n = len(c)
    r = [b[k] - _dot(c[k], ad) for k in range(n)]
    numeric = all(isinstance(x, _NUMBER) for x in list(valid) + r)
    taken = False
    sets = []
    for S in (S for size in range(4) for S in combinations(range(n), size)):
        usable = True
        for i in S:
            usable = both(usable, valid[i])
        regular = _regular(S, c)
        if known_false(usable) or known_false(regular):
            continue
        a, lam, _ = _solve(S, c, r, ad)
        flag = both(both(usable, regular), _optimal(S, a, lam, c, b, valid))
        if numeric:
            if flag:
                return [(S, True)], True
            continue
        sets.append((S, both(flag, negation(taken))))
        taken = either(taken, flag)
    return sets, taken


def nearest_slot(c, valid):
    """Per slot, the condition that it is the nearest valid one (smallest ``‖d‖²``, first on ties)."""
    flags, best = [], None
    for k in range(len(c)):
        s2 = _dot(c[k], c[k])
        closer = valid[k] if best is None else both(valid[k], s2 < best)
        flags = [both(f, negation(closer)) for f in flags] + [closer]
        best = s2 if best is None else select(closer, s2, best)
    return flags


def barrier_filter(d, e, an, ad, valid, barrier: BarrierParameters, decision=None):
    """The filtered acceleration, whether a constraint is active, and the decision taken.

    Parameters
    ----------
    d, e, an : sequences of 3-tuples
        Per neighbour slot, ``p - p_j``, ``v - v_j`` and the neighbour's nominal acceleration
        ``a_d,j`` (numbers, symbols or :class:`.jets.Jet`).
    ad : 3-tuple
        The tracking law's desired acceleration ``a_d``.
    valid : sequence of conditions
        Slot in use and ``d != 0``.
    barrier : BarrierParameters
    decision : optional
        The decision returned by a value-level call: a call on jets takes the same active set
        (its value components are those of that call, bit for bit).

    Returns
    -------
    (a, active, decision)
        ``a`` is ``a_d`` itself (the same objects) when no constraint is active.
    """
    n = len(d)
    b = [half_space(d[k], e[k], ad, an[k], barrier) for k in range(n)]
    if decision is None:
        cv = [tuple(value(x) for x in dk) for dk in d]
        sets, found = choose_active_set(cv, [value(x) for x in b], tuple(value(x) for x in ad), valid)
        decision = (sets, found, nearest_slot(cv, valid))
    sets, found, nearest = decision
    active = negation(both(found, sets[0][1])) if sets and not sets[0][0] else True
    if known_false(active):
        return tuple(ad), False, decision
    r = [b[k] - _dot(d[k], ad) for k in range(n)]
    a = tuple(ad)
    if found is not True:                    # no optimal set: the nearest neighbour's constraint
        for k in range(n):
            if not known_false(nearest[k]):
                a = jet_select(nearest[k], _solve((k,), d, r, ad)[0], a)
    for S, chosen in reversed(sets):
        a = jet_select(chosen, _solve(S, d, r, ad)[0], a)
    # the optional bound on the length of the correction (eq. of the module docstring)
    if known_false(barrier.a_max > 0.0):
        return a, active, decision
    delta = [a[0] - ad[0], a[1] - ad[1], a[2] - ad[2]]
    norm = jet_sqrt(_dot(delta, delta))
    bounded = both(barrier.a_max > 0.0, value(norm) > barrier.a_max)
    if not known_false(bounded):
        scale = (1.0 / jet_select(bounded, norm, 1.0)) * barrier.a_max
        a = jet_select(bounded, tuple(ad[i] + delta[i] * scale for i in range(3)), a)
    return a, active, decision
