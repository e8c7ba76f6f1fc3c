"""One quad's FMUs co-simulated about hover, to compare with the linear analysis.

The system is a one-quad formation (reference, tracking controller, supervisor, plant: the same
FMUs and wiring as ``ssp/arrowhead``, written with :mod:`quadfmi.ssp`) whose leader path is a
circle of radius 0 and angular rate 0: the reference is the constant point
``(center_x, center_y, altitude)`` with zero velocity, acceleration, jerk and snap (hover). It
is run by the project's master, :func:`quadfmi.master.simulate`.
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

#: Hover point of the one-quad system (NED; 5 m above ground as in the paper).
HOVER_POSITION = (0.0, 0.0, -5.0)
_STATE = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
_REFERENCE = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
              "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref")
QUAD = "solo"


def fmu_paths(build_dir: Path | str | None = None) -> dict[str, Path]:
    """Built artefacts by file name (``QuadPlant.fmu`` ...), building what changed."""
    from quadfmi.build import PROJECT_DIR, build

    return build(Path(build_dir) if build_dir else PROJECT_DIR / "build")


def _flat_gains(k: Mapping[str, Any]) -> dict[str, float]:
    out = {n: float(k[n]) for n in ("a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta")}
    for name in ("D1", "D2"):
        D = np.asarray(k[name], float)
        out.update({f"{name}_{i + 1}{j + 1}": float(D[i, j]) for i in range(3) for j in range(3)})
    return out


def hover_ssp(fmu_dir: Path | str, folder: Path | str, gains: Mapping[str, Any] | None = None) -> Path:
    """Write and pack the one-quad hover system; return the ``.ssp`` archive.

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
    from quadfmi.formations import Formation, ParameterSet, Quad
    from quadfmi.ssp import pack_ssp, write_formation_sources

    k = make_gains(**dict(gains or {}))
    formation = Formation(
        name="hover", description="one quad about a hover reference (stability analysis)",
        quads=(Quad(QUAD, (0.0, 0.0), HOVER_POSITION),),
        parameter_sets=(ParameterSet("hover", supervisor_enabled=False),),
        path={"path": 0, "center_x": HOVER_POSITION[0], "center_y": HOVER_POSITION[1], "radius": 0.0,
              "omega": 0.0, "phase": 0.0, "altitude": HOVER_POSITION[2]},
        model={n: float(k[n]) for n in ("m", "Jxx", "Jyy", "Jzz", "g")},
        tracking_gains=_flat_gains(k),
    )
    folder = Path(folder)
    source = write_formation_sources(formation, folder / "hover")
    return pack_ssp(source, Path(fmu_dir), folder / "hover.ssp")


def cosimulate_hover(archive: Path | str, initial_offset, step: float, stop_time: float,
                     plant: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Co-simulate the hover system from an initial deviation of the plant state.

    Parameters
    ----------
    archive : path
        From :func:`hover_ssp`.
    initial_offset : sequence of 12
        Plant state minus hover (``x - x*, ..., r``) at ``t = 0``.
    step, stop_time : float
        Communication step and stop time (a whole number of steps).
    plant : mapping, optional
        Plant constants overriding the controller's model (``m, g, Jxx, Jyy, Jzz``).

    Returns
    -------
    dict
        ``time`` (N,), ``state`` (12, N) plant state, ``reference`` (15, N), ``result`` (the
        master's structured array).

    Raises
    ------
    quadfmi.master.SimulationError
        An FMU failed or an output became non-finite (the master's report).
    """
    from quadfmi.master import simulate

    start = {f"{QUAD}_plant.{name}0": float(v) + (HOVER_POSITION[i] if i < 3 else 0.0)
             for i, (name, v) in enumerate(zip(_STATE, initial_offset))}
    for name, v in (plant or {}).items():
        if name in ("m", "g", "Jxx", "Jyy", "Jzz"):
            start[f"{QUAD}_plant.{name}"] = float(v)
    n = round(stop_time / step)
    result = simulate(Path(archive), parameter_set="hover", stop_time=n * step, step=step, start_values=start,
                      output_interval=step)
    state = np.stack([result[f"{QUAD}_plant.{v}"] for v in _STATE])
    reference = np.stack([result[f"{QUAD}_reference.{v}"] for v in _REFERENCE])
    return {"time": result["time"], "state": state, "reference": reference, "result": result}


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
        Plant state minus hover at ``t = 0``.
    step, stop_time : float
        Communication step and duration.
    workdir : path, optional
        Where to write the one-quad SSP (a temporary folder by default).

    Returns
    -------
    dict
        ``t_cosim``, ``cosim`` (12, N) error states of the co-simulation, ``t_linear``,
        ``linear`` (12, N) the linear response at the same times, ``peak`` (largest absolute
        co-simulated error), ``relative_deviation`` (max |linear - cosim| / peak over all 12
        states), ``initial_state``, ``step``.
    """
    fmu_dir = Path(fmus["QuadPlant.fmu"]).parent
    with tempfile.TemporaryDirectory(prefix="quadfmi-stability-") as tmp:
        archive = hover_ssp(fmu_dir, Path(workdir) if workdir else Path(tmp), gains)
        run = cosimulate_hover(archive, initial_offset, step, stop_time, plant)
    e = error_states(run["state"], run["reference"], gains)
    lin = linear_response(e[:, 0], run["time"], gains)
    peak = float(np.abs(e).max())
    return {"t_cosim": run["time"], "cosim": e, "t_linear": run["time"], "linear": lin, "peak": peak,
            "relative_deviation": float(np.abs(lin - e).max() / peak), "initial_state": e[:, 0].tolist(),
            "step": step}
