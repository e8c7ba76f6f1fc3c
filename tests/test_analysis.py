"""Stability analysis (issue 5): eq. (13), its linearisation, Lyapunov matrix, region of
attraction, the sampled-data loop and the parameter sets of the SSP. No FMU is needed here; the
co-simulation comparisons are in ``test_analysis_cosim.py``.

Tolerances are derived from the numerics named beside each one.
"""

from __future__ import annotations

import json
import math
import shutil
import zipfile

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from quadfmi.analysis import error_dynamics as ed
from quadfmi.analysis import sampled as sd
from quadfmi.analysis.gains import PAPER_GAINS, condition_violations, make_gains
from quadfmi.analysis.params import parameter_set_names, read_quad_parameters
from quadfmi.analysis.report import analyse
import hover_loop
from quadfmi.cli import main
from quadfmi.errors import SSPError
from quadfmi.paths import PROJECT_DIR

ARROWHEAD = PROJECT_DIR / "ssp" / "arrowhead"
U = np.finfo(float).eps


def _second_derivatives(fun, n, step=1e-3):
    """|d^2 f / dx_i^2| at 0 by central second differences (one column per coordinate)."""
    f0 = fun(np.zeros(n))
    cols = []
    for i in range(n):
        d = np.zeros(n)
        d[i] = step
        cols.append(np.abs(fun(d) - 2 * f0 + fun(-d)) / step**2)
    return np.stack(cols, axis=1)


def assert_same_poles(actual, expected, atol):
    """Each expected pole matched to a distinct actual one within ``atol`` (greedy nearest)."""
    left = list(np.asarray(actual, complex))
    assert len(left) == len(expected)
    for p in expected:
        i = int(np.argmin([abs(q - p) for q in left]))
        assert abs(left[i] - p) <= atol, (p, left[i])
        left.pop(i)


# ---------------------------------------------------------------- eq. (13) and its linearisation

def test_linearize_equals_closed_form_jacobian():
    """``control.linearize`` (forward differences, eps = 1e-6) equals the hand-derived Jacobian.

    The forward-difference error of column i is eps/2 |f_ii| + O(eps^2) with f_ii the second
    derivative along coordinate i (rounding: |f| ~ 1e-5 at the perturbed point, so u |f| / eps
    ~ 1e-15); the bound uses f_ii measured by central second differences, plus 1e-9 for the
    O(eps^2) term (third derivatives are O(10-100) for these gains).
    """
    eps = 1e-6
    sys = ed.error_dynamics_system()
    lin = control.linearize(sys, np.zeros(12), [], eps=eps)
    A = ed.error_dynamics_jacobian()
    k = make_gains()
    f2 = _second_derivatives(lambda x: ed.error_dynamics_rhs(x, k), 12)
    assert np.all(np.abs(lin.A - A) <= 0.5 * eps * f2 * 1.01 + 1e-9)
    # and a central-difference Jacobian agrees to O(step^2 f''') + rounding: ~1e-9
    central = sd.central_jacobian(lambda x: ed.error_dynamics_rhs(x, k), np.zeros(12), step=1e-5)
    np.testing.assert_allclose(central, A, rtol=0, atol=1e-8)


def test_linearize_with_other_gains_equals_closed_form():
    """Same identity for a non-diagonal D and unequal gains (the closed form is not paper-specific)."""
    gains = dict(a1=2.0, a2=0.5, b1=1.5, b2=0.7, c1=3.0, c2=1.0, alpha=0.8, beta=1.3, gamma=2.0, delta=0.6,
                 rho=1.5, eta=0.9, D1=[[6, 1, 0], [1, 5, 0.5], [0, 0.5, 4]], D2=[[4, 0.3, 0], [0.3, 5, 0], [0, 0, 3]])
    k = make_gains(**gains)
    central = sd.central_jacobian(lambda x: ed.error_dynamics_rhs(x, k), np.zeros(12), step=1e-5)
    np.testing.assert_allclose(central, ed.error_dynamics_jacobian(**gains), rtol=0, atol=1e-8)


def test_paper_poles_and_verdict():
    """Poles -1 (x and y, double each), -1 +- j (z), (-5 +- sqrt 5)/2 (each attitude axis).

    The x and y loops, s^2 + 2 s + 1, have a defective double root: a perturbation delta of the
    matrix moves it by ~sqrt(delta); eig's backward error delta ~ u |A| ~ 1e-15 gives ~1e-7, so
    1e-6 for the -1 poles and 1e-12 (relative rounding of simple eigenvalues) for the others.
    """
    poles = np.linalg.eigvals(ed.error_dynamics_jacobian())
    assert np.sum(np.abs(poles + 1) < 1e-6) == 4
    simple = poles[np.abs(poles + 1) >= 1e-6]
    expected = [-1 + 1j, -1 - 1j] + [(-5 + math.sqrt(5)) / 2] * 3 + [(-5 - math.sqrt(5)) / 2] * 3
    assert_same_poles(simple, expected, atol=1e-12)
    assert_same_poles(ed.analytic_poles(), expected + [-1.0] * 4, atol=1e-7)
    assert ed.stability_verdict(poles) == "asymptotically stable"
    result = analyse(roa_directions=0)
    assert result["stable"] and result["violations"] == []
    assert result["verdict"] == "asymptotically stable"
    # control.damp on the linearize result: the z loop has zeta = 1/sqrt 2, wn = sqrt 2
    z = [d for d in result["eq13"]["damping"] if abs(d["pole"][1]) > 0.5]
    assert len(z) == 2 and all(abs(d["zeta"] - 2**-0.5) < 1e-5 and abs(d["wn"] - 2**0.5) < 1e-5 for d in z)


def test_poles_do_not_depend_on_a_constant_reference_acceleration():
    """Frozen at the paper's circle's centripetal 0.4 m/s^2 (any direction), the trivial solution
    is still an equilibrium and the Jacobian of (13) keeps its diagonal blocks: same poles. The
    Jacobian is taken by central differences (step 1e-5: error ~1e-9), which moves the defective
    -1 poles by ~sqrt(1e-9) ~ 3e-5: tolerance 1e-3 for them, 1e-6 for the simple ones."""
    k = make_gains()
    expected = ed.analytic_poles()
    for acc in [(0.4, 0.0, 0.0), (0.0, -0.4, 0.0), (0.28, 0.28, 0.1)]:
        f0 = ed.error_dynamics_rhs(np.zeros(12), k, acc)
        assert np.abs(f0).max() < 1e-15  # still an equilibrium
        J = sd.central_jacobian(lambda x: ed.error_dynamics_rhs(x, k, acc), np.zeros(12), step=1e-5)
        assert np.abs(J[3:6, 6:9] - ed.error_dynamics_jacobian()[3:6, 6:9]).max() > 1e-3  # coupling did change
        poles = np.linalg.eigvals(J)
        assert np.sum(np.abs(poles + 1) < 1e-3) == 4
        assert_same_poles(poles[np.abs(poles + 1) >= 1e-3], expected[np.abs(expected + 1) >= 1e-3], atol=1e-6)


@pytest.mark.parametrize("override, fragment, linear_verdict", [
    ({"a1": -1.0}, "a1 = -1 must be > 0", "unstable"),         # x loop s^2 + 0 s - 1: a pole at +1
    ({"D1": np.diag([5.0, -2.0, 5.0])}, "D1 must be positive definite", "unstable"),
    ({"c1": 6.0, "c2": 4.0}, "c1 + c2 = 10 must be < g", "asymptotically stable"),  # linearly fine, (10) may break
    ({"eta": 0.0}, "eta = 0 must be > 0", "marginal"),          # z loop s^2 + 2: poles on the axis
])
def test_violated_conditions_are_reported(override, fragment, linear_verdict):
    """A gain set against the paper's conditions is reported, and never called stable."""
    assert any(fragment in v for v in condition_violations(make_gains(**override)))
    result = analyse(override, roa_directions=0)
    assert result["eq13"]["verdict"] == linear_verdict
    assert not result["stable"]
    assert "conditions violated" in result["verdict"]


def test_bad_gain_values_are_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="unknown gain 'zeta'"):
        make_gains(zeta=1.0)
    with pytest.raises(ValueError, match="D1 must be 3x3"):
        make_gains(D1=np.eye(2))
    with pytest.raises(ValueError, match="a1 = 'x' is not a number"):
        make_gains(a1="x")
    with pytest.raises(ValueError, match="not finite"):
        make_gains(rho=float("nan"))
    assert "D2 must be symmetric" in " ".join(condition_violations(make_gains(D2=[[5, 1, 0], [0, 5, 0], [0, 0, 5]])))


# ---------------------------------------------------------------- Lyapunov matrix and region of attraction

def test_lyapunov_matrix_solves_its_equation_and_is_positive_definite():
    """``A' P + P A = -I`` to rounding: a backward-stable solver leaves a residual of order
    n u |A| |P|; 10 n u |A|_2 |P|_2 is the bound (~1e-11 here)."""
    A = ed.error_dynamics_jacobian()
    P = ed.lyapunov_matrix(A)
    residual = np.abs(A.T @ P + P @ A + np.eye(12)).max()
    assert residual <= 10 * 12 * U * np.linalg.norm(A, 2) * np.linalg.norm(P, 2)
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0
    # it is the Gramian: P = int_0^inf exp(A' t) exp(A t) dt (independent quadrature check)
    t = np.linspace(0, 40, 4001)
    step = scipy.linalg.expm(A * (t[1] - t[0]))      # exp(A t_k) = step^k
    vals, transition = np.empty((len(t), 12, 12)), np.eye(12)
    for k in range(len(t)):
        vals[k] = transition.T @ transition
        transition = step @ transition
    gram = scipy.integrate.trapezoid(vals, t, axis=0)
    np.testing.assert_allclose(gram, P, rtol=0, atol=1e-3 * np.abs(P).max())  # trapezoid, dt = 0.01: O(dt^2 |A|^2)


def test_region_of_attraction_estimate_holds_on_fresh_samples():
    """On 200 000 fresh points (another generator) inside ``{V < c}``, ``V' < 0``; the limiting
    state sits on ``V = c`` with ``V' >= 0``; and two seeds agree on ``c`` (the SLSQP refinement
    converges to the same constrained minimum: agreement to 1e-6 relative, SLSQP's ftol 1e-12
    on V ~ 0.2 leaves ~1e-11)."""
    A = ed.error_dynamics_jacobian()
    P = ed.lyapunov_matrix(A)
    k = make_gains()
    roa = ed.region_of_attraction_estimate(P, k, seed=0)
    c = roa["c"]
    assert 0 < c < roa["v_range"][1]
    x = np.array(roa["limiting_state"])
    assert abs(x @ P @ x - c) <= 1e-9 * c
    assert 2 * x @ P @ ed.error_dynamics_rhs(x, k) >= -1e-12
    rng = np.random.default_rng(12345)
    n = 200_000
    X = rng.standard_normal((12, n))
    X /= np.sqrt(np.einsum("in,ij,jn->n", X, P, X))
    X *= np.sqrt(c * rng.uniform(0, 1, n) ** (1 / 6))  # uniform in the ellipsoid's volume, 12 dims
    vdot = 2 * np.einsum("in,ij,jn->n", X, P, ed.error_dynamics_rhs(X, k))
    assert np.all(vdot < 0)
    other = ed.region_of_attraction_estimate(P, k, seed=1, n_directions=5000)
    assert abs(other["c"] - c) <= 1e-6 * c


# ---------------------------------------------------------------- sampled-data loop

def test_plant_and_controller_jacobians_match_their_closed_forms():
    """Finite differences of eq. (3) and of the law functions equal the hover closed forms.

    Central differences: plant step 1e-5, truncation O(1e-10), rounding u |f| / step ~ 1e-10;
    law step 1e-6 on outputs of size |Ub| ~ 10: rounding ~ 10 u / 1e-6 ~ 2e-9.
    """
    k = make_gains()
    cl = sd.closed_loop_matrices(k)
    assert cl["K_source"] == "laws"
    A0, B0 = sd.hover_plant_jacobians(k)
    np.testing.assert_allclose(cl["A"], A0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(cl["B"], B0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(cl["K"], sd.hover_controller_gain(k), rtol=0, atol=1e-7)


def test_continuous_closed_loop_has_the_poles_of_eq13():
    """Plant (3) + law linearised: the same poles as the linearised (13) (it is a change of
    coordinates). K carries ~1e-9 difference error, so the defective -1 poles move by
    ~sqrt(1e-9 |B|) ~ 1e-4: tolerance 1e-3 for them, 1e-6 for the simple ones."""
    cl = sd.closed_loop_matrices()
    poles = np.linalg.eigvals(cl["Acl"])
    assert np.sum(np.abs(poles + 1) < 1e-3) == 4
    simple = poles[np.abs(poles + 1) >= 1e-3]
    expected = ed.analytic_poles()[np.abs(ed.analytic_poles() + 1) >= 1e-3]
    assert_same_poles(simple, expected, atol=1e-6)


def test_spectral_radius_tends_to_continuous_decay_for_small_steps():
    """rho(h) -> exp(-h) (slowest continuous pole -1) as h -> 0. The -1 poles are defective
    (Jordan blocks of the x and y loops), so an O(h^3) perturbation of Phi = exp(Acl h) + O(h^3)
    splits them by O(h^1.5): (1 - rho)/h - 1 must vanish like sqrt(h) -- checked as the ratio of
    the deviations at h = 1e-3 and 1e-4 being sqrt(10) within 10%."""
    cl = sd.closed_loop_matrices()
    dev = {h: abs((1 - sd.spectral_radius(cl["A"], cl["B"], cl["K"], h)) / h - 1.0) for h in (1e-3, 1e-4)}
    assert dev[1e-4] < 1e-2
    assert abs(dev[1e-3] / dev[1e-4] / math.sqrt(10) - 1) < 0.1


def test_largest_stable_step_is_where_spectral_radius_crosses_one():
    """The bisection result brackets rho = 1 to its 1e-10 width and agrees with an independent
    computation: Brent's root of rho(h) - 1 with Phi from scipy's expm of the augmented matrix
    instead of control.sample_system (agreement to 1e-8 relative: both brackets are far
    narrower, and the two exponentials agree to ~1e-14)."""
    cl = sd.closed_loop_matrices()
    A, B, K = cl["A"], cl["B"], cl["K"]
    h_star = sd.largest_stable_step(A, B, K)
    assert sd.spectral_radius(A, B, K, h_star * (1 - 1e-8)) < 1 < sd.spectral_radius(A, B, K, h_star * (1 + 1e-8))
    for h in np.linspace(1e-3, h_star * (1 - 1e-6), 50):
        assert sd.spectral_radius(A, B, K, h) < 1

    def phi(h):
        M = np.zeros((16, 16))
        M[:12, :12], M[:12, 12:] = A, B
        E = scipy.linalg.expm(M * h)
        return E[:12, :12] + E[:12, 12:] @ K

    root = scipy.optimize.brentq(lambda h: np.abs(np.linalg.eigvals(phi(h))).max() - 1.0, 0.5 * h_star, 1.2 * h_star,
                                 xtol=1e-14)
    # the crossing eigenvalue is real and negative (a period-2 oscillation of the attitude rates)
    w = np.linalg.eigvals(phi(h_star * (1 + 1e-6)))
    assert abs(w[np.argmax(np.abs(w))] + 1) < 1e-5
    assert abs(root - h_star) <= 1e-8 * h_star
    assert 0.28 < h_star < 0.30  # the paper's gains: 0.2901 s


def test_plant_mismatch_changes_the_sampled_loop():
    """The plant's own constants are used for the sampled loop: a heavier plant than the
    controller's model lowers the continuous z-loop gain, so the poles of A + BK move."""
    k = make_gains()
    same = sd.closed_loop_matrices(k)
    heavy = sd.closed_loop_matrices(k, plant={"m": 2.0})
    assert np.abs(np.sort_complex(np.linalg.eigvals(same["Acl"])) - np.sort_complex(np.linalg.eigvals(heavy["Acl"]))).max() > 0.1


# ---------------------------------------------------------------- parameter sets from the SSP

def test_arrowhead_parameter_sets_give_the_paper_gains():
    """The paper's examples fly the paper's gains; the barrier set the same but for the attitude
    gains D1, D2 of its realisation (BARRIER_ATTITUDE_GAINS), in the tracking controllers too."""
    assert parameter_set_names(ARROWHEAD) == ["example1", "example2", "cbf"]
    barrier_attitude = {"D1": 100.0 * np.eye(3), "D2": 20.0 * np.eye(3)}
    for name in ("example1", "example2", "cbf"):
        quads = read_quad_parameters(ARROWHEAD, name)
        assert [q.quad for q in quads] == ["leader", "follower1", "follower2"]
        expected = {**PAPER_GAINS, **(barrier_attitude if name == "cbf" else {})}
        for q in quads:
            k = make_gains(**q.controller)
            for n, v in expected.items():
                np.testing.assert_array_equal(k[n], v, err_msg=f"{name}, {q.quad}: {n}")
            assert q.plant["m"] == 1.0 and q.plant["Jzz"] == 0.0625


def test_ssp_archive_reads_like_its_folder(tmp_path):
    archive = tmp_path / "arrowhead.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in ARROWHEAD.rglob("*"):
            if p.is_file():
                zf.write(p, p.relative_to(ARROWHEAD).as_posix())
    a = read_quad_parameters(archive, "example2")
    b = read_quad_parameters(ARROWHEAD, "example2")
    assert [(q.quad, q.controller, q.plant) for q in a] == [(q.quad, q.controller, q.plant) for q in b]


def test_unknown_parameter_set_lists_the_available_ones():
    with pytest.raises(SSPError, match=r"unknown parameter set 'nope' \(available: example1, example2, cbf\)"):
        read_quad_parameters(ARROWHEAD, "nope")


def _edited_copy(tmp_path, name, value):
    copy = tmp_path / "arrowhead"
    shutil.copytree(ARROWHEAD, copy)
    ssv = copy / "resources" / "example1" / "follower1_controller.ssv"
    text = ssv.read_text()
    marker = f'<ssv:Parameter name="{name}">\n      <ssv:Real value="'
    start = text.index(marker) + len(marker)
    end = text.index('"', start)
    ssv.write_text(text[:start] + value + text[end:])
    return copy


# ---------------------------------------------------------------- CLI

def test_cli_paper_gains_prints_and_writes_json(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("quadfmi.analysis.cli._cosim_responses", lambda case, h_star=None: (None, "not in this test"))
    out = tmp_path / "fig"
    assert main(["stability", "--json", str(tmp_path / "a.json"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "verdict: asymptotically stable" in text
    assert "largest stable communication step h = 0.290" in text
    data = json.loads((tmp_path / "a.json").read_text())
    result = data["cases"][0]["analysis"]
    # against the hand-written hover model (tests/hover_loop.py: scipy, no code of quadfmi.analysis).
    # The analysis differentiates the laws and the plant by central differences with steps of
    # ~1e-6: rounding makes its matrices ~eps |u| / 1e-6 ~ 1e-9 relative off, which moves h* by
    # as much (h* is a simple root of rho(h) - 1); both roots are found to 1e-10 or better.
    assert result["sampled"]["largest_stable_step"] == pytest.approx(hover_loop.largest_stable_step(), rel=1e-8)
    assert {p.name for p in out.iterdir()} == {"poles.png", "spectral_radius.png"}


def test_cli_json_dash_writes_the_json_to_stdout_and_the_report_to_stderr(tmp_path, capsys, monkeypatch):
    """``--json -`` is stdout (no file named ``-``); stdout then holds the JSON alone."""
    monkeypatch.setattr("quadfmi.analysis.cli._cosim_responses", lambda case, h_star=None: (None, "not in this test"))
    monkeypatch.chdir(tmp_path)
    assert main(["stability", "--json", "-", "--out", str(tmp_path / "fig")]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["cases"][0]["analysis"]["stable"] is True
    assert "verdict: asymptotically stable" in captured.err
    assert not (tmp_path / "-").exists()


def test_cli_reads_the_ssp_and_groups_identical_quads(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("quadfmi.analysis.cli._cosim_responses", lambda case, h_star=None: (None, "not in this test"))
    assert main(["stability", str(ARROWHEAD), "--parameter-set", "example2", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "arrowhead [example2]: leader, follower1, follower2" in text


def test_cli_reports_an_unstable_parameter_set(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("quadfmi.analysis.cli._cosim_responses", lambda case, h_star=None: (None, "not in this test"))
    copy = _edited_copy(tmp_path, "a1", "-1.0")
    assert main(["stability", str(copy), "--parameter-set", "example1", "--out", str(tmp_path / "f")]) == 1
    text = capsys.readouterr().out
    assert "arrowhead [example1]: leader, follower2" in text
    assert "arrowhead [example1]: follower1" in text
    assert "a1 = -1 must be > 0" in text and "verdict: unstable" in text


@pytest.mark.parametrize("argv, message", [
    (["stability", "ssp/nowhere"], "no such SSP folder or archive"),
    (["stability", str(ARROWHEAD), "--parameter-set", "example9"], "unknown parameter set 'example9'"),
    (["stability", "--parameter-set", "example1"], "--parameter-set needs an SSP"),
])
def test_cli_bad_input_is_a_one_line_error(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_cli_rejects_a_non_numeric_gain(tmp_path, capsys):
    copy = _edited_copy(tmp_path, "rho", "fast")
    assert main(["stability", str(copy), "--parameter-set", "example1"]) == 2
    err = capsys.readouterr().err
    assert "follower1_controller.ssv" in err or "rho" in err
