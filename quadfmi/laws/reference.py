"""The virtual formation (eqs. 14-15): leader paths and one slot's reference trajectory.

A leader path gives ``x(t), y(t)`` analytically with derivatives to the fifth order (the fifth
is needed for the fourth derivative of an offset slot, which rotates with the path tangent) and
a constant altitude ``z = h`` (NED: ``h = -5`` is 5 m up).  Paths (``path`` code):

* ``0`` circle (the paper's): ``x = cx + R cos θ``, ``y = cy + R sin θ``, ``θ = ω t + phase``;
* ``1`` straight line at constant velocity: ``x = x0 + vx t``, ``y = y0 + vy t``;
* ``2`` figure-eight (lemniscate of Gerono): ``x = cx + R sin θ``, ``y = cy + (R/2) sin 2θ``;
  its speed ``|ω| R sqrt(cos²θ + cos²2θ)`` never vanishes, so the tangent is smooth.

The slot with offset ``(ξ_i, γ_i)`` in the moving frame whose ``x_m`` axis is the path tangent
(eqs. 14-15) is ``r = p + R_η (ξ_i, γ_i)``; with the unit tangent ``u = (cos η, sin η) = ṗ/|ṗ|``
this is ``r = p + ξ_i u + γ_i (-u_y, u_x)``, linear in ``u``, so ``r^(k) = p^(k) + ξ_i u^(k) +
γ_i (-u_y^(k), u_x^(k))``.  The derivatives of ``u`` come from those of ``ṗ`` by jet arithmetic
(closed form on the circle).

A :class:`Transition` moves the offset from ``(ξ_i, γ_i)`` to a goal offset between ``t = T0`` and
``T0 + TD`` (a show's change of shape): ``o(t) = (1 - s) o_start + s o_goal`` with the smoothstep
``s(τ)``, ``τ = (t - T0)/TD`` clamped to ``[0, 1]``, the polynomial of degree 9 whose derivatives
1 to 4 vanish at both ends, so the reference and its derivatives to the snap, which the tracking
law feeds forward, stay continuous at ``T0`` and ``T0 + TD``.  Then ``r^(k) = p^(k) + sum_j C(k,j)
(ξ^(j) u^(k-j) + γ^(j) (-u_y^(k-j), u_x^(k-j)))`` (Leibniz on eq. 15).  With ``TD = 0`` there is no
transition and the law is the one above, operation for operation.
"""

from __future__ import annotations

from math import pi

from .backend import (as_float, as_int, atan2, both, branch, choose, cos, either, fmax, fmin, known_false, negation,
                      select, sin, sqrt)
from .params import Rule, check_parameters

CIRCLE, LINE, FIGURE_EIGHT = 0, 1, 2
_HALF_PI = 0.5 * pi
_BINOM = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1), (1, 4, 6, 4, 1), (1, 5, 10, 10, 5, 1))


class PathParameters:
    """Parameters of a leader path (the FMU's parameter names); defaults: the paper's circle."""

    __slots__ = ("path", "center_x", "center_y", "radius", "omega", "phase", "altitude",
                 "start_x", "start_y", "speed_x", "speed_y")

    def __init__(self, path=CIRCLE, center_x=0.0, center_y=0.0, radius=10.0, omega=0.2, phase=0.0,
                 altitude=-5.0, start_x=0.0, start_y=0.0, speed_x=1.0, speed_y=0.0):
        self.path = as_int(path)
        self.center_x = as_float(center_x)
        self.center_y = as_float(center_y)
        self.radius = as_float(radius)
        self.omega = as_float(omega)
        self.phase = as_float(phase)
        self.altitude = as_float(altitude)
        self.start_x = as_float(start_x)
        self.start_y = as_float(start_y)
        self.speed_x = as_float(speed_x)
        self.speed_y = as_float(speed_y)


def _circle_jet(pp: PathParameters, t, order: int):
    th = pp.omega * t + pp.phase
    R, w = pp.radius, pp.omega
    X = [pp.center_x + R * cos(th)]
    Y = [pp.center_y + R * sin(th)]
    c, s = cos(th), sin(th)
    f = R
    for k in range(1, order + 1):
        f *= w
        # d^k/dt^k (cos th, sin th) = w^k (cos(th + k π/2), sin(th + k π/2))
        c, s = -s, c
        X.append(f * c)
        Y.append(f * s)
    return X, Y


def _line_jet(pp: PathParameters, t, order: int):
    return ([pp.start_x + pp.speed_x * t, pp.speed_x] + [0.0] * (order - 1),
            [pp.start_y + pp.speed_y * t, pp.speed_y] + [0.0] * (order - 1))


def _figure_eight_jet(pp: PathParameters, t, order: int):
    th = pp.omega * t + pp.phase
    R, w = pp.radius, pp.omega
    c, s = cos(th), sin(th)
    c2, s2 = cos(2.0 * th), sin(2.0 * th)
    X = [pp.center_x + R * s]
    Y = [pp.center_y + 0.5 * R * s2]
    f = R
    f2 = 0.5 * R
    for k in range(1, order + 1):
        f *= w
        f2 *= 2.0 * w
        s, c = c, -s            # sin(th + k π/2)
        s2, c2 = c2, -s2
        X.append(f * s)
        Y.append(f2 * s2)
    return X, Y


def _unknown_path(code):
    raise ValueError(f"path: unknown path code {code} (0 circle, 1 straight line, 2 figure-eight)")


_PATH_JETS = {CIRCLE: _circle_jet, LINE: _line_jet, FIGURE_EIGHT: _figure_eight_jet}


def path_jet(pp: PathParameters, t: float, order: int = 5):
    """Leader position and derivatives: lists ``X, Y`` of ``order + 1`` values and the altitude."""
    X, Y = choose(pp.path, _PATH_JETS, _unknown_path, pp, t, order)
    return X, Y, pp.altitude


def _jmul(a, b, n):
    return [sum(_BINOM[k][j] * a[j] * b[k - j] for j in range(k + 1)) for k in range(n + 1)]


def unit_tangent_jet(vx, vy, n: int = 4):
    """``u = v/|v|`` and its derivatives to order ``n`` from those of ``v`` (lists of length n+1)."""
    s2 = _jmul(vx, vx, n)
    t = _jmul(vy, vy, n)
    s2 = [s2[k] + t[k] for k in range(n + 1)]
    # speed = sqrt(s2):  s2^(k) = sum C(k,j) sp^(j) sp^(k-j)
    sp = [sqrt(s2[0])]
    for k in range(1, n + 1):
        acc = s2[k] - sum(_BINOM[k][j] * sp[j] * sp[k - j] for j in range(1, k))
        sp.append(acc / (2.0 * sp[0]))
    ux, uy = [], []
    for k in range(n + 1):
        # v = sp u  ->  u^(k) = (v^(k) - sum_{j>=1} C(k,j) sp^(j) u^(k-j)) / sp
        ux.append((vx[k] - sum(_BINOM[k][j] * sp[j] * ux[k - j] for j in range(1, k + 1))) / sp[0])
        uy.append((vy[k] - sum(_BINOM[k][j] * sp[j] * uy[k - j] for j in range(1, k + 1))) / sp[0])
    return ux, uy


def unit_tangent_jet4(vx, vy):
    """:func:`unit_tangent_jet` for ``n = 4``, unrolled (``u = v w`` with ``w = |v|^-1``)."""
    x0, x1, x2, x3, x4 = vx[0], vx[1], vx[2], vx[3], vx[4]
    y0, y1, y2, y3, y4 = vy[0], vy[1], vy[2], vy[3], vy[4]
    g0 = x0 * x0 + y0 * y0
    g1 = 2.0 * (x0 * x1 + y0 * y1)
    g2 = 2.0 * (x0 * x2 + x1 * x1 + y0 * y2 + y1 * y1)
    g3 = 2.0 * (x0 * x3 + 3.0 * x1 * x2 + y0 * y3 + 3.0 * y1 * y2)
    g4 = 2.0 * (x0 * x4 + 4.0 * x1 * x3 + 3.0 * x2 * x2 + y0 * y4 + 4.0 * y1 * y3 + 3.0 * y2 * y2)
    # w = g^a, a = -1/2:  g w' = a g' w, differentiated k times
    a = -0.5
    f0 = 1.0 / sqrt(g0)
    f1 = a * g1 * f0 / g0
    f2 = (a * (g1 * f1 + g2 * f0) - g1 * f1) / g0
    f3 = (a * (g1 * f2 + 2.0 * g2 * f1 + g3 * f0) - (2.0 * g1 * f2 + g2 * f1)) / g0
    f4 = (a * (g1 * f3 + 3.0 * g2 * f2 + 3.0 * g3 * f1 + g4 * f0)
          - (3.0 * g1 * f3 + 3.0 * g2 * f2 + g3 * f1)) / g0
    ux = [x0 * f0, x1 * f0 + x0 * f1, x2 * f0 + 2.0 * x1 * f1 + x0 * f2,
          x3 * f0 + 3.0 * (x2 * f1 + x1 * f2) + x0 * f3,
          x4 * f0 + 4.0 * (x3 * f1 + x1 * f3) + 6.0 * x2 * f2 + x0 * f4]
    uy = [y0 * f0, y1 * f0 + y0 * f1, y2 * f0 + 2.0 * y1 * f1 + y0 * f2,
          y3 * f0 + 3.0 * (y2 * f1 + y1 * f2) + y0 * f3,
          y4 * f0 + 4.0 * (y3 * f1 + y1 * f3) + 6.0 * y2 * f2 + y0 * f4]
    return ux, uy


def _generic_tangent(pp: PathParameters, t, X, Y):
    """The tangent from the path's jet (eq. 15: ``u = ṗ/|ṗ|``)."""
    if X is None:
        X, Y, _ = path_jet(pp, t)
    return unit_tangent_jet4(X[1:], Y[1:])


def _circle_tangent(pp: PathParameters, t, X=None, Y=None):
    """The circle's tangent in closed form: ``η = θ ± π/2`` with the sign of ``ω`` (no jet needed)."""
    w = pp.omega
    eta = pp.omega * t + pp.phase + select(w > 0.0, _HALF_PI, -_HALF_PI)
    c, s = cos(eta), sin(eta)
    ux, uy = [c], [s]
    f = 1.0
    for _ in range(4):
        f *= w
        c, s = -s, c
        ux.append(f * c)
        uy.append(f * s)
    return ux, uy


def tangent_jet(pp: PathParameters, t: float, X=None, Y=None):
    """Unit tangent ``(cos η, sin η)`` of the path and its derivatives to order 4."""
    return branch(pp.path == CIRCLE, _circle_tangent, _generic_tangent, pp, t, X, Y)


def heading_jet(ux, uy):
    """``η = atan2(u_y, u_x)`` (in (-π, π]) and ``η̇, η̈, η⃛`` from the tangent jet (orders 0-4)."""
    out = [atan2(uy[0], ux[0])]
    # η̇ = ux uy' - uy ux'; differentiate with Leibniz
    for k in range(0, 3):
        out.append(sum(_BINOM[k][j] * (ux[j] * uy[k - j + 1] - uy[j] * ux[k - j + 1]) for j in range(k + 1)))
    return out


class Transition:
    """A change of the slot offset to ``(goal_offset_x, goal_offset_y)`` from ``t = start`` over
    ``duration`` seconds (the FMU's parameters ``goal_offset_x``, ``goal_offset_y``,
    ``transition_start``, ``transition_duration``); ``duration = 0``: none (the default)."""

    __slots__ = ("goal_offset_x", "goal_offset_y", "start", "duration")

    def __init__(self, goal_offset_x=0.0, goal_offset_y=0.0, start=0.0, duration=0.0):
        self.goal_offset_x = as_float(goal_offset_x)
        self.goal_offset_y = as_float(goal_offset_y)
        self.start = as_float(start)
        self.duration = as_float(duration)


def smoothstep_jet(tau):
    """The smoothstep ``s(τ) = τ⁵ (126 - 420 τ + 540 τ² - 315 τ³ + 70 τ⁴)`` and its derivatives 1-4
    in ``τ`` (in ``[0, 1]``): ``s(0) = 0``, ``s(1) = 1``; the derivatives are factored so that
    they are exactly zero at both ends."""
    r = 1.0 - tau
    t2 = tau * tau
    r2 = r * r
    return [t2 * t2 * tau * (126.0 + tau * (-420.0 + tau * (540.0 + tau * (-315.0 + tau * 70.0)))),
            630.0 * (t2 * t2) * (r2 * r2),
            2520.0 * (t2 * tau) * (r2 * r) * (1.0 - 2.0 * tau),
            2520.0 * t2 * r2 * (3.0 + tau * (-14.0 + tau * 14.0)),
            15120.0 * tau * r * (1.0 + tau * (-9.0 + tau * (21.0 - tau * 14.0)))]


def offset_jet(start, goal, transition: Transition, t):
    """One coordinate of the moving offset, ``(1 - s) start + s goal``, and its four time
    derivatives ``(goal - start) s^(k)(τ) / TD^k`` (for ``transition.duration > 0``)."""
    tau = fmin(fmax((t - transition.start) / transition.duration, 0.0), 1.0)
    S = smoothstep_jet(tau)
    out = [(1.0 - S[0]) * start + S[0] * goal]
    scale, rate = goal - start, 1.0 / transition.duration
    for k in range(1, 5):
        scale = scale * rate
        out.append(scale * S[k])
    return out


def slot_reference(pp: PathParameters, t: float, offset_x: float = 0.0, offset_y: float = 0.0,
                   transition: Transition | None = None):
    """Eq. (15): the slot's reference and derivatives to the fourth order, and the heading η.

    With a ``transition`` of positive duration the offset moves from ``(offset_x, offset_y)`` to
    its goal (the module's docstring); without one, or with duration 0, it stays.

    Returns
    -------
    tuple
        16 floats: ``x, y, z, vx, vy, vz, ax, ay, az, jx, jy, jz, sx, sy, sz, eta`` (the
        formation reference FMU's outputs, in that order).
    """
    X, Y, h = path_jet(pp, t)
    ux, uy = tangent_jet(pp, t, X, Y)
    xi, ga = offset_x, offset_y
    out = []
    if transition is None or known_false(transition.duration > 0.0):
        for k in range(5):
            out.append(X[k] + xi * ux[k] - ga * uy[k])
            out.append(Y[k] + xi * uy[k] + ga * ux[k])
            out.append(h if k == 0 else 0.0)
    else:
        XI = offset_jet(xi, transition.goal_offset_x, transition, t)
        GA = offset_jet(ga, transition.goal_offset_y, transition, t)
        for k in range(5):
            # Leibniz on eq. (15): r^(k) = p^(k) + sum_j C(k, j) R(η)^(k-j) o^(j)
            terms = [(_BINOM[k][j], XI[j], GA[j], ux[k - j], uy[k - j]) for j in range(k + 1)]
            out.append(X[k] + sum(c * (x * cx - g * cy) for c, x, g, cx, cy in terms))
            out.append(Y[k] + sum(c * (x * cy + g * cx) for c, x, g, cx, cy in terms))
            out.append(h if k == 0 else 0.0)
    out.append(atan2(uy[0], ux[0]))
    return tuple(out)


def _curved(p):
    return either(p["path"] == CIRCLE, p["path"] == FIGURE_EIGHT)


#: The path rules (:class:`.params.Rule`): a known path code, and what that path needs.
PATH_RULES = [
    Rule("path = %.17g must be 0 (circle), 1 (straight line) or 2 (figure-eight)", ("path",),
         lambda p: both(both(p["path"] != CIRCLE, p["path"] != LINE), p["path"] != FIGURE_EIGHT)),
    Rule("radius = %.17g must be > 0", ("radius",), lambda p: both(_curved(p), p["radius"] <= 0.0)),
    Rule("omega = %.17g must be nonzero (the path tangent is undefined at rest)", ("omega",),
         lambda p: both(_curved(p), p["omega"] == 0.0)),
    Rule("speed_x, speed_y = (%.17g, %.17g) must not both be zero (the path tangent is undefined "
         "at rest)", ("speed_x", "speed_y"),
         lambda p: both(p["path"] == LINE, p["speed_x"] * p["speed_x"] + p["speed_y"] * p["speed_y"] <= 0.0)),
]

#: The transition's rule: a duration of at least 0 (0: no transition).
TRANSITION_RULES = [
    Rule("transition_duration = %.17g s must be >= 0 (0: no transition)", ("transition_duration",),
         lambda p: negation(p["transition_duration"] >= 0.0)),
]


def check_path_parameters(pp: PathParameters, offset_x: float = 0.0, offset_y: float = 0.0) -> list[str]:
    """Messages naming each bad parameter (empty when all are valid): :data:`PATH_RULES`."""
    values = {name: getattr(pp, name) for name in PathParameters.__slots__}
    values.update(offset_x=offset_x, offset_y=offset_y)
    return check_parameters(PATH_RULES, values)
