"""Adapter from an analysis gain set to the project's tracking law (:mod:`quadfmi.laws.tracking`).

The controller FMU runs :func:`quadfmi.laws.tracking.tracking_law`; differentiating the same
function here makes the sampled-data analysis describe the law the co-simulation executes.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from quadfmi.laws.tracking import tracking_law

_GAIN_ORDER = ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")


def law_arguments(gains: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments ``gains, D1, D2, model`` of ``tracking_law`` from a gain set."""
    D1 = tuple(float(v) for v in np.asarray(gains["D1"], float).ravel())
    D2 = tuple(float(v) for v in np.asarray(gains["D2"], float).ravel())
    return {
        "gains": tuple(float(gains[n]) for n in _GAIN_ORDER),
        "D1": D1,
        "D2": D2,
        "model": (float(gains["m"]), float(gains["Jxx"]), float(gains["Jyy"]), float(gains["Jzz"]), float(gains["g"])),
    }


def controller_map(gains: Mapping[str, Any], reference=None) -> Callable[[np.ndarray], np.ndarray]:
    """``x -> [Ub, Mx, My, Mz]`` of ``tracking_law`` at a fixed reference.

    Parameters
    ----------
    gains : mapping
        Gain set (:func:`quadfmi.analysis.gains.make_gains`).
    reference : sequence of 15, optional
        Reference position, velocity, acceleration, jerk, snap; default hover at the origin.

    Returns
    -------
    callable
    """
    kw = law_arguments(gains)
    ref = tuple(float(v) for v in (reference if reference is not None else np.zeros(15)))

    def fun(x):
        out = tracking_law(tuple(float(v) for v in x), ref, **kw)
        return np.array([out.Ub, out.Mx, out.My, out.Mz])

    return fun
