"""The supervisor's switching rule (eqs. 21-22) at its threshold: active exactly while an enabled
neighbour is closer than d*, sampled just below and just above d* (the audit's 0.97 d* mutant
passed a suite that never sampled inside [0.97 d*, d*))."""

import math

import pytest

from quadfmi.laws import supervisor_law

D_STAR = 1.5  # m, the paper's d* (section V)
HOVER = [9.81, 0.0, 0.0, 0.0]


def law_at(distance, enabled=True):
    """The law with the quad at rest at the origin and one neighbour at rest at (distance, 0, 0):
    the computed distance is sqrt(distance**2), which IEEE arithmetic returns exactly."""
    neighbour = [distance, 0.0, 0.0] + [0.0] * 6
    return supervisor_law([0.0] * 12, HOVER, [0.0] * 3, [0.0] * 3, [0.0] * 3, [neighbour], D_STAR, 2.5, 0.8,
                          enabled=enabled)


BELOW = [math.nextafter(D_STAR, 0.0), D_STAR * (1 - 1e-12), D_STAR * 0.999, D_STAR * 0.99, D_STAR * 0.97,
         D_STAR * 0.9, D_STAR * 0.5]
ABOVE = [D_STAR, math.nextafter(D_STAR, math.inf), D_STAR * (1 + 1e-12), D_STAR * 1.001, D_STAR * 1.03, 2 * D_STAR]


@pytest.mark.parametrize("distance", BELOW)
def test_active_just_below_d_star(distance):
    out = law_at(distance)
    assert out.distance == distance
    assert out.active
    # and engaged means the evasive law: the line-of-sight acceleration of eq. (25), -k1 (d* - s)
    assert out.a_cmd_x == pytest.approx(-2.5 * (D_STAR - distance), abs=1e-15)


@pytest.mark.parametrize("distance", ABOVE)
def test_inactive_at_and_above_d_star(distance):
    out = law_at(distance)
    assert out.distance == distance
    assert not out.active
    assert list(out[2:6]) == HOVER


@pytest.mark.parametrize("distance", BELOW)
def test_disabled_supervisor_is_never_active(distance):
    assert not law_at(distance, enabled=False).active
