"""Gain sets of the tracking controller (8)-(12) and the plant constants the analysis needs.

A gain set is a plain ``dict``: scalar gains ``a1 a2 b1 b2 c1 c2 alpha beta gamma delta rho eta``
of eq. (8), the 3x3 matrices ``D1, D2`` of eq. (11), and the constants ``m, g`` and
``Jxx, Jyy, Jzz`` of eq. (3). The gain that eq. (8) calls ``ρ`` (position gain of the z loop) is
the one eq. (13) calls ``λ``: the same number, written ``rho`` here (``lam`` is accepted as an
alias).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

#: Scalar gains of eq. (8), in the order the paper lists them.
SCALAR_GAINS = ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")
#: Plant constants of eq. (3) used by the analysis.
PLANT_CONSTANTS = ("m", "g", "Jxx", "Jyy", "Jzz")

#: Section V of the paper: a_i = b_i = c_i = 1, alpha = beta = gamma = delta = eta = 1, rho = 2,
#: D1 = D2 = diag(5, 5, 5), m = 1, J = diag(0.125/4, 0.125/4, 0.250/4). The paper does not state
#: g; 9.81 m/s^2 is used (the plant FMU's default).
PAPER_GAINS: dict[str, Any] = {
    "a1": 1.0, "a2": 1.0, "b1": 1.0, "b2": 1.0, "c1": 1.0, "c2": 1.0,
    "alpha": 1.0, "beta": 1.0, "gamma": 1.0, "delta": 1.0, "rho": 2.0, "eta": 1.0,
    "D1": np.diag([5.0, 5.0, 5.0]), "D2": np.diag([5.0, 5.0, 5.0]),
    "m": 1.0, "g": 9.81, "Jxx": 0.125 / 4, "Jyy": 0.125 / 4, "Jzz": 0.250 / 4,
}

_ALIASES = {"lam": "rho", "lambda": "rho", "lambda_": "rho"}


def make_gains(base: Mapping[str, Any] | None = None, **overrides: Any) -> dict[str, Any]:
    """Complete, type-checked gain set: the paper's gains updated by ``base`` then ``overrides``.

    Parameters
    ----------
    base : mapping, optional
        Gains to start from instead of the paper's (missing names fall back to the paper's).
        Matrix entries may be given element-wise as ``D1_11`` ... ``D2_33`` (the SSP's flat
        parameter names); ``D1``/``D2`` may be a 3x3 array or a length-3 diagonal.
    **overrides
        Further gains, same forms as ``base``.

    Returns
    -------
    dict
        Every name of :data:`PAPER_GAINS`, scalars as ``float``, ``D1, D2`` as 3x3 arrays.

    Raises
    ------
    ValueError
        Unknown name, non-numeric or non-finite value, wrong matrix shape.
    """
    gains: dict[str, Any] = {k: (np.array(v, float) if k in ("D1", "D2") else v) for k, v in PAPER_GAINS.items()}
    items = list((base or {}).items()) + list(overrides.items())
    elements: dict[str, dict[tuple[int, int], float]] = {"D1": {}, "D2": {}}
    for name, value in items:
        name = _ALIASES.get(name, name)
        if name in ("D1", "D2"):
            arr = np.array(value, dtype=float)
            if arr.shape == (3,):
                arr = np.diag(arr)
            if arr.shape != (3, 3):
                raise ValueError(f"{name} must be 3x3 or a length-3 diagonal, got shape {arr.shape}")
            gains[name] = arr
            elements[name].clear()
        elif len(name) == 5 and name[:3] in ("D1_", "D2_") and name[3] in "123" and name[4] in "123":
            elements[name[:2]][(int(name[3]) - 1, int(name[4]) - 1)] = _as_float(name, value)
        elif name in SCALAR_GAINS or name in PLANT_CONSTANTS:
            gains[name] = _as_float(name, value)
        else:
            raise ValueError(f"unknown gain {name!r} (known: {', '.join(SCALAR_GAINS + PLANT_CONSTANTS)}, D1, D2, D1_ij, D2_ij)")
    for name, entries in elements.items():
        for (i, j), value in entries.items():
            gains[name][i, j] = value
    for name in ("D1", "D2"):
        if not np.all(np.isfinite(gains[name])):
            raise ValueError(f"{name} has non-finite entries")
    return gains


def _as_float(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"gain {name} = {value!r} is not a number") from None
    if not np.isfinite(out):
        raise ValueError(f"gain {name} = {value!r} is not finite")
    return out


def condition_violations(gains: Mapping[str, Any]) -> list[str]:
    """The paper's conditions on the gains that ``gains`` violates (empty list: none).

    Section II-B requires ``a_i, b_i, c_i, alpha, beta, gamma, delta, rho, eta > 0``,
    ``c1 + c2 < g`` (so that ``rho2 + g > 0`` and ``theta_d, phi_d`` stay in ``(-pi/2, pi/2)``
    for any error, eq. 10, at a reference with ``z''* = 0``), and ``D1 = D1' > 0``,
    ``D2 = D2' > 0`` (eq. 11). The plant needs ``m > 0``, ``g > 0`` and ``J > 0``.

    Parameters
    ----------
    gains : mapping
        A gain set from :func:`make_gains`.

    Returns
    -------
    list of str
        One readable sentence per violated condition.
    """
    out = []
    for name in SCALAR_GAINS:
        if not gains[name] > 0:
            out.append(f"{name} = {gains[name]:g} must be > 0 (eq. 8)")
    if not gains["c1"] + gains["c2"] < gains["g"]:
        out.append(f"c1 + c2 = {gains['c1'] + gains['c2']:g} must be < g = {gains['g']:g} (eq. 8)")
    for name in ("D1", "D2"):
        D = np.asarray(gains[name], float)
        if not np.allclose(D, D.T, rtol=0, atol=1e-12 * max(1.0, np.abs(D).max())):
            out.append(f"{name} must be symmetric (eq. 11)")
        elif not np.linalg.eigvalsh(D).min() > 0:
            out.append(f"{name} must be positive definite, smallest eigenvalue {np.linalg.eigvalsh(D).min():g} (eq. 11)")
    for name in PLANT_CONSTANTS:
        if not gains[name] > 0:
            out.append(f"{name} = {gains[name]:g} must be > 0 (eq. 3)")
    return out
