"""The points of a sweep: ``--vary`` grids and ``--sample`` distributions."""

from __future__ import annotations

import itertools
import math
from typing import Mapping, Sequence

import numpy as np

DISTRIBUTIONS = ("uniform", "normal")


class SweepError(ValueError):
    """Bad sweep settings (an unknown variable, a bad range, a resume of a different sweep)."""



def parse_vary(text: str) -> tuple[str, list]:
    """``"comp.var=start:stop:num"`` (evenly spaced, ends included) or ``"comp.var=v1,v2,..."``.

    Returns ``(name, values)``; numbers become ``int`` or ``float``, anything else (``true``)
    stays a string for the master to parse against the variable's type.
    """
    name, values = _split_assignment(text, "--vary")
    if ":" in values:
        try:
            start, stop, num = values.split(":")
            count = int(num)
            grid = np.linspace(float(start), float(stop), count)
        except ValueError:
            raise SweepError(f"--vary {text}: expected start:stop:num with numbers, got {values!r}") from None
        if count < 1:
            raise SweepError(f"--vary {text}: the number of values must be at least 1, got {count}")
        return name, [float(v) for v in grid]
    return name, [_number_or_text(v.strip()) for v in values.split(",") if v.strip()]


def parse_sample(text: str) -> tuple[str, dict]:
    """``"comp.var=uniform:a:b"`` or ``"comp.var=normal:mu:sigma"``: ``(name, distribution)``."""
    name, spec = _split_assignment(text, "--sample")
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in DISTRIBUTIONS:
        raise SweepError(f"--sample {text}: expected uniform:a:b or normal:mu:sigma, got {spec!r}")
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise SweepError(f"--sample {text}: the distribution's parameters must be numbers") from None
    return name, check_distribution(name, {"distribution": parts[0], "a" if parts[0] == "uniform" else "mu": a,
                                      "b" if parts[0] == "uniform" else "sigma": b})


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or "." not in name or not values.strip():
        raise SweepError(f"{option} {text}: expected component.variable=..., e.g. follower2_supervisor.k1=1:4:4")
    return name, values.strip()


def _number_or_text(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def check_distribution(name: str, spec: Mapping) -> dict:
    """Check a distribution ``{"distribution": "uniform", "a": .., "b": ..}`` or ``normal`` (mu, sigma)."""
    kind = spec.get("distribution")
    keys = {"uniform": ("a", "b"), "normal": ("mu", "sigma")}.get(kind)
    if keys is None or any(k not in spec for k in keys):
        raise SweepError(f"sample {name}: expected {{'distribution': 'uniform', 'a', 'b'}} or "
                         f"{{'distribution': 'normal', 'mu', 'sigma'}}, got {dict(spec)}")
    first, second = (float(spec[k]) for k in keys)
    if not (math.isfinite(first) and math.isfinite(second)):
        raise SweepError(f"sample {name}: the distribution's parameters must be finite")
    if kind == "uniform" and not first < second:
        raise SweepError(f"sample {name}: uniform:a:b needs a < b, got a = {first}, b = {second}")
    if kind == "normal" and not second > 0:
        raise SweepError(f"sample {name}: normal:mu:sigma needs sigma > 0, got {second}")
    return {"distribution": kind, keys[0]: first, keys[1]: second}


def sweep_points(vary: Mapping[str, Sequence] | None = None, sample: Mapping[str, Mapping] | None = None,
                 samples: int | None = None, seed: int = 0) -> list[dict]:
    """The runs of a sweep, in order: the full grid of ``vary`` times ``samples`` draws of ``sample``.

    The draws come from ``numpy.random.default_rng(seed)``, ``samples`` values per sampled
    variable in the order ``sample`` names them, so the same arguments give the same points.
    """
    vary, sample = dict(vary or {}), dict(sample or {})
    if not vary and not sample:
        raise SweepError("nothing to vary: give a grid axis (--vary) or a sampled variable (--sample); "
                         "one run is `quadfmi run`")
    both = set(vary) & set(sample)
    if both:
        raise SweepError(f"{', '.join(sorted(both))}: both varied and sampled")
    for name, values in vary.items():
        if len(values) == 0:
            raise SweepError(f"vary {name}: no values")
    grid = [dict(zip(vary, combination)) for combination in itertools.product(*vary.values())]
    if not sample:
        if samples is not None:
            raise SweepError(f"--samples {samples} given but nothing to sample (no --sample)")
        return grid
    if samples is None:
        raise SweepError(f"--sample {', '.join(sample)} needs the number of draws: --samples N")
    if int(samples) < 1:
        raise SweepError(f"--samples {samples}: the number of draws must be at least 1")
    rng = np.random.default_rng(seed)
    draws = {}
    for name, spec in sample.items():
        spec = check_distribution(name, spec)
        if spec["distribution"] == "uniform":
            draws[name] = rng.uniform(spec["a"], spec["b"], int(samples))
        else:
            draws[name] = rng.normal(spec["mu"], spec["sigma"], int(samples))
    drawn = [{name: float(values[i]) for name, values in draws.items()} for i in range(int(samples))]
    return [{**point, **draw} for point in grid for draw in drawn]
