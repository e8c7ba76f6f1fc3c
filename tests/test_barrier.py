"""The barrier-function filter (supervisor method 1): the QP it solves, its derivatives, its
reciprocity, and the safety it gives double integrators (quadfmi/laws/barrier.py)."""

import math
import random

import numpy as np
import pytest

from quadfmi.laws import supervisor_law
from quadfmi.laws.barrier import (SOFT, TURN_BAND, BarrierParameters, barrier_filter, choose_active_set,
                                  half_space, turned_nominal)
from quadfmi.laws.jets import Jet, jet_sqrt
from test_supervisor import assert_feedforward_matches_finite_differences, bits, random_case, sine_desired

#: the filter without the right-hand rule (turn = 0), the bound (a_max = 0) and the margin, and with
#: the rule (turn = 1)
BARRIER = BarrierParameters(d_s=1.2, k0=1.0, k1=2.0, a_max=0.0, turn=0.0, margin=0.0)
TURNING = BARRIER._replace(turn=1.0)


def random_pairs(rnd, n):
    """``n`` neighbours around the origin: relative positions, velocities, nominal accelerations."""
    d = []
    for _ in range(n):
        u = [rnd.gauss(0, 1) for _ in range(3)]
        norm = math.sqrt(sum(c * c for c in u))
        s = rnd.uniform(1.0, 2.5)
        d.append(tuple(s * c / norm for c in u))
    e = [tuple(rnd.uniform(-2, 2) for _ in range(3)) for _ in range(n)]
    an = [tuple(rnd.uniform(-1, 1) for _ in range(3)) for _ in range(n)]
    ad = tuple(rnd.uniform(-2, 2) for _ in range(3))
    return d, e, an, ad


@pytest.mark.parametrize("barrier", [BARRIER, TURNING], ids=["without turn", "right-hand rule"])
def test_the_filter_solves_its_soft_quadratic_programme(barrier):
    """``min |a - a_t|² + Σ u_k² / (SOFT |d_k|²)``, ``d_kᵀ a >= b_k - u_k`` (``a_t`` the nominal,
    turned by the right-hand rule or ``a_d`` itself; the half-spaces ``b_k`` those of ``a_d``
    either way), checked independently of the enumeration: with the violations ``u_k`` of the
    point returned and ``λ_k = u_k / (SOFT |d_k|²)``, ``a - a_t = Σ λ_k d_k`` (the optimality
    condition of this convex problem); every active-set size met, an optimal set found every
    time (the soft problem is never infeasible), and a_d itself (bitwise) when it is feasible and not turned."""
    rnd = random.Random(1)
    seen = set()
    for _ in range(300):
        n = rnd.randint(1, 4)
        d, e, an, ad = random_pairs(rnd, n)
        a, active, _ = barrier_filter(d, e, an, ad, [True] * n, barrier)
        b = [half_space(d[k], e[k], ad, an[k], barrier) for k in range(n)]
        target, turning = turned_nominal(d, ad, b, [True] * n, barrier)
        sets, found = choose_active_set(d, b, target, [True] * n)
        feasible = all(np.dot(d[k], target) >= b[k] for k in range(n))
        assert found and active == (not feasible or turning)
        if not active:
            assert bits_of(a) == bits_of(ad)
            continue
        if feasible:
            assert bits_of(a) == bits_of(target)
            continue
        seen.add(len(sets[0][0]))
        scale = 1.0 + max(abs(v) for v in b) + max(map(abs, target))
        u = [max(0.0, b[k] - np.dot(d[k], a)) for k in range(n)]
        lam = [u[k] / (SOFT * np.dot(d[k], d[k])) for k in range(n)]
        assert np.subtract(a, target) == pytest.approx(sum(l * np.array(dk) for l, dk in zip(lam, d)),
                                                       abs=1e-9 * scale / SOFT)
    assert seen == {1, 2, 3, 4}                   # four at once: only soft constraints can


def bits_of(v):
    return [bits(x) for x in v]


def test_constraints_that_do_not_meet_share_the_violation():
    """Two neighbours on either side along x, both closing fast: the half-spaces do not meet. The
    soft QP keeps both in force and stops between them, each violated in proportion to its
    multiplier (u_k = SOFT |d_k|² λ_k, a - a_d = Σ λ_k d_k, no side component)."""
    d = [(1.0, 0.0, 0.0), (-1.1, 0.0, 0.0)]
    e = [(-3.0, 0.0, 0.0), (3.0, 0.0, 0.0)]
    an = [(0.0, 0.0, 0.0)] * 2
    ad = (0.0, 0.0, 0.0)
    a, active, (mask, _) = barrier_filter(d, e, an, ad, [True, True], BARRIER)
    b = [half_space(d[k], e[k], ad, an[k], BARRIER) for k in range(2)]
    assert b[0] > 0.0 and b[1] > 0.0 and active and mask == [True, True]       # a_x >= 0.x and a_x <= -0.x
    u = [b[k] - np.dot(d[k], a) for k in range(2)]
    lam = [u[k] / (SOFT * np.dot(d[k], d[k])) for k in range(2)]
    assert min(u) > 0.0 and a[1] == 0.0 and a[2] == 0.0
    # λ_k ~ u_k / SOFT: the difference of two such terms, to their rounding
    assert a[0] == pytest.approx(lam[0] * 1.0 - lam[1] * 1.1, abs=1e-12 * max(lam))


def _sandwich(angle):
    """A quad between a neighbour ahead closing on it (1.25 m) and one behind (3.6 m) closing
    faster, their lines of sight ``angle`` apart from opposite (the arrowhead's fling at 7.1 s)."""
    behind = (-3.6 * math.cos(angle), -3.6 * math.sin(angle), 0.0)
    d = [(-1.25, 0.0, 0.0), tuple(-c for c in behind)]
    e = [(0.2, 0.0, 0.0), (-1.5 * math.cos(angle), -1.5 * math.sin(angle), 0.0)]
    return d, e, [(0.0, 0.0, 0.0)] * 2, (0.05, -0.1, 0.0)


def test_the_filter_is_continuous_as_two_neighbours_come_into_line_and_bounded():
    """The sandwich of :func:`_sandwich` as the two lines of sight come into line (20 degrees to
    0.05 degrees from opposite): the filtered acceleration changes by less than a Lipschitz bound
    from one angle to the next, where the hard QP with its singular sets dropped at 6 degrees
    jumped back from its far-off wedge vertex (measured on the arrowhead, the jump that flung
    follower 2); and with a bound a_max = 4 m/s² its change to a_d stays below 4 m/s²,
    while unbounded it runs off to several times that."""
    angles = np.radians(np.linspace(20.0, 0.05, 800))
    for barrier, limit in ((BARRIER, None), (TURNING._replace(a_max=4.0), 4.0)):
        out = []
        for angle in angles:
            d, e, an, ad = _sandwich(angle)
            a, active, _ = barrier_filter(d, e, an, ad, [True, True], barrier, share=[0.5, 1.0])
            assert active
            out.append(np.subtract(a, ad))
        out = np.array(out)
        steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
        change = np.linalg.norm(out, axis=1)
        # between neighbouring angles (0.025 degrees apart) the point moves smoothly: the largest
        # step is within a few times the median step of the steepest stretch, not a jump
        assert steps.max() < 0.05 * change.max(), (barrier, steps.max(), change.max())
        if limit is None:
            assert change.max() > 1.5 * 4.0
        else:
            assert change.max() < limit


def test_reciprocal_corrections_cover_the_pair_deficit():
    """Two quads running the filter on each other: equal and opposite corrections, which
    together meet ḧ + k1 ḣ + k0 h = 0 (h = |d| - d_s, the condition on the relative
    acceleration) but for the soft constraints' fraction SOFT / (1 + SOFT) of the deficit."""
    rnd = random.Random(3)
    for _ in range(50):
        d, e, an, ad = random_pairs(rnd, 1)
        d, e = d[0], e[0]
        ad_j = an[0]
        ad_j = tuple(ad[c] + 0.0 * ad_j[c] for c in range(3))      # the same nominal: a rigid pair
        a_i, act_i, _ = barrier_filter([d], [e], [ad_j], ad, [True], BARRIER)
        minus = lambda v: tuple(-c for c in v)
        a_j, act_j, _ = barrier_filter([minus(d)], [minus(e)], [ad], ad_j, [True], BARRIER)
        assert act_i == act_j
        if not act_i:
            continue
        assert np.subtract(a_i, ad) == pytest.approx(-np.subtract(a_j, ad_j), abs=1e-13)
        before = _condition(d, e, ad, ad_j)
        after = _condition(d, e, a_i, a_j)
        # the soft constraints: the pair meets SOFT / (1 + SOFT) short of the whole deficit
        assert after == pytest.approx(before * SOFT / (1 + SOFT), abs=1e-12 * (1 + abs(before)))


def _condition(d, e, a_i, a_j):
    """``ḧ + k1 ḣ + k0 h`` of the pair (h = |d| - d_s) under the accelerations ``a_i``, ``a_j``."""
    dist = np.linalg.norm(d)
    hd = np.dot(d, e) / dist
    hdd = (np.dot(e, e) - hd * hd) / dist + np.dot(d, np.subtract(a_i, a_j)) / dist
    return hdd + BARRIER.k1 * hd + BARRIER.k0 * (dist - BARRIER.d_s)


@pytest.mark.parametrize("share", [1.0, 0.5, 0.25])
def test_a_share_corrects_that_fraction_of_the_deficit_by_value(share):
    """One quad filtering against a neighbour that keeps its nominal acceleration (one-way: σ = 1
    covers the whole deficit alone; σ = 1/2 half of it, the mutual neighbour doing the rest):
    the condition's residual after the correction is (1 - σ / (1 + SOFT)) times the one before
    (the soft constraints), to rounding."""
    rnd = random.Random(7)
    checked = 0
    for _ in range(60):
        d, e, an, ad = random_pairs(rnd, 1)
        a, active, _ = barrier_filter(d, e, an, ad, [True], BARRIER, share=[share])
        before = _condition(d[0], e[0], ad, an[0])
        if not active:
            assert before >= 0.0
            continue
        checked += 1
        after = _condition(d[0], e[0], a, an[0])
        assert before < 0.0
        assert after == pytest.approx((1.0 - share / (1 + SOFT)) * before, abs=1e-12 * (1 + abs(before)))
    assert checked >= 10


def _watches(folder):
    """``{supervisor component: {slot: watched quad}}`` from an SSD's ``<quad>_plant.x -> n<k>_x``."""
    from xml.etree import ElementTree as ET

    watched = {}
    for c in ET.parse(folder / "SystemStructure.ssd").getroot().iter():
        if c.tag.endswith("Connection") and c.get("startConnector") == "x" and c.get("endConnector", "").endswith("_x") \
                and c.get("endConnector").startswith("n"):
            watched.setdefault(c.get("endElement"), {})[c.get("endConnector")[:-2]] = c.get("startElement")[:-len("_plant")]
    return watched


def _shares(folder, component):
    from xml.etree import ElementTree as ET

    root = ET.parse(folder / "resources" / "cbf" / f"{component}.ssv").getroot()
    return {p.get("name")[:-len("_share")]: float(p[0].get("value"))
            for p in root.iter() if p.tag.endswith("Parameter") and p.get("name", "").endswith("_share")}


def test_the_barrier_shares_of_the_formations_are_a_half_when_mutual_and_one_when_one_way():
    """The committed sets ``cbf``, by value: the arrowhead's as the paper's geometry gives them
    (both followers watch the leader, which watches nobody, and each other), and in every
    formation σ = 1/2 exactly for a neighbour that watches back, 1 for one that does not."""
    from quadfmi.paths import PROJECT_DIR

    arrowhead = PROJECT_DIR / "ssp" / "arrowhead"
    assert _watches(arrowhead) == {"follower1_supervisor": {"n1": "leader", "n2": "follower2"},
                                   "follower2_supervisor": {"n1": "follower1", "n2": "leader"}}
    assert _shares(arrowhead, "follower1_supervisor") == {"n1": 1.0, "n2": 0.5}
    assert _shares(arrowhead, "follower2_supervisor") == {"n1": 0.5, "n2": 1.0}
    seen = set()
    for folder in sorted((PROJECT_DIR / "ssp").iterdir()):
        if not (folder / "resources" / "cbf").is_dir():
            continue        # the radio systems: their sets cbf-<link> are the base system's cbf
        watches = _watches(folder)
        for supervisor, slots in watches.items():
            me = supervisor[:-len("_supervisor")]
            expected = {slot: 0.5 if me in watches.get(f"{other}_supervisor", {}).values() else 1.0
                        for slot, other in slots.items()}
            assert _shares(folder, supervisor) == expected, (folder.name, supervisor)
            seen.update(expected.values())
    assert seen == {0.5, 1.0}


def test_jets_apply_the_rules_of_differentiation():
    t, h = 0.7, 1e-4
    f = lambda x: (x * x + 3.0) / (x * 2.0 - 5.0) * 1.5 - jet_sqrt(x * x + 1.0) + x
    x = Jet(math.sin(t), math.cos(t), -math.sin(t))
    y = f(x)
    g = lambda s: f(math.sin(s))
    d1 = (g(t + h) - g(t - h)) / (2 * h)
    d2 = (g(t + h) - 2 * g(t) + g(t - h)) / (h * h)
    assert y.v == g(t)                                   # the value bitwise
    assert y.d1 == pytest.approx(d1, rel=1e-7)           # central differences: O(h²) = 1e-8
    assert y.d2 == pytest.approx(d2, rel=1e-5)           # plus rounding ~ EPS/h² = 2e-8


def test_barrier_feedforward_matches_finite_differences():
    """ȧ_cmd, ä_cmd and ξ̇*, ξ̈* of method 1 vs central differences along a closed loop, a_d
    pushing towards a neighbour that closes in, so one constraint binds throughout."""
    assert_feedforward_matches_finite_differences((1.6, 0.3, -5.1), (-0.6, 0.1, 0.0), sine_desired((1.0, 0.0, 0.0)),
                                                  n=600, checked=(50, 300, 550), method=1, barrier=BARRIER,
                                                  neighbour_jerks=[(0.0, 0.0, 0.0)])


def test_method_1_passes_the_command_through_bitwise_when_no_constraint_binds():
    rnd = random.Random(5)
    for _ in range(20):
        state, command, ad, nb = random_case(rnd, 6.0)
        nb[3:6] = state[3:6]                            # far and not closing
        out = supervisor_law(state, command, ad[:3], ad[3:6], ad[6:], [nb], method=1, barrier=BARRIER)
        assert not out.active
        assert [bits(v) for v in out[2:6]] == [bits(v) for v in command]


def _fly_head_on(barrier, offset: float, steps: int = 12000, step: float = 1e-3) -> np.ndarray:
    """Two point masses 6 m apart (the second ``offset`` m off the line) driven at each other with
    a_d = ±1 m/s² along x, each filtered against the other, explicit Euler at ``step``: the
    positions after every step, shape ``(steps, 2, 3)``."""
    p = [np.array([0.0, 0.0, 0.0]), np.array([6.0, offset, 0.0])]
    v = [np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])]
    ad = [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)]
    trajectory = np.empty((steps, 2, 3))
    for k in range(steps):
        acc = []
        for i in (0, 1):
            j = 1 - i
            a, _, _ = barrier_filter([tuple(p[i] - p[j])], [tuple(v[i] - v[j])], [ad[j]], ad[i], [True], barrier)
            acc.append(np.array(a))
        for i in (0, 1):
            p[i] = p[i] + v[i] * step
            v[i] = v[i] + acc[i] * step
        trajectory[k] = p
    return trajectory


@pytest.mark.parametrize("offset", [0.0, 0.3])
def test_double_integrators_under_the_filter_keep_d_s(offset):
    """Two point masses driven at each other (a_d = ±1 m/s² along x, head on or offset), each
    filtered against the other: the continuous-time barrier keeps h >= 0; with explicit Euler at
    1 ms the distance may dip below d_s by O(step) (closing speed of a few m/s x 1 ms)."""
    p = _fly_head_on(BARRIER, offset)
    closest = float(np.linalg.norm(p[:, 0] - p[:, 1], axis=1).min())
    p = p[-1]
    assert closest >= BARRIER.d_s - 5e-3
    if offset == 0.0:
        # head on, a_d pressing them together: they stop at d_s and stay (the symmetric deadlock)
        assert closest == pytest.approx(BARRIER.d_s, abs=5e-3)
        assert p[0][0] < p[1][0]
    else:
        # off the line of centres, the constraint's normal turns and they slide past each other
        assert p[0][0] > p[1][0]


def _turned(d, e, ad, an, barrier, share=0.5, valid=True):
    """``turned_nominal`` for one neighbour, its half-space from :func:`half_space`."""
    return turned_nominal([d], ad, [half_space(d, e, ad, an, barrier, share)], [valid], barrier)


def test_the_right_hand_rule_turns_the_deficit_to_the_right_within_its_band():
    """``turned_nominal`` by value: the deficit of the half-space at the nominal per unit of
    distance, ``σ (k1 v - k0 h + nᵀ(a_d - a_d,j))`` for a neighbour closed on at ``v`` along the
    line of sight, times the closeness (1 at d_s, falling linearly to 0 at d_s (1 + TURN_BAND)),
    times the gain, added along the horizontal right of the line of sight.

    Both ways against the rule before (the share of the inward part of the relative nominal):
    a quad chasing a neighbour whose nominal is its own (both saturated alike) and closing on it
    by speed alone is turned (the rule before saw nothing), and two quads whose nominals press
    together while they draw apart fast enough are not (the rule before turned them).  Nothing
    for a formation moving rigidly (its common acceleration may point into the neighbour, as
    the circle's centripetal one does in the arrowhead), beyond the band, for a disabled slot,
    or with turn = 0."""
    d_s, k0, k1 = TURNING.d_s, TURNING.k0, TURNING.k1
    ad = (1.5, 0.2, -0.1)                        # north, into a neighbour due north
    for s, w in ((d_s, 1.0), (d_s * (1 + TURN_BAND / 2), 0.5), (0.5 * d_s, 1.0)):
        for share in (0.5, 1.0):
            for v, an in ((0.8, ad), (0.0, (0.3, 0.0, 0.0)), (0.4, (0.3, 0.0, 0.0))):
                (ax, ay, az), turning = _turned((-s, 0.0, 0.0), (v, 0.0, 0.0), ad, an,
                                                TURNING._replace(turn=2.0), share)
                deficit = share * (k1 * v - k0 * (s - d_s) + ad[0] - an[0])
                assert turning and ax == ad[0] and az == ad[2]
                assert ay - ad[1] == pytest.approx(2.0 * deficit * w, rel=1e-12)   # right of north: east
    # a neighbour due east, no relative speed: the inward part is the y component, turned to the
    # south (-x); σ = 1/2
    (ax, ay, _), turning = _turned((0.0, -1.3, 0.0), (0.0,) * 3, ad, (0.0,) * 3, TURNING)
    w = (d_s * (1 + TURN_BAND) - 1.3) / (d_s * TURN_BAND)
    assert turning and ax - ad[0] == pytest.approx(-0.5 * (0.2 - k0 * (1.3 - d_s)) * w, rel=1e-12)
    assert ay == ad[1]
    an = (0.3, 0.0, 0.0)
    for d, e, nominal, valid, barrier in (((-1.3, 0.0, 0.0), (0.8, 0, 0), an, True, BARRIER),       # turn = 0
                                          ((1.3, 0.0, 0.0), (0.0, 0, 0), an, True, TURNING),        # drawn apart
                                          ((-1.3, 0.0, 0.0), (-1.0, 0, 0), an, True, TURNING),      # opening
                                          ((-1.3, 0.0, 0.0), (0.0, 0, 0), ad, True, TURNING),       # rigid
                                          ((-d_s * (1 + TURN_BAND) - 1e-9, 0.0, 0.0), (0.8, 0, 0), an, True,
                                           TURNING),                                                # beyond
                                          ((-1.3, 0.0, 0.0), (0.8, 0, 0), an, False, TURNING)):    # slot off
        target, turning = _turned(d, e, ad, nominal, barrier, valid=valid)
        assert not turning and target == ad


def test_barrier_feedforward_with_the_right_hand_rule_matches_finite_differences():
    """The turned nominal's derivatives come out of the same jets: method 1 with turn = 1 on a
    loop that stays inside the band with the rule acting."""
    assert_feedforward_matches_finite_differences((1.6, 0.3, -5.1), (-0.6, 0.1, 0.0), sine_desired((1.0, 0.0, 0.0)),
                                                  n=600, checked=(50, 300, 550), method=1, barrier=TURNING,
                                                  neighbour_jerks=[(0.0, 0.0, 0.0)])


def test_the_right_hand_rule_resolves_the_head_on_deadlock_and_keeps_d_s():
    """The head-on pair of ``test_double_integrators_under_the_filter_keep_d_s`` (which stops face
    to face without the rule): with it, each turns to its own right, they pass (quad 0 east of
    quad 1 as they do, i.e. on its right), reach their nominal's side and the barrier still
    holds to the Euler step's O(h) margin."""
    trajectory = _fly_head_on(TURNING, 0.0)
    closest = float(np.linalg.norm(trajectory[:, 0] - trajectory[:, 1], axis=1).min())
    level = np.flatnonzero(np.abs(trajectory[:, 0, 0] - trajectory[:, 1, 0]) < 1e-2)
    side = trajectory[level[0], 0, 1] - trajectory[level[0], 1, 1] if level.size else None
    p = trajectory[-1]
    assert closest >= BARRIER.d_s - 5e-3
    assert p[0][0] > p[1][0] + 10.0                       # passed and gone on
    assert side is not None and side > BARRIER.d_s - 5e-3  # quad 0 passed on the east
