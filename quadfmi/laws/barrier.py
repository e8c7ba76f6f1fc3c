"""The barrier-function safety filter: the supervisor's ``method = 1`` (beside the paper's rule).

Per watched neighbour ``j`` (own position ``p``, relative position ``d = p - p_j``, distance
``s = ‖d‖``, relative velocity ``e = ḋ``) the barrier on the distance ``h = s - d_s`` must obey the
second-order (exponential) condition ``ḧ + k1 ḣ + k0 h >= 0`` (Nguyen & Sreenath's exponential
CBF; with ``k1² >= 4 k0`` its poles are real and negative, so ``h`` stays positive from a safe
start).  With ``ṡ = dᵀe/s`` and ``s̈ = (eᵀe - ṡ²)/s + d̂ᵀ(a - a_j)`` this is a half-space on the
relative acceleration, ``dᵀ(a - a_j) >= B = -(eᵀe - ṡ²) - k1 dᵀe - k0 s (s - d_s)``.  (The
squared distance ``s² - d_s²`` would do as the barrier too, but its ``ḧ`` holds ``2 ṡ²`` whatever
the sign of ``ṡ``: the faster two quads close, the weaker its condition.)  Shared between the two
quads (reciprocal, after Wang, Ames & Egerstedt, IEEE T-RO 2017), each corrects its own
commanded acceleration by its share ``σ`` of the deficit of that condition at the nominal
accelerations, its own tracking law's ``a_d`` and the neighbour's ``a_d,j`` (an input, with its
two derivatives)::

    dᵀ (a - a_d) >= σ (B - dᵀ(a_d - a_d,j)),   i.e.   dᵀ a >= b = σ (B - dᵀ(a_d - a_d,j)) + dᵀ a_d

``σ = 1/2`` when the two watch each other, so that the two corrections together cover the whole
deficit; ``σ = 1`` towards a neighbour that does not watch back (the leader, say).  Splitting around the nominal
accelerations rather than around zero keeps a formation that turns together (a common
acceleration, ``dᵀ(a_d - a_d,j) = -(eᵀe - ṡ²)`` for a rigid motion) free of corrections;
splitting around the neighbour's *measured* acceleration instead would count its correction
twice (the two would then cover only 2/3 of the deficit).

The filtered acceleration is the one closest to the nominal under all the half-spaces: the
tracking law's ``a_d``, turned by the right-hand rule near a neighbour whose half-space ``a_d``
violates (:func:`turned_nominal`, ``turn = 0``: ``a_d`` itself), ``min ‖a - a_t‖²`` (a quadratic
programme) with *soft* constraints (a relaxed CBF-QP, Ames et al., "Control Barrier Functions:
Theory and Applications", ECC 2019): each violation ``u_k`` of ``c_kᵀ a >= b_k`` costs
``u_k² / (SOFT ‖c_k‖²)``, so a constraint in force is met to ``1/(1 + SOFT)`` of its deficit
(0.1 %), every active set's Gram matrix ``C_S C_Sᵀ + SOFT diag`` is regular and the problem is
never infeasible.  Its solution is therefore continuous in the data: the hard QP, when two
neighbours on either side come into line, has its point at the vertex of a wedge that runs off
to the side like the inverse of the angle between their normals, and dropping that set at a
threshold (as before) made the command jump back, which with the attitude loop's rate at
that moment flung a quad (measured: roll 1.19 rad, 23 m/s sideways).  Solved exactly by
enumerating the active sets (any of the ``K`` constraints; soft, more than three can be in force
at once): for a set ``S``,
``a = a_t + C_Sᵀ λ`` with ``(C_S C_Sᵀ + SOFT diag) λ = b_S - C_S a_t``; the optimum is the
first set, in order of size then slot numbers, whose multipliers are ``>= 0`` and whose
solution satisfies every other constraint (the KKT conditions).  The bound ``a_max > 0`` then
holds the change to ``a_d`` below that length, smoothly (:func:`bounded_change`; the condition
may then be violated: that is what the bound costs).  ``margin`` moves the barrier out to
``d_s + margin``.

On numbers the sets are tried in order and the first optimal one is kept; on symbols every set
is tried and the decisions are selections, so generated C takes the same branch.  The point of
the chosen set is then computed once, by a Cholesky factorisation masked to it
(:func:`masked_projection`).  Fed
:class:`.jets.Jet` inputs the same function returns ``ȧ``, ``ä`` exactly (the active set is
fixed between switching instants).  Realised like the paper's rule (:mod:`.supervisor`).
"""

from __future__ import annotations

from itertools import combinations
from typing import NamedTuple

from .aged import AGE_MAX, JERK, SNAP
from .backend import both, either, fabs, known_false, negation
from .jets import jet_select, jet_sqrt, value


#: default bound on the filter's change to a_d (m/s², :func:`bounded_change`): a tilt of at most
#: atan(8 / g) = 39 degrees on top of the nominal, whose own bound per axis is |ẍ*| + a1 + a2 =
#: 2.4 m/s² for the paper's gains and circle (eq. 16).  It binds where the soft QP's point runs
#: off between two neighbours nearly in line: the arrowhead's follower 2 between the leader,
#: which keeps to its path, and follower 1.  There the bound, not the constraints, decides, and
#: the pair closes below d_s.  Measured on 1000 random arrowhead starts (seeds 19 and 7; the
#: right-hand rule's gain 2.5): 4 m/s² 1 and 2 runs below d_s (down to 1.186 m), 8 m/s² 0 and 1
#: (1.194 m; the margin takes the rest, see MARGIN)
A_MAX = 8.0
#: default gain of the right-hand rule (:func:`turned_nominal`, the stall measure the deficit):
#: measured on 1000 random starts of the arrowhead and the crossing (seed 19, the bound 4 m/s²)
#: and on the six quads' committed start (follower 5's formation error RMS over 10-20 s).
#: 1.5: 5 crossing runs below d_s (1.131 m), follower 5 0.393 m; 2: 1 arrowhead run below d_s
#: (1.196 m) and, on seed 7, a crossing run at 1.118 m (a released pair the tracking loop
#: realises late), follower 5 0.350 m; 2.5: only the bound's arrowhead runs (A_MAX), follower 5
#: 0.327 m; 3: 3 arrowhead runs (1.196 m), follower 5 0.316 m
TURN = 2.5
#: default margin on d_s (m): the certificate is on the commanded acceleration, and the
#: attitude loop realises it with an error ε left by each kink of the filter's command (an
#: active set changing); a pair held at the barrier settles where k0 h = -ε, and ε was measured
#: at 0.015-0.02 m/s² with the paper's attitude gains (poles -1.38, -3.62; a held follower of
#: the arrowhead, docs/supervision.md), so ε / k0 with k0 = 1 is 0.02 m.  With the sets' cbf
#: attitude gains (poles -10) the closest pair of 2000 random starts came 12 mm inside d_s +
#: 0.02 m, still outside d_s.  To it 0.01 m for the sandwich of A_MAX (the right-hand rule's
#: deficit measure): follower 2 between the leader and follower 1, where the soft QP shares the
#: violation of the two constraints that cannot both hold (measured 0.026 m inside d_s + 0.02 m
#: in 1 of 1000 random arrowhead starts, seed 7)
MARGIN = 0.03


class BarrierParameters(NamedTuple):
    """``d_s`` (m), ``k0`` (1/s²), ``k1`` (1/s) of ``ḧ + k1 ḣ + k0 h >= 0``; ``a_max`` (m/s², 0:
    none) the bound on the filter's change to ``a_d`` (:func:`bounded_change`); ``turn`` the gain
    of the right-hand rule (:func:`turned_nominal`; 0: the filter without it); ``margin`` (m)
    added to ``d_s`` in the barrier: the filter protects ``d_s + margin``; ``snap`` (m/s⁴),
    ``jerk`` (m/s³) and ``age_max`` (s) the age-aware filter's bounds and largest age
    (:mod:`.aged`, ``method = 2``)."""
    d_s: float = 1.2
    k0: float = 1.0
    k1: float = 2.0
    a_max: float = A_MAX
    turn: float = TURN
    margin: float = MARGIN
    snap: float = SNAP
    jerk: float = JERK
    age_max: float = AGE_MAX


#: the right-hand rule acts within this fraction of d_s beyond d_s (full strength at d_s)
TURN_BAND = 0.5


_NUMBER = (bool, int, float)

#: relative tolerance of the KKT checks
_TOL = 1e-10
#: the constraints' softness ε: a constraint in force is met to the fraction 1/(1 + ε) of its
#: deficit (:func:`gram`)
SOFT = 1e-3


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def half_space(d, e, ad, an, barrier: BarrierParameters, share=0.5, widen=None):
    """``b`` of ``dᵀ a >= b`` for one neighbour (jets or numbers; 3-tuples ``d``, ``e``, own
    ``a_d``, the neighbour's nominal acceleration ``an``; ``share`` the responsibility σ;
    ``widen`` (m) moves this barrier out beyond ``d_s + margin``, :func:`.aged.age_widening`)."""
    s2 = _dot(d, d)
    s = jet_sqrt(s2)
    de = _dot(d, e)
    guarded = barrier.d_s + barrier.margin if widen is None else widen + (barrier.d_s + barrier.margin)
    B = -(_dot(e, e) - de * de / s2) - de * barrier.k1 - s * (s - guarded) * barrier.k0
    own = _dot(d, ad)
    return (B - (own - _dot(d, an))) * share + own


def gram(c):
    """``G[i, j] = c_iᵀ c_j`` (both orders) of the constraint normals, the diagonal times
    ``1 + SOFT``: the Gram matrix of the soft constraints (every active set's is regular)."""
    G = {}
    for i in range(len(c)):
        for j in range(i + 1):
            G[i, j] = G[j, i] = _dot(c[i], c[j])
        G[i, i] = G[i, i] * (1.0 + SOFT)
    return G


def _multipliers(S, G, r):
    """``λ`` of ``(C_S C_Sᵀ) λ = r_S`` (Cramer's rule up to three constraints, a Cholesky
    factorisation beyond: soft constraints can all be in force at once)."""
    if len(S) > 3:
        return _cholesky_solve(S, G, r)
    if len(S) == 1:
        i, = S
        return (r[i] / G[i, i],)
    if len(S) == 2:
        i, j = S
        det = _gram_determinant(S, G)
        return ((r[i] * G[j, j] - r[j] * G[i, j]) / det, (r[j] * G[i, i] - r[i] * G[i, j]) / det)
    i, j, k = S
    m11, m12, m13 = G[j, j] * G[k, k] - G[j, k] * G[j, k], G[i, k] * G[j, k] - G[i, j] * G[k, k], \
        G[i, j] * G[j, k] - G[i, k] * G[j, j]
    m22, m23 = G[i, i] * G[k, k] - G[i, k] * G[i, k], G[i, j] * G[i, k] - G[i, i] * G[j, k]
    m33 = G[i, i] * G[j, j] - G[i, j] * G[i, j]
    det = G[i, i] * m11 + G[i, j] * m12 + G[i, k] * m13
    return ((r[i] * m11 + r[j] * m12 + r[k] * m13) / det,
            (r[i] * m12 + r[j] * m22 + r[k] * m23) / det,
            (r[i] * m13 + r[j] * m23 + r[k] * m33) / det)


def _cholesky_solve(S, G, r):
    """``λ`` of ``(C_S C_Sᵀ) λ = r_S`` by a Cholesky factorisation (the soft Gram matrix is
    positive definite)."""
    L = {}
    for x, i in enumerate(S):
        for j in S[:x + 1]:
            t = G[i, j]
            for k in S[:S.index(j)]:
                t = t - L[i, k] * L[j, k]
            L[i, j] = jet_sqrt(t) if i == j else t / L[j, j]
    y = {}
    for x, i in enumerate(S):
        t = r[i]
        for k in S[:x]:
            t = t - L[i, k] * y[k]
        y[i] = t / L[i, i]
    lam = {}
    for i in reversed(S):
        t = y[i]
        for k in S[S.index(i) + 1:]:
            t = t - L[k, i] * lam[k]
        lam[i] = t / L[i, i]
    return tuple(lam[i] for i in S)


def _gram_determinant(S, G):
    """``det(C_S C_Sᵀ)`` for two or three constraints."""
    if len(S) == 2:
        i, j = S
        return G[i, i] * G[j, j] - G[i, j] * G[i, j]
    i, j, k = S
    return (G[i, i] * (G[j, j] * G[k, k] - G[j, k] * G[j, k])
            + G[i, j] * (G[i, k] * G[j, k] - G[i, j] * G[k, k])
            + G[i, k] * (G[i, j] * G[j, k] - G[i, k] * G[j, j]))


def _optimal(S, lam, G, r, valid):
    """KKT of ``S``: ``λ >= 0``, and every other valid constraint holds (to a tolerance) at
    ``a = a_d + C_Sᵀ λ``, i.e. ``Σ_i G_ki λ_i >= r_k``."""
    ok = True
    for l in lam:
        ok = both(ok, l >= 0.0)
    for k in range(len(r)):
        if k in S:
            continue
        reach = 0.0
        for i, l in zip(S, lam):
            reach = reach + G[k, i] * l
        tol = 0.0 if not S else (fabs(r[k]) + fabs(reach) + 1.0) * _TOL
        ok = both(ok, either(negation(valid[k]), reach - r[k] >= -tol))
    return ok


def masked_projection(mask, c, r, ad):
    """``a_d + Σ λ_k c_k`` with ``(C_S C_Sᵀ) λ_S = r_S`` on the constraints ``S`` where ``mask``
    holds (``λ = 0`` elsewhere): the point of the active set, by a Cholesky factorisation.

    On symbols the system is the full ``K x K`` one with the rows and columns outside the mask
    replaced by the identity (positive definite whenever ``C_S C_Sᵀ`` is), so one factorisation
    serves every active set; on numbers only the masked rows are formed.
    """
    idx = [k for k in range(len(c)) if not known_false(mask[k])]

    def entry(i, j):
        g = _dot(c[i], c[j])          # only the masked entries (gram() would form them all)
        g = g * (1.0 + SOFT) if i == j else g
        if mask[i] is True and mask[j] is True:
            return g
        return jet_select(both(mask[i], mask[j]), g, 1.0 if i == j else 0.0)

    L = {}
    for x, i in enumerate(idx):
        for j in idx[:x + 1]:
            t = entry(i, j)
            for k in idx[:idx.index(j)]:
                t = t - L[i, k] * L[j, k]
            L[i, j] = jet_sqrt(t) if i == j else t / L[j, j]
    y = {}
    for x, i in enumerate(idx):                       # L y = M r
        t = r[i] if mask[i] is True else jet_select(mask[i], r[i], 0.0)
        for k in idx[:x]:
            t = t - L[i, k] * y[k]
        y[i] = t / L[i, i]
    lam = {}
    for x in reversed(range(len(idx))):               # Lᵀ λ = y
        i = idx[x]
        t = y[i]
        for k in idx[x + 1:]:
            t = t - L[k, i] * lam[k]
        lam[i] = t / L[i, i]
    a = [ad[0], ad[1], ad[2]]
    for i in idx:
        a = [a[0] + c[i][0] * lam[i], a[1] + c[i][1] * lam[i], a[2] + c[i][2] * lam[i]]
    return tuple(a)


def choose_active_set(c, b, ad, valid):
    """The optimal active set of ``min ‖a - a_d‖²`` under ``c_kᵀ a >= b_k`` (value level).

    Returns ``(sets, found)``: a list of ``(S, chosen)``, ``chosen`` the condition that ``S`` is
    the first optimal set (with numbers: only that set, ``chosen`` True), and whether any is.
    """
    n = len(c)
    r = [b[k] - _dot(c[k], ad) for k in range(n)]
    G = gram(c)
    numeric = all(isinstance(x, _NUMBER) for x in list(valid) + r)
    taken = False
    sets = []
    for S in (S for size in range(n + 1) for S in combinations(range(n), size)):
        usable = True
        for i in S:
            usable = both(usable, valid[i])
        if known_false(usable):
            continue
        lam = _multipliers(S, G, r) if S else ()
        flag = both(usable, _optimal(S, lam, G, r, valid))
        if numeric:
            if flag:
                return [(S, True)], True
            continue
        sets.append((S, both(flag, negation(taken))))
        taken = either(taken, flag)
    return sets, taken


def _clamp01(x):
    """``x`` limited to ``[0, 1]`` (jets or numbers; the branch taken from the value)."""
    x = jet_select(value(x) > 1.0, 1.0, x)
    return jet_select(value(x) < 0.0, 0.0, x)


def turned_nominal(d, ad, b, valid, barrier: BarrierParameters):
    """The nominal acceleration with the right-hand rule: ``(a_t, turning)``.

    A reactive filter stalls where the nominal ``a_d`` points into a neighbour along the line of
    sight: the filter then cancels the inward part, the filtered acceleration is small while the
    nominal is not, and nothing moves the pair off that line (Grover et al., "The Before, During
    and After of Multi-Robot Deadlock", IJRR 2023; the right-hand rule of Wang, Ames & Egerstedt,
    "Safety Barrier Certificates for Collisions-Free Multirobot Systems", T-RO 2017).  Per valid
    neighbour (``n = -d/s`` the unit vector towards it, ``b`` its half-space, :func:`half_space`)
    the stall measure is the *deficit* of this quad's half-space at the nominal per unit of
    distance, ``c = max(0, b - dᵀa_d) / s``: the acceleration the filter takes off ``a_d`` along
    the line of sight.  It holds the share σ, the relative nominal ``a_d - a_d,j`` and the
    barrier's velocity terms, so it also sees a quad that chases a neighbour moving the same way
    (their nominals alike, both saturated, eq. 16) and closes on it by its speed alone, which
    the inward part of the relative nominal (the rule before) does not; a formation that moves
    rigidly at its slots has no deficit (:func:`half_space`), so it is not turned.  It is
    multiplied by the closeness ``w = clamp((d_p (1 + TURN_BAND) - s) / (d_p TURN_BAND))``
    (``d_p = d_s + margin``; 1 at ``d_p``, 0 beyond the band); the rule adds ``turn c w`` along
    ``r = (-n_y, n_x, 0)``, the horizontal right of ``n`` (NED: x north, y east): with ``turn =
    1`` what the filter cancels along the line of sight is given back at right angles to it.
    Every quad turns to its own right, so two that meet head on circle round each other instead
    of stopping face to face; one held behind a neighbour that keeps its path goes round it.  As
    the pair turns, the line of sight turns with it and ``c`` falls to zero.  Only the nominal
    changes: the half-spaces are those of the controllers' ``a_d``, so the certificate holds as
    without the rule.  ``turning`` is the condition that the correction is nonzero.
    """
    if known_false(barrier.turn > 0.0):
        return tuple(ad), False
    ax, ay, az = ad
    turning = False
    guarded = barrier.d_s + barrier.margin
    for dk, bk, ok in zip(d, b, valid):
        if known_false(ok):
            continue
        s = jet_sqrt(_dot(dk, dk))
        deficit = (bk - _dot(dk, ad)) / s
        w = _clamp01((guarded * (1.0 + TURN_BAND) - s) / (guarded * TURN_BAND))
        push = deficit * w * barrier.turn
        on = both(both(ok, barrier.turn > 0.0), both(value(deficit) > 0.0, value(w) > 0.0))
        push = jet_select(on, push, 0.0)
        ax = ax + dk[1] / s * push               # r = (-n_y, n_x, 0) with n = -d/s
        ay = ay - dk[0] / s * push
        turning = either(turning, on)
    return (ax, ay, az), turning


def bounded_change(a, ad, barrier: BarrierParameters):
    """``a_d + δ (1 + (|δ|/a_max)⁸)^(-1/8)`` with ``δ = a - a_d``: the filter's change to the
    nominal held below ``a_max`` (``a_max`` 0: ``a`` as it is).

    Smooth (a polynomial in ``δᵀδ`` under the roots), so ``ȧ`` and ``ä`` stay continuous where
    the bound starts to act, and the attitude loop is not kicked there; below ``a_max / 2`` it
    takes less than 0.05 % off ``δ``.  Where the constraints ask for more (two neighbours nearly
    in line on either side: the soft QP's point, far to the side, grows like the inverse of the
    angle between their normals), the change is ``a_max`` long in the QP's direction: the
    bounded command that goes the QP's way.
    """
    if known_false(barrier.a_max > 0.0):
        return a
    delta = [a[0] - ad[0], a[1] - ad[1], a[2] - ad[2]]
    on = barrier.a_max > 0.0
    q = _dot(delta, delta) / jet_select(on, barrier.a_max * barrier.a_max, 1.0)
    q2 = q * q
    f = 1.0 / jet_sqrt(jet_sqrt(jet_sqrt(q2 * q2 + 1.0)))
    return jet_select(on, tuple(ad[i] + delta[i] * f for i in range(3)), a)


def barrier_filter(d, e, an, ad, valid, barrier: BarrierParameters, share=None, decision=None, widen=None):
    """The filtered acceleration, whether a constraint is active, and the decision taken.

    Parameters
    ----------
    d, e, an : sequences of 3-tuples
        Per neighbour slot, ``p - p_j``, ``v - v_j`` and the neighbour's nominal acceleration
        ``a_d,j`` (numbers, symbols or :class:`.jets.Jet`).
    ad : 3-tuple
        The tracking law's desired acceleration ``a_d``: the half-spaces' split point; the
        filter's target is ``a_d`` turned by the right-hand rule (:func:`turned_nominal`).
    valid : sequence of conditions
        Slot in use and ``d != 0``.
    barrier : BarrierParameters
    share : sequence, optional
        Per slot the responsibility σ (default 1/2: the neighbour watches back).
    decision : optional
        The decision returned by a value-level call: a call on jets takes the same active set
        (its value components are those of that call, bit for bit).
    widen : sequence, optional
        Per slot how far its barrier moves out beyond ``d_s + margin`` (m; :mod:`.aged`).

    Returns
    -------
    (a, active, decision)
        ``a`` is ``a_d`` itself (the same objects) when no constraint is active and the
        right-hand rule does not act.
    """
    n = len(d)
    share = [0.5] * n if share is None else share
    b = [half_space(d[k], e[k], ad, an[k], barrier, share[k], None if widen is None else widen[k])
         for k in range(n)]
    target, turning = turned_nominal(d, ad, b, valid, barrier)
    if decision is None:
        cv = [tuple(value(x) for x in dk) for dk in d]
        sets, _ = choose_active_set(cv, [value(x) for x in b], tuple(value(x) for x in target), valid)
        mask = [False] * n                       # the constraints in force: the optimal set's
        for S, chosen in sets:
            for k in S:
                mask[k] = either(mask[k], chosen)
        binding = negation(sets[0][1]) if sets and not sets[0][0] else True
        decision = (mask, either(binding, turning))
    mask, active = decision
    if known_false(active):
        return tuple(ad), False, decision
    r = [b[k] - _dot(d[k], target) for k in range(n)]
    return bounded_change(masked_projection(mask, d, r, target), ad, barrier), active, decision
