"""The virtual formation (eqs. 14-15): leader paths, slot offsets, and FormationReference.fmu."""

import math
import sys

import pytest

from quadfmi.laws.reference import (CIRCLE, FIGURE_EIGHT, LINE, PathParameters, check_path_parameters,
                                    heading_jet, path_jet, slot_reference, tangent_jet,
                                    unit_tangent_jet, unit_tangent_jet4)

EPS = sys.float_info.epsilon

PATHS = {
    "circle": PathParameters(),
    "circle-cw-offset-centre": PathParameters(center_x=3.0, center_y=-2.0, radius=4.0, omega=-0.7,
                                              phase=0.4, altitude=-2.0),
    "line": PathParameters(path=LINE, start_x=1.0, start_y=-2.0, speed_x=0.8, speed_y=-0.6),
    "figure-eight": PathParameters(path=FIGURE_EIGHT, center_x=1.0, radius=6.0, omega=0.5, phase=0.3),
}
OFFSETS = [(0.0, 0.0), (-1.0, 1.0), (-1.0, -1.0), (2.5, 0.7)]


def assert_derivative(f, df, t, delta, scale):
    """``df(t)`` against central differences of ``f`` at ``t``.

    The error of a central difference with step ``δ`` is ``C δ²`` (truncation) plus about
    ``ε |f| / δ`` (rounding).  Richardson: the difference between the estimates at ``δ`` and
    ``δ/2`` is ``(3/4) C δ²``, so the error of the ``δ/2`` estimate is a third of it.  The test
    allows that truncation error plus the rounding bound (times 4 for the subtraction and the
    division), with a factor 2 for the ``O(δ⁴)`` remainder the Richardson estimate ignores.
    """
    d1 = (f(t + delta) - f(t - delta)) / (2 * delta)
    d2 = (f(t + delta / 2) - f(t - delta / 2)) / delta
    tol = 2 * (abs(d1 - d2) / 3 + 4 * EPS * scale / delta)
    assert abs(df(t) - d2) <= tol, (df(t), d2, tol)


@pytest.mark.parametrize("name", PATHS)
@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("t", [0.0, 1.7, 12.3])
def test_each_derivative_is_the_finite_difference_of_the_one_below(name, offset, t):
    pp = PATHS[name]
    def comp(k, i):
        return lambda s: slot_reference(pp, s, *offset)[3 * k + i]
    scale = 1.0 + max(abs(v) for v in slot_reference(pp, t, *offset)[:15])
    for k in range(4):                  # position -> velocity -> acceleration -> jerk -> snap
        for i in range(3):
            assert_derivative(comp(k, i), comp(k + 1, i), t, 1e-2, scale)


@pytest.mark.parametrize("name", PATHS)
def test_path_fifth_derivative(name):
    pp = PATHS[name]
    for i, X in enumerate((0, 1)):
        f = lambda s, k=4: path_jet(pp, s)[X][k]
        df = lambda s: path_jet(pp, s)[X][5]
        assert_derivative(f, df, 0.9, 1e-2, 1.0 + pp.radius)


@pytest.mark.parametrize("name", PATHS)
def test_heading_and_its_derivatives(name):
    pp = PATHS[name]
    t = 2.1
    def eta_k(k):
        return lambda s: heading_jet(*tangent_jet(pp, s))[k]
    # η is the direction of the velocity
    X, Y, _ = path_jet(pp, t)
    assert heading_jet(*tangent_jet(pp, t))[0] == pytest.approx(math.atan2(Y[1], X[1]), abs=4 * EPS * math.pi)
    unwrap = lambda s: math.remainder(eta_k(0)(s) - eta_k(0)(t), 2 * math.pi)
    assert_derivative(unwrap, eta_k(1), t, 1e-3, 2 * math.pi)
    for k in (1, 2):
        assert_derivative(eta_k(k), eta_k(k + 1), t, 1e-2, 1.0)
    if pp.path == CIRCLE:
        assert heading_jet(*tangent_jet(pp, t))[1:] == pytest.approx([pp.omega, 0.0, 0.0], abs=1e-15)


def test_circle_closed_form_tangent_equals_the_generic_jet():
    pp = PATHS["circle-cw-offset-centre"]
    for t in (0.0, 0.8, 5.0):
        X, Y, _ = path_jet(pp, t)
        closed = tangent_jet(pp, t)
        generic = unit_tangent_jet(X[1:], Y[1:], 4)
        unrolled = unit_tangent_jet4(X[1:], Y[1:])
        for a, b, c in zip(closed, generic, unrolled):
            assert a == pytest.approx(b, abs=1e-14)
            assert c == pytest.approx(b, abs=1e-14)


def test_paper_virtual_positions_at_t0():
    """Leader on the paper's circle at (10, 0, -5) heading +y; slots (-1, 1) and (-1, -1)."""
    pp = PathParameters()
    leader = slot_reference(pp, 0.0)
    assert leader[:3] == pytest.approx((10.0, 0.0, -5.0), abs=1e-14)
    assert leader[15] == pytest.approx(math.pi / 2, abs=1e-15)
    assert slot_reference(pp, 0.0, -1.0, 1.0)[:3] == pytest.approx((9.0, -1.0, -5.0), abs=1e-14)
    assert slot_reference(pp, 0.0, -1.0, -1.0)[:3] == pytest.approx((11.0, -1.0, -5.0), abs=1e-14)


def test_slots_form_a_rigid_formation():
    """Slot-to-leader distance and the offset seen in the tangent frame are constant."""
    pp = PATHS["figure-eight"]
    for t in (0.0, 1.0, 4.0, 9.0):
        lead = slot_reference(pp, t)
        slot = slot_reference(pp, t, 2.5, 0.7)
        eta = lead[15]
        dx, dy = slot[0] - lead[0], slot[1] - lead[1]
        along = math.cos(eta) * dx + math.sin(eta) * dy
        across = -math.sin(eta) * dx + math.cos(eta) * dy
        assert (along, across) == pytest.approx((2.5, 0.7), abs=1e-13)
        assert slot[2] == lead[2] == pp.altitude
        assert slot[5] == slot[8] == slot[11] == slot[14] == 0.0


@pytest.mark.parametrize("bad, name", [
    (dict(path=3), "path"), (dict(radius=0.0), "radius"), (dict(radius=-1.0), "radius"),
    (dict(omega=0.0), "omega"), (dict(path=LINE, speed_x=0.0, speed_y=0.0), "speed_x"),
    (dict(altitude=math.nan), "altitude"),
])
def test_path_parameter_checks(bad, name):
    errors = check_path_parameters(PathParameters(**bad))
    assert len(errors) == 1 and errors[0].startswith(name)
    assert check_path_parameters(PathParameters()) == []
