"""The collision-avoidance law, eqs. (21)-(25), realised through the flatness inverse (26).

For a neighbour at ``r_n`` (own position ``r``): ``d = r_n - r``, ``s = ‖d‖``, ``d̂ = d/s``,
``e_d = d* - s``. Eqs. (23)-(25) replace the line-of-sight component of the desired acceleration
``a_d`` (from the tracking law) and keep the orthogonal one::

    a_cmd = (I - d̂ d̂ᵀ) a_d + (-k1 e_d - k2 ė_d) d̂

The paper writes (25) in the horizontal plane (``z̈* = 0``); here it is the same formula in 3-D,
which is the paper's when the quads fly at one altitude (``d_z = 0``, ``a_d,z = -ρ2``).

Realisation, eq. (26): ``Ub* = m ‖a_cmd - g e3‖`` as the paper writes it (no measured attitude
in it; Example 2's followers then keep 0.4167 m, where the tracking law's ``m Ū(a_cmd)/cos φ``
of eq. 9 kept 0.4026 m, docs/supervision.md), ``ξ* = (φ*, θ*, 0)`` by the flatness inverse (26)
of ``a_cmd``, and ``M`` by the attitude loop (11)-(12) with ``ξ*, ξ̇*, ξ̈*`` fed forward (the
paper's "nominal torque" of (26) plus the same attitude feedback the tracking controller uses,
so the attitude error still obeys eq. 13).

Several neighbours closer than ``d*`` at once: the single-neighbour law is applied in turn,
farthest first, each to the output of the previous one; so the nearest neighbour's
line-of-sight law (23) holds exactly, the others' hold up to the coupling of the lines of sight
(exactly when they are orthogonal), and the component orthogonal to all of them is ``a_d``'s.
Between two neighbours on opposite sides this pushes the quad towards the middle, away from the
nearer.  A neighbour at ``s = 0`` (no direction) is skipped.

``method = 1`` replaces eqs. (21)-(25) by the barrier-function filter of :mod:`.barrier` (every
enabled neighbour takes part; active while one of its constraints binds), ``method = 2`` by the
same filter on each neighbour predicted over the age of its copy, with a margin that grows with
the age (:mod:`.aged`), both realised the same way
except for the thrust: the barrier filter, our extension, keeps eq. (9)'s ``m Ū(a_cmd)/cos φ``.
The attitude gains ``D1``, ``D2`` are the supervisor's own parameters (the paper's 5 I by
default; the SSP sets ``cbf`` give 100 I and 20 I, an attitude loop ten times faster than the
barrier condition, so that the filter's command is realised: docs/supervision.md).

Derivatives of ``a_cmd`` (hence ``ξ̇*``, ``ξ̈*``) are propagated exactly from what the inputs
carry, in order: ``a_cmd`` -> ``Ub`` -> own acceleration (eq. 3 under this ``Ub``) -> ``d̈`` ->
``ȧ_cmd`` -> ``U̇b`` -> own jerk -> ``d⃛`` -> ``ä_cmd``.  What is approximated, and why:

* nothing about the neighbours: each supervisor publishes its plant's jerk under the command it
  applies (``jx, jy, jz``) and receives each watched neighbour's (``neighbour_jerks``), so
  ``d⃛ = j_n - j`` is exact, like the tracking controller's feedforward.  Without them
  (``neighbour_jerks`` None) ``j_n = 0``; it enters only ``ä_cmd`` (hence ``ξ̈*``);
* nothing about the own ``a_d`` either: the tracking controller computes ``ȧ_d``, ``ä_d`` with
  the plant following the *tracking* thrust, while under evasion it follows ``Ub*``; the
  controller also publishes the partials of ``a_d`` (``partials``: ``P = ∂a_d/∂p``,
  ``V = ∂a_d/∂v``, ``V̇``, ``H = ∂V/∂v`` per axis, :func:`.tracking.desired_partials`), and the
  jets here use ``ȧ_d + V δ`` and ``ä_d + V (j - j_t) + δ (P + 2 V̇ + H δ)`` with ``δ = a - a_t``,
  ``a, j`` the plant's acceleration and jerk under ``Ub*`` and ``a_t, j_t`` under the tracking
  thrust (:class:`Feedforward`).  Without them (``partials`` None) the tracking controller's
  ``ȧ_d``, ``ä_d`` are taken as they are.

* nothing about the neighbours' nominal ``ȧ_d,j``, ``ä_d,j`` either (the barrier filter's split
  point): each supervisor publishes its own ``ȧ_d``, ``ä_d`` under the command it applies
  (``ad_dot_applied_*``, ``ad_ddot_applied_*``), and the watchers take those, not the tracking
  controller's (computed for the tracking thrust: under the filter their error, up to
  0.3 m/s³, went into ``ȧ_cmd`` and kicked the attitude loop).

What remains approximate is the sampled data of a co-simulation (inputs held over a step).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

from .attitude import attitude_frame, attitude_torque
from .backend import both, branch, choose, either, farthest_first, fmin, known_false, select, sqrt
from .aged import clean_age, predicted_slots, slot_widening
from .barrier import BarrierParameters, barrier_filter
from .flatness import flatness_inverse_jet
from .jets import Jet
from .tracking import PAPER_D, Model


class SupervisorOutput(NamedTuple):
    """Result of :func:`supervisor_law` (with ``active`` False the command is the input one).

    ``jx, jy, jz``: the plant's jerk under the applied command (eq. 3 differentiated), so that
    the neighbours' supervisors can form ``d⃛`` exactly; ``ad_dot_applied_*``,
    ``ad_ddot_applied_*``: the own ``ȧ_d``, ``ä_d`` under the applied command
    (:class:`Feedforward`; the tracking controller's when inactive), so that the neighbours'
    barrier filters differentiate their split point ``a_d,j`` exactly."""
    active: bool
    distance: float
    Ub: float
    Mx: float
    My: float
    Mz: float
    a_cmd_x: float
    a_cmd_y: float
    a_cmd_z: float
    phi_c: float
    theta_c: float
    psi_c: float
    dphi_c: float
    dtheta_c: float
    dpsi_c: float
    ddphi_c: float
    ddtheta_c: float
    ddpsi_c: float
    a_cmd_dot_x: float
    a_cmd_dot_y: float
    a_cmd_dot_z: float
    a_cmd_ddot_x: float
    a_cmd_ddot_y: float
    a_cmd_ddot_z: float
    jx: float
    jy: float
    jz: float
    ad_dot_applied_x: float
    ad_dot_applied_y: float
    ad_dot_applied_z: float
    ad_ddot_applied_x: float
    ad_ddot_applied_y: float
    ad_ddot_applied_z: float


INF = float("inf")
NAN = float("nan")


class Feedforward(NamedTuple):
    """The own ``a_d``'s derivatives as the tracking controller computes them, for the tracking
    thrust (``ad_dot``, ``ad_ddot``, the plant's acceleration ``acc`` and jerk ``jerk`` under it),
    and its partials (12 values ``P, V, V̇, H`` per axis, :func:`.tracking.desired_partials`; None:
    the derivatives are taken as they are)."""
    ad_dot: tuple
    ad_ddot: tuple
    partials: tuple | None
    acc: tuple
    jerk: tuple

    def rate(self, acc):
        """``ȧ_d`` with the plant's acceleration ``acc`` instead of the tracking one."""
        if self.partials is None:
            return tuple(self.ad_dot)
        V = self.partials[3:6]
        return tuple(self.ad_dot[c] + V[c] * (acc[c] - self.acc[c]) for c in range(3))

    def second_rate(self, acc, jerk):
        """``ä_d`` with the plant's acceleration ``acc`` and jerk ``jerk`` instead of the tracking ones."""
        if self.partials is None:
            return tuple(self.ad_ddot)
        P, V, V1, H = (self.partials[3 * k:3 * k + 3] for k in range(4))
        out = []
        for c in range(3):
            delta = acc[c] - self.acc[c]
            out.append(self.ad_ddot[c] + V[c] * (jerk[c] - self.jerk[c])
                       + delta * (P[c] + 2.0 * V1[c] + H[c] * delta))
        return tuple(out)


def avoidance_acceleration(pos, vel, ad, neighbour, d_star: float, k1: float, k2: float):
    """Eqs. (23)-(25) for one neighbour at value level: ``a_cmd`` from ``a_d`` (3-tuples)."""
    dx = neighbour[0] - pos[0]
    dy = neighbour[1] - pos[1]
    dz = neighbour[2] - pos[2]
    s = sqrt(dx * dx + dy * dy + dz * dz)
    ux, uy, uz = dx / s, dy / s, dz / s
    s1 = ux * (neighbour[3] - vel[0]) + uy * (neighbour[4] - vel[1]) + uz * (neighbour[5] - vel[2])
    lam = -k1 * (d_star - s) + k2 * s1           # -k1 e_d - k2 ė_d
    kap = lam - (ux * ad[0] + uy * ad[1] + uz * ad[2])
    return ad[0] + kap * ux, ad[1] + kap * uy, ad[2] + kap * uz


def supervisor_law(state, command, ad, ad_dot, ad_ddot, neighbours: Sequence,
                   d_star: float = 1.5, k1: float = 2.5, k2: float = 0.8,
                   D1=PAPER_D, D2=PAPER_D, model=Model(), enabled: bool = True,
                   neighbour_jerks: Sequence | None = None, method: int = 0,
                   barrier: BarrierParameters = BarrierParameters(),
                   partials: Sequence | None = None, neighbour_ages: Sequence | None = None) -> SupervisorOutput:
    """The collision supervisor (eqs. 21-26, or the barrier filter).

    Parameters
    ----------
    state : 12-sequence
        Own state ``x, y, z, vx, vy, vz, phi, theta, psi, p, q, r``.
    command : 4-sequence
        Tracking command ``Ub, Mx, My, Mz``; returned unchanged (the same objects) when inactive.
    ad, ad_dot, ad_ddot : 3-sequences
        Desired acceleration of the tracking law ``a_d = (-ρ1, σ1, -ρ2)`` and its two derivatives.
    neighbours : sequence of 9-sequences
        The *enabled* neighbours, each ``(x, y, z, vx, vy, vz, ax, ay, az)``.
    d_star, k1, k2 : float
        Eq. (23).
    enabled : bool
        False: never active (the distance is still reported).
    neighbour_jerks : optional sequence of 3-sequences
        The neighbours' jerks (their supervisors' ``jx, jy, jz``; default zero).
    method : int
        0 the paper's rule (eqs. 21-25), 1 the barrier filter (:mod:`.barrier`), 2 the age-aware
        barrier filter (:mod:`.aged`).
    barrier : BarrierParameters
        ``d_s``, gains and bound of the barrier filter.
    partials : optional 12-sequence
        The tracking controller's partials of ``a_d`` (``P, V, V̇, H`` per axis, x y z each): the
        evasive jets then use ``ȧ_d``, ``ä_d`` under the applied command (default: as given).
    neighbour_ages : optional sequence
        Per slot the age (s) of the neighbour's values (a radio's ``n<k>_age``; default 0:
        fresh); only method 2 reads it.

    Returns
    -------
    SupervisorOutput
        ``active``, ``distance`` to the nearest neighbour (inf if none), the command for the plant,
        the commanded acceleration (``a_d`` when inactive) and, when active, the evasive attitude
        ``ξ*`` with its derivatives and the derivatives of ``a_cmd`` (NaN when inactive); the
        plant's jerk under the applied command.
    """
    return SupervisorOutput._make(supervisor_values(state, command, ad, ad_dot, ad_ddot, neighbours, d_star,
                                                    k1, k2, D1, D2, model, enabled, neighbour_jerks,
                                                    method=method, barrier=barrier, partials=partials,
                                                    neighbour_ages=neighbour_ages))


def plant_acceleration(Ub, frame, model):
    """The plant's acceleration ``n Ub/m + g e3`` under the thrust ``Ub`` (eq. 3)."""
    kk = Ub / model[0]
    return frame[12] * kk, frame[13] * kk, frame[14] * kk + model[4]


def plant_jerk(Ub, Ub1, frame, rates, model):
    """The plant's jerk ``R (-q, p, 0) Ub/m + n U̇b/m`` (eq. 3 differentiated)."""
    m = model[0]
    r1x, r1y, r1z, r2x, r2y, r2z, nx, ny, nz = frame[6:15]
    p, q = rates[0], rates[1]
    kk, kk1 = Ub / m, Ub1 / m
    return ((-q * r1x + p * r2x) * kk + nx * kk1, (-q * r1y + p * r2y) * kk + ny * kk1,
            (-q * r1z + p * r2z) * kk + nz * kk1)


def thrust_and_acceleration(a0, frame, model):
    """``Ub`` of eq. (9) realising ``a0`` with the measured roll, and the plant's acceleration
    under it (eq. 3); also ``Ū`` and ``g - a0_z`` for :func:`thrust_rate_and_jerk`.  The tracking
    thrust, and the barrier filter's."""
    m, g = model[0], model[4]
    G = g - a0[2]
    Nb = sqrt(a0[0] * a0[0] + G * G)
    Ub = m * Nb / frame[0]
    return Ub, plant_acceleration(Ub, frame, model), Nb, G


def thrust_rate_and_jerk(a0, a1, Nb, G, Ub, frame, rates, model):
    """``U̇b`` of :func:`thrust_and_acceleration` for ``ȧ = a1`` and the plant's jerk under it."""
    m = model[0]
    cf, sf, ct, st = frame[0:4]
    p, q, r = rates
    Nb1 = (a0[0] * a1[0] - G * a1[2]) / Nb
    dphi = p + (q * sf + r * cf) * st / ct
    Ub1 = m * (Nb1 + Nb * sf / cf * dphi) / cf
    return plant_jerk(Ub, Ub1, frame, rates, model)


def paper_thrust_and_acceleration(a0, frame, model):
    """Eq. (26)'s evasive thrust ``Ub* = m ‖a0 - g e3‖`` (no measured attitude in it) and the
    plant's acceleration under it (eq. 3); the paper's rule's thrust."""
    m, g = model[0], model[4]
    G = g - a0[2]
    Ub = m * sqrt(a0[0] * a0[0] + a0[1] * a0[1] + G * G)
    return Ub, plant_acceleration(Ub, frame, model)


def paper_thrust_rate_and_jerk(a0, a1, Ub, frame, rates, model):
    """``U̇b* = m (a0 - g e3)·ȧ / ‖a0 - g e3‖`` for ``ȧ = a1`` and the plant's jerk under it."""
    m, g = model[0], model[4]
    Ub1 = m * m * (a0[0] * a1[0] + a0[1] * a1[1] + (a0[2] - g) * a1[2]) / Ub
    return plant_jerk(Ub, Ub1, frame, rates, model)


def supervisor_values(state, command, ad, ad_dot, ad_ddot, neighbours, d_star=1.5, k1=2.5, k2=0.8,
                      D1=PAPER_D, D2=PAPER_D, model=Model(), enabled=True, neighbour_jerks=None,
                      slot_enabled=None, method=0, barrier=BarrierParameters(),
                      neighbour_nominal=None, slot_share=None, partials=None, neighbour_ages=None) -> tuple:
    """:func:`supervisor_law` as a plain tuple in the field order of :class:`SupervisorOutput`.

    ``slot_enabled`` (one condition per entry of ``neighbours``, default all true) drops a
    neighbour slot from the distance and the law.  Memoryless: active exactly while an enabled
    neighbour is closer than ``d_star`` (method 0) or a barrier constraint binds (method 1);
    there is no on/off state to carry between steps.  ``neighbour_nominal`` (per slot the
    neighbour's tracking ``a_d`` and its two derivatives, 9 values; default its measured
    acceleration and jerk) is the barrier filter's split point, ``slot_share`` (per slot, default
    1/2) its share of each pair's deficit; ``partials``, ``neighbour_ages`` those of
    :func:`supervisor_law`.  Traceable (:mod:`.backend`): with symbols
    every slot and both methods are computed and the decisions (which neighbours are close,
    their order, the active set, the method, active or not) are selections.
    """
    x, y, z, vx, vy, vz, phi, theta, psi, p, q, r = state
    dist = INF
    slots = []
    for i, nb in enumerate(neighbours):
        dx = nb[0] - x
        dy = nb[1] - y
        dz = nb[2] - z
        s = sqrt(dx * dx + dy * dy + dz * dz)
        use = True if slot_enabled is None else slot_enabled[i]
        dist = select(use, fmin(dist, s), dist)
        jerk = (0.0, 0.0, 0.0) if neighbour_jerks is None else tuple(neighbour_jerks[i])
        nominal = (*nb[6:9], *jerk, 0.0, 0.0, 0.0) if neighbour_nominal is None else tuple(neighbour_nominal[i])
        share = 0.5 if slot_share is None else slot_share[i]
        slots.append((use, s, i, dx, dy, dz, nb, jerk, nominal, share))
    frame = attitude_frame(phi, theta, psi)
    rates = (p, q, r)
    # the plant's jerk under the tracking command (a_cmd = a_d), published when inactive
    Ub_t, acc_t, Nb_t, G_t = thrust_and_acceleration(ad, frame, model)
    jerk_t = thrust_rate_and_jerk(ad, ad_dot, Nb_t, G_t, Ub_t, frame, rates, model)
    feed = Feedforward(tuple(ad_dot), tuple(ad_ddot), None if partials is None else tuple(partials),
                       acc_t, jerk_t)
    inactive = (False, dist, command[0], command[1], command[2], command[3],
                ad[0], ad[1], ad[2], NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN,
                NAN, NAN, NAN, NAN, NAN, NAN, *jerk_t, *ad_dot, *ad_ddot)
    if known_false(enabled):
        return inactive
    ages = [0.0] * len(slots) if neighbour_ages is None else list(neighbour_ages)
    rule = choose(method, {0: _paper_rule, 1: _barrier_rule, 2: _age_rule}, _unknown_method,
                  state, ad, feed, slots, ages, d_star, k1, k2, barrier, frame, model)
    active = both(enabled, rule[0])
    if known_false(active):
        return inactive
    # generated C computes the realisation only while active (a run-time branch)
    out = branch(active, _realised, _passed_through, rule[1:], state, D1, D2, model, inactive)
    return (active, dist, *out[0:7], *select(active, out[7:22], inactive[9:24]), *out[22:31])


def _realised(rule, state, D1, D2, model, inactive):
    """Eq. (26) with the attitude loop for the rule's ``(a, ȧ, ä, Ub, jerk, ȧ_d, ä_d)``: the
    command, ``a``, ``ξ*`` and its derivatives, ``ȧ``, ``ä``, the jerk, ``ȧ_d``, ``ä_d`` (fields
    2..32 of the output)."""
    a0, a1, a2, Ub, jerk = rule[0:3], rule[3:6], rule[6:9], rule[9], rule[10:13]
    (_, _, _, _, _, _, phc, phc1, phc2, thc, thc1, thc2) = flatness_inverse_jet(a0, a1, a2, model[4])
    Mx, My, Mz = attitude_torque(*state[6:12], phc, thc, 0.0, phc1, thc1, 0.0, phc2, thc2, 0.0,
                                 D1, D2, model[1], model[2], model[3])
    return (Ub, Mx, My, Mz, *a0, phc, thc, 0.0, phc1, thc1, 0.0, phc2, thc2, 0.0, *a1, *a2, *jerk, *rule[13:19])


def _passed_through(rule, state, D1, D2, model, inactive):
    """The inactive output's fields 2..32, its NaN ones as zeros (the caller selects the NaNs:
    a traced law then holds no NaN constant)."""
    return (*inactive[2:9], *(0.0,) * 15, *inactive[24:33])


def _unknown_method(code):
    raise ValueError(f"method = {code}: 0 (the paper's rule), 1 (the barrier filter) or 2 (the age-aware filter)")


_NOT_ACTIVE = (False,) + (NAN,) * 19


def _paper_rule(state, ad, feed, slots, ages, d_star, k1, k2, barrier, frame, model):
    """Eqs. (21)-(25), farthest neighbour first: ``(active, a, ȧ, ä, Ub, jerk, ȧ_d, ä_d)``
    flattened (``ȧ_d``, ``ä_d`` under this command).

    ``a`` and its derivatives are propagated exactly, in order: ``a_cmd`` -> ``Ub`` -> own
    acceleration -> ``d̈`` -> ``ȧ_cmd`` -> ``U̇b`` -> own jerk -> ``d⃛`` -> ``ä_cmd``.
    """
    entries = []
    for use, s, i, dx, dy, dz, nb, jerk, _, _ in slots:
        valid = both(use, both(s < d_star, s > 0.0))
        if known_false(valid):
            continue                             # floats: a far neighbour takes no further part
        entries.append((valid, s, i, dx, dy, dz, *nb[3:9], *jerk))
    close = False
    for entry in entries:
        close = either(close, entry[0])
    if known_false(close):
        return _NOT_ACTIVE
    # generated C orders the neighbours and computes the evasion only while one is close (a
    # run-time branch)
    return (close, *branch(close, _paper_evasion, _no_evasion, state, ad, feed, entries,
                           d_star, k1, k2, frame, model))


def _no_evasion(*_):
    """Zeros in place of the rule's values when no neighbour is close (never read then)."""
    return (0.0,) * 19


def _paper_evasion(state, ad, feed, entries, d_star, k1, k2, frame, model):
    """:func:`_paper_rule`'s values for the neighbour ``entries``: ``(a, ȧ, ä, Ub, jerk, ȧ_d, ä_d)``."""
    vx, vy, vz = state[3:6]
    ordered = farthest_first(entries)
    # value level and first-order geometry (needs only positions and velocities); an entry that
    # is not close leaves a_cmd and its derivatives as they are
    geo = []
    a0x, a0y, a0z = ad[0], ad[1], ad[2]
    for valid, s, i, dx, dy, dz, nvx, nvy, nvz, nax, nay, naz, *jerk in ordered:
        ddx, ddy, ddz = nvx - vx, nvy - vy, nvz - vz
        ux, uy, uz = dx / s, dy / s, dz / s
        s1 = ux * ddx + uy * ddy + uz * ddz
        u1x, u1y, u1z = (ddx - ux * s1) / s, (ddy - uy * s1) / s, (ddz - uz * s1) / s
        kap = -k1 * (d_star - s) + k2 * s1 - (ux * a0x + uy * a0y + uz * a0z)     # λ - d̂·a
        geo.append((valid, s, ux, uy, uz, s1, u1x, u1y, u1z, ddx, ddy, ddz, nax, nay, naz, jerk,
                    a0x, a0y, a0z, kap))
        a0x = select(valid, a0x + kap * ux, a0x)
        a0y = select(valid, a0y + kap * uy, a0y)
        a0z = select(valid, a0z + kap * uz, a0z)
    a0 = (a0x, a0y, a0z)
    Ub, (axo, ayo, azo) = paper_thrust_and_acceleration(a0, frame, model)     # (26)
    # first order: ȧ_d with the own acceleration under this Ub
    ad_dot = feed.rate((axo, ayo, azo))
    a1x, a1y, a1z = ad_dot
    geo1 = []
    for (valid, s, ux, uy, uz, s1, u1x, u1y, u1z, ddx, ddy, ddz, nax, nay, naz, jerk,
         apx, apy, apz, kap) in geo:
        d2x, d2y, d2z = nax - axo, nay - ayo, naz - azo
        s2 = (ddx * ddx + ddy * ddy + ddz * ddz + s * (ux * d2x + uy * d2y + uz * d2z) - s1 * s1) / s
        kap1 = (k1 * s1 + k2 * s2
                - (u1x * apx + u1y * apy + u1z * apz + ux * a1x + uy * a1y + uz * a1z))
        geo1.append((d2x, d2y, d2z, s2, a1x, a1y, a1z, kap1))
        a1x = select(valid, a1x + (kap1 * ux + kap * u1x), a1x)
        a1y = select(valid, a1y + (kap1 * uy + kap * u1y), a1y)
        a1z = select(valid, a1z + (kap1 * uz + kap * u1z), a1z)
    a1 = (a1x, a1y, a1z)
    jxo, jyo, jzo = paper_thrust_rate_and_jerk(a0, a1, Ub, frame, state[9:12], model)
    # second order: ä_d with the own acceleration and jerk under this Ub
    ad_ddot = feed.second_rate((axo, ayo, azo), (jxo, jyo, jzo))
    a2x, a2y, a2z = ad_ddot
    for (valid, s, ux, uy, uz, s1, u1x, u1y, u1z, ddx, ddy, ddz, nax, nay, naz, jerk,
         apx, apy, apz, kap), (d2x, d2y, d2z, s2, ap1x, ap1y, ap1z, kap1) in zip(geo, geo1):
        d3x, d3y, d3z = jerk[0] - jxo, jerk[1] - jyo, jerk[2] - jzo
        s3 = (3.0 * (ddx * d2x + ddy * d2y + ddz * d2z) + s * (ux * d3x + uy * d3y + uz * d3z)
              - 3.0 * s1 * s2) / s
        u2x = (d2x - 2.0 * u1x * s1 - ux * s2) / s
        u2y = (d2y - 2.0 * u1y * s1 - uy * s2) / s
        u2z = (d2z - 2.0 * u1z * s1 - uz * s2) / s
        kap2 = (k1 * s2 + k2 * s3
                - (u2x * apx + u2y * apy + u2z * apz + 2.0 * (u1x * ap1x + u1y * ap1y + u1z * ap1z)
                   + ux * a2x + uy * a2y + uz * a2z))
        a2x = select(valid, a2x + (kap2 * ux + 2.0 * kap1 * u1x + kap * u2x), a2x)
        a2y = select(valid, a2y + (kap2 * uy + 2.0 * kap1 * u1y + kap * u2y), a2y)
        a2z = select(valid, a2z + (kap2 * uz + 2.0 * kap1 * u1z + kap * u2z), a2z)
    return (*a0, *a1, a2x, a2y, a2z, Ub, jxo, jyo, jzo, *ad_dot, *ad_ddot)


def _barrier_rule(state, ad, feed, slots, ages, d_star, k1, k2, barrier, frame, model):
    """The barrier filter of :mod:`.barrier` on the slots as held (the ages left out)."""
    return _filtered(state, ad, feed, slots, None, barrier, frame, model)


def _age_rule(state, ad, feed, slots, ages, d_star, k1, k2, barrier, frame, model):
    """The age-aware filter of :mod:`.aged`: each slot predicted over its age, its share 1 past
    ``age_max``, the barrier filter on those slots with the margins widened by the age."""
    taus = [clean_age(age) for age in ages]
    return _filtered(state, ad, feed, predicted_slots(slots, taus, state, barrier), taus, barrier, frame, model)


def _filtered(state, ad, feed, slots, taus, barrier, frame, model):
    """The barrier filter of :mod:`.barrier` with its two derivatives: ``(active, a, ȧ, ä, Ub,
    jerk, ȧ_d, ä_d)``; ``taus`` the slots' ages for the widened margins (None: none).

    Three calls in order, as for the paper's rule: on values (``a``, hence ``Ub`` and the own
    acceleration, hence ``d̈``), on jets carrying ``ḋ, d̈``, the neighbours' jerks and ``ȧ_d``
    (``ȧ``, hence ``U̇b`` and the own jerk, hence ``d⃛``), on jets carrying ``d⃛`` and ``ä_d``
    (``ä``).
    """
    vel = state[3:6]
    d, e, valid, neighbour_acc, neighbour_jerk, nominal, shares, ages = [], [], [], [], [], [], [], []
    for k, (use, s, i, dx, dy, dz, nb, jerk, nom, share) in enumerate(slots):
        ok = both(use, s > 0.0)
        if known_false(ok):
            continue
        ages.append(None if taus is None else taus[k])
        d.append((-dx, -dy, -dz))
        e.append((vel[0] - nb[3], vel[1] - nb[4], vel[2] - nb[5]))
        valid.append(ok)
        neighbour_acc.append(nb[6:9])
        neighbour_jerk.append(jerk)
        nominal.append(nom)
        shares.append(share)
    taus = None if taus is None else ages
    an = [n[0:3] for n in nominal]
    a0, active, decision = barrier_filter(d, e, an, ad, valid, barrier, shares,
                                          widen=slot_widening(d, e, ad, an, taus, barrier))
    if known_false(active):
        return _NOT_ACTIVE
    # generated C computes the derivatives only while a constraint binds (a run-time branch)
    return (active, *branch(active, _barrier_evasion, _no_evasion, state, ad, feed, a0, d, e,
                            valid, neighbour_acc, neighbour_jerk, nominal, shares, decision, barrier,
                            frame, model, taus))


def _barrier_evasion(state, ad, feed, a0, d, e, valid, neighbour_acc, neighbour_jerk, nominal,
                     shares, decision, barrier, frame, model, taus):
    """:func:`_filtered`'s values once the value-level filter gave ``a0`` and its decision."""
    Ub, acc, Nb, G = thrust_and_acceleration(a0, frame, model)
    d2 = [tuple(acc[c] - na[c] for c in range(3)) for na in neighbour_acc]
    jd = [tuple(Jet(dk[c], ek[c], d2k[c]) for c in range(3)) for dk, ek, d2k in zip(d, e, d2)]
    je = [tuple(Jet(ek[c], d2k[c]) for c in range(3)) for ek, d2k in zip(e, d2)]
    jan = [tuple(Jet(n[c], n[3 + c], n[6 + c]) for c in range(3)) for n in nominal]
    ad_dot = feed.rate(acc)
    jad = tuple(Jet(ad[c], ad_dot[c]) for c in range(3))
    a1 = tuple(c.d1 for c in barrier_filter(jd, je, jan, jad, valid, barrier, shares, decision,
                                            slot_widening(jd, je, jad, jan, taus, barrier))[0])
    jerk = thrust_rate_and_jerk(a0, a1, Nb, G, Ub, frame, state[9:12], model)
    je = [tuple(Jet(ek[c], d2k[c], jerk[c] - nj[c]) for c in range(3))
          for ek, d2k, nj in zip(e, d2, neighbour_jerk)]
    ad_ddot = feed.second_rate(acc, jerk)
    jad = tuple(Jet(ad[c], ad_dot[c], ad_ddot[c]) for c in range(3))
    a2 = tuple(c.d2 for c in barrier_filter(jd, je, jan, jad, valid, barrier, shares, decision,
                                            slot_widening(jd, je, jad, jan, taus, barrier))[0])
    return (*a0, *a1, *a2, Ub, *jerk, *ad_dot, *ad_ddot)
