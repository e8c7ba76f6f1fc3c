"""Stability analysis against the co-simulated FMUs (issue 5).

One quad (reference, tracking controller and plant FMUs) follows a constant-velocity reference,
the analysis' operating point, from a small initial error. Two drivers: fmpy's ``FMU2Slave``
directly (:func:`quadfmi.analysis.cosim.cosimulate_with_fmpy`, the analysis' own check) and the
project's master on a one-quad SSP (:func:`quadfmi.master.simulate`), which must report a
diverging run cleanly.
"""

from __future__ import annotations

import time

import control
import numpy as np
import pytest

from quadfmi.analysis import cosim
from quadfmi.analysis import sampled as sd
from quadfmi.cli import main

#: Initial deviation of the plant from the reference: 2 cm on each axis, at rest relative to it.
X0 = np.array([0.02, -0.02, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)
#: Nonlinear residual for this amplitude: the leading neglected terms of (8) are the cubic
#: ones of tanh, (k e)^3 / 3 relative to k e, with k e <= 2 * 0.02 (rho = 2): 5e-4 of the
#: amplitude. The plant's RK4 substeps add ~1e-10. Tolerances below use 4x that, 2e-3.
NONLINEAR = 2e-3


@pytest.fixture(scope="module")
def loop():
    cl = sd.closed_loop_matrices()
    cl["h_star"] = sd.largest_stable_step(cl["A"], cl["B"], cl["K"])
    return cl


def _deviation(run):
    dev = run["state"].copy()
    dev[0:6] -= run["reference"][0:6]
    return dev


def test_linear_response_matches_cosimulated_error_trajectory(artefacts):
    """``control.initial_response`` of the linearised (13) vs the FMUs' error trajectory at the
    SSD's step h = 1e-3: within 1% of the peak (the issue's bound). The expected deviation is the
    zero-order hold's (inputs held up to h: about h max|e'| over the peak, ~0.4%) plus the
    nonlinear residual, and the result must be below that estimate too."""
    r = cosim.compare_linear_and_cosimulation(artefacts, initial_offset=X0, step=1e-3, stop_time=8.0)
    assert r["relative_deviation"] < 0.01
    rate = np.abs(np.diff(r["cosim"], axis=1)).max() / r["step"]
    assert r["relative_deviation"] <= r["step"] * rate / r["peak"] + NONLINEAR
    # the error actually went somewhere: position errors decayed by > 10x in 8 s (slowest pole -1)
    assert np.abs(r["cosim"][0:3, -1]).max() < 0.1 * np.abs(r["cosim"][0:3, 0]).max()


@pytest.mark.parametrize("fraction", [0.17, 0.9])
def test_sampled_linear_prediction_matches_cosimulation(artefacts, loop, fraction):
    """At h = 0.17 h* and 0.9 h* the ZOH prediction x_k = (Ad + Bd K)^k x0 follows the
    co-simulated plant state step by step within the nonlinear residual: the sampled-data model
    (plant integrates [t_k, t_k + h) with inputs from its own state at t_k, no extra delay) is
    the co-simulation's. The same model with one step of extra input delay is far off (so the
    comparison does discriminate)."""
    h = fraction * loop["h_star"]
    n = round(10.0 / h)
    run = cosim.cosimulate_with_fmpy(artefacts, None, X0, h, n * h)
    lin = sd.sampled_linear_response(loop["A"], loop["B"], loop["K"], h, X0, n)
    assert np.abs(_deviation(run) - lin).max() <= NONLINEAR * np.abs(X0).max()
    sysd = control.sample_system(control.ss(loop["A"], loop["B"], np.eye(12), 0), h)
    x, u, delayed = X0.copy(), loop["K"] @ X0, [X0.copy()]
    for _ in range(n):
        x, u = sysd.A @ x + sysd.B @ u, loop["K"] @ x
        delayed.append(x)
    assert np.abs(_deviation(run) - np.array(delayed).T).max() > 10 * NONLINEAR * np.abs(X0).max()


def test_step_just_below_largest_stable_h_stays_bounded(artefacts, loop):
    """h = 0.97 h*: spectral radius < 1, so the co-simulation decays (as predicted, within the
    nonlinear residual) instead of growing."""
    h = 0.97 * loop["h_star"]
    rho = sd.spectral_radius(loop["A"], loop["B"], loop["K"], h)
    assert rho < 1
    n = 60
    run = cosim.cosimulate_with_fmpy(artefacts, None, X0, h, n * h)
    dev = _deviation(run)
    lin = sd.sampled_linear_response(loop["A"], loop["B"], loop["K"], h, X0, n)
    assert np.abs(dev - lin).max() <= NONLINEAR * np.abs(X0).max()
    assert np.abs(dev[:, -1]).max() < np.abs(X0).max()


def test_step_well_above_largest_stable_h_diverges_and_is_reported(artefacts, loop):
    """h = 1.5 h*: spectral radius ~2.7, the error grows until the plant refuses a step
    (pitch at the pi/2 singularity of L(xi)); the failure names the plant component."""
    h = 1.5 * loop["h_star"]
    assert sd.spectral_radius(loop["A"], loop["B"], loop["K"], h) > 2
    with pytest.raises(cosim.CosimulationError, match="component solo_plant"):
        cosim.cosimulate_with_fmpy(artefacts, None, X0, h, 100 * h)


def test_master_bounded_below_and_reports_divergence_above(artefacts, loop, tmp_path):
    """The same two runs through the project's master on a one-quad SSP: bounded at 0.97 h*,
    and at 1.5 h* a SimulationError naming the plant, raised promptly (not a hang)."""
    from quadfmi.master import SimulationError

    archive = cosim.hover_ssp(artefacts["QuadPlant.fmu"].parent, tmp_path)
    h = 0.97 * loop["h_star"]
    run = cosim.cosimulate_with_master(archive, X0, h, 60 * h)
    lin = sd.sampled_linear_response(loop["A"], loop["B"], loop["K"], h, X0, 59)  # t_0 .. t_59
    assert np.abs(_deviation(run) - lin).max() <= NONLINEAR * np.abs(X0).max()
    h = 1.5 * loop["h_star"]
    t0 = time.perf_counter()
    with pytest.raises(SimulationError, match="solo_plant"):
        cosim.cosimulate_with_master(archive, X0, h, 100 * h)
    assert time.perf_counter() - t0 < 60


def test_cli_writes_the_linear_vs_cosimulation_figure(artefacts, tmp_path, capsys):
    assert main(["stability", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "linear (13) vs co-simulated FMUs (h = 0.001 s)" in text
    assert "co-simulation at h = 0.2814 s (spectral radius 0.913): bounded" in text
    assert "co-simulation at h = 0.3771 s (spectral radius 1.961): diverged: component solo_plant" in text
    assert {p.name for p in tmp_path.iterdir()} == {"poles.png", "spectral_radius.png", "linear_vs_cosim.png",
                                                    "step_runs.png"}
