"""One quad's FMUs co-simulated about a constant-velocity reference, to compare with the analysis.

The system is a one-quad formation (reference, tracking controller, supervisor, plant: the same
FMUs and wiring as ``ssp/arrowhead``, written with :mod:`quadfmi.ssp.writer`) whose leader path is the
reference FMU's straight line (``path = 1``) at constant velocity :data:`REFERENCE_VELOCITY`:
zero reference acceleration, jerk and snap. That is the analysis' operating point: eq. (3) has no
velocity-dependent term, so the linearisation about constant velocity is the one about hover
(the reference FMU rejects a circle of radius 0, a path at rest has no tangent). It is run by
the project's master, :func:`quadfmi.master.simulate`.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any, Mapping

import control
import numpy as np

from quadfmi.analysis import error_dynamics as ed
from quadfmi.analysis.gains import make_gains
from quadfmi.master import SimulationError, simulate
from quadfmi.master.plan import make_plan

#: Reference position at t = 0 (NED; 5 m above ground as in the paper) and its constant velocity.
REFERENCE_START = (0.0, 0.0, -5.0)
REFERENCE_VELOCITY = (1.0, 0.5, 0.0)
_STATE = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
_REFERENCE = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
              "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref")
QUAD = "solo"


def fmu_paths(build_dir: Path | str | None = None) -> dict[str, Path]:
    """Built artefacts by file name (``QuadPlant.fmu`` ...), building what changed (default:
    the project's, :func:`quadfmi.build.project_artefacts`)."""
    from quadfmi.build import build, project_artefacts

    return build(Path(build_dir)) if build_dir else project_artefacts()


def _flat_gains(k: Mapping[str, Any]) -> dict[str, float]:
    out = {n: float(k[n]) for n in ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")}
    for name in ("D1", "D2"):
        D = np.asarray(k[name], float)
        out.update({f"{name}_{i + 1}{j + 1}": float(D[i, j]) for i in range(3) for j in range(3)})
    return out


def hover_ssp(fmu_dir: Path | str, folder: Path | str, gains: Mapping[str, Any] | None = None) -> Path:
    """Write and pack the one-quad constant-velocity system; return the ``.ssp`` archive.

    Parameters
    ----------
    fmu_dir : path
        Folder holding the built FMUs.
    folder : path
        Work folder (sources in ``folder/hover``, archive ``folder/hover.ssp``).
    gains : mapping, optional
        Controller gains and model (paper's by default).

    Returns
    -------
    Path
    """
    from quadfmi.ssp.formations import Formation, ParameterSet, Quad
    from quadfmi.ssp.writer import pack_ssp, write_formation_sources

    k = make_gains(**dict(gains or {}))
    formation = Formation(
        name="hover", description="one quad about a hover reference (stability analysis)",
        quads=(Quad(QUAD, (0.0, 0.0), REFERENCE_START),),
        parameter_sets=(ParameterSet("hover", supervisor_enabled=False),),
        path={"path": 1, "start_x": REFERENCE_START[0], "start_y": REFERENCE_START[1],
              "speed_x": REFERENCE_VELOCITY[0], "speed_y": REFERENCE_VELOCITY[1], "altitude": REFERENCE_START[2]},
        model={n: float(k[n]) for n in ("m", "Jxx", "Jyy", "Jzz", "g")},
        tracking_gains=_flat_gains(k),
    )
    folder = Path(folder)
    source = write_formation_sources(formation, folder / "hover")
    return pack_ssp(source, Path(fmu_dir), folder / "hover.ssp")


def cosimulate_with_master(archive: Path | str, initial_offset, step: float, stop_time: float,
                     plant: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Co-simulate the one-quad system from an initial deviation of the plant state.

    Parameters
    ----------
    archive : path
        From :func:`hover_ssp`.
    initial_offset : sequence of 12
        Plant state minus the reference (``x - x*, ..., vx - vx*, ..., r``) at ``t = 0``.
    step, stop_time : float
        Communication step and stop time (a whole number of steps).
    plant : mapping, optional
        Plant constants overriding the controller's model (``m, g, Jxx, Jyy, Jzz``).

    Returns
    -------
    dict
        ``time`` (N,) the sample times ``t_0 .. t_{N-1}``, ``state`` (12, N) plant state and
        ``reference`` (15, N) the reference at those times, ``result`` (the master's structured
        array, N + 1 rows).

    Raises
    ------
    quadfmi.master.SimulationError
        An FMU failed or an output became non-finite (the master's report); its ``partial``
        holds the samples up to the failure, paired as in the result.
    """
    nominal = list(REFERENCE_START) + list(REFERENCE_VELOCITY) + [0.0] * 6
    start = {f"{QUAD}_plant.{name}0": float(v) + nominal[i] for i, (name, v) in enumerate(zip(_STATE, initial_offset))}
    for name, v in (plant or {}).items():
        if name in ("m", "g", "Jxx", "Jyy", "Jzz"):
            start[f"{QUAD}_plant.{name}"] = float(v)
    n = round(stop_time / step)
    try:
        result = simulate(make_plan(Path(archive), parameter_set="hover", stop_time=n * step, step=step,
                                    start_values=start, output_interval=step))
    except SimulationError as exc:
        if exc.partial is not None:
            exc.partial = _paired_samples(exc.partial)  # the trajectory up to the failure, for plots
        raise
    return _paired_samples(result)


def _paired_samples(result: np.ndarray) -> dict[str, np.ndarray]:
    # The master records, at t_{k+1}, the plant's state at t_{k+1} but the sampled blocks' outputs
    # held over [t_k, t_{k+1}) (computed in doStep(t_k)): the reference at t_k is in row k+1.
    # Pair them by sample time; the last plant sample has no reference sample and is dropped.
    state = np.stack([result[f"{QUAD}_plant.{v}"] for v in _STATE])[:, :-1]
    reference = np.stack([result[f"{QUAD}_reference.{v}"] for v in _REFERENCE])[:, 1:]
    return {"time": result["time"][:-1], "state": state, "reference": reference, "result": result}


def error_states(state, reference, gains: Mapping[str, Any] | None = None) -> np.ndarray:
    """The states ``[e1, e2, mu1, mu2]`` of (13) from plant states and references.

    ``e1, e2`` are position and velocity minus the reference; ``mu1 = xi - xi_d``,
    ``mu2 = xi' - xi_d'`` with ``xi' = L(xi) omega`` (eq. 2) and ``xi_d, xi_d'`` from the law
    function the controller FMU runs (:func:`quadfmi.laws.tracking.tracking_law`), evaluated on
    the same plant state and reference.

    Parameters
    ----------
    state : array_like, shape (12, N)
    reference : array_like, shape (15, N)
    gains : mapping, optional

    Returns
    -------
    numpy.ndarray, shape (12, N)
    """
    from quadfmi.analysis.lawbridge import law_arguments
    from quadfmi.laws.tracking import tracking_law

    kw = law_arguments(make_gains(**dict(gains or {})))
    state = np.asarray(state, float)
    reference = np.asarray(reference, float)
    out = np.empty((12, state.shape[1]))
    out[0:3] = state[0:3] - reference[0:3]
    out[3:6] = state[3:6] - reference[3:6]
    for j in range(state.shape[1]):
        x = tuple(float(v) for v in state[:, j])
        law = tracking_law(x, tuple(float(v) for v in reference[:, j]), **kw)
        phi, theta, psi, p, q, r = x[6:12]
        dphi = p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(theta)  # L(xi) omega, eq. (2)
        dtheta = q * math.cos(phi) - r * math.sin(phi)
        dpsi = (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)
        out[6:9, j] = (phi - law.phi_d, theta - law.theta_d, psi - law.psi_d)
        out[9:12, j] = (dphi - law.dphi_d, dtheta - law.dtheta_d, dpsi - law.dpsi_d)
    return out


def linear_response(e0, time, gains: Mapping[str, Any] | None = None) -> np.ndarray:
    """``control.initial_response`` of the linearised (13) from ``e0`` at the times ``time``."""
    lin = ed.linearized_error_dynamics(**make_gains(**dict(gains or {})))
    resp = control.initial_response(lin, timepts=np.asarray(time, float), initial_state=np.asarray(e0, float))
    return np.asarray(resp.outputs)


def compare_linear_and_cosimulation(fmus: Mapping[str, Path], gains: Mapping[str, Any] | None = None,
                                    plant: Mapping[str, Any] | None = None,
                                    initial_offset=(0.02, -0.02, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                                    step: float = 1e-3, stop_time: float = 8.0,
                                    workdir: Path | str | None = None) -> dict[str, Any]:
    """Linear (13) response vs the co-simulated FMUs' error trajectory, from a small initial error.

    Parameters
    ----------
    fmus : mapping
        Built artefacts (:func:`fmu_paths`); needs ``QuadPlant.fmu`` and the controller FMUs.
    gains, plant : mapping, optional
        Controller gains / plant constants (paper's by default).
    initial_offset : sequence of 12
        Plant state minus the reference at ``t = 0``.
    step, stop_time : float
        Communication step and duration.
    workdir : path, optional
        Where to write the one-quad SSP for the master (a temporary folder by default).

    Returns
    -------
    dict
        ``t_cosim``, ``cosim`` (12, N) error states of the co-simulation, ``t_linear``,
        ``linear`` (12, N) the linear response at the same times, ``peak`` (largest absolute
        co-simulated error), ``relative_deviation`` (max |linear - cosim| / peak over all 12
        states), ``initial_state``, ``step``.
    """
    with tempfile.TemporaryDirectory(prefix="quadfmi-stability-") as tmp:
        archive = hover_ssp(Path(fmus["QuadPlant.fmu"]).parent, Path(workdir) if workdir else Path(tmp), gains)
        run = cosimulate_with_master(archive, initial_offset, step, stop_time, plant)
    e = error_states(run["state"], run["reference"], gains)
    lin = linear_response(e[:, 0], run["time"], gains)
    peak = float(np.abs(e).max())
    return {"t_cosim": run["time"], "cosim": e, "t_linear": run["time"], "linear": lin, "peak": peak,
            "relative_deviation": float(np.abs(lin - e).max() / peak), "initial_state": e[:, 0].tolist(),
            "step": step}


def step_runs(fmus: Mapping[str, Path], gains: Mapping[str, Any] | None, plant: Mapping[str, Any] | None,
              h_star: float, fractions=(0.97, 1.3), n_steps: int = 60,
              initial_offset=(0.02, -0.02, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0)) -> list[dict[str, Any]]:
    """Co-simulations just below and above the largest stable step, with their ZOH predictions.

    Parameters
    ----------
    fmus : mapping
        Built artefacts.
    gains, plant : mapping or None
        Controller gains / plant constants.
    h_star : float
        Largest stable step (:func:`quadfmi.analysis.sampled.largest_stable_step`).
    fractions : sequence of float
        Steps as fractions of ``h_star``.
    n_steps : int
        Steps per run (a diverging run stops where an FMU refuses a step).
    initial_offset : sequence of 12
        Plant state minus the reference at ``t = 0``.

    Returns
    -------
    list of dict
        ``step, rho, time, cosim`` (max absolute deviation per step), ``linear`` (same, predicted),
        ``cosim_states`` (12, N) and ``linear_states`` (12, n_steps + 1) the deviations per state
        (SI units: m, m/s, rad, rad/s), ``outcome`` (``"bounded"``, ``"growing"`` or the failure
        message).
    """
    from quadfmi.analysis import sampled as sd

    cl = sd.closed_loop_matrices(gains, plant=plant)
    x0 = np.asarray(initial_offset, float)
    out = []
    with tempfile.TemporaryDirectory(prefix="quadfmi-stability-") as tmp:
        archive = hover_ssp(Path(fmus["QuadPlant.fmu"]).parent, Path(tmp), gains)
        runs = []
        for f in fractions:
            h = f * h_star
            try:
                runs.append((h, cosimulate_with_master(archive, x0, h, n_steps * h, plant), None))
            except SimulationError as exc:
                runs.append((h, exc.partial, f"diverged: {exc}"))
    for h, run, outcome in runs:
        rho = sd.spectral_radius(cl["A"], cl["B"], cl["K"], h)
        lin_states = sd.sampled_linear_response(cl["A"], cl["B"], cl["K"], h, x0, n_steps)
        dev_states = run["state"].copy()
        dev_states[0:6] -= run["reference"][0:6]
        dev, lin = np.abs(dev_states).max(axis=0), np.abs(lin_states).max(axis=0)
        if outcome is None:
            outcome = "bounded" if dev[-1] <= dev[0] else "growing"
        out.append({"step": h, "rho": rho, "time": run["time"], "cosim": dev, "linear": lin,
                    "cosim_states": dev_states, "linear_states": lin_states, "outcome": outcome})
    return out
