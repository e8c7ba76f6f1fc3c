"""Stability analysis against the co-simulated FMUs (issue 5).

One quad (reference, tracking controller and plant FMUs) follows a constant-velocity reference,
the analysis' operating point, from a small initial error. Two drivers: the project's master on a
one-quad SSP (:func:`quadfmi.analysis.cosim.cosimulate_with_master`, what the analysis itself
uses), which must report a diverging run cleanly, and, as an independent check of the master's
sampled-data semantics, fmpy's ``FMU2Slave`` driven directly by :func:`cosimulate_with_fmpy`
below (reference -> controller -> plant, no supervisor).
"""

from __future__ import annotations

import re
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

import control
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

import hover_loop
from quadfmi.analysis import cosim
from quadfmi.analysis import sampled as sd
from quadfmi.cli import main
from quadfmi.master.hosting import FmuLog

#: Initial deviation of the plant from the reference: 2 cm on each axis, at rest relative to it.
X0 = np.array([0.02, -0.02, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)
#: Nonlinear residual for this amplitude: the leading neglected terms of (8) are the cubic
#: ones of tanh, (k e)^3 / 3 relative to k e, with k e <= 2 * 0.02 (rho = 2): 5e-4 of the
#: amplitude. The plant's RK4 substeps add ~1e-10. Tolerances below use 4x that, 2e-3.
NONLINEAR = 2e-3


# ---------------------------------------------- an independent driver: fmpy's FMU2Slave directly

class CosimulationError(RuntimeError):
    """An FMU call failed or an output became non-finite in :func:`cosimulate_with_fmpy`."""


class _Slave:
    """One FMU instance with its value references by name."""

    log: FmuLog | None = None

    def __init__(self, path: Path, workdir: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.name = name
        md = read_model_description(str(path))
        unzip = extract(str(path), unzipdir=str(workdir / name))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def call(self, what: str, t: float, fun, *args):
        """``fun(*args)``; an FMI status above Warning (fmpy's FMICallException, nothing broader:
        a bug of this driver must not pass for the expected failure) becomes a CosimulationError."""
        try:
            return fun(*args)
        except FMICallException as exc:
            log = self.log.tail(self.name, 1) if self.log else ""
            raise CosimulationError(f"component {self.name}: {what} failed at t = {t:.6g} s: {exc}{log}") from None

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        for name, value in values.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(value)])
            elif self.types[name] == "Boolean":
                self.fmu.setBoolean([self.vr[name]], [bool(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])


def cosimulate_with_fmpy(fmus: Mapping[str, Path], gains: Mapping[str, Any] | None, initial_offset,
                         step: float, stop_time: float, plant: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Co-simulate one quad's reference, controller and plant FMUs directly with fmpy's ``FMU2Slave``.

    The same semantics as the project's master (docs/architecture.md, "Co-simulation semantics"): per step ``t_k = k h`` the
    reference steps, then the controller with the reference and the plant state at ``t_k``,
    then the plant integrates ``[t_k, t_k + h)`` with the controller's outputs (the supervisor,
    a pass-through while inactive, is left out).

    Parameters
    ----------
    fmus : mapping
        Built artefacts by file name (``QuadPlant.fmu``, ``FormationReference.fmu``,
        ``TrackingController.fmu``).
    gains : mapping or None
        Controller gains and model (paper's by default).
    initial_offset : sequence of 12
        Plant state minus the reference at ``t = 0``.
    step, stop_time : float
        Communication step and duration (``round(stop_time / step)`` steps).
    plant : mapping, optional
        Plant constants differing from the controller's model.

    Returns
    -------
    dict
        As :func:`quadfmi.analysis.cosim.cosimulate_with_master` (without ``result``).

    Raises
    ------
    CosimulationError
        An FMU call failed or an output became non-finite; the message names the component. Its
        ``partial`` attribute holds the trajectory up to the failure (same keys as the result).
    """
    k = cosim.make_gains(**dict(gains or {}))
    model = {n: float(k[n]) for n in ("m", "Jxx", "Jyy", "Jzz", "g")}
    plant_model = {**model, **{n: float(v) for n, v in (plant or {}).items() if n in model}}
    nominal = list(cosim.REFERENCE_START) + list(cosim.REFERENCE_VELOCITY) + [0.0] * 6
    n_steps = round(stop_time / step)
    with tempfile.TemporaryDirectory(prefix="quadfmi-stability-") as tmp:
        ref = _Slave(Path(fmus["FormationReference.fmu"]), Path(tmp), f"{cosim.QUAD}_reference")
        ctrl = _Slave(Path(fmus["TrackingController.fmu"]), Path(tmp), f"{cosim.QUAD}_controller")
        plt_ = _Slave(Path(fmus["QuadPlant.fmu"]), Path(tmp), f"{cosim.QUAD}_plant")
        slaves = (ref, ctrl, plt_)
        log = FmuLog()
        try:
            for s in slaves:
                s.log = log
                s.call("instantiate", 0.0, lambda: s.fmu.instantiate(callbacks=log.callbacks, loggingOn=True))
                s.call("setupExperiment", 0.0, lambda: s.fmu.setupExperiment(startTime=0.0))
            ref.call("setting parameters", 0.0, ref.set_parameters, {
                "path": 1, "start_x": cosim.REFERENCE_START[0], "start_y": cosim.REFERENCE_START[1],
                "speed_x": cosim.REFERENCE_VELOCITY[0], "speed_y": cosim.REFERENCE_VELOCITY[1], "altitude": cosim.REFERENCE_START[2],
                "offset_x": 0.0, "offset_y": 0.0})
            ctrl.call("setting parameters", 0.0, ctrl.set_parameters, {**cosim._flat_gains(k), **model})
            plt_.call("setting parameters", 0.0, plt_.set_parameters, {
                **plant_model, **{f"{v}0": float(d) + nominal[i] for i, (v, d) in enumerate(zip(cosim._STATE, initial_offset))}})
            for s in slaves:
                s.call("fmi2EnterInitializationMode", 0.0, s.fmu.enterInitializationMode)
                s.call("fmi2ExitInitializationMode", 0.0, s.fmu.exitInitializationMode)
            ref_out = [ref.vr[v] for v in cosim._REFERENCE]
            ctrl_in = [ctrl.vr[v] for v in cosim._REFERENCE + cosim._STATE]
            ctrl_out = [ctrl.vr[v] for v in ("Ub", "Mx", "My", "Mz")]
            plant_in = [plt_.vr[v] for v in ("Ub", "Mx", "My", "Mz")]
            plant_out = [plt_.vr[v] for v in cosim._STATE]
            time = np.arange(n_steps + 1) * step
            state = np.empty((12, n_steps + 1))
            reference = np.empty((15, n_steps + 1))
            x = plt_.call("fmi2GetReal", 0.0, plt_.fmu.getReal, plant_out)
            filled = 0
            for j in range(n_steps + 1):
                t = j * step  # integer step count, no accumulated float time
                ref.call("fmi2DoStep", t, ref.fmu.doStep, t, step)
                r = ref.call("fmi2GetReal", t, ref.fmu.getReal, ref_out)
                state[:, j], reference[:, j] = x, r
                filled = j + 1
                if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
                    bad = f"{cosim.QUAD}_plant" if not np.all(np.isfinite(x)) else f"{cosim.QUAD}_reference"
                    raise CosimulationError(f"component {bad}: non-finite output at t = {t:.6g} s")
                if j == n_steps:
                    break
                ctrl.call("fmi2SetReal", t, ctrl.fmu.setReal, ctrl_in, list(r) + list(x))
                ctrl.call("fmi2DoStep", t, ctrl.fmu.doStep, t, step)
                u = ctrl.call("fmi2GetReal", t, ctrl.fmu.getReal, ctrl_out)
                if not np.all(np.isfinite(u)):
                    raise CosimulationError(f"component {cosim.QUAD}_controller: non-finite output at t = {t:.6g} s")
                plt_.call("fmi2SetReal", t, plt_.fmu.setReal, plant_in, u)
                plt_.call("fmi2DoStep", t, plt_.fmu.doStep, t, step)
                x = plt_.call("fmi2GetReal", t + step, plt_.fmu.getReal, plant_out)
        except CosimulationError as exc:
            if "filled" in locals():  # the trajectory up to the failure, for plots
                exc.partial = {"time": time[:filled], "state": state[:, :filled], "reference": reference[:, :filled]}
            raise
        finally:
            for s in slaves:
                for fun in (s.fmu.terminate, s.fmu.freeInstance):
                    try:
                        fun()
                    except FMICallException:
                        pass
    return {"time": time, "state": state, "reference": reference}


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
    run = cosimulate_with_fmpy(artefacts, None, X0, h, n * h)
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
    run = cosimulate_with_fmpy(artefacts, None, X0, h, n * h)
    dev = _deviation(run)
    lin = sd.sampled_linear_response(loop["A"], loop["B"], loop["K"], h, X0, n)
    assert np.abs(dev - lin).max() <= NONLINEAR * np.abs(X0).max()
    assert np.abs(dev[:, -1]).max() < np.abs(X0).max()


def test_step_well_above_largest_stable_h_diverges_and_is_reported(artefacts, loop):
    """h = 1.5 h*: spectral radius ~2.7, the error grows until the plant refuses a step
    (pitch at the pi/2 singularity of L(xi)); the failure names the plant component."""
    h = 1.5 * loop["h_star"]
    assert sd.spectral_radius(loop["A"], loop["B"], loop["K"], h) > 2
    with pytest.raises(CosimulationError, match="component solo_plant"):
        cosimulate_with_fmpy(artefacts, None, X0, h, 100 * h)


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
    # the two runs at 0.97 h* and 1.3 h*, their radii against the hand-written hover model
    # (tests/hover_loop.py, no code of quadfmi.analysis), to the printed rounding (4 and 3 decimals)
    h_star = hover_loop.largest_stable_step()
    runs = re.findall(r"co-simulation at h = ([0-9.]+) s \(spectral radius ([0-9.]+)\): (\w+)", text)
    assert [outcome for _, _, outcome in runs] == ["bounded", "diverged"]
    for (h, rho, _), factor in zip(runs, (0.97, 1.3)):
        assert float(h) == pytest.approx(factor * h_star, abs=5e-5)
        assert float(rho) == pytest.approx(hover_loop.spectral_radius(factor * h_star), abs=5e-4)
    assert "diverged: component solo_plant" in text
    assert {p.name for p in tmp_path.iterdir()} == {"poles.png", "spectral_radius.png", "linear_vs_cosim.png",
                                                    "step_runs.png"}
