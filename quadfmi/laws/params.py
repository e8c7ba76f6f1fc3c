"""Parameter checks of the controller FMUs (done at initialization): plain messages, no FMI."""

from __future__ import annotations

from math import isfinite, sqrt

GAIN_NAMES = ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")


def check_spd(name: str, D) -> list[str]:
    """``D`` (row-major 9-tuple) symmetric positive definite?  Messages name ``D`` and its entries."""
    if not all(isfinite(v) for v in D):
        return [f"{name} must be finite, got {tuple(D)}"]
    scale = max(abs(v) for v in D) or 1.0
    errors = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        a, b = D[3 * i + j], D[3 * j + i]
        if abs(a - b) > 1e-12 * scale:
            errors.append(f"{name} must be symmetric: {name}_{i + 1}{j + 1} = {a} != "
                          f"{name}_{j + 1}{i + 1} = {b}")
    if errors:
        return errors
    # Cholesky: positive pivots <=> positive definite
    l11 = D[0]
    if l11 > 0.0:
        l11 = sqrt(l11)
        l21, l31 = D[3] / l11, D[6] / l11
        p2 = D[4] - l21 * l21
        if p2 > 0.0:
            l22 = sqrt(p2)
            l32 = (D[7] - l31 * l21) / l22
            p3 = D[8] - l31 * l31 - l32 * l32
            if p3 > 0.0:
                return []
    return [f"{name} must be positive definite, got {tuple(D)}"]


def check_model(m: float, Jxx: float, Jyy: float, Jzz: float, g: float) -> list[str]:
    errors = []
    if not (isfinite(m) and m > 0.0):
        errors.append(f"m = {m} must be > 0")
    for name, v in (("Jxx", Jxx), ("Jyy", Jyy), ("Jzz", Jzz)):
        if not (isfinite(v) and v > 0.0):
            errors.append(f"{name} = {v} must be > 0 (J positive definite)")
    if not (isfinite(g) and g > 0.0):
        errors.append(f"g = {g} must be > 0")
    return errors


def check_tracking_parameters(gains, D1, D2, model) -> list[str]:
    """Gains > 0, ``c1 + c2 < g``, ``D1``, ``D2`` SPD, ``m > 0``, ``J`` positive."""
    errors = []
    for name, v in zip(GAIN_NAMES, gains):
        if not (isfinite(v) and v > 0.0):
            errors.append(f"{name} = {v} must be > 0")
    g = model[4]
    c1, c2 = gains[4], gains[5]
    if not (c1 + c2 < g):
        errors.append(f"c1 + c2 = {c1 + c2} must be < g = {g} (no free fall, eq. 8)")
    errors += check_spd("D1", D1)
    errors += check_spd("D2", D2)
    errors += check_model(*model)
    return errors


def check_supervisor_parameters(d_star, k1, k2, D1, D2, model) -> list[str]:
    """``d_star > 0``, ``k1, k2 > 0``, ``D1``, ``D2`` SPD, ``m > 0``, ``J`` positive."""
    errors = []
    for name, v in (("d_star", d_star), ("k1", k1), ("k2", k2)):
        if not (isfinite(v) and v > 0.0):
            errors.append(f"{name} = {v} must be > 0")
    errors += check_spd("D1", D1)
    errors += check_spd("D2", D2)
    errors += check_model(*model)
    return errors
