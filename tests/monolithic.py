"""An independent monolithic integration of Example 2 (the paper's section V, supervisor on
follower 2) with exact evasive feedforward: the reference the co-simulation is measured against.

One ODE of the three quads' 36 states (plant eq. 3 written here in numpy), integrated by scipy's
``solve_ivp`` (DOP853, tight tolerances): the controllers act continuously, with no sampling and
no held inputs.  The tracking law (8)-(12) and the supervisor (21)-(26) are the project's value
level laws (under evasion the thrust is (26)'s ``m ‖a* - g e3‖``; ``attitude_error_reference.py``
checks it independently), but the derivatives of the own ``a_d`` under the evasive command are not taken from
the tracking controller's partials: they are formed here by automatic differentiation (CasADi)
of ``a_d(p, v, t)`` along the motion, ``ȧ_d = ∂a_d/∂p v + ∂a_d/∂v a + ∂a_d/∂t`` with ``a`` the
plant's acceleration under the evasive thrust, and ``ä_d`` likewise with the plant's jerk under
it; the supervisor is evaluated three times per right-hand side (its thrust does not depend on
``ȧ_d``, its jerk not on ``ä_d``, so the third evaluation is exact).
"""

from __future__ import annotations

import math

import numpy as np

from quadfmi.ssp.formations import ARROWHEAD, PAPER_SUPERVISOR
from quadfmi.laws import PathParameters, slot_reference, supervisor_values, tracking_values
from quadfmi.laws.tracking import Model

MODEL = Model()
J = np.diag([MODEL.Jxx, MODEL.Jyy, MODEL.Jzz])
PATH = PathParameters()                                  # the paper's circle


def plant_rhs(s, Ub, M):
    """Eq. (3): the derivative of ``x, y, z, vx, vy, vz, phi, theta, psi, p, q, r``."""
    phi, th, psi, p, q, r = s[6:12]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    acc = np.array([-(cp * st * cf + sf * sp), -(-sf * cp + st * cf * sp), -ct * cf]) * Ub / MODEL.m
    acc[2] += MODEL.g
    xidot = np.linalg.solve(np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]]), s[9:12])
    w = np.asarray(s[9:12])
    wdot = np.linalg.solve(J, np.cross(J @ w, w) + np.asarray(M))
    return np.concatenate([s[3:6], acc, xidot, wdot]), acc


def _desired_acceleration_derivatives(offset):
    """CasADi functions of ``(p, v, a, j, t)``: ``ȧ_d`` and ``ä_d`` along a motion."""
    import casadi as ca

    p, v, a, j, t = (ca.SX.sym(n, 3) if n != "t" else ca.SX.sym(n) for n in "pvajt")
    state = [p[0], p[1], p[2], v[0], v[1], v[2]] + [0.0] * 6
    ad = ca.vertcat(*tracking_values(state, slot_reference(PATH, t, *offset)[:15])[13:16])
    ad1 = ca.jtimes(ad, p, v) + ca.jtimes(ad, v, a) + ca.jacobian(ad, t)
    ad2 = ca.jtimes(ad1, p, v) + ca.jtimes(ad1, v, a) + ca.jtimes(ad1, a, j) + ca.jacobian(ad1, t)
    return ca.Function("ad1", [p, v, a, t], [ad1]), ca.Function("ad2", [p, v, a, j, t], [ad2])


class Example2:
    """The right-hand side of Example 2's monolithic ODE (``exact``: the evasive feedforward
    formed by differentiation; False: the tracking controller's ``ȧ_d``, ``ä_d``, as before
    issue 19)."""

    def __init__(self, exact: bool = True):
        self.quads = ARROWHEAD.quads
        self.exact = exact
        self.ad1, self.ad2 = _desired_acceleration_derivatives(self.quads[2].offset)

    def rhs(self, t, y):
        out, accs, jerks = [], {}, {}
        for k, quad in enumerate(self.quads):
            s = y[12 * k:12 * k + 12]
            tr = tracking_values(s, slot_reference(PATH, t, *quad.offset)[:15])
            command, ad, ad1, ad2 = tr[0:4], tr[13:16], tr[16:19], tr[19:22]
            if quad.watches:
                (other,) = quad.watches
                i = [q.name for q in self.quads].index(other)
                nb = (*y[12 * i:12 * i + 6], *accs[other])
                law = lambda d1, d2: supervisor_values(s, command, ad, d1, d2, [nb], **PAPER_SUPERVISOR,
                                                      neighbour_jerks=[jerks[other]])
                sup = law(ad1, ad2)
                if self.exact and sup[0]:
                    _, acc = plant_rhs(s, sup[2], sup[3:6])
                    ad1 = np.asarray(self.ad1(s[0:3], s[3:6], acc, t)).ravel()
                    sup = law(ad1, ad2)
                    ad2 = np.asarray(self.ad2(s[0:3], s[3:6], acc, sup[24:27], t)).ravel()
                    sup = law(ad1, ad2)
                command, jerk = sup[2:6], sup[24:27]
            else:
                jerk = supervisor_values(s, command, ad, ad1, ad2, [])[24:27]
            f, acc = plant_rhs(s, command[0], command[1:4])
            accs[quad.name], jerks[quad.name] = acc, jerk
            out.append(f)
        return np.concatenate(out)

    def initial_state(self):
        y = np.zeros(36)
        for k, quad in enumerate(self.quads):
            y[12 * k:12 * k + 3] = quad.initial_position
        return y


def follower_separation(stop_time: float = 6.0, exact: bool = True, rtol: float = 1e-10):
    """Example 2's minimum follower separation over ``[0, stop_time]`` and its time: the
    integration's dense output sampled at 0.1 ms, refined by a bounded scalar search."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import minimize_scalar

    system = Example2(exact)
    sol = solve_ivp(system.rhs, (0.0, stop_time), system.initial_state(), method="DOP853",
                    rtol=rtol, atol=rtol, dense_output=True, max_step=0.01)
    assert sol.success, sol.message
    d = lambda t: float(np.linalg.norm(sol.sol(t)[12:15] - sol.sol(t)[24:27]))
    ts = np.arange(0.0, stop_time, 1e-4)
    states = sol.sol(ts)                                   # one call for every sample
    k = int(np.argmin(np.linalg.norm(states[12:15] - states[24:27], axis=0)))
    best = minimize_scalar(d, bounds=(ts[max(k - 1, 0)], ts[min(k + 1, len(ts) - 1)]), method="bounded",
                           options={"xatol": 1e-9})
    return best.fun, best.x
