"""Stability under communication delay: the evasive error dynamics (25) and the barrier filter's loop.

Both loops are, along the line of sight and linearised at their equilibrium, a double integrator
in a distance error ``x`` (``e_d = d* - ‖d‖`` of eq. 23, or the barrier ``h = s - d_s``) whose
commanded acceleration holds a fresh term in the quad's own state and a term in the neighbour's
state as the radio delivers it, ``L`` communication steps old (docs/stability.md derives it)::

    ẍ = -(kp x + kd ẋ) - (kp x(t - L h) + kd ẋ(t - L h))

with ``kp, kd = k1, k2`` for eq. (25) applied by both quads of a pair (the paper's Remark) and
``kp, kd = k0 / 2, k1 / 2`` for the barrier filter's reciprocal pair (each takes half of the
deficit of ``ḧ + k1 ḣ + k0 h >= 0``).  Under the paper's rule only the higher-index quad
manoeuvres: its own state is fresh, the neighbour's delayed position is an exogenous signal, and
the delay enters as a disturbance (no delay margin: :func:`one_sided_offset`).

In discrete time at the communication step ``h`` (zero-order hold, as the master steps it):
``x[k+1] = Ad x[k] + Bd u[k]``, ``u[k] = -K x[k] - K x[k - L]``, the neighbour's branch through
``z^-L`` (a shift register of ``L`` samples).  Beside it the continuous delay margin
``PM / ω_c`` of the neighbour's branch with the own loop closed, and the delay at which the
closed loop with a Padé approximant of ``e^{-sτ}`` (``control.pade``) first loses stability.
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np

from quadfmi.laws.barrier import BarrierParameters

#: the paper's gains of eq. (23) (section V)
PAPER_K1, PAPER_K2 = 2.5, 0.8
#: the communication step of the committed systems (s)
DEFAULT_STEP = 1e-3
#: order of the Padé approximant of the delay
PADE_ORDER = 8


def loops(k1: float = PAPER_K1, k2: float = PAPER_K2, barrier: BarrierParameters = BarrierParameters()):
    """The two reciprocal loops as ``{name: (kp, kd)}``.

    Parameters
    ----------
    k1, k2 : float
        Gains of eq. (23).
    barrier : BarrierParameters
        The barrier filter's ``k0``, ``k1`` (each quad of the pair takes half).

    Returns
    -------
    dict
        ``{"evasive (25)": (k1, k2), "barrier": (k0 / 2, k1 / 2)}``.
    """
    return {"evasive (25)": (float(k1), float(k2)), "barrier": (barrier.k0 / 2.0, barrier.k1 / 2.0)}


def _plant(kp: float, kd: float, h: float):
    """The double integrator with state ``(x, ẋ)`` sampled with ZOH, output ``K x`` (dt ``h``)."""
    plant = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[kp, kd]], [[0.0]])
    return control.sample_system(plant, h, method="zoh")


def delay_line(latency: int, h: float):
    """``z^-L`` as a discrete state-space shift register of ``L`` samples.

    Parameters
    ----------
    latency : int
        ``L >= 1`` communication steps.
    h : float
        Communication step (s).

    Returns
    -------
    control.StateSpace
        ``y[k] = u[k - L]``, ``dt = h``.
    """
    if latency < 1 or int(latency) != latency:
        raise ValueError(f"latency {latency!r}: a whole number of communication steps, at least 1")
    n = int(latency)
    a = np.eye(n, k=-1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = np.zeros((1, n))
    c[0, -1] = 1.0
    return control.ss(a, b, c, [[0.0]], h)


def discrete_closed_loop(kp: float, kd: float, h: float, latency: int):
    """The sampled loop with the neighbour's term ``L`` steps old: ``u = -K x - z^-L K x``.

    Parameters
    ----------
    kp, kd : float
        Gains on the distance error and its rate.
    h : float
        Communication step (s).
    latency : int
        ``L`` (steps).

    Returns
    -------
    control.StateSpace
        The closed loop (``2 + L`` states, ``dt = h``).
    """
    plant = _plant(kp, kd, h)
    return control.feedback(plant, 1 + delay_line(latency, h))


#: up to this latency the spectral radius is the largest pole modulus of the python-control loop;
#: beyond it (eigenvalues of a 2 + L matrix are slow: 50 s at L = 2212) the argument principle
EIG_LIMIT = 200


def spectral_radius(kp: float, kd: float, h: float, latency: int, method: str = "auto") -> float:
    """Largest pole modulus of :func:`discrete_closed_loop` (``< 1``: asymptotically stable).

    Parameters
    ----------
    kp, kd, h, latency
        As :func:`discrete_closed_loop`.
    method : {"auto", "eig", "winding"}
        ``"eig"``: the poles of the python-control closed loop; ``"winding"``: bisection on the
        radius ``r`` of the count of characteristic roots outside ``|z| = r`` (:func:`roots_outside`);
        ``"auto"``: ``"eig"`` up to :data:`EIG_LIMIT` steps.

    Returns
    -------
    float
    """
    if method == "eig" or (method == "auto" and latency <= EIG_LIMIT):
        return float(np.max(np.abs(discrete_closed_loop(kp, kd, h, latency).poles())))
    lo, hi = 0.0, 2.0
    while roots_outside(kp, kd, h, latency, hi):
        hi *= 2.0
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if roots_outside(kp, kd, h, latency, mid) else (lo, mid)
    return _polished(kp, kd, h, latency, 0.5 * (lo + hi))


def _circle(latency: int) -> np.ndarray:
    """Angles on the circle: uniform (64 per ``2π/(L + 3)``) and geometric near ``θ = 0``, where the
    slow roots (``z = e^{sh}``, ``|s h| << 1``) crowd."""
    near = np.geomspace(1e-9, 0.5, 4000)
    theta = np.concatenate([np.linspace(0.0, 2.0 * np.pi, 64 * (int(latency) + 3) + 1), near, 2.0 * np.pi - near])
    return np.sort(theta)


def _polished(kp: float, kd: float, h: float, latency: int, radius: float) -> float:
    """The modulus of the root nearest the circle ``|z| = radius``, refined by Newton's method."""
    a, b = characteristic_parts(kp, kd, h)
    n = int(latency)
    theta = _circle(n)
    z = radius * np.exp(1j * theta)
    q = np.abs(np.polyval(a, z) + np.polyval(b, z) * z ** (-n))
    root = z[int(np.argmin(q))]
    da, db = np.polyder(a), np.polyder(b)
    for _ in range(60):
        value = root ** n * np.polyval(a, root) + np.polyval(b, root)
        slope = n * root ** (n - 1) * np.polyval(a, root) + root ** n * np.polyval(da, root) + np.polyval(db, root)
        step = value / slope
        root -= step
        if abs(step) < 1e-15:
            break
    return float(abs(root)) if abs(abs(root) - radius) < 1e-6 else radius


def characteristic_parts(kp: float, kd: float, h: float):
    """``(A, B)`` with the closed loop's characteristic polynomial ``z^L A(z) + B(z)``.

    With the sampled open loop ``K (zI - Ad)^-1 Bd = n(z)/d(z)`` (python-control ``tf``, ``dt = h``),
    ``1 + (1 + z^-L) n/d = 0`` gives ``A = d + n``, ``B = n`` (coefficients, highest power first).
    """
    g = control.tf(_plant(kp, kd, h))
    num = np.atleast_1d(np.squeeze(g.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(g.den[0][0])).astype(float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    return den + num, num


def roots_outside(kp: float, kd: float, h: float, latency: int, radius: float = 1.0) -> int:
    """How many closed-loop poles lie on or outside ``|z| = radius`` (the argument principle).

    ``P(z) = z^L A(z) + B(z)`` has ``L + deg A`` roots; those inside the circle are the winding
    number of ``P`` along it, ``L`` plus that of ``A(z) + B(z) z^-L``, sampled finely enough
    (:func:`_circle`) that no step turns by more than a fraction of a turn.
    """
    a, b = characteristic_parts(kp, kd, h)
    n = int(latency)
    theta = _circle(n)
    z = radius * np.exp(1j * theta)
    q = np.polyval(a, z) + np.polyval(b, z) * radius ** (-n) * np.exp(-1j * n * theta)
    turns = np.sum(np.angle(q[1:] / q[:-1])) / (2.0 * np.pi)
    inside = n + int(round(turns))
    return (n + len(a) - 1) - inside


def neighbour_branch(kp: float, kd: float, h: float | None = None):
    """The neighbour's branch with the own loop closed: ``G = K (zI - Ad + Bd K)^-1 Bd`` (or in ``s``).

    The closed loop with the delay is ``1 + z^-L G(z) = 0`` (``1 + e^{-sτ} G(s) = 0``).

    Parameters
    ----------
    kp, kd : float
        Gains.
    h : float or None
        Communication step; ``None``: continuous time, ``G(s) = (kp + kd s)/(s² + kd s + kp)``.

    Returns
    -------
    control.StateSpace
    """
    if h is None:
        plant = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[kp, kd]], [[0.0]])
    else:
        plant = _plant(kp, kd, h)
    return control.feedback(plant, 1)


def _crossover(g):
    """``(PM in rad, ω_c in rad/s)`` of ``g`` (the phase margin at its gain crossover)."""
    with warnings.catch_warnings():  # its fallback to the frequency response is the accurate one here
        warnings.simplefilter("ignore", UserWarning)
        _gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(g, returnall=False)
    if not np.isfinite(wgc) or not np.isfinite(pm):
        return math.inf, 0.0
    return math.radians(pm), float(wgc)


def largest_stable_latency(kp: float, kd: float, h: float) -> int:
    """The largest ``L`` for which the discrete closed loop stays stable.

    From the discrete phase margin, ``1 + z^-L G(z)`` first touches the unit circle at
    ``L = PM_d / (ω_c h)``; the result is checked on the spectral radius at ``L`` and ``L + 1``
    (and corrected by stepping when the two disagree).

    Parameters
    ----------
    kp, kd : float
        Gains.
    h : float
        Communication step (s).

    Returns
    -------
    int
        ``L*`` (``0`` when even ``L = 1`` is unstable).
    """
    pm, wc = _crossover(neighbour_branch(kp, kd, h))
    if not math.isfinite(pm):
        raise ValueError("the neighbour's branch has no gain crossover: no finite delay margin")
    guess = max(0, math.ceil(pm / (wc * h)) - 1)
    stable = lambda n: n == 0 or roots_outside(kp, kd, h, n) == 0  # noqa: E731
    while guess > 0 and not stable(guess):
        guess -= 1
    while stable(guess + 1):
        guess += 1
    return guess


def continuous_margins(kp: float, kd: float, order: int = PADE_ORDER) -> dict:
    """Continuous delay margin ``PM / ω_c`` and the Padé-approximant margin.

    Parameters
    ----------
    kp, kd : float
        Gains.
    order : int
        Order of ``control.pade``.

    Returns
    -------
    dict
        ``phase_margin`` (rad), ``crossover`` (rad/s), ``delay_margin`` (s, ``PM / ω_c``) and
        ``pade_margin`` (s): the smallest delay at which ``1 + pade(τ) G(s)`` has a pole with
        ``Re >= 0`` (bisection to 1e-9 s).
    """
    g = neighbour_branch(kp, kd)
    pm, wc = _crossover(g)
    tau = pm / wc

    def unstable(t):
        num, den = control.pade(t, order)
        loop = control.feedback(g * control.ss(control.tf(num, den)), 1)
        return float(np.max(loop.poles().real)) >= 0.0

    lo, hi = 0.5 * tau, 1.5 * tau
    if unstable(lo) or not unstable(hi):
        raise ValueError("Padé margin not bracketed by [0.5, 1.5] PM/ω_c")
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return {"phase_margin": pm, "crossover": wc, "delay_margin": tau, "pade_margin": 0.5 * (lo + hi)}


def one_sided_offset(neighbour_speed: float, latency: int, h: float) -> float:
    """Under the paper's rule (one quad manoeuvres): the distance error a delay leaves (m).

    The delayed neighbour position is an exogenous input, ``ë + k2 ė + k1 e = -k1 δ - k2 δ̇ - a_j``
    with ``δ`` the neighbour's line-of-sight displacement over ``L h``: for a neighbour closing at
    a constant ``v`` the loop settles ``v L h`` off ``d*`` whatever the gains, and stays stable.

    Parameters
    ----------
    neighbour_speed : float
        The neighbour's closing speed along the line of sight (m/s).
    latency : int
        ``L`` (steps).
    h : float
        Communication step (s).

    Returns
    -------
    float
        ``v L h`` (m).
    """
    return float(neighbour_speed) * int(latency) * float(h)


def delay_analysis(latencies, h: float = DEFAULT_STEP, k1: float = PAPER_K1, k2: float = PAPER_K2,
                   barrier: BarrierParameters = BarrierParameters()) -> dict:
    """The delay margins of both loops and their spectral radius at the given latencies.

    Parameters
    ----------
    latencies : sequence of int
        ``L`` values (communication steps, each ``>= 1``).
    h : float
        Communication step (s).
    k1, k2 : float
        Gains of eq. (23).
    barrier : BarrierParameters
        The barrier filter's gains.

    Returns
    -------
    dict
        ``step`` and per loop (``loops``: name -> dict) ``gains``, ``largest_stable_latency``
        (steps), ``discrete_delay_margin`` (s, ``L* h``), the continuous ``phase_margin``,
        ``crossover``, ``delay_margin``, ``pade_margin`` and ``at``: per requested ``L`` its
        ``delay`` (s), ``spectral_radius`` and ``stable``.
    """
    for latency in latencies:
        delay_line(latency, h)  # validates
    out = {"step": float(h), "latencies": [int(n) for n in latencies], "loops": {}}
    for name, (kp, kd) in loops(k1, k2, barrier).items():
        star = largest_stable_latency(kp, kd, h)
        entry = {"gains": [kp, kd], "largest_stable_latency": star, "discrete_delay_margin": star * h}
        entry.update(continuous_margins(kp, kd))
        entry["at"] = []
        for n in latencies:
            rho = spectral_radius(kp, kd, h, int(n))
            entry["at"].append({"latency": int(n), "delay": int(n) * h, "spectral_radius": rho, "stable": rho < 1.0})
        out["loops"][name] = entry
    out["stable"] = all(a["stable"] for e in out["loops"].values() for a in e["at"])
    return out


def format_delay_report(result: dict) -> str:
    """The delay analysis as the lines ``quadfmi stability --latency`` prints.

    Parameters
    ----------
    result : dict
        From :func:`delay_analysis`.

    Returns
    -------
    str
    """
    h = result["step"]
    lines = [f"delay margins at the communication step h = {h:g} s (neighbour's information L steps old)"]
    for name, e in result["loops"].items():
        kp, kd = e["gains"]
        lines.append(f"  {name}: x'' = -({kp:g} x + {kd:g} x') - ({kp:g} x + {kd:g} x')(t - L h)")
        lines.append(f"    discrete (z^-L): largest stable L = {e['largest_stable_latency']} steps "
                     f"= {e['discrete_delay_margin']:.4g} s")
        pm = math.degrees(e["phase_margin"])
        lines.append(f"    continuous: PM = {pm:.2f} deg at w_c = {e['crossover']:.4f} rad/s, "
                     f"PM/w_c = {e['delay_margin']:.4f} s; Pade (order {PADE_ORDER}) {e['pade_margin']:.4f} s")
        for a in e["at"]:
            verdict = "stable" if a["stable"] else "UNSTABLE"
            lines.append(f"    L = {a['latency']} ({a['delay']:.4g} s): "
                         f"spectral radius {a['spectral_radius']:.6f}, {verdict}")
    lines.append("  paper's rule (only the higher-index quad manoeuvres): the delay is a disturbance, no "
                 "delay margin; a neighbour closing at v leaves the distance v L h off d*")
    return "\n".join(lines)
