"""Parameter checks of the controllers as rule tables (done at initialization): no FMI.

A :class:`Rule` is a condition on the parameter vector, given as a mapping from parameter names to
values, and a printf format with one ``%.17g`` per argument.  The same table serves

* the Python laws (the pythonfmu FMUs, the tests): :func:`check_parameters` first rejects
  non-finite values, then formats ``rule.format % values`` for every rule violated;
* the generated C (:mod:`quadfmi.fmu.codegen`): the conditions are traced with the math backend into
  ``law_check`` and the formats printed with ``snprintf``, so both variants give the same
  message.  Non-finite parameters never reach ``law_check``: the FMI layer rejects them when
  they are set, so the conditions need no ``isfinite``.

Conditions use comparisons and the functions of :mod:`.backend` only (they are traced).
"""

from __future__ import annotations

from math import isfinite
from typing import Callable, Mapping, NamedTuple

from .backend import both, either, fabs, fmax, negation

GAIN_NAMES = ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")
MODEL_NAMES = ("m", "Jxx", "Jyy", "Jzz", "g")


def matrix_names(name: str) -> tuple[str, ...]:
    """``D_11, D_12, ..., D_33``: the parameter names of a 3x3 gain, row-major."""
    return tuple(f"{name}_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))


class Rule(NamedTuple):
    """One parameter rule: ``violated(p)`` true means ``format % (p[a] for a in args)`` is the error."""
    format: str
    args: tuple[str, ...]
    violated: Callable[[Mapping], object]


def check_parameters(rules, values: Mapping[str, float]) -> list[str]:
    """Messages of the violated rules (empty when all hold); non-finite values are reported first.

    Parameters
    ----------
    rules : sequence of Rule
    values : mapping
        Parameter name -> value (Integer and Boolean parameters as numbers).
    """
    bad = ["%s = %.17g must be finite" % (name, v) for name, v in values.items() if not isfinite(v)]
    if bad:
        return bad
    return [rule.format % tuple(values[a] for a in rule.args) for rule in rules if rule.violated(values)]


def fraction(name: str) -> Rule:
    """``0 < name <= 1``."""
    return Rule(f"{name} = %.17g must be in (0, 1]", (name,), lambda p: either(p[name] <= 0.0, p[name] > 1.0))


def positive(name: str, note: str = "") -> Rule:
    """``name > 0``."""
    return Rule(f"{name} = %.17g must be > 0{note}", (name,), lambda p: p[name] <= 0.0)


def _symmetric(D):
    """The three symmetry conditions of a row-major 3x3 (entries equal to 1e-12 of the largest)."""
    scale = fmax(fmax(fmax(fabs(D[0]), fabs(D[1])), fmax(fabs(D[2]), fabs(D[3]))),
                 fmax(fmax(fabs(D[4]), fabs(D[5])), fmax(fmax(fabs(D[6]), fabs(D[7])), fabs(D[8]))))
    return [fabs(D[3 * i + j] - D[3 * j + i]) <= 1e-12 * scale for i, j in ((0, 1), (0, 2), (1, 2))]


def _positive_definite(D):
    """Sylvester's criterion: the leading principal minors of a symmetric 3x3 are positive."""
    minor2 = D[0] * D[4] - D[1] * D[3]
    det = D[0] * (D[4] * D[8] - D[5] * D[7]) - D[1] * (D[3] * D[8] - D[5] * D[6]) \
        + D[2] * (D[3] * D[7] - D[4] * D[6])
    return both(both(D[0] > 0.0, minor2 > 0.0), det > 0.0)


def spd_rules(name: str) -> list[Rule]:
    """``D`` symmetric (three rules, one per entry pair) and, when symmetric, positive definite."""
    names = matrix_names(name)

    def entries(p):
        return [p[n] for n in names]

    rules = []
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        a, b = names[3 * i + j], names[3 * j + i]
        rules.append(Rule(f"{name} must be symmetric: {a} = %.17g != {b} = %.17g", (a, b),
                          lambda p, k=k: negation(_symmetric(entries(p))[k])))

    def not_spd(p):
        D = entries(p)
        s01, s02, s12 = _symmetric(D)
        return both(both(both(s01, s02), s12), negation(_positive_definite(D)))

    rules.append(Rule(f"{name} must be positive definite, got (" + ", ".join(["%.17g"] * 9) + ")",
                      names, not_spd))
    return rules


MODEL_RULES = [positive("m")] + [positive(n, " (J positive definite)") for n in ("Jxx", "Jyy", "Jzz")] \
    + [positive("g")]

#: Gains > 0, ``c1 + c2 < g``, ``D1``, ``D2`` SPD, ``m > 0``, ``J`` positive.
TRACKING_RULES = [positive(n) for n in GAIN_NAMES] + [
    Rule("c1 + c2 must be < g (no free fall, eq. 8): c1 = %.17g, c2 = %.17g, g = %.17g",
         ("c1", "c2", "g"), lambda p: p["c1"] + p["c2"] >= p["g"]),
] + spd_rules("D1") + spd_rules("D2") + MODEL_RULES

#: ``d_star > 0``, ``k1, k2 > 0``, ``D1``, ``D2`` SPD, ``m > 0``, ``J`` positive; ``method`` 0, 1 or 2,
#: the barrier's ``d_s``, ``k0``, ``k1 > 0`` with real poles (``k1² >= 4 k0``), ``a_max >= 0``, ``turn >= 0``, ``margin >= 0``,
#: the age-aware filter's ``snap, jerk >= 0``, ``age_max > 0`` and (method 2) ``a_max > 0``
#: (the slots' shares in (0, 1] come with the interface table's K).
SUPERVISOR_RULES = [positive("d_star"), positive("k1"), positive("k2")] \
    + spd_rules("D1") + spd_rules("D2") + MODEL_RULES + [
    Rule("method = %.17g must be 0 (the paper's rule), 1 (the barrier filter) or 2 (the age-aware filter)",
         ("method",), lambda p: both(both(p["method"] != 0, p["method"] != 1), p["method"] != 2)),
    positive("d_s"), positive("cbf_k0"), positive("cbf_k1"),
    Rule("cbf_k1^2 must be >= 4 cbf_k0 (real poles of h'' + k1 h' + k0 h): cbf_k0 = %.17g, cbf_k1 = %.17g",
         ("cbf_k0", "cbf_k1"), lambda p: p["cbf_k1"] * p["cbf_k1"] < 4.0 * p["cbf_k0"]),
    Rule("cbf_a_max = %.17g must be >= 0 (0: no bound)", ("cbf_a_max",), lambda p: p["cbf_a_max"] < 0.0),
    Rule("cbf_turn = %.17g must be >= 0 (0: no right-hand rule)", ("cbf_turn",), lambda p: negation(p["cbf_turn"] >= 0.0)),
    Rule("cbf_margin = %.17g must be >= 0", ("cbf_margin",), lambda p: negation(p["cbf_margin"] >= 0.0)),
    Rule("cbf_snap = %.17g must be >= 0", ("cbf_snap",), lambda p: negation(p["cbf_snap"] >= 0.0)),
    Rule("cbf_jerk = %.17g must be >= 0", ("cbf_jerk",), lambda p: negation(p["cbf_jerk"] >= 0.0)),
    positive("cbf_age_max"),
    Rule("cbf_a_max = %.17g must be positive with method = %.17g (the age-aware filter bounds the "
         "relative acceleration by it)", ("cbf_a_max", "method"), lambda p: both(p["method"] == 2, negation(p["cbf_a_max"] > 0.0))),
]

