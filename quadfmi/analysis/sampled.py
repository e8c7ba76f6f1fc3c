"""Sampled-data closed loop: plant (3) + tracking controller (8)-(12) with a zero-order hold.

In the co-simulation the controller (and the supervisor, a pass-through while inactive) read the
plant's outputs at ``t_k`` and hold their outputs over ``[t_k, t_k + h)``; the master orders
reference -> controller -> supervisor -> plant, so the plant integrates ``[t_k, t_k + h)`` with
inputs computed from its own state at ``t_k``: no extra step of delay. Linearised about hover
(constant reference position, zero reference velocity, acceleration, jerk and snap), with plant
state ``x = [x, y, z, vx, vy, vz, phi, theta, psi, p, q, r]`` and input ``u = [Ub, Mx, My, Mz]``:

    x' = A x + B u            (plant, eq. 3, continuous)
    u_k = K x_k               (controller, a static map of the state at t_k)
    x_{k+1} = (Ad + Bd K) x_k (Ad, Bd: zero-order-hold discretisation of (A, B), step h)

The controller's Jacobian ``K`` is taken by central finite differences of the project's own law
functions (:mod:`quadfmi.laws.tracking`, the code the controller FMU runs) when they are
importable, and is also available in closed form (:func:`hover_controller_gain`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import control
import numpy as np

from quadfmi.analysis.gains import make_gains

PLANT_STATES = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
PLANT_INPUTS = ["Ub", "Mx", "My", "Mz"]


def plant_rhs(x, u, gains: Mapping[str, Any]) -> np.ndarray:
    """Right-hand side of the rigid-body model (3) (NED, ``F = [0, 0, -Ub]``, eq. 4).

    Parameters
    ----------
    x : array_like, shape (12,)
        ``[x, y, z, vx, vy, vz, phi, theta, psi, p, q, r]``.
    u : array_like, shape (4,)
        ``[Ub, Mx, My, Mz]``.
    gains : mapping
        Needs ``m, g, Jxx, Jyy, Jzz`` (diagonal ``J``, as the paper's section V).

    Returns
    -------
    numpy.ndarray, shape (12,)
    """
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    phi, theta, psi = x[6:9]
    w = x[9:12]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    # third column of R(xi), eq. (1), times F_z = -Ub
    r3 = np.array([cp * st * cf + sf * sp, -sf * cp + st * cf * sp, ct * cf])
    dv = -r3 * u[0] / gains["m"] + np.array([0.0, 0.0, gains["g"]])
    L = np.array([[1.0, sf * st / ct, cf * st / ct], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])  # L = M^-1, eq. (2)
    J = np.array([gains["Jxx"], gains["Jyy"], gains["Jzz"]])
    dw = (np.cross(J * w, w) + u[1:4]) / J  # J^-1 S(J w) w + J^-1 M, eq. (3)
    return np.concatenate([x[3:6], dv, L @ w, dw])


def hover_input(gains: Mapping[str, Any]) -> np.ndarray:
    """Hover input ``[m g, 0, 0, 0]``."""
    return np.array([gains["m"] * gains["g"], 0.0, 0.0, 0.0])


def hover_plant_jacobians(gains: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form ``(A, B)`` of eq. (3) at hover (angles, rates, velocity zero, ``Ub = m g``).

    ``vx' = -g theta``, ``vy' = g phi``, ``vz' = -Ub/m + g``, ``xi' = omega``,
    ``omega' = J^-1 M`` (the gyroscopic term is quadratic in ``omega``).

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (12x12), ``B`` (12x4).
    """
    g = gains["g"]
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3, 7], A[4, 6] = -g, g
    A[6:9, 9:12] = np.eye(3)
    B = np.zeros((12, 4))
    B[5, 0] = -1.0 / gains["m"]
    B[9:12, 1:4] = np.diag([1.0 / gains["Jxx"], 1.0 / gains["Jyy"], 1.0 / gains["Jzz"]])
    return A, B


def central_jacobian(fun: Callable[[np.ndarray], np.ndarray], x0, step: float = 1e-5) -> np.ndarray:
    """Jacobian of ``fun`` at ``x0`` by central differences (truncation error ``O(step^2)``).

    Parameters
    ----------
    fun : callable
        ``R^n -> R^m``.
    x0 : array_like, shape (n,)
        Point.
    step : float
        Absolute perturbation per coordinate.

    Returns
    -------
    numpy.ndarray, shape (m, n)
    """
    x0 = np.asarray(x0, float)
    cols = []
    for i in range(x0.size):
        dx = np.zeros_like(x0)
        dx[i] = step
        cols.append((np.asarray(fun(x0 + dx), float) - np.asarray(fun(x0 - dx), float)) / (2 * step))
    return np.stack(cols, axis=1)


def hover_controller_gain(gains: Mapping[str, Any]) -> np.ndarray:
    """Closed-form Jacobian ``K = du/dx`` of the tracking law (8)-(12) at hover.

    With ``kx = (a1 alpha, (a1 + a2) beta)``, ``ky = (b1 gamma, (b1 + b2) delta)``,
    ``kz = (c1 rho, (c1 + c2) eta)``, first order about hover and the plant's linearisation
    ``x'' = -g theta``, ``y'' = g phi``: ``dUb = m (kz1 e13 + kz2 e23)`` (eq. 9),
    ``theta_d = (kx1 e11 + kx2 e21)/g``, ``theta_d' = (kx1 e21 - kx2 g theta)/g``,
    ``theta_d'' = -kx1 theta - kx2 q``; ``phi_d = -(ky1 e12 + ky2 e22)/g``,
    ``phi_d' = -(ky1 e22 + ky2 g phi)/g``, ``phi_d'' = -ky1 phi - ky2 p`` (eq. 10 and its
    derivatives); ``M = J (xi_d'' - D1 (xi - xi_d) - D2 (omega - xi_d'))`` (eqs. 11-12, the bracket
    of (12) is quadratic in the rates).

    Returns
    -------
    numpy.ndarray, shape (4, 12)
    """
    k = make_gains(**dict(gains))
    g = k["g"]
    kx1, kx2 = k["a1"] * k["alpha"], (k["a1"] + k["a2"]) * k["beta"]
    ky1, ky2 = k["b1"] * k["gamma"], (k["b1"] + k["b2"]) * k["delta"]
    kz1, kz2 = k["c1"] * k["rho"], (k["c1"] + k["c2"]) * k["eta"]
    n = 12
    X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, P, Q, R = range(n)
    # rows: xi_d, xi_d', xi_d'' as linear functions of the state
    xi_d = np.zeros((3, n))
    xi_d[1, X], xi_d[1, VX] = kx1 / g, kx2 / g
    xi_d[0, Y], xi_d[0, VY] = -ky1 / g, -ky2 / g
    xi_d1 = np.zeros((3, n))
    xi_d1[1, VX], xi_d1[1, THETA] = kx1 / g, -kx2
    xi_d1[0, VY], xi_d1[0, PHI] = -ky1 / g, -ky2
    xi_d2 = np.zeros((3, n))
    xi_d2[1, THETA], xi_d2[1, Q] = -kx1, -kx2
    xi_d2[0, PHI], xi_d2[0, P] = -ky1, -ky2
    xi = np.zeros((3, n))
    xi[:, PHI:PSI + 1] = np.eye(3)
    omega = np.zeros((3, n))
    omega[:, P:R + 1] = np.eye(3)
    T = xi_d2 - k["D1"] @ (xi - xi_d) - k["D2"] @ (omega - xi_d1)  # eq. (11)
    K = np.zeros((4, n))
    K[0, Z], K[0, VZ] = k["m"] * kz1, k["m"] * kz2
    K[1:4] = np.diag([k["Jxx"], k["Jyy"], k["Jzz"]]) @ T  # eq. (12) at hover
    return K


def law_controller_map(gains: Mapping[str, Any], reference=None) -> Callable[[np.ndarray], np.ndarray] | None:
    """``u = k(x)`` from the project's law functions at a fixed reference, or ``None``.

    Parameters
    ----------
    gains : mapping
        Gain set.
    reference : mapping, optional
        Reference position, velocity, acceleration, jerk, snap; hover at the origin by default.

    Returns
    -------
    callable or None
        Maps the plant state (12,) to ``[Ub, Mx, My, Mz]``; ``None`` when
        :mod:`quadfmi.laws.tracking` is not importable.
    """
    try:
        from quadfmi.analysis import lawbridge
    except ImportError:  # pragma: no cover - laws not present
        return None
    return lawbridge.controller_map(gains, reference)


def closed_loop_matrices(gains: Mapping[str, Any] | None = None, plant: Mapping[str, Any] | None = None,
                         use_laws: bool = True) -> dict[str, Any]:
    """Plant and controller Jacobians at hover and the continuous closed loop ``A + B K``.

    Parameters
    ----------
    gains : mapping, optional
        Gain set (paper's by default); its ``m, g, J`` are the controller's model.
    plant : mapping, optional
        The plant's own ``m, g, Jxx, Jyy, Jzz`` (default: the controller's model). The plant is
        linearised at its hover input ``m g``; the controller at the plant's hover state.
    use_laws : bool
        Differentiate the project's law functions when available (else the closed form).

    Returns
    -------
    dict
        ``A, B`` (plant, by central differences of :func:`plant_rhs`), ``K``, ``Acl = A + B K``,
        ``K_source`` (``"laws"`` or ``"closed form"``).
    """
    k = make_gains(**dict(gains or {}))
    pk = dict(k)
    pk.update({n: float(v) for n, v in (plant or {}).items() if n in ("m", "g", "Jxx", "Jyy", "Jzz")})
    u0 = hover_input(pk)
    x0 = np.zeros(12)
    A = central_jacobian(lambda x: plant_rhs(x, u0, pk), x0)
    B = central_jacobian(lambda u: plant_rhs(x0, u, pk), u0)
    fun = law_controller_map(k) if use_laws else None
    if fun is not None:
        K, source = central_jacobian(fun, x0, step=1e-6), "laws"
    else:
        K, source = hover_controller_gain(k), "closed form"
    return {"A": A, "B": B, "K": K, "Acl": A + B @ K, "K_source": source}


def sampled_closed_loop(A, B, K, h: float) -> np.ndarray:
    """``Ad + Bd K``: the closed loop over one communication step ``h`` (zero-order hold).

    Parameters
    ----------
    A, B : array_like
        Continuous plant Jacobians.
    K : array_like
        Controller Jacobian (``u_k = K x_k``).
    h : float
        Communication step, > 0.

    Returns
    -------
    numpy.ndarray
        Transition matrix of ``x_{k+1} = (Ad + Bd K) x_k``.
    """
    A, B, K = (np.asarray(a, float) for a in (A, B, K))
    n = A.shape[0]
    sysd = control.sample_system(control.ss(A, B, np.eye(n), np.zeros((n, B.shape[1]))), h, method="zoh")
    return sysd.A + sysd.B @ K


def spectral_radius(A, B, K, h: float) -> float:
    """Spectral radius of :func:`sampled_closed_loop`."""
    return float(np.abs(np.linalg.eigvals(sampled_closed_loop(A, B, K, h))).max())


def largest_stable_step(A, B, K, h_max: float = 5.0, n_grid: int = 400, rtol: float = 1e-10) -> float:
    """Largest ``h`` such that every step in ``(0, h)`` gives spectral radius < 1.

    The spectral radius is scanned on ``n_grid`` steps spaced geometrically in
    ``[h_max * 1e-4, h_max]``; the first grid interval where it reaches 1 is bisected down to a
    relative width ``rtol``. A stable island beyond the first crossing (possible in principle)
    is not reported: the co-simulation would have to jump over unstable steps to reach it.

    Parameters
    ----------
    A, B, K : array_like
        As :func:`sampled_closed_loop`.
    h_max : float
        Upper end of the scan.
    n_grid : int
        Number of scanned steps.
    rtol : float
        Relative width of the final bisection bracket.

    Returns
    -------
    float
        The step where the spectral radius first reaches 1 (``inf`` when it stays below 1
        up to ``h_max``).
    """
    grid = np.geomspace(h_max * 1e-4, h_max, n_grid)
    lo = 0.0
    for h in grid:
        if spectral_radius(A, B, K, h) >= 1.0:
            hi = h
            break
        lo = h
    else:
        return math.inf
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if spectral_radius(A, B, K, mid) >= 1.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def sampled_linear_response(A, B, K, h: float, x0, n_steps: int) -> np.ndarray:
    """``x_k = (Ad + Bd K)^k x0`` for ``k = 0 .. n_steps``: the linear sampled-data prediction.

    Parameters
    ----------
    A, B, K : array_like
        As :func:`sampled_closed_loop`.
    h : float
        Communication step.
    x0 : array_like, shape (12,)
        Initial deviation of the plant state from the reference.
    n_steps : int
        Number of steps.

    Returns
    -------
    numpy.ndarray, shape (12, n_steps + 1)
    """
    Phi = sampled_closed_loop(A, B, K, h)
    out = np.empty((len(x0), n_steps + 1))
    out[:, 0] = x0
    for k in range(n_steps):
        out[:, k + 1] = Phi @ out[:, k]
    return out
