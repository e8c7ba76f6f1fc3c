"""The tracking law (eqs. 8-12), the flatness inverse (26) and the attitude loop, as plain functions.

The closed-loop checks integrate eq. (3) with a plain RK4 in which the law is evaluated at
every stage (continuous-time control), so the simulated trajectory is the one the law's exact
derivatives describe.
"""

import math
import random
import sys

import pytest

from quadfmi.laws import (PAPER_D, Model, PathParameters, TrackingGains, attitude_torque, body_rates,
                          euler_rates, flatness_inverse, flatness_inverse_jet, forward_acceleration,
                          slot_reference, tracking_law)

EPS = sys.float_info.epsilon
MODEL = Model()
G = MODEL.g


def plant_rhs(s, Ub, M, model=MODEL):
    """Eq. (3): d/dt of (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r), diagonal J."""
    m, Jxx, Jyy, Jzz, g = model
    x, y, z, vx, vy, vz, phi, theta, psi, p, q, r = s
    ax, ay, az = forward_acceleration(phi, theta, psi, Ub, m, g)
    dphi, dtheta, dpsi = euler_rates(phi, theta, p, q, r)
    hx, hy, hz = Jxx * p, Jyy * q, Jzz * r
    # J ω̇ = (J ω) × ω + M
    return (vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi,
            (hy * r - hz * q + M[0]) / Jxx, (hz * p - hx * r + M[1]) / Jyy, (hx * q - hy * p + M[2]) / Jzz)


def rk4(f, s, t, h):
    k1 = f(t, s)
    k2 = f(t + h / 2, [a + h / 2 * b for a, b in zip(s, k1)])
    k3 = f(t + h / 2, [a + h / 2 * b for a, b in zip(s, k2)])
    k4 = f(t + h, [a + h * b for a, b in zip(s, k3)])
    return [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]


def closed_loop(s0, ref_of_t, T, h, gains=TrackingGains(), D1=PAPER_D, D2=PAPER_D):
    """Continuous-time closed loop: samples ``(t, state, TrackingOutput)`` every step."""
    def f(t, s):
        out = tracking_law(s, ref_of_t(t), gains, D1, D2, MODEL)
        return plant_rhs(s, out.Ub, out[1:4])
    s, out = list(s0), []
    n = round(T / h)
    for k in range(n + 1):
        t = k * h
        out.append((t, s, tracking_law(s, ref_of_t(t), gains, D1, D2, MODEL)))
        if k < n:
            s = rk4(f, s, t, h)
    return out


# a reference with vertical motion, so the altitude loop ρ2 and its derivatives are exercised
def climbing_reference(t):
    base = list(slot_reference(PathParameters(), t, -1.0, 1.0)[:15])
    w = 0.8
    base[2] += 1.5 * math.sin(w * t)
    for k in range(1, 5):
        base[3 * k + 2] = 1.5 * w ** k * math.sin(w * t + k * math.pi / 2)
    return base


def test_zero_error_gives_the_reference_acceleration():
    rnd = random.Random(3)
    for _ in range(20):
        ref = [rnd.uniform(-3, 3) for _ in range(15)]
        ref[8] = rnd.uniform(-2, 2)             # |z̈*| < g - c1 - c2
        state = ref[:6] + [rnd.uniform(-0.3, 0.3) for _ in range(3)] + [rnd.uniform(-1, 1) for _ in range(3)]
        out = tracking_law(state, ref)
        assert (out.ad_x, out.ad_y, out.ad_z) == pytest.approx(ref[6:9], abs=8 * EPS * 3)


#: Gains that differ on every axis and between the two terms of each (the paper's are all 1 but
#: rho = 2, which hides a gain of one axis used on another); stable, c1 + c2 < g - |z̈*|.
DISTINCT_GAINS = TrackingGains(a1=1.3, a2=0.7, b1=0.9, b2=1.4, c1=1.1, c2=0.6,
                               alpha=0.8, beta=1.2, gamma=1.5, delta=0.9, rho=2.2, eta=1.3)
DISTINCT_D1 = (4.0, 0.0, 0.0, 0.0, 5.5, 0.0, 0.0, 0.0, 6.5)
DISTINCT_D2 = (3.5, 0.0, 0.0, 0.0, 4.5, 0.0, 0.0, 0.0, 5.0)


def test_each_axis_uses_its_own_gains():
    """a_d = (-ρ1, σ1, -ρ2) of eq. (8) written out per axis with gains distinct on every axis."""
    k = DISTINCT_GAINS
    rnd = random.Random(17)
    for _ in range(20):
        ref = [rnd.uniform(-2, 2) for _ in range(15)]
        state = [rnd.uniform(-2, 2) for _ in range(6)] + [rnd.uniform(-0.3, 0.3) for _ in range(3)] + \
            [rnd.uniform(-1, 1) for _ in range(3)]
        e = [state[i] - ref[i] for i in range(3)]
        ed = [state[3 + i] - ref[3 + i] for i in range(3)]
        rho1 = -ref[6] + k.a1 * math.tanh(k.alpha * e[0] + k.beta * ed[0]) + k.a2 * math.tanh(k.beta * ed[0])
        sig1 = ref[7] - k.b1 * math.tanh(k.gamma * e[1] + k.delta * ed[1]) - k.b2 * math.tanh(k.delta * ed[1])
        rho2 = -ref[8] + k.c1 * math.tanh(k.rho * e[2] + k.eta * ed[2]) + k.c2 * math.tanh(k.eta * ed[2])
        out = tracking_law(state, ref, DISTINCT_GAINS, DISTINCT_D1, DISTINCT_D2)
        assert (out.ad_x, out.ad_y, out.ad_z) == pytest.approx((-rho1, sig1, -rho2), abs=16 * EPS * 10)


def test_flatness_inverse_round_trips_through_the_force_equation():
    rnd = random.Random(5)
    for _ in range(50):
        a = (rnd.uniform(-6, 6), rnd.uniform(-6, 6), rnd.uniform(-8, 8))
        psi = rnd.uniform(-1.2, 1.2)
        U, phi, theta = flatness_inverse(*a, G, psi)
        m = rnd.uniform(0.5, 3.0)
        back = forward_acceleration(phi, theta, psi, m * U, m, G)
        assert back == pytest.approx(a, abs=32 * EPS * (G + 10))
        # and the paper's arcsin form of eq. (26), with cos φ in the last line
        fx, fy = -a[0] / U, -a[1] / U
        assert phi == pytest.approx(math.asin(fx * math.sin(psi) - fy * math.cos(psi)), abs=1e-12)
        assert theta == pytest.approx(math.asin((fx * math.cos(psi) + fy * math.sin(psi)) / math.cos(phi)),
                                      abs=1e-12)


def test_flatness_jet_derivatives():
    """(U, φ, θ) derivatives vs finite differences along a polynomial a(t), ψ(t)."""
    def a_of(t):
        return ((1.0 + 0.5 * t - 0.3 * t * t, -0.4 + 0.2 * t + 0.25 * t * t, 0.7 - 0.6 * t + 0.1 * t * t),
                (0.5 - 0.6 * t, 0.2 + 0.5 * t, -0.6 + 0.2 * t), (-0.6, 0.5, 0.2))
    psi = lambda t: (0.3 + 0.4 * t - 0.2 * t * t, 0.4 - 0.4 * t, -0.4)
    def jet(t):
        return flatness_inverse_jet(*a_of(t), G, *psi(t))
    t, d = 0.4, 1e-3
    for base in (0, 3, 6, 9):          # N, U, phi, theta
        for k in (0, 1):
            num = (jet(t + d)[base + k] - jet(t - d)[base + k]) / (2 * d)
            num2 = (jet(t + d / 2)[base + k] - jet(t - d / 2)[base + k]) / d
            tol = 2 * (abs(num - num2) / 3 + 4 * EPS * 20 / d)
            assert jet(t)[base + k + 1] == pytest.approx(num2, abs=tol)


def test_eqs_9_10_are_the_flatness_inverse_of_the_desired_acceleration():
    """Ub, φ_d, θ_d of (9)-(10) equal eq. (26) of a_d = (-ρ1, σ1, -ρ2) except cos φ measured."""
    rnd = random.Random(7)
    for _ in range(20):
        ref = [rnd.uniform(-2, 2) for _ in range(15)]
        state = [rnd.uniform(-2, 2) for _ in range(6)] + [rnd.uniform(-0.4, 0.4), rnd.uniform(-0.4, 0.4), 0.0] + \
            [rnd.uniform(-1, 1) for _ in range(3)]
        out = tracking_law(state, ref)
        U, phi, theta = flatness_inverse(out.ad_x, out.ad_y, out.ad_z, G)
        assert (out.phi_d, out.theta_d) == pytest.approx((phi, theta), abs=1e-14)
        # (9): Ub = m Ū / cos φ with Ū = U cos φ_d
        assert out.Ub == pytest.approx(MODEL.m * U * math.cos(phi) / math.cos(state[6]), rel=1e-14)
        # with the measured roll equal to the desired one, (9) is the flatness thrust
        state[6] = out.phi_d
        assert tracking_law(state, ref).Ub == pytest.approx(MODEL.m * U, rel=1e-14)


def test_kinematics_round_trip():
    rnd = random.Random(11)
    for _ in range(20):
        phi, theta = rnd.uniform(-1, 1), rnd.uniform(-1.2, 1.2)
        w = [rnd.uniform(-2, 2) for _ in range(3)]
        assert body_rates(phi, theta, *euler_rates(phi, theta, *w)) == pytest.approx(w, abs=1e-13)


def test_attitude_loop_gives_eq_13_instantaneously():
    """With M of (12), the plant's ξ̈ equals T of (11): μ̈ = -D1 μ - D2 μ̇ (full D matrices)."""
    rnd = random.Random(13)
    D1 = (5.0, 0.7, -0.2, 0.7, 4.0, 0.3, -0.2, 0.3, 6.0)
    D2 = (3.0, -0.4, 0.1, -0.4, 5.0, 0.2, 0.1, 0.2, 4.0)
    for _ in range(10):
        s = [0.0] * 6 + [rnd.uniform(-0.6, 0.6) for _ in range(3)] + [rnd.uniform(-1, 1) for _ in range(3)]
        xd = [rnd.uniform(-0.5, 0.5) for _ in range(9)]
        M = attitude_torque(*s[6:12], *xd, D1, D2, MODEL.Jxx, MODEL.Jyy, MODEL.Jzz)
        # ξ̈ by central differences of ξ̇ = L(ξ) ω along the plant's own flow (M held)
        def xi_dd(h):
            def rates(step):
                st = rk4(lambda t, z: plant_rhs(z, 9.81, M), s, 0.0, step)
                return euler_rates(st[6], st[7], *st[9:12])
            return [(a - b) / (2 * h) for a, b in zip(rates(h), rates(-h))]
        coarse, fine = xi_dd(2e-4), xi_dd(1e-4)
        mu = [s[6 + i] - xd[i] for i in range(3)]
        dmu = [v - xd[3 + i] for i, v in enumerate(euler_rates(s[6], s[7], *s[9:12]))]
        T = [xd[6 + i] - sum(D1[3 * i + j] * mu[j] + D2[3 * i + j] * dmu[j] for j in range(3)) for i in range(3)]
        for i in range(3):
            # Richardson estimate of the difference's truncation error, + rounding of ξ̇ ~ 1 / h
            tol = 2 * (abs(coarse[i] - fine[i]) / 3 + 4 * EPS * 10 / 1e-4)
            assert fine[i] == pytest.approx(T[i], abs=tol)


@pytest.mark.parametrize("gains", ["paper", "distinct"])
@pytest.mark.parametrize("reference", ["circle", "climbing"])
def test_feedforward_matches_finite_differences_along_a_trajectory(reference, gains):
    """ξ̇_d, ξ̈_d and ȧ_d, ä_d of the law vs central differences of ξ_d(t), a_d(t) in closed loop,
    with the paper's gains and with gains distinct per axis (a derivative that takes another
    axis's gain shows only there)."""
    ref = climbing_reference if reference == "climbing" else \
        (lambda t: slot_reference(PathParameters(), t, -1.0, 1.0)[:15])
    h = 1e-3
    s0 = [12.0, 2.0, -4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    laws = dict(gains=DISTINCT_GAINS, D1=DISTINCT_D1, D2=DISTINCT_D2) if gains == "distinct" else {}
    traj = closed_loop(s0, ref, 1.5, h, **laws)
    fields = [("phi_d", "dphi_d", "ddphi_d"), ("theta_d", "dtheta_d", "ddtheta_d"),
              ("ad_x", "ad_dot_x", "ad_ddot_x"), ("ad_y", "ad_dot_y", "ad_ddot_y"),
              ("ad_z", "ad_dot_z", "ad_ddot_z")]
    for k in (100, 700, 1300):
        for f0, f1, f2 in fields:
            for lo, hi in ((f0, f1), (f1, f2)):
                val = lambda i: getattr(traj[i][2], lo)
                d1 = (val(k + 2) - val(k - 2)) / (4 * h)
                d2 = (val(k + 1) - val(k - 1)) / (2 * h)
                scale = 1.0 + abs(val(k))
                # Richardson error estimate of the h-difference, + rounding, + the RK4 error of the
                # sampled trajectory (O(h⁴) per unit time, far below the difference errors)
                tol = 2 * (abs(d1 - d2) / 3 + 4 * EPS * scale / h) + 1e-9
                assert getattr(traj[k][2], hi) == pytest.approx(d2, abs=tol), (lo, hi, k)


def test_attitude_error_follows_eq_13_in_continuous_closed_loop():
    """μ(t) of the RK4 closed loop vs the closed-form solution of μ̈ = -5 μ - 5 μ̇."""
    h = 2e-3
    traj = closed_loop([12.0, 2.0, -5.0] + [0.0] * 9, lambda t: slot_reference(PathParameters(), t, -1.0, 1.0)[:15],
                       3.0, h)
    out0 = traj[0][2]
    l1, l2 = (-5 + math.sqrt(5)) / 2, (-5 - math.sqrt(5)) / 2
    mu0 = [0.0 - out0.phi_d, 0.0 - out0.theta_d]
    dmu0 = [0.0 - out0.dphi_d, 0.0 - out0.dtheta_d]
    worst = 0.0
    for t, s, out in traj:
        for i, (des) in enumerate((out.phi_d, out.theta_d)):
            A = (dmu0[i] - l2 * mu0[i]) / (l1 - l2)
            B = mu0[i] - A
            worst = max(worst, abs((s[6 + i] - des) - (A * math.exp(l1 * t) + B * math.exp(l2 * t))))
    # RK4's global error on the linear μ dynamics: ~ (|λ2| h)⁴ max|μ0| (x10 for the constant)
    assert worst < 10 * (abs(l2) * h) ** 4 * max(map(abs, mu0)), worst
