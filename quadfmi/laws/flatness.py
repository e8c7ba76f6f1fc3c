"""Flatness inverse of the quadrotor's force equation (eq. 26), with its first two time derivatives.

The translational dynamics of eq. (3)/(6) are ``a = R(ξ) (0, 0, -Ub)/m + g e3`` (NED, ``z`` down).
Given a desired inertial acceleration ``a`` and yaw ``ψ``, the thrust per unit mass ``U = Ub/m``
and the roll and pitch that realise ``a`` are (write ``w = a - g e3`` and rotate it by ``-ψ``:
``bx = cψ wx + sψ wy``, ``by = -sψ wx + cψ wy``)::

    U = |w|,   φ = atan2(by, sqrt(bx² + wz²)),   θ = atan2(-bx, -wz)

which is eq. (26) written with ``atan2`` (the paper's ``arcsin`` form, with ``f = -a_xy/U``; its
last line divides by ``cos φ`` — printed there as ``cos ψ``).  Valid while ``-wz = g - az > 0``
(no free fall; the tracking law guarantees it through ``c1 + c2 < g``).

Derivatives are propagated in order ("jet" arithmetic on ``(value, first, second)`` triples):
``(a, ȧ, ä)`` and ``(ψ, ψ̇, ψ̈)`` in, ``(U, U̇, Ü)``, ``(φ, φ̇, φ̈)``, ``(θ, θ̇, θ̈)`` out — exact, no
finite differences.  Arithmetic from :mod:`.backend` (floats or traced symbols).
"""

from __future__ import annotations

from .backend import atan2, cos, sin, sqrt


def atan2_jet(y: float, y1: float, y2: float, x: float, x1: float, x2: float) -> tuple[float, float, float]:
    """``atan2(y, x)`` and its first two time derivatives from those of ``y`` and ``x``."""
    r2 = x * x + y * y
    n1 = x * y1 - y * x1
    v1 = n1 / r2
    # d/dt (x y' - y x') = x y'' - y x''
    v2 = ((x * y2 - y * x2) - v1 * 2.0 * (x * x1 + y * y1)) / r2
    return atan2(y, x), v1, v2


def norm_jet(x: float, x1: float, x2: float, y: float, y1: float, y2: float) -> tuple[float, float, float]:
    """``sqrt(x² + y²)`` and its first two time derivatives."""
    n = sqrt(x * x + y * y)
    n1 = (x * x1 + y * y1) / n
    n2 = (x1 * x1 + x * x2 + y1 * y1 + y * y2 - n1 * n1) / n
    return n, n1, n2


def flatness_inverse(ax: float, ay: float, az: float, g: float, psi: float = 0.0) -> tuple[float, float, float]:
    """Eq. (26): ``(U, φ, θ)`` with ``U = Ub/m`` realising the acceleration ``(ax, ay, az)`` at yaw ``ψ``."""
    c = cos(psi)
    s = sin(psi)
    bx = c * ax + s * ay
    by = -s * ax + c * ay
    wz = az - g
    n = sqrt(bx * bx + wz * wz)
    return sqrt(n * n + by * by), atan2(by, n), atan2(-bx, -wz)


def flatness_inverse_jet(a0: tuple, a1: tuple, a2: tuple, g: float,
                         psi: float = 0.0, psi1: float = 0.0, psi2: float = 0.0):
    """Eq. (26) with two time derivatives.

    Parameters
    ----------
    a0, a1, a2 : 3-sequences
        Desired acceleration ``a``, its rate ``ȧ`` and ``ä`` (inertial NED).
    g : float
        Gravity.
    psi, psi1, psi2 : float
        Desired yaw and its two derivatives (0 in the paper).

    Returns
    -------
    tuple
        ``(N, N1, N2, U, U1, U2, phi, phi1, phi2, theta, theta1, theta2)`` where
        ``N = sqrt(bx² + wz²)`` is the paper's ``Ū`` of eq. (9) when ``a = (-ρ1, σ1, -ρ2)``
        (``Ū = U cos φ``) and ``U = Ub/m`` the flatness thrust per unit mass.
    """
    ax, ay, az = a0
    ax1, ay1, az1 = a1
    ax2, ay2, az2 = a2
    if psi == 0.0 and psi1 == 0.0 and psi2 == 0.0:
        bx, bx1, bx2 = ax, ax1, ax2
        by, by1, by2 = ay, ay1, ay2
    else:
        c = cos(psi)
        s = sin(psi)
        c1 = -s * psi1
        s1 = c * psi1
        c2 = -c * psi1 * psi1 - s * psi2
        s2 = -s * psi1 * psi1 + c * psi2
        bx = c * ax + s * ay
        bx1 = c1 * ax + c * ax1 + s1 * ay + s * ay1
        bx2 = c2 * ax + 2.0 * c1 * ax1 + c * ax2 + s2 * ay + 2.0 * s1 * ay1 + s * ay2
        by = -s * ax + c * ay
        by1 = -s1 * ax - s * ax1 + c1 * ay + c * ay1
        by2 = -s2 * ax - 2.0 * s1 * ax1 - s * ax2 + c2 * ay + 2.0 * c1 * ay1 + c * ay2
    # X = -wz = g - az > 0, Y = -bx; θ = atan2(Y, X), N = |(X, Y)|   (atan2_jet, norm_jet inlined)
    X, X1, X2 = g - az, -az1, -az2
    r2 = X * X + bx * bx
    q1 = X * X1 + bx * bx1                       # (1/2) d/dt r2
    theta1 = (bx * X1 - X * bx1) / r2            # (X Ẏ - Y Ẋ)/r2 with Y = -bx
    theta2 = ((bx * X2 - X * bx2) - theta1 * 2.0 * q1) / r2
    theta = atan2(-bx, X)
    N = sqrt(r2)
    N1 = q1 / N
    N2 = (X1 * X1 + X * X2 + bx1 * bx1 + bx * bx2 - N1 * N1) / N
    # φ = atan2(by, N), U = |(N, by)|
    u2 = N * N + by * by
    p1 = N * N1 + by * by1
    phi1 = (N * by1 - by * N1) / u2
    phi2 = ((N * by2 - by * N2) - phi1 * 2.0 * p1) / u2
    phi = atan2(by, N)
    U = sqrt(u2)
    U1 = p1 / U
    U2 = (N1 * N1 + N * N2 + by1 * by1 + by * by2 - U1 * U1) / U
    return N, N1, N2, U, U1, U2, phi, phi1, phi2, theta, theta1, theta2


def thrust_direction(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """``R(ξ) (0, 0, -1)``: the inertial acceleration per unit ``Ub/m`` (first vector of eq. 6)."""
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    cp, sp = cos(psi), sin(psi)
    return (-cp * st * cf - sf * sp, sf * cp - st * cf * sp, -ct * cf)


def forward_acceleration(phi: float, theta: float, psi: float, Ub: float, m: float, g: float) -> tuple[float, float, float]:
    """The plant's translational acceleration ``R(ξ)(0,0,-Ub)/m + g e3`` (eq. 3)."""
    nx, ny, nz = thrust_direction(phi, theta, psi)
    k = Ub / m
    return nx * k, ny * k, nz * k + g
