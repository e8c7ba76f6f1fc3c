"""Rigid-body kinematics of eq. (2)-(3) and the computed-torque attitude loop (eqs. 11-12 / 19-20).

One attitude-loop function serves the tracking controller and the collision supervisor: both
hand it a desired attitude ``ξ_d`` with its exact first and second derivatives.

Eq. (12) simplifies with ``ω = M(ξ) ξ̇`` and ``H = L Ṁ L``::

    M = J M(ξ) (T + [H - L J⁻¹ S(J M ξ̇)] M ξ̇) = J (M(ξ) T + Ṁ ξ̇) + ω × (J ω)

which puts ``ξ̈ = T`` into the plant ``J ω̇ = (J ω) × ω + M`` exactly (``S(a) b = a × b``).
``J`` is diagonal (``Jxx, Jyy, Jzz``), as in the paper's examples.
"""

from __future__ import annotations

from .backend import cos, sin, tan


def attitude_frame(phi: float, theta: float, psi: float) -> tuple:
    """Trigonometry of the Euler angles and the body axes in the inertial frame (eq. 1).

    Returns ``(cos φ, sin φ, cos θ, sin θ, cos ψ, sin ψ, r1, r2, n)`` flattened to 15 floats:
    ``r1``, ``r2`` the first two columns of ``R(ξ)`` and ``n = R (0, 0, -1)`` the thrust direction.
    """
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    cp, sp = cos(psi), sin(psi)
    return (cf, sf, ct, st, cp, sp,
            ct * cp, ct * sp, -st,
            cp * st * sf - cf * sp, cf * cp + st * sf * sp, ct * sf,
            -(cp * st * cf + sf * sp), sf * cp - st * cf * sp, -ct * cf)


def euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    """``ξ̇ = L(ξ) ω_b`` (inverse of eq. 2); singular at ``θ = ±π/2``."""
    cf, sf = cos(phi), sin(phi)
    w = q * sf + r * cf
    return p + w * tan(theta), q * cf - r * sf, w / cos(theta)


def body_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> tuple[float, float, float]:
    """``ω_b = M(ξ) ξ̇`` (eq. 2)."""
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    return dphi - st * dpsi, cf * dtheta + ct * sf * dpsi, -sf * dtheta + ct * cf * dpsi


def attitude_torque(phi: float, theta: float, psi: float, p: float, q: float, r: float,
                    phi_d: float, theta_d: float, psi_d: float,
                    dphi_d: float, dtheta_d: float, dpsi_d: float,
                    ddphi_d: float, ddtheta_d: float, ddpsi_d: float,
                    D1: tuple, D2: tuple, Jxx: float, Jyy: float, Jzz: float) -> tuple[float, float, float]:
    """Body torques ``M`` of eqs. (11)-(12) for the desired attitude ``ξ_d, ξ̇_d, ξ̈_d``.

    ``D1``, ``D2`` are 3x3 gains as 9-tuples, row-major. Returns ``(Mx, My, Mz)``; with it the
    attitude error ``μ = ξ - ξ_d`` obeys ``μ̈ = -D1 μ - D2 μ̇`` (eq. 13) exactly.
    """
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    w = q * sf + r * cf
    dphi = p + w * st / ct
    dtheta = q * cf - r * sf
    dpsi = w / ct
    # attitude error and eq. (11)
    e1 = phi - phi_d
    e2 = theta - theta_d
    e3 = psi - psi_d
    f1 = dphi - dphi_d
    f2 = dtheta - dtheta_d
    f3 = dpsi - dpsi_d
    T1 = ddphi_d - (D1[0] * e1 + D1[1] * e2 + D1[2] * e3) - (D2[0] * f1 + D2[1] * f2 + D2[2] * f3)
    T2 = ddtheta_d - (D1[3] * e1 + D1[4] * e2 + D1[5] * e3) - (D2[3] * f1 + D2[4] * f2 + D2[5] * f3)
    T3 = ddpsi_d - (D1[6] * e1 + D1[7] * e2 + D1[8] * e3) - (D2[6] * f1 + D2[7] * f2 + D2[8] * f3)
    # ω̇ = M(ξ) T + Ṁ ξ̇
    w1 = T1 - st * T3 - ct * dtheta * dpsi
    w2 = (cf * T2 + ct * sf * T3 - sf * dphi * dtheta
          + (ct * cf * dphi - st * sf * dtheta) * dpsi)
    w3 = (-sf * T2 + ct * cf * T3 - cf * dphi * dtheta
          - (st * cf * dtheta + ct * sf * dphi) * dpsi)
    # M = J ω̇ + ω × (J ω)
    hx, hy, hz = Jxx * p, Jyy * q, Jzz * r
    return (Jxx * w1 + q * hz - r * hy,
            Jyy * w2 + r * hx - p * hz,
            Jzz * w3 + p * hy - q * hx)
