"""The age-aware barrier filter (supervisor method 2, quadfmi/laws/aged.py): the prediction over
a copy's age, the margin that grows with it, the certificate it gives a pair closing with old
information, and what it leaves alone; on the FMUs, method 2 with no radio is method 1 bit for bit."""

import math
import random

import numpy as np
import pytest

from quadfmi.laws.aged import age_widening, predicted_neighbour, prediction_bounds
from quadfmi.laws.barrier import SOFT, BarrierParameters
from quadfmi.laws.supervisor import supervisor_values
from quadfmi.master import simulate
from test_supervisor import assert_feedforward_matches_finite_differences, bits, sine_desired

#: the defaults (bounds, margin, right-hand rule, age_max 0.2 s)
BARRIER = BarrierParameters()
HOVER = (0.0, 0.0, 0.0)


def cubic(p0, v0, a0, j0, t):
    """A neighbour on a cubic: position, velocity, acceleration at ``t``."""
    return ([p0[c] + v0[c] * t + a0[c] * t * t / 2 + j0[c] * t ** 3 / 6 for c in range(3)],
            [v0[c] + a0[c] * t + j0[c] * t * t / 2 for c in range(3)],
            [a0[c] + j0[c] * t for c in range(3)])


def test_the_prediction_is_exact_for_a_neighbour_on_a_cubic():
    """Held at t = 0, predicted over the age: position, velocity, acceleration of a cubic and a
    nominal on a quadratic, to rounding (a few ulps of the largest term)."""
    rnd = random.Random(3)
    for _ in range(50):
        p0, v0, a0, j0 = ([rnd.uniform(-3, 3) for _ in range(3)] for _ in range(4))
        n0, n1, n2 = ([rnd.uniform(-2, 2) for _ in range(3)] for _ in range(3))
        for tau in (0.001, 0.05, 0.2, 0.5):
            row, jerk, nominal = predicted_neighbour((*p0, *v0, *a0), j0, (*n0, *n1, *n2), tau)
            p, v, a = cubic(p0, v0, a0, j0, tau)
            truth = [*p, *v, *a, *j0, *(n0[c] + n1[c] * tau + n2[c] * tau * tau / 2 for c in range(3)),
                     *(n1[c] + n2[c] * tau for c in range(3)), *n2]
            assert np.allclose([*row, *jerk, *nominal], truth, rtol=0, atol=1e-14 * 20)


def test_the_bounds_are_the_smaller_taylor_remainder_and_zero_at_age_zero():
    """``P = min(S τ⁴/24, 2 J τ³/6)``, ``V = min(S τ³/6, 2 J τ²/2)``: the snap bound for young
    copies, the jerk bound for old ones (they cross at τ = 4 J / S = 0.16 s); nothing at τ = 0,
    and the widening grows with the age."""
    S, J = BARRIER.snap, BARRIER.jerk
    for tau in (0.01, 0.1, 0.15, 0.17, 0.3, 1.0):
        P, V = prediction_bounds(tau, BARRIER)
        assert P == pytest.approx(min(S * tau ** 4 / 24, J * tau ** 3 / 3), rel=1e-15)
        assert V == pytest.approx(min(S * tau ** 3 / 6, J * tau ** 2), rel=1e-15)
    assert prediction_bounds(0.0, BARRIER) == (0.0, 0.0)
    pair = dict(d=(1.4, 0.1, 0.0), e=(-0.5, 0.2, 0.0), ad=(0.1, 0.0, 0.0), an=(-0.2, 0.1, 0.0))
    widths = [age_widening(tau=tau, barrier=BARRIER, **pair) for tau in (0.0, 0.02, 0.05, 0.1, 0.2, 0.4)]
    assert widths[0] == 0.0 and all(b > a for a, b in zip(widths, widths[1:]))


def barrier_condition(d, e, a_rel, barrier):
    """``s̈ + k1 ṡ + k0 (s - d_p)`` of a pair: relative position, velocity, acceleration."""
    s = np.linalg.norm(d)
    n = d / s
    sideways = e - (n @ e) * n
    return sideways @ sideways / s + n @ a_rel + barrier.k1 * (n @ e) + barrier.k0 * (s - barrier.d_s - barrier.margin)


def test_the_widening_bounds_the_condition_on_any_present_the_bounds_allow():
    """The predicted pair against presents off the prediction by up to ``P`` in position and
    ``V`` in velocity and in the neighbour's nominal, along the directions that move the
    condition most (the pair's sideways relative velocity, the line of sight, across it; head
    on, or passing at up to 3 m/s): the condition moves by at most ``k0 E`` (``age_widening``,
    which bounds the move either way) in every case, and by more than half of it in some (91 %
    measured: the bound is not loose by orders). It fails with the centripetal term's bound left
    out, and with ``k1 W`` left out (both tried)."""
    rnd = random.Random(5)
    worst = 0.0
    for _ in range(3000):
        s_hat = rnd.uniform(1.3, 3.0)
        n_hat = np.array([rnd.gauss(0, 1), rnd.gauss(0, 1), 0.3 * rnd.gauss(0, 1)])
        n_hat /= np.linalg.norm(n_hat)
        across = np.cross(n_hat, [0.0, 0.0, 1.0])
        across /= np.linalg.norm(across)
        e_hat = -rnd.uniform(0.0, 2.5) * n_hat + rnd.uniform(-3.0, 3.0) * across
        ad, an_hat = (np.array([rnd.uniform(-1, 1) for _ in range(3)]) for _ in range(2))
        tau = rnd.uniform(0.02, 0.2)
        P, V = prediction_bounds(tau, BARRIER)
        widening = age_widening(tuple(s_hat * n_hat), tuple(e_hat), tuple(ad), tuple(an_hat), tau, BARRIER)
        predicted = barrier_condition(s_hat * n_hat, e_hat, ad - an_hat, BARRIER)
        sideways = e_hat - (n_hat @ e_hat) * n_hat
        slower = sideways / max(np.linalg.norm(sideways), 1e-12)
        for dp in (P * n_hat, P * across, -P * across, P * rnd.choice([-1, 1]) * slower):
            for dv in (V * slower, V * n_hat, rnd.uniform(0, V) * slower + rnd.uniform(0, V) * n_hat / 2):
                # the neighbour's true state is the prediction minus (dp, dv): d and e move by +dp, +dv
                true = barrier_condition(s_hat * n_hat + dp, e_hat + dv, ad - (an_hat - V * n_hat), BARRIER)
                error = abs(true - predicted)
                assert error <= BARRIER.k0 * widening, (tau, error, widening)
                worst = max(worst, error / (BARRIER.k0 * widening))
    assert worst > 0.5, worst


def test_at_age_zero_the_age_aware_filter_is_the_barrier_filter_bitwise():
    """Where there is no radio (every age 0) method 2 computes what method 1 does, bit for bit,
    active or not."""
    rnd = random.Random(8)
    actives = 0
    for _ in range(200):
        state = [rnd.uniform(-1, 1) for _ in range(6)] + [rnd.uniform(-0.2, 0.2) for _ in range(3)] + [0.0] * 3
        slots = []
        for _ in range(3):
            u = [rnd.gauss(0, 1) for _ in range(3)]
            n = math.sqrt(sum(c * c for c in u))
            s = rnd.uniform(1.3, 3.0)
            slots.append([state[c] + s * u[c] / n for c in range(3)] + [rnd.uniform(-1.5, 1.5) for _ in range(6)])
        options = dict(neighbour_jerks=[[rnd.uniform(-1, 1) for _ in range(3)] for _ in slots],
                       neighbour_nominal=[[rnd.uniform(-1, 1) for _ in range(9)] for _ in slots],
                       slot_share=[0.5, 1.0, 0.5], barrier=BARRIER)
        ad = [rnd.uniform(-1, 1) for _ in range(9)]
        fresh = supervisor_values(state, (9.81, 0, 0, 0), ad[:3], ad[3:6], ad[6:], slots, method=1, **options)
        aged = supervisor_values(state, (9.81, 0, 0, 0), ad[:3], ad[3:6], ad[6:], slots, method=2,
                                 neighbour_ages=[0.0] * 3, **options)
        assert [bits(float(v)) for v in aged] == [bits(float(v)) for v in fresh]
        actives += fresh[0]
    assert 40 <= actives <= 160


def true_condition(own, a, neighbour, barrier):
    """``dᵀ(a - a_j) - B`` of the true pair (the barrier at ``d_s + margin``): >= 0 is the
    certificate's condition (the neighbour's acceleration its nominal: it does not watch back)."""
    d = np.subtract(own[0], neighbour[0])
    e = np.subtract(own[1], neighbour[1])
    s = np.linalg.norm(d)
    de = d @ e
    B = -(e @ e - de * de / (s * s)) - barrier.k1 * de - barrier.k0 * s * (s - (barrier.d_s + barrier.margin))
    return d @ (np.asarray(a) - neighbour[2]) - B


def closing_case(rnd, worst: str):
    """A quad and a neighbour closing in, the neighbour's copy ``tau`` old: ``(held copy,
    jerk, nominal, tau, true present (p, v, a_j), own state, own a_d)``.

    The neighbour's nominal is its acceleration (it keeps to its path: share 1).  From the copy
    on it moves with its snap at the bound (``worst = "snap"``: position and velocity off the
    prediction by the bound's ``P`` and ``V``) or with its nominal's third derivative at the
    bound (``"nominal"``: the nominal off by ``V``), either way towards the quad; or passing by
    (``"sideways"``: up to 1.5 m/s across the line of sight) with its snap at the bound along the
    pair's sideways relative velocity, so that the true one is smaller than predicted and the
    centripetal part of the distance's acceleration with it.
    """
    S = BARRIER.snap
    s0 = rnd.uniform(1.6, 2.6)
    u = np.array([rnd.gauss(0, 1), rnd.gauss(0, 1), 0.2 * rnd.gauss(0, 1)])
    u /= np.linalg.norm(u)                                # from the quad to the neighbour
    tau = rnd.uniform(0.03, 0.2)
    p0 = s0 * u
    v0 = -rnd.uniform(0.8, 2.0) * u + rnd.uniform(-0.3, 0.3) * np.array([-u[1], u[0], 0.0])
    a0 = np.array([rnd.uniform(-0.5, 0.5) for _ in range(3)])
    j0 = np.array([rnd.uniform(-1.0, 1.0) for _ in range(3)])
    towards = -u
    # the true present: the cubic of the copy plus the worst deviation the assumptions allow
    p, v, a = (np.array(x) for x in cubic(p0, v0, a0, j0, tau))
    if worst == "sideways":
        across = rnd.uniform(-1.5, 1.5) * np.array([-u[1], u[0], 0.0]) / np.hypot(u[0], u[1])
        v0, v = v0 + across, v + across
        p = p + across * tau
    own = ([0.0, 0.0, 0.0], [rnd.uniform(-0.3, 0.3) for _ in range(3)])
    if worst == "sideways":
        e = np.subtract(own[1], v)
        sideways = e - (e @ u) * u
        towards = sideways / np.linalg.norm(sideways)     # the neighbour's velocity along it: less of it
    if worst in ("snap", "sideways"):
        p, v, a = p + S * tau ** 4 / 24 * towards, v + S * tau ** 3 / 6 * towards, a + S * tau ** 2 / 2 * towards
        nominal, truth_nominal = (*a0, *j0, 0.0, 0.0, 0.0), a - S * tau ** 2 / 2 * towards
    else:
        p, v = p + S * tau ** 5 / 120 * towards, v + S * tau ** 4 / 24 * towards
        nominal, truth_nominal = (*a0, *j0, 0.0, 0.0, 0.0), a + S * tau ** 3 / 6 * towards
    ad = tuple(rnd.uniform(-0.5, 0.5) for _ in range(3))
    return (*p0, *v0, *a0), tuple(j0), nominal, tau, (p, v, truth_nominal), own, ad


@pytest.mark.parametrize("worst", ["snap", "nominal", "sideways"])
def test_a_pair_closing_with_old_information_is_held_by_the_age_aware_filter(worst):
    """A neighbour that does not watch back closes in while its copy is up to ``age_max`` old,
    deviating from the prediction as far as the assumptions allow, towards the quad.  The
    age-aware filter's command meets the barrier condition of the *true* pair (to the soft QP's
    fraction of the deficit and the bound's 0.05 %) in every case, and is active whenever the
    nominal breaks it; the barrier filter on the held copy breaks it in most of them."""
    rnd = random.Random({"snap": 11, "nominal": 12, "sideways": 13}[worst])
    broken = kept = 0
    for _ in range(300):
        held, jerk, nominal, tau, truth, own, ad = closing_case(rnd, worst)
        state = (*own[0], *own[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        common = dict(neighbour_jerks=[jerk], neighbour_nominal=[nominal], slot_share=[1.0], barrier=BARRIER)
        aged = supervisor_values(state, (9.81, 0, 0, 0), ad, HOVER, HOVER, [held], method=2,
                                 neighbour_ages=[tau], **common)
        fresh = supervisor_values(state, (9.81, 0, 0, 0), ad, HOVER, HOVER, [held], method=1, **common)
        a, a_fresh = np.array(aged[6:9]), np.array(fresh[6:9])
        change = np.linalg.norm(a - ad)
        if change > BARRIER.a_max / 2:
            continue                                      # the bound, not the certificate, decides
        kept += 1
        s = np.linalg.norm(truth[0])
        at_nominal = true_condition(own, ad, truth, BARRIER)
        assert aged[0] or at_nominal >= 0.0, (tau, at_nominal)
        tolerance = 2.0 * (SOFT + 5e-4) * s * change + 1e-12
        assert true_condition(own, a, truth, BARRIER) >= -tolerance, (tau, true_condition(own, a, truth, BARRIER))
        broken += true_condition(own, a_fresh, truth, BARRIER) < -tolerance
    assert kept >= 150 and broken >= kept // 2, (kept, broken)


def test_a_pair_far_apart_is_left_alone():
    """10 m apart and closing at 1 m/s with a copy 0.1 s or ``age_max`` (0.2 s) old: the margin
    widens by 0.12 m or 1.03 m, no constraint binds, the command passes through bit for bit."""
    rnd = random.Random(2)
    for tau in (0.1, BARRIER.age_max):
        for _ in range(20):
            state = [0.0, 0.0, -5.0] + [rnd.uniform(-0.5, 0.5) for _ in range(3)] + [0.0] * 6
            held = [10.0, rnd.uniform(-1, 1), -5.0, -1.0, 0.0, 0.0] + [rnd.uniform(-0.5, 0.5) for _ in range(3)]
            command = (rnd.uniform(8, 11), 0.01, -0.02, 0.0)
            out = supervisor_values(state, command, (0.3, -0.2, 0.0), HOVER, HOVER, [held], method=2,
                                    neighbour_jerks=[(0.5, 0.0, 0.0)], neighbour_ages=[tau], barrier=BARRIER)
            assert not out[0]
            assert [bits(v) for v in out[2:6]] == [bits(v) for v in command]


def test_past_age_max_the_quad_takes_the_whole_deficit():
    """Just below ``age_max`` the quad takes its share (1/2) of the pair's deficit, just above it
    all of it: the command is then the one with share 1 at the same age."""
    held = [1.5, 0.1, -5.0, -1.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    state = (0.0, 0.0, -5.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    barrier = BARRIER._replace(turn=0.0)

    def command(tau, share):
        return supervisor_values(state, (9.81, 0, 0, 0), (0.5, 0.0, 0.0), HOVER, HOVER, [held], method=2,
                                 neighbour_jerks=[(0.0, 0.0, 0.0)], slot_share=[share], neighbour_ages=[tau],
                                 barrier=barrier)[6:9]
    below, above = barrier.age_max * (1 - 1e-9), barrier.age_max * (1 + 1e-9)
    assert np.linalg.norm(np.subtract(command(below, 0.5), command(below, 1.0))) > 0.1      # the share matters
    assert command(above, 0.5) == command(above, 1.0)                                       # past age_max: 1
    assert np.linalg.norm(np.subtract(command(below, 0.5), command(above, 0.5))) > 0.1


def test_age_aware_feedforward_matches_finite_differences():
    """ȧ_cmd, ä_cmd and ξ̇*, ξ̈* of method 2 (a copy 80 ms old on a lossless link: the age stays
    constant) vs central differences along a closed loop, a constraint binding throughout: the
    widening's derivatives enter exactly."""
    assert_feedforward_matches_finite_differences((1.8, 0.3, -5.1), (-0.6, 0.1, 0.0), sine_desired((1.0, 0.0, 0.0)),
                                                  n=600, checked=(50, 300, 550), method=2, barrier=BARRIER,
                                                  neighbour_jerks=[(0.0, 0.0, 0.0)], neighbour_ages=[0.08])


def test_method_2_without_a_radio_runs_as_method_1_bitwise(arrowhead):
    """The committed arrowhead (no radio: every age input 0) under set cbf with every supervisor
    switched to method 2: bitwise the cbf run over 3 s, through the filter's first activations
    (1.764 s)."""
    outputs = ["*_plant.x", "*_plant.y", "*_plant.z", "*_supervisor.active"]
    cbf = simulate(arrowhead, parameter_set="cbf", stop_time=3.0, outputs=outputs)
    aged = simulate(arrowhead, parameter_set="cbf", stop_time=3.0, outputs=outputs,
                    start_values={f"{q}_supervisor.method": 2 for q in ("leader", "follower1", "follower2")})
    assert any(cbf[name].any() for name in cbf.dtype.names if name.endswith(".active"))
    for name in cbf.dtype.names:
        assert cbf[name].tobytes() == aged[name].tobytes(), name
