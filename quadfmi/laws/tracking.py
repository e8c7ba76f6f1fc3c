"""The tracking controller: eqs. (8)-(12), i.e. (16)-(20) with the full altitude loop ``ρ2``.

Position loop (8) with ``ψ_d = 0``::

    ρ1 = -ẍ* + a1 tanh(α ex + β ėx) + a2 tanh(β ėx)
    σ1 =  ÿ* - b1 tanh(γ ey + δ ėy) - b2 tanh(δ ėy)
    ρ2 = -z̈* + c1 tanh(ρ ez + η ėz) + c2 tanh(η ėz)

(``e = position - reference``).  The paper divides ``ẍ*`` and ``ÿ*`` by ``cos ψ`` of the
measured yaw; here by ``cos ψ_d = 1``.  The two agree in the paper's runs (the yaw loop keeps
``ψ ≡ 0`` from ``ψ(0) = ψ̇(0) = 0``), and with the measured ``ψ`` the second derivative ``ρ̈``
would depend on ``ψ̈``, i.e. on the torque being computed (an algebraic loop).

Thrust (9) ``Ub = m Ū / cos φ`` with the measured roll ``φ``; desired attitude (10).  These
equal the flatness inverse (26) of the desired acceleration ``a_d = (-ρ1, σ1, -ρ2)`` except for
the measured ``cos φ`` in (9), so (10) is computed by :func:`flatness_inverse_jet`.

Exact feedforward ``ξ̇_d``, ``ξ̈_d`` for (11), computed in order, without algebraic loop:

1. ``ρ`` from position, velocity and the reference; ``Ū``; ``Ub`` (9);
2. the plant's acceleration from the measured attitude and this ``Ub`` (eq. 3; no measured
   acceleration is used);
3. ``ρ̇`` (needs that acceleration and the reference jerk); ``Ū̇``; ``U̇b`` (needs ``φ̇`` from the
   body rates);
4. the plant's jerk ``d/dt[R(-e3)] Ub/m + R(-e3) U̇b/m = R(ω × (-e3)) Ub/m + R(-e3) U̇b/m``;
5. ``ρ̈`` (needs the jerk and the reference snap);
6. ``ξ_d, ξ̇_d, ξ̈_d`` by the flatness inverse of ``(a_d, ȧ_d, ä_d)``; ``T`` (11) and ``M`` (12).

The only approximation is the one of the model itself: the plant's acceleration and jerk are
those of eq. (3) under the commanded ``Ub`` — exact for the project's plant.

For the supervisor, which applies another thrust under evasion, the law also publishes per axis
the partial derivatives of ``a_d`` (diagonal for (8): axis ``k`` of ``a_d`` depends on axis ``k``
of the position and velocity errors only), ``P = ∂a_d/∂p``, ``V = ∂a_d/∂v``, the rate ``V̇`` along
the tracking command and ``H = ∂V/∂v``: with ``δ = a - a_t`` the own acceleration under another
command less the one under the tracking thrust (and ``j - j_t`` likewise for the jerk)::

    ȧ_d(a) = ȧ_d + V δ,     ä_d(a, j) = ä_d + V (j - j_t) + δ (P + 2 V̇ + H δ)

exactly (see :func:`desired_partials`).
"""

from __future__ import annotations

from typing import NamedTuple

from .attitude import attitude_frame, attitude_torque
from .backend import tanh
from .flatness import flatness_inverse_jet


class TrackingGains(NamedTuple):
    """Position-loop gains of eq. (8) (paper: all 1 except ``rho = 2``)."""
    a1: float = 1.0
    a2: float = 1.0
    b1: float = 1.0
    b2: float = 1.0
    c1: float = 1.0
    c2: float = 1.0
    alpha: float = 1.0
    beta: float = 1.0
    gamma: float = 1.0
    delta: float = 1.0
    rho: float = 2.0
    eta: float = 1.0


class Model(NamedTuple):
    """Quadrotor model (paper: ``m = 1``, ``J = diag(0.125, 0.125, 0.25)/4``, ``g = 9.81``)."""
    m: float = 1.0
    Jxx: float = 0.125 / 4
    Jyy: float = 0.125 / 4
    Jzz: float = 0.25 / 4
    g: float = 9.81


#: The paper's ``D1 = D2 = 5 I`` as row-major 9-tuples.
PAPER_D = (5.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 5.0)


class TrackingOutput(NamedTuple):
    """Result of :func:`tracking_law`."""
    Ub: float
    Mx: float
    My: float
    Mz: float
    phi_d: float
    theta_d: float
    psi_d: float
    dphi_d: float
    dtheta_d: float
    dpsi_d: float
    ddphi_d: float
    ddtheta_d: float
    ddpsi_d: float
    ad_x: float
    ad_y: float
    ad_z: float
    ad_dot_x: float
    ad_dot_y: float
    ad_dot_z: float
    ad_ddot_x: float
    ad_ddot_y: float
    ad_ddot_z: float
    ad_dp_x: float
    ad_dp_y: float
    ad_dp_z: float
    ad_dv_x: float
    ad_dv_y: float
    ad_dv_z: float
    ad_dv_dot_x: float
    ad_dv_dot_y: float
    ad_dv_dot_z: float
    ad_dv_dv_x: float
    ad_dv_dv_y: float
    ad_dv_dv_z: float


def _tanh_terms(k1: float, k2: float, ga: float, gb: float, e: float, e1: float, e2: float, e3: float):
    """``k1 tanh(ga e + gb ė) + k2 tanh(gb ė)`` and two time derivatives (``e1 = ė`` ...)."""
    u = ga * e + gb * e1
    u1 = ga * e1 + gb * e2
    u2 = ga * e2 + gb * e3
    w = gb * e1
    w1 = gb * e2
    w2 = gb * e3
    tu = tanh(u)
    tw = tanh(w)
    su = 1.0 - tu * tu
    sw = 1.0 - tw * tw
    return (k1 * tu + k2 * tw,
            k1 * su * u1 + k2 * sw * w1,
            k1 * su * (u2 - 2.0 * tu * u1 * u1) + k2 * sw * (w2 - 2.0 * tw * w1 * w1))


def desired_partials(k1, k2, ga, gb, tu, tw, u1, w1):
    """One axis of ``a_d = a_ref - (k1 tanh u + k2 tanh w)``, ``u = ga e + gb ė``, ``w = gb ė``:
    ``P = ∂a_d/∂e``, ``V = ∂a_d/∂ė``, its rate ``V̇`` (``u̇ = u1``, ``ẇ = w1``) and ``H = ∂V/∂ė``.

    ``tu, tw`` are ``tanh u, tanh w``; ``d/du (1 - tanh² u) = -2 tanh u (1 - tanh² u)``.  Along any
    motion ``ä_d = s_ref + Ṗ ė + P ë + V̇ ë + V e⃛`` with ``Ṗ = ∂P/∂e ė + H_eė ë`` and
    ``V̇ = H_eė ė + H ë``, so an acceleration ``ë + δ`` instead of ``ë`` adds ``V δ`` to ``ȧ_d``
    and ``V Δe⃛ + δ (P + 2 V̇ + H δ)`` to ``ä_d`` (the mixed partial ``H_eė`` cancels).
    """
    su, sw = 1.0 - tu * tu, 1.0 - tw * tw
    cu, cw = k1 * tu * su, k2 * tw * sw
    return (-k1 * su * ga, -(k1 * su + k2 * sw) * gb, (cu * u1 + cw * w1) * gb * 2.0,
            (cu + cw) * gb * gb * 2.0)


def position_loop(e, ed, k1, k2, ga, gb):
    """One axis of eq. (8) at value level: ``k1 tanh(ga e + gb ė) + k2 tanh(gb ė)``."""
    return k1 * tanh(ga * e + gb * ed) + k2 * tanh(gb * ed)


def tracking_law(state, ref, gains=TrackingGains(), D1=PAPER_D, D2=PAPER_D, model=Model()) -> TrackingOutput:
    """Thrust, torques and desired attitude of the tracking controller (eqs. 8-12).

    Parameters
    ----------
    state : 12-sequence
        Own plant state ``x, y, z, vx, vy, vz, phi, theta, psi, p, q, r`` (NED; ``p, q, r`` body rates).
    ref : 15-sequence
        Reference position, velocity, acceleration, jerk, snap:
        ``x_ref, y_ref, z_ref, vx_ref, ..., sz_ref`` (the outputs of the formation reference).
    gains : TrackingGains or 12-sequence
        ``a1 a2 b1 b2 c1 c2 alpha beta gamma delta rho eta``.
    D1, D2 : 9-sequences
        Attitude-loop gains, row-major.
    model : Model or 5-sequence
        ``m, Jxx, Jyy, Jzz, g``.
    """
    return TrackingOutput._make(tracking_values(state, ref, gains, D1, D2, model))


def tracking_values(state, ref, gains=TrackingGains(), D1=PAPER_D, D2=PAPER_D, model=Model()) -> tuple:
    """:func:`tracking_law` as a plain tuple in the field order of :class:`TrackingOutput` (faster)."""
    x, y, z, vx, vy, vz, phi, theta, psi, p, q, r = state
    (xr, yr, zr, vxr, vyr, vzr, axr, ayr, azr, jxr, jyr, jzr, sxr, syr, szr) = ref
    a1, a2, b1, b2, c1, c2, alpha, beta, gamma, delta, rho, eta = gains
    m, Jxx, Jyy, Jzz, g = model

    # R(ξ) columns 1, 2 and the thrust direction n = R (0, 0, -1)
    (cf, sf, ct, st, cp, sp, r1x, r1y, r1z, r2x, r2y, r2z,
     nx, ny, nz) = attitude_frame(phi, theta, psi)

    ex, ey, ez = x - xr, y - yr, z - zr
    ex1, ey1, ez1 = vx - vxr, vy - vyr, vz - vzr

    # 1. value level: ρ, Ū, Ub (9).  Per axis k1 tanh(u) + k2 tanh(w), u = ga e + gb ė, w = gb ė
    Tux = tanh(alpha * ex + beta * ex1)
    Twx = tanh(beta * ex1)
    Tuy = tanh(gamma * ey + delta * ey1)
    Twy = tanh(delta * ey1)
    Tuz = tanh(rho * ez + eta * ez1)
    Twz = tanh(eta * ez1)
    rho1 = -axr + a1 * Tux + a2 * Twx
    sig1 = ayr - b1 * Tuy - b2 * Twy
    rho2 = -azr + c1 * Tuz + c2 * Twz
    G = rho2 + g
    Nb = (rho1 * rho1 + G * G) ** 0.5          # Ū
    Ub = m * Nb / cf
    # 2. the plant's acceleration under this Ub
    k = Ub / m
    ex2 = nx * k - axr
    ey2 = ny * k - ayr
    ez2 = nz * k + g - azr
    # 3. first derivatives: ρ̇, Ū̇, U̇b  (d/dt tanh u = (1 - tanh² u) u̇)
    Sux, Swx = 1.0 - Tux * Tux, 1.0 - Twx * Twx
    Suy, Swy = 1.0 - Tuy * Tuy, 1.0 - Twy * Twy
    Suz, Swz = 1.0 - Tuz * Tuz, 1.0 - Twz * Twz
    ux1, wx1 = alpha * ex1 + beta * ex2, beta * ex2
    uy1, wy1 = gamma * ey1 + delta * ey2, delta * ey2
    uz1, wz1 = rho * ez1 + eta * ez2, eta * ez2
    rho1_1 = -jxr + a1 * Sux * ux1 + a2 * Swx * wx1
    sig1_1 = jyr - b1 * Suy * uy1 - b2 * Swy * wy1
    rho2_1 = -jzr + c1 * Suz * uz1 + c2 * Swz * wz1
    Nb1 = (rho1 * rho1_1 + G * rho2_1) / Nb
    dphi = p + (q * sf + r * cf) * st / ct
    Ub1 = m * (Nb1 + Nb * sf / cf * dphi) / cf
    # 4. the plant's jerk: R (-q, p, 0) Ub/m + n U̇b/m
    k1 = Ub1 / m
    ex3 = (-q * r1x + p * r2x) * k + nx * k1 - jxr
    ey3 = (-q * r1y + p * r2y) * k + ny * k1 - jyr
    ez3 = (-q * r1z + p * r2z) * k + nz * k1 - jzr
    # 5. second derivatives ρ̈  (d²/dt² tanh u = (1 - tanh² u)(ü - 2 tanh u u̇²))
    ux2, wx2 = alpha * ex2 + beta * ex3, beta * ex3
    uy2, wy2 = gamma * ey2 + delta * ey3, delta * ey3
    uz2, wz2 = rho * ez2 + eta * ez3, eta * ez3
    rho1_2 = (-sxr + a1 * Sux * (ux2 - 2.0 * Tux * ux1 * ux1)
              + a2 * Swx * (wx2 - 2.0 * Twx * wx1 * wx1))
    sig1_2 = (syr - b1 * Suy * (uy2 - 2.0 * Tuy * uy1 * uy1)
              - b2 * Swy * (wy2 - 2.0 * Twy * wy1 * wy1))
    rho2_2 = (-szr + c1 * Suz * (uz2 - 2.0 * Tuz * uz1 * uz1)
              + c2 * Swz * (wz2 - 2.0 * Twz * wz1 * wz1))
    # 6. ξ_d and derivatives: flatness inverse of a_d = (-ρ1, σ1, -ρ2), ψ_d = 0
    ad = (-rho1, sig1, -rho2)
    ad1 = (-rho1_1, sig1_1, -rho2_1)
    ad2 = (-rho1_2, sig1_2, -rho2_2)
    (_, _, _, _, _, _, phd, phd1, phd2, thd, thd1, thd2) = flatness_inverse_jet(ad, ad1, ad2, g)
    Mx, My, Mz = attitude_torque(phi, theta, psi, p, q, r,
                                 phd, thd, 0.0, phd1, thd1, 0.0, phd2, thd2, 0.0,
                                 D1, D2, Jxx, Jyy, Jzz)
    # the partials of a_d for the supervisor's evasive feedforward, P, V, V̇, H per axis
    px, vx_, dvx, hx = desired_partials(a1, a2, alpha, beta, Tux, Twx, ux1, wx1)
    py, vy_, dvy, hy = desired_partials(b1, b2, gamma, delta, Tuy, Twy, uy1, wy1)
    pz, vz_, dvz, hz = desired_partials(c1, c2, rho, eta, Tuz, Twz, uz1, wz1)
    return (Ub, Mx, My, Mz, phd, thd, 0.0, phd1, thd1, 0.0, phd2, thd2, 0.0,
            ad[0], ad[1], ad[2], ad1[0], ad1[1], ad1[2], ad2[0], ad2[1], ad2[2],
            px, py, pz, vx_, vy_, vz_, dvx, dvy, dvz, hx, hy, hz)
