"""The age-aware barrier filter: the supervisor's ``method = 2`` (docs/supervision.md, "The
age-aware filter").

Over a radio a supervisor holds of each neighbour the copy broadcast ``τ`` seconds ago (the
radio's ``n<k>_age``; 0 without a radio).  This filter is the barrier filter of :mod:`.barrier`
with two changes per slot:

* **Prediction to the present** (:func:`predicted_neighbour`): the held position, velocity and
  acceleration are carried over the age with the published jerk, the neighbour's nominal
  ``a_d,j`` with its published ``ȧ_d,j``, ``ä_d,j`` (the exact Taylor polynomials: a neighbour
  whose jerk, and whose nominal's second derivative, are constant over the age is predicted
  exactly).
* **A margin that grows with the age** (:func:`age_widening`), from the assumption that over the
  age of a copy the neighbour's snap and its nominal's third derivative stay within ``snap``
  (m/s⁴) and its jerk and its nominal's second derivative within ``jerk`` (m/s³).  Then the
  predicted position is off by at most ``P = min(snap τ⁴/24, jerk τ³/3)`` and the predicted
  velocity and nominal by at most ``V = min(snap τ³/6, jerk τ²)`` (Taylor's remainder; the jerk
  of the prediction is the held one, so the jerk's change is at most ``2 jerk``).  The barrier
  condition ``s̈ + k1 ṡ + k0 (s - d_p) >= 0`` evaluated on the predicted pair is then off by at
  most ``E`` (docs/supervision.md derives it term by term), and the slot's barrier distance is
  moved out by ``E / k0``: the condition enforced on the prediction, less ``E``, is the
  condition on the true pair.

Past the stated maximum age ``age_max`` the copy is taken as that of a neighbour that may not
hear this quad either: the quad no longer counts on the neighbour's share of the pair's deficit
and takes all of it (``σ = 1``, :func:`aged_share`), the prediction and the widening going on as
above (the jerk bound, growing like ``τ³`` and ``τ²``, keeps them finite).

Plain arithmetic, :func:`.jets.jet_sqrt` and :func:`.jets.jet_select` only: traced to C like
the rest of the laws, and fed :class:`.jets.Jet` inputs it returns the widening's two time
derivatives, the age held constant: exact on a lossless link, where every step brings a copy of
the same age; while packets are lost the age grows at rate 1 and the margin with it, which the
feedforward ``ȧ``, ``ä`` leave out (the command stays continuous: the margin is).
"""

from __future__ import annotations

from .backend import fmax, select, sqrt
from .jets import jet_select, jet_sqrt, value

#: default bound on the neighbour's snap and on its nominal's third derivative (m/s⁴): the largest
#: one-step difference of a published jerk and of a published ``ä_d`` over the committed
#: ``cbf`` runs of the crossing was 170 and 164 m/s⁴ (the arrowhead's 66 and 131), at the kinks
#: of the filter's command
SNAP = 200.0
#: default bound on the neighbour's jerk and on its nominal's second derivative (m/s³): largest
#: published jerk and ``ä_d`` over the same runs 6.0 and 5.9 (the arrowhead's 1.7 and 5.9)
JERK = 8.0
#: default largest age (s) of a copy for which the reciprocal share holds: twice the 100 ms link's
#: latency (its bursts of 10 lost packets on average leave ages of 0.1-0.16 s)
AGE_MAX = 0.2
#: squared speed added under the roots of :func:`age_widening` ((m/s)², (m/s²)²): keeps their
#: derivatives finite at rest, and the bound above the speed by at most 0.01 m/s
_FLOOR = 1e-4


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _smaller(a, b):
    """The smaller of two jets or numbers (the branch taken from the values)."""
    return jet_select(value(a) < value(b), a, b)


def prediction_bounds(tau, barrier):
    """``(P, V)``: bounds on the error of the predicted position (m) and of the predicted
    velocity and nominal (m/s, m/s²) of a copy ``tau`` seconds old (jets or numbers), from the
    bounds ``barrier.snap`` and ``barrier.jerk``."""
    t2 = tau * tau
    t3 = t2 * tau
    position = _smaller(t3 * tau * (barrier.snap / 24.0), t3 * (barrier.jerk / 3.0))
    speed = _smaller(t3 * (barrier.snap / 6.0), t2 * barrier.jerk)
    return position, speed


def predicted_neighbour(nb, jerk, nominal, tau):
    """The held copy carried ``tau`` seconds on: ``(row, jerk, nominal)``.

    ``nb`` is ``(x, y, z, vx, vy, vz, ax, ay, az)``, ``jerk`` 3 values, ``nominal`` the nominal
    ``a_d,j`` with its two rates (9 values); the position by the cubic in ``tau`` of the held
    velocity, acceleration and jerk, the velocity and acceleration by its derivatives, the jerk
    as held; the nominal by the quadratic of its rates.
    """
    p = tuple(nb[c] + tau * (nb[3 + c] + tau * (nb[6 + c] * 0.5 + tau * (jerk[c] / 6.0))) for c in range(3))
    v = tuple(nb[3 + c] + tau * (nb[6 + c] + tau * (jerk[c] * 0.5)) for c in range(3))
    a = tuple(nb[6 + c] + tau * jerk[c] for c in range(3))
    n0 = tuple(nominal[c] + tau * (nominal[3 + c] + tau * (nominal[6 + c] * 0.5)) for c in range(3))
    n1 = tuple(nominal[3 + c] + tau * nominal[6 + c] for c in range(3))
    return (*p, *v, *a), tuple(jerk), (*n0, *n1, *nominal[6:9])


def aged_share(share, tau, barrier):
    """The slot's share of the pair's deficit: ``share`` up to ``barrier.age_max``, 1 past it."""
    return select(tau > barrier.age_max, 1.0, share)


def clean_age(age):
    """The age as the filter takes it: ``max(age, 0)``."""
    return fmax(age, 0.0)


def age_widening(d, e, ad, an, tau, barrier):
    """``E / k0`` (m): how far the slot's barrier distance moves out for a copy ``tau`` old.

    ``d``, ``e`` the predicted relative position and velocity (own minus neighbour), ``ad`` the
    own nominal, ``an`` the neighbour's predicted nominal (3-tuples; jets or numbers).  With
    ``P``, ``V`` of :func:`prediction_bounds`, ``s₋ = s - P`` (at least ``s/2``) below the true
    distance, ``u = |e| + V`` above the true relative speed, ``W = V + 2 u P / s₋`` above the
    error of ``ṡ`` (the line of sight turns by at most ``2 P / s₋``) and
    ``R = |a_d - a_d,j| + V + 2 a_max`` above the relative acceleration (each filter changes
    its nominal by at most ``a_max``)::

        E = k0 P + k1 W + (4 u W + 4 W²) / s₋ + u² P / s₋² + V + 2 P R / s₋

    the bounds on the errors of ``k0 s``, ``k1 ṡ``, of the centripetal ``|e_⊥|²/s``, of the
    neighbour's nominal and of the line of sight in ``d̂ᵀ(a - a_j)``.  Zero at ``tau = 0``.
    """
    position, speed = prediction_bounds(tau, barrier)
    s = jet_sqrt(_dot(d, d))
    low = jet_select(value(position) < value(s) * 0.5, s - position, s * 0.5)
    u = jet_sqrt(_dot(e, e) + _FLOOR) + speed
    relative = [ad[c] - an[c] for c in range(3)]
    reach = jet_sqrt(_dot(relative, relative) + _FLOOR) + speed + barrier.a_max * 2.0
    turn = speed + u * position * 2.0 / low
    error = (position * barrier.k0 + turn * barrier.k1 + (u * turn * 4.0 + turn * turn * 4.0) / low
             + u * u * position / (low * low) + speed + position * reach * 2.0 / low)
    return error / barrier.k0


def predicted_slots(slots, taus, state, barrier):
    """The supervisor's neighbour slots ``(use, s, i, dx, dy, dz, row, jerk, nominal, share)``
    with each neighbour predicted over its slot's age (:func:`predicted_neighbour`; ``dx, dy,
    dz``, ``s`` from the own position ``state[0:3]``) and its share by :func:`aged_share`."""
    out = []
    for (use, _, i, _, _, _, nb, jerk, nominal, share), tau in zip(slots, taus):
        row, jerk, nominal = predicted_neighbour(nb, jerk, nominal, tau)
        dx, dy, dz = row[0] - state[0], row[1] - state[1], row[2] - state[2]
        s = sqrt(dx * dx + dy * dy + dz * dz)
        out.append((use, s, i, dx, dy, dz, row, jerk, nominal, aged_share(share, tau, barrier)))
    return out


def slot_widening(d, e, ad, nominal, taus, barrier):
    """Per slot :func:`age_widening` (None when ``taus`` is None: no widening)."""
    if taus is None:
        return None
    return [age_widening(dk, ek, ad, nk, tau, barrier) for dk, ek, nk, tau in zip(d, e, nominal, taus)]
