"""The closed-loop error dynamics (13) of one quadrotor, with python-control.

State (12): ``e1 = phi1 - phi1*`` (position error), ``e2 = phi2 - phi2*`` (velocity error),
``mu1 = xi - xi_d`` and ``mu2 = xi' - xi_d'`` (attitude and attitude-rate errors), in that order.
Eq. (13) is exact given the laws (8)-(12): it follows from substituting (9) and (11)-(12) into (6).

Its nonlinear terms depend on the reference acceleration through ``rho1, sigma1, rho2`` (eq. 8),
hence through ``U_b_bar`` (eq. 9) and ``theta_d, phi_d`` (eq. 10). The trivial solution is an
equilibrium of (13) for any *constant* reference acceleration; the analysis is done about hover /
constant-velocity flight (``x''* = y''* = z''* = 0``, the default of the parameters
``xdd_ref, ydd_ref, zdd_ref``), where ``U_b_bar = g`` and ``theta_d = phi_d = 0``. The yaw angle
is ``psi = psi_d + mu1[2]`` with ``psi_d = 0`` (eq. 10). The gain ``lambda`` of (13)'s z row is
the gain ``rho`` of eq. (8): the same number, called ``rho`` here.
"""

from __future__ import annotations

from typing import Any, Mapping

import control
import numpy as np

from quadfmi.analysis.gains import make_gains

STATE_NAMES = ["e11", "e12", "e13", "e21", "e22", "e23", "mu11", "mu12", "mu13", "mu21", "mu22", "mu23"]


def desired_thrust_and_attitude(e1, e2, psi, gains: Mapping[str, Any], ref_acc=(0.0, 0.0, 0.0)):
    """``rho1, sigma1, rho2`` (eq. 8), ``U_b_bar`` (eq. 9) and ``theta_d, phi_d`` (eq. 10).

    Parameters
    ----------
    e1, e2 : array_like, shape (3, ...)
        Position and velocity errors (vectorised over trailing axes).
    psi : array_like
        Yaw angle (enters eq. 8 through ``C_psi``).
    gains : mapping
        Gain set (:func:`quadfmi.analysis.gains.make_gains`).
    ref_acc : sequence of 3
        Reference acceleration ``(x''*, y''*, z''*)``.

    Returns
    -------
    tuple
        ``(rho1, sigma1, rho2, Ubar, theta_d, phi_d, A, B, C)`` where ``A, B, C`` are the
        saturated feedback terms ``a1 tanh(.) + a2 tanh(.)`` etc. of (8) and (13).
    """
    k = gains
    A = k["a1"] * np.tanh(k["alpha"] * e1[0] + k["beta"] * e2[0]) + k["a2"] * np.tanh(k["beta"] * e2[0])
    B = k["b1"] * np.tanh(k["gamma"] * e1[1] + k["delta"] * e2[1]) + k["b2"] * np.tanh(k["delta"] * e2[1])
    C = k["c1"] * np.tanh(k["rho"] * e1[2] + k["eta"] * e2[2]) + k["c2"] * np.tanh(k["eta"] * e2[2])
    cpsi = np.cos(psi)
    rho1 = -ref_acc[0] / cpsi + A  # eq. (8)
    sigma1 = ref_acc[1] / cpsi - B
    rho2 = -ref_acc[2] + C
    ubar = np.hypot(rho1, rho2 + k["g"])  # eq. (9)
    theta_d = np.arctan2(rho1, rho2 + k["g"])  # eq. (10); equals arctan(rho1/(rho2+g)) as rho2+g > 0
    phi_d = np.arctan(sigma1 / ubar)
    return rho1, sigma1, rho2, ubar, theta_d, phi_d, A, B, C


def error_dynamics_rhs(x, gains: Mapping[str, Any], ref_acc=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Right-hand side of eq. (13).

    Parameters
    ----------
    x : array_like, shape (12,) or (12, N)
        ``[e1, e2, mu1, mu2]``; several states as columns.
    gains : mapping
        Gain set.
    ref_acc : sequence of 3
        Constant reference acceleration (default hover / constant velocity).

    Returns
    -------
    numpy.ndarray
        ``dx/dt``, same shape as ``x``.
    """
    x = np.asarray(x, float)
    e1, e2, mu1, mu2 = x[0:3], x[3:6], x[6:9], x[9:12]
    psi = mu1[2]  # psi_d = 0 (eq. 10)
    _, _, _, ubar, theta_d, phi_d, A, B, C = desired_thrust_and_attitude(e1, e2, psi, gains, ref_acc)
    phi = phi_d + mu1[0]
    theta = theta_d + mu1[1]
    cpsi, spsi, tphi = np.cos(psi), np.sin(psi), np.tan(phi)
    # eq. (13), rows of e2'
    de2 = np.stack([
        -A * cpsi - ubar * (np.sin(theta) - np.sin(theta_d)) * cpsi - ubar * tphi * spsi,
        -B * cpsi + ubar * (tphi - np.tan(phi_d)) * cpsi - ubar * np.sin(theta) * spsi,
        -C - ubar * (np.cos(theta) - np.cos(theta_d)),
    ])
    D1, D2 = np.asarray(gains["D1"]), np.asarray(gains["D2"])
    dmu2 = -np.tensordot(D1, mu1, 1) - np.tensordot(D2, mu2, 1)  # eq. (13), mu2'
    return np.concatenate([e2, de2, mu2, dmu2])


def error_dynamics_system(**gains: Any) -> control.NonlinearIOSystem:
    """Eq. (13) as a python-control nonlinear system (``control.nlsys``), no inputs.

    Parameters
    ----------
    **gains
        Gains of eqs. (8) and (11) and constants (see :func:`quadfmi.analysis.gains.make_gains`);
        missing ones are the paper's (section V).

    Returns
    -------
    control.NonlinearIOSystem
        States ``e11 ... mu23``, outputs = states. Its parameters ``xdd_ref, ydd_ref, zdd_ref``
        (default 0, hover / constant velocity) set a constant reference acceleration.
    """
    k = make_gains(**gains)

    def updfcn(t, x, u, params):
        acc = (params.get("xdd_ref", 0.0), params.get("ydd_ref", 0.0), params.get("zdd_ref", 0.0))
        return error_dynamics_rhs(x, k, acc)

    return control.nlsys(updfcn, None, states=STATE_NAMES, inputs=0, outputs=STATE_NAMES,
                         params={"xdd_ref": 0.0, "ydd_ref": 0.0, "zdd_ref": 0.0}, name="eq13")


def error_dynamics_jacobian(**gains: Any) -> np.ndarray:
    """Closed-form Jacobian of eq. (13) at the trivial solution, hover reference (``x''* = 0``).

    At ``e = 0, mu = 0``: ``U_b_bar = g``, ``theta_d = phi_d = psi = 0``; ``d(S_theta - S_theta_d)
    = d mu12``, ``d(T_phi - T_phi_d) = d mu11``, ``d(C_theta - C_theta_d) = 0`` and the
    ``T_phi S_psi``, ``S_theta S_psi`` terms are second order. Hence, per axis,
    ``e21' = -a1 alpha e11 - (a1 + a2) beta e21 - g mu12``,
    ``e22' = -b1 gamma e12 - (b1 + b2) delta e22 + g mu11``,
    ``e23' = -c1 rho e13 - (c1 + c2) eta e23``, and ``mu2' = -D1 mu1 - D2 mu2``.

    Parameters
    ----------
    **gains
        As :func:`error_dynamics_system`.

    Returns
    -------
    numpy.ndarray, shape (12, 12)
    """
    k = make_gains(**gains)
    g = k["g"]
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3, 0], A[3, 3], A[3, 7] = -k["a1"] * k["alpha"], -(k["a1"] + k["a2"]) * k["beta"], -g
    A[4, 1], A[4, 4], A[4, 6] = -k["b1"] * k["gamma"], -(k["b1"] + k["b2"]) * k["delta"], g
    A[5, 2], A[5, 5] = -k["c1"] * k["rho"], -(k["c1"] + k["c2"]) * k["eta"]
    A[6:9, 9:12] = np.eye(3)
    A[9:12, 6:9] = -k["D1"]
    A[9:12, 9:12] = -k["D2"]
    return A


def linearized_error_dynamics(ref_acc=(0.0, 0.0, 0.0), **gains: Any) -> control.StateSpace:
    """``control.linearize`` of :func:`error_dynamics_system` at the trivial solution.

    Parameters
    ----------
    ref_acc : sequence of 3
        Constant reference acceleration of the operating point (default hover).
    **gains
        As :func:`error_dynamics_system`.

    Returns
    -------
    control.StateSpace
        ``A`` is the Jacobian (python-control's finite differences), ``B`` empty, ``C = I``.
    """
    sys = error_dynamics_system(**gains)
    params = {"xdd_ref": ref_acc[0], "ydd_ref": ref_acc[1], "zdd_ref": ref_acc[2]}
    return control.linearize(sys, np.zeros(12), [], params=params, name="eq13_lin")


def analytic_poles(**gains: Any) -> np.ndarray:
    """Poles of the linearised (13) from the per-axis characteristic polynomials.

    The Jacobian is block triangular (the attitude errors drive the position errors, not back),
    so its eigenvalues are the roots of ``s^2 + (a1+a2) beta s + a1 alpha`` (x),
    ``s^2 + (b1+b2) delta s + b1 gamma`` (y), ``s^2 + (c1+c2) eta s + c1 rho`` (z) and the
    eigenvalues of ``[[0, I], [-D1, -D2]]`` (attitude).

    Returns
    -------
    numpy.ndarray
        12 poles, sorted by real then imaginary part.
    """
    k = make_gains(**gains)
    roots = [np.roots([1.0, (k["a1"] + k["a2"]) * k["beta"], k["a1"] * k["alpha"]]),
             np.roots([1.0, (k["b1"] + k["b2"]) * k["delta"], k["b1"] * k["gamma"]]),
             np.roots([1.0, (k["c1"] + k["c2"]) * k["eta"], k["c1"] * k["rho"]])]
    att = np.block([[np.zeros((3, 3)), np.eye(3)], [-k["D1"], -k["D2"]]])
    return np.sort_complex(np.concatenate(roots + [np.linalg.eigvals(att)]))


def stability_verdict(poles, continuous: bool = True, tol: float | None = None) -> str:
    """Verdict on the linearisation from its poles.

    Parameters
    ----------
    poles : array_like
        Eigenvalues.
    continuous : bool
        ``True``: compare real parts with 0; ``False``: moduli with 1.
    tol : float, optional
        Margin inside which the verdict is ``"marginal"`` (linearisation inconclusive). Default
        ``1e-9 * max(1, max |pole|)``, well above the rounding of a 12x12 eigen-solve (~1e-14
        relative) and far below any physically meaningful decay rate.

    Returns
    -------
    str
        ``"asymptotically stable"``, ``"unstable"`` or ``"marginal"``.
    """
    poles = np.asarray(poles, complex)
    if tol is None:
        tol = 1e-9 * max(1.0, float(np.abs(poles).max()))
    margin = poles.real.max() if continuous else np.abs(poles).max() - 1.0
    if margin < -tol:
        return "asymptotically stable"
    if margin > tol:
        return "unstable"
    return "marginal"


def lyapunov_matrix(A, Q=None) -> np.ndarray:
    """``P`` with ``A' P + P A = -Q`` (``Q = I`` by default), from ``control.lyap``.

    ``control.lyap(A, Q)`` solves ``A X + X A' + Q = 0``; passing ``A'`` gives the equation
    whose ``P`` makes ``V = e' P e`` a Lyapunov function of ``e' = A e`` (``V' = -e' Q e``).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Hurwitz matrix.
    Q : array_like, shape (n, n), optional
        Symmetric positive definite; identity by default.

    Returns
    -------
    numpy.ndarray
        Symmetric ``P`` (symmetrised to remove rounding asymmetry).
    """
    A = np.asarray(A, float)
    Q = np.eye(A.shape[0]) if Q is None else np.asarray(Q, float)
    P = control.lyap(A.T, Q)
    return 0.5 * (P + P.T)


def _lyapunov_derivative(X, P, k, ref_acc):
    """``V' = 2 e' P f(e)`` for columns ``X``, and a mask of the states outside the domain of (13)."""
    with np.errstate(all="ignore"):
        _, _, _, _, theta_d, phi_d, *_ = desired_thrust_and_attitude(X[0:3], X[3:6], X[8], k, ref_acc)
        outside = (np.abs(phi_d + X[6]) >= np.pi / 2) | (np.abs(theta_d + X[7]) >= np.pi / 2)
        vdot = 2.0 * np.einsum("in,ij,jn->n", X, P, error_dynamics_rhs(X, k, ref_acc))
    return vdot, outside


def region_of_attraction_estimate(P, gains: Mapping[str, Any] | None = None, n_directions: int = 20000,
                                  n_levels: int = 120, v_max: float = 1.0e3, n_refine: int = 20, seed: int = 0,
                                  ref_acc=(0.0, 0.0, 0.0)) -> dict[str, Any]:
    """Largest sublevel set ``{e' P e < c}`` of (13) on which ``V' < 0`` was found everywhere sampled.

    Sampling: ``n_directions`` directions ``d`` drawn uniformly on the 12-sphere (normalised
    Gaussian vectors, generator seeded with ``seed``) plus the 24 signed coordinate axes, each
    scaled so that ``d' P d = 1``. Along each, ``V`` is scanned on ``n_levels`` values spaced
    geometrically in ``[v_max * 1e-8, v_max]`` for the first point ``sqrt(v) d`` where
    ``V' = 2 e' P f(e) >= 0`` or where the state leaves the domain of (13) (``|phi|, |theta| >=
    pi/2``: ``T_phi`` and ``L(xi)`` are singular there); that crossing is then bisected (40
    halvings of ``log v``). Refinement: from the ``n_refine`` crossings of lowest ``V``, SLSQP
    minimises ``V`` subject to ``V' / |e|^2 >= 0`` (normalised so that the origin, where ``V' = 0``,
    is excluded). ``c`` is the lowest ``V`` found on ``{V' >= 0}``
    (or outside the domain). It is an estimate, not a proof: a point with ``V' >= 0`` and
    ``V < c`` may exist between the samples.

    Parameters
    ----------
    P : array_like, shape (12, 12)
        Lyapunov matrix of the linearisation (:func:`lyapunov_matrix`).
    gains : mapping, optional
        Gain set (paper's by default).
    n_directions, n_levels, v_max, n_refine, seed :
        Sampling and refinement, as above.
    ref_acc : sequence of 3
        Constant reference acceleration (hover by default).

    Returns
    -------
    dict
        ``c`` (level), ``limiting_state`` (the state found with ``V = c``, ``V' >= 0``; ``None``
        when nothing failed up to ``v_max``), ``limiting_reason`` and the sampling settings.
    """
    from scipy.optimize import minimize

    k = make_gains(**(gains or {}))
    P = np.asarray(P, float)
    rng = np.random.default_rng(seed)
    dirs = np.concatenate([rng.standard_normal((12, n_directions)), np.eye(12), -np.eye(12)], axis=1)
    dirs /= np.sqrt(np.einsum("in,ij,jn->n", dirs, P, dirs))  # d' P d = 1
    levels = np.geomspace(v_max * 1e-8, v_max, n_levels)
    n = dirs.shape[1]
    hi = np.full(n, np.inf)
    lo = np.zeros(n)
    prev = 0.0
    for v in levels:  # ascending: the first failing level per direction is kept
        alive = np.isinf(hi)
        if not alive.any():
            break
        vdot, outside = _lyapunov_derivative(np.sqrt(v) * dirs[:, alive], P, k, ref_acc)
        idx = np.flatnonzero(alive)[~(vdot < 0) | outside]
        hi[idx], lo[idx] = v, prev
        prev = v
    failed = np.flatnonzero(np.isfinite(hi))
    result = {"n_directions": n, "n_levels": n_levels, "v_range": [v_max * 1e-8, v_max], "seed": seed,
              "n_refine": n_refine, "method": "ray sampling + bisection + SLSQP refinement"}
    if failed.size == 0:
        return {**result, "c": float(v_max), "limiting_state": None, "limiting_reason": "none up to v_max"}
    lo_f, hi_f, d_f = np.maximum(lo[failed], levels[0] * 1e-3), hi[failed], dirs[:, failed]
    for _ in range(40):  # bisection on log v
        mid = np.sqrt(lo_f * hi_f)
        vdot, outside = _lyapunov_derivative(np.sqrt(mid) * d_f, P, k, ref_acc)
        bad = ~(vdot < 0) | outside
        hi_f = np.where(bad, mid, hi_f)
        lo_f = np.where(bad, lo_f, mid)
    best = int(np.argmin(hi_f))
    c, state = float(hi_f[best]), np.sqrt(hi_f[best]) * d_f[:, best]
    _, out_best = _lyapunov_derivative(state[:, None], P, k, ref_acc)
    reason = "leaves the domain (|phi| or |theta| >= pi/2)" if out_best[0] else "V' >= 0"

    def vdot_columns(E):
        # V' / |e|^2 per column: the plain V' would admit the origin (V' = 0 there) as a minimiser
        # (|e|^2 of a contiguous copy: the dot of a strided column rounds otherwise)
        vd, outside = _lyapunov_derivative(E, P, k, ref_acc)
        return [float(v) / max(float(e @ e), 1e-300) if not out else 1.0
                for v, e, out in zip(vd, np.ascontiguousarray(E.T), outside)]

    def vdot_scalar(e):
        return vdot_columns(np.asarray(e, float)[:, None])[0]

    def vdot_gradient(e):
        # SLSQP's own forward differences (step sqrt(eps), the step as represented), the 12
        # displaced states in one call instead of 12: the same numbers (each column's value is
        # the same whatever the other columns), a sixth of the calls
        e = np.asarray(e, float)
        h = np.sqrt(np.finfo(float).eps)
        values = vdot_columns(np.column_stack([e] + [e + h * unit for unit in np.eye(e.size)]))
        return np.array([(values[1 + i] - values[0]) / ((e[i] + h) - e[i]) for i in range(e.size)])

    for j in np.argsort(hi_f)[:n_refine]:
        x0 = np.sqrt(hi_f[j]) * d_f[:, j]
        sol = minimize(lambda e: float(e @ P @ e), x0, jac=lambda e: 2.0 * P @ e, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": vdot_scalar, "jac": vdot_gradient}],
                       options={"maxiter": 200, "ftol": 1e-12})
        v = float(sol.x @ P @ sol.x)
        if v < c and vdot_scalar(sol.x) >= 0:
            c, state, reason = v, sol.x, "V' >= 0 (SLSQP refinement)"
    return {**result, "c": c, "limiting_state": [float(s) for s in state], "limiting_reason": reason}


def damping_table(sys_or_A) -> list[dict[str, float]]:
    """Natural frequency, damping ratio and pole, from ``control.damp`` (not printed).

    Parameters
    ----------
    sys_or_A : control.StateSpace or array_like
        A continuous-time system or its ``A`` matrix.

    Returns
    -------
    list of dict
        ``{"pole": complex, "wn": float, "zeta": float}`` per pole, in ``control.damp``'s order.
    """
    sys = sys_or_A if isinstance(sys_or_A, control.StateSpace) else control.ss(
        np.asarray(sys_or_A, float), np.zeros((len(sys_or_A), 1)), np.eye(len(sys_or_A)), 0)
    wn, zeta, poles = control.damp(sys, doprint=False)
    return [{"pole": complex(p), "wn": float(w), "zeta": float(z)} for w, z, p in zip(wn, zeta, poles)]
