"""The stability analysis of one gain set, as a JSON-able dictionary, its text form and figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from quadfmi.analysis import error_dynamics as ed
from quadfmi.analysis import sampled as sd
from quadfmi.analysis.gains import condition_violations, make_gains


def _c(z: complex) -> list[float]:
    return [float(np.real(z)), float(np.imag(z))]


def analyse(gains: Mapping[str, Any] | None = None, plant: Mapping[str, Any] | None = None,
            roa_directions: int = 20000, steps=(1e-3, 1e-2, 0.05, 0.1, 0.2)) -> dict[str, Any]:
    """Stability analysis of eq. (13) and of the sampled-data closed loop for one gain set.

    Parameters
    ----------
    gains : mapping, optional
        Controller gain set (see :func:`quadfmi.analysis.gains.make_gains`); paper's by default.
    plant : mapping, optional
        Plant constants ``m, g, Jxx, Jyy, Jzz`` when they differ from the controller's model
        (used for the sampled-data loop only; eq. 13 assumes the model is exact).
    roa_directions : int
        Directions sampled by the region-of-attraction estimate (0: skip the estimate).
    steps : sequence of float
        Communication steps at which the spectral radius is tabulated.

    Returns
    -------
    dict
        ``gains``, ``violations``, ``eq13`` (poles of ``control.linearize``, analytic poles,
        ``jacobian_error`` between linearize and the closed form, damping table, verdict),
        ``lyapunov`` (``P`` eigenvalue range, residual), ``region_of_attraction``, ``sampled``
        (continuous closed-loop poles, ``largest_stable_step``, spectral radius at ``steps``),
        ``verdict`` and ``stable`` (verdict is stable and no condition is violated).
    """
    k = make_gains(**dict(gains or {}))
    violations = condition_violations(k)
    lin = ed.linearized_error_dynamics(**k)
    A = ed.error_dynamics_jacobian(**k)
    poles = np.sort_complex(np.linalg.eigvals(lin.A))
    verdict13 = ed.stability_verdict(np.linalg.eigvals(A))
    out: dict[str, Any] = {
        "gains": {n: (np.asarray(v).tolist() if n in ("D1", "D2") else v) for n, v in k.items()},
        "violations": violations,
        "operating_point": "trivial solution of (13), hover / constant-velocity reference (x''* = 0)",
        "eq13": {
            "poles": [_c(p) for p in poles],
            "analytic_poles": [_c(p) for p in ed.analytic_poles(**k)],
            "jacobian_error": float(np.abs(lin.A - A).max()),
            "damping": [{"pole": _c(d["pole"]), "wn": d["wn"], "zeta": d["zeta"]}
                        for d in sorted(ed.damping_table(lin), key=lambda d: (d["wn"], d["pole"].imag))],
            "verdict": verdict13,
        },
    }
    if verdict13 == "asymptotically stable":
        P = ed.lyapunov_matrix(A)
        ev = np.linalg.eigvalsh(P)
        out["lyapunov"] = {"Q": "identity", "P_eigenvalues": [float(ev.min()), float(ev.max())],
                           "residual": float(np.abs(A.T @ P + P @ A + np.eye(12)).max()), "P": P.tolist()}
        if roa_directions > 0:
            roa = ed.region_of_attraction_estimate(P, k, n_directions=roa_directions)
            roa["ball_radius"] = math.sqrt(roa["c"] / ev.max())  # largest ball inside {V <= c}
            out["region_of_attraction"] = roa
    pk = dict(k)
    if plant:
        pk.update({n: float(plant[n]) for n in ("m", "g", "Jxx", "Jyy", "Jzz") if n in plant})
    cl = sd.closed_loop_matrices(k, plant=pk)
    cl_poles = np.sort_complex(np.linalg.eigvals(cl["Acl"]))
    h_max = sd.largest_stable_step(cl["A"], cl["B"], cl["K"]) if cl_poles.real.max() < 0 else 0.0
    out["sampled"] = {
        "K_source": cl["K_source"],
        "continuous_poles": [_c(p) for p in cl_poles],
        "largest_stable_step": h_max,
        "spectral_radius": [[h, sd.spectral_radius(cl["A"], cl["B"], cl["K"], h)] for h in steps],
    }
    stable = verdict13 == "asymptotically stable" and not violations and h_max > 0
    out["verdict"] = verdict13 if not violations else f"{verdict13} (linearisation), paper's conditions violated"
    out["stable"] = bool(stable)
    return out


def format_report(result: Mapping[str, Any], label: str = "") -> str:
    """Human-readable text of :func:`analyse`'s result (poles, damping, verdict, largest step)."""
    lines = [f"== {label}" if label else "== stability of the error dynamics (13)"]
    if result["violations"]:
        lines.append("paper's conditions violated:")
        lines += [f"  - {v}" for v in result["violations"]]
    lines.append(f"operating point: {result['operating_point']}")
    lines.append("poles of the linearised (13) (control.linearize) and damping (control.damp):")
    lines.append(f"  {'pole':>24}  {'wn':>8}  {'zeta':>8}")
    for d in result["eq13"]["damping"]:
        re, im = d["pole"]
        lines.append(f"  {re:12.6f} {im:+11.6f}j  {d['wn']:8.4f}  {d['zeta']:8.4f}")
    lines.append(f"  |linearize - closed-form Jacobian| = {result['eq13']['jacobian_error']:.2e}")
    lines.append(f"verdict: {result['verdict']}")
    if "lyapunov" in result:
        ly = result["lyapunov"]
        lines.append(f"Lyapunov A'P + PA = -I: eig(P) in [{ly['P_eigenvalues'][0]:.4g}, {ly['P_eigenvalues'][1]:.4g}],"
                     f" residual {ly['residual']:.1e}")
    if "region_of_attraction" in result:
        roa = result["region_of_attraction"]
        lines.append(f"region of attraction estimate: V = e'Pe < {roa['c']:.4g} (contains the ball |e| < "
                     f"{roa['ball_radius']:.4g}); {roa['n_directions']} sampled directions x {roa['n_levels']} levels + bisection,"
                     f" SLSQP refinement from {roa['n_refine']}, seed {roa['seed']}")
    s = result["sampled"]
    lines.append(f"sampled-data loop (plant (3) + tracking law, K from {s['K_source']}, zero-order hold):")
    lines.append("  " + ", ".join(f"rho(h={h:g}) = {r:.4f}" for h, r in s["spectral_radius"]))
    lines.append(f"largest stable communication step h = {s['largest_stable_step']:.6g} s")
    return "\n".join(lines)


#: Rows of the linear-vs-co-simulation figure: (state indices, quantity, unit).
RESPONSE_ROWS = (((0, 1, 2), "position error e1", "m"), ((3, 4, 5), "velocity error e2", "m/s"),
                 ((6, 7), "attitude error mu1", "rad"))
#: Panels of the step-runs figure: (state indices of the plant-state deviation, quantity, unit).
STEP_RUN_PANELS = ((slice(0, 3), "max |position - reference|", "m"),
                   (slice(6, 9), "max |Euler angle|", "rad"))


def stability_figures(result: Mapping[str, Any], gains: Mapping[str, Any] | None = None,
                      plant: Mapping[str, Any] | None = None, responses: Mapping[str, Any] | None = None,
                      label: str = "") -> dict[str, Any]:
    """Pole map, spectral radius against ``h`` and (given ``responses``) the co-simulation checks.

    Parameters
    ----------
    result : mapping
        :func:`analyse`'s result.
    gains, plant : mapping, optional
        As :func:`analyse` (needed to recompute the spectral-radius curve).
    responses : mapping, optional
        From :func:`quadfmi.analysis.cosim.compare_linear_and_cosimulation`, with the runs of
        :func:`quadfmi.analysis.cosim.step_runs` under ``"step_runs"``.
    label : str
        What was analysed (system, parameter set, quads), the first line of every title.

    Returns
    -------
    dict
        matplotlib figures by file name: ``poles.png``, ``spectral_radius.png`` and, with
        ``responses``, ``linear_vs_cosim.png`` (eq. 13's initial response against the FMUs) and
        ``step_runs.png`` (co-simulations around the largest stable step).
    """
    import matplotlib
    matplotlib.use("Agg")

    def title(what: str) -> str:
        return f"{label}\n{what}" if label else what

    figures = {"poles.png": _poles_figure(result, title),
               "spectral_radius.png": _spectral_radius_figure(result, gains, plant, title)}
    if responses is not None:
        figures["linear_vs_cosim.png"] = _linear_vs_cosim_figure(responses, title)
    if responses is not None and responses.get("step_runs"):
        figures["step_runs.png"] = _step_runs_figure(responses["step_runs"], result["sampled"]["largest_stable_step"],
                                                     title)
    return figures


def _poles_figure(result, title):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
    p = np.array(result["eq13"]["poles"])
    q = np.array(result["sampled"]["continuous_poles"])
    ax.plot(q[:, 0], q[:, 1], "o", mfc="none", ms=11, label="plant (3) + law, A + BK")
    ax.plot(p[:, 0], p[:, 1], "x", ms=8, label="eq. (13), control.linearize")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [1/s]")
    ax.set_title(title(f"poles, {result['verdict']}"), fontsize=10)
    ax.grid(True, alpha=0.4)
    ax.legend()
    return fig


def _spectral_radius_figure(result, gains, plant, title):
    import matplotlib.pyplot as plt

    k = make_gains(**dict(gains or {}))
    pk = dict(k)
    if plant:
        pk.update({n: float(plant[n]) for n in ("m", "g", "Jxx", "Jyy", "Jzz") if n in plant})
    cl = sd.closed_loop_matrices(k, plant=pk)
    h_max = result["sampled"]["largest_stable_step"]
    hs = np.geomspace(1e-3, max(2.0 * h_max, 1.0) if math.isfinite(h_max) else 5.0, 300)
    rho = [sd.spectral_radius(cl["A"], cl["B"], cl["K"], h) for h in hs]
    fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
    ax.semilogx(hs, rho)
    ax.axhline(1.0, color="k", lw=0.8)
    if math.isfinite(h_max) and h_max > 0:
        ax.axvline(h_max, color="r", ls="--", label=f"largest stable h = {h_max:.4g} s")
        ax.legend()
    ax.set_xlabel("communication step h [s]")
    ax.set_ylabel("spectral radius of Ad + Bd K [-]")
    ax.set_ylim(0, min(3.0, max(rho) * 1.05))
    ax.grid(True, which="both", alpha=0.4)
    ax.set_title(title("sampled-data closed loop (zero-order hold)"), fontsize=10)
    return fig


def _linear_vs_cosim_figure(responses, title):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, layout="constrained")
    t_lin, t_co = np.asarray(responses["t_linear"]), np.asarray(responses["t_cosim"])
    for ax, (rows, quantity, unit) in zip(axes, RESPONSE_ROWS):
        for i in rows:
            name = ed.STATE_NAMES[i]
            line, = ax.plot(t_co, responses["cosim"][i], lw=2.5, alpha=0.5, label=f"{name} co-sim")
            ax.plot(t_lin, responses["linear"][i], "--", color=line.get_color(), label=f"{name} linear")
        ax.set_ylabel(f"{quantity} [{unit}]")
        ax.grid(True, alpha=0.4)
        ax.legend(ncol=2, fontsize=7)
    axes[-1].set_xlabel("t [s]")
    fig.align_ylabels(axes)
    axes[0].set_title(title(f"linear (13) vs co-simulated FMUs, h = {responses['step']:g} s, "
                            f"max deviation {100 * responses['relative_deviation']:.2f}% of peak"),
                      fontsize=10)
    return fig


def _step_runs_figure(runs, h_max, title):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True, layout="constrained")
    for ax, (rows, quantity, unit) in zip(axes, STEP_RUN_PANELS):
        for run in runs:
            line, = ax.semilogy(run["time"], np.abs(run["cosim_states"][rows]).max(axis=0), lw=2.5,
                                alpha=0.5, label=f"co-sim h = {run['step']:.4g} s ({run['outcome'].split(':')[0]})")
            ax.semilogy(np.arange(run["linear_states"].shape[1]) * run["step"],
                        np.abs(run["linear_states"][rows]).max(axis=0), "--", color=line.get_color(),
                        label=f"ZOH prediction, rho = {run['rho']:.3f}")
        deviations = np.concatenate([np.abs(run["cosim_states"][rows]).ravel() for run in runs])
        ax.set_ylim(0.5 * deviations[deviations > 0].min(), 10 * deviations.max())
        ax.set_ylabel(f"{quantity} [{unit}]")
        ax.grid(True, which="both", alpha=0.4)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0.0, max(float(run["time"][-1]) for run in runs))
    fig.align_ylabels(axes)
    axes[0].set_title(title(f"around the largest stable step h* = {h_max:.4g} s"), fontsize=10)
    return fig


def write_figures(result: Mapping[str, Any], out_dir: Path | str, gains: Mapping[str, Any] | None = None,
                  plant: Mapping[str, Any] | None = None, responses: Mapping[str, Any] | None = None,
                  prefix: str = "", label: str = "") -> list[Path]:
    """Write :func:`stability_figures` as PNG files.

    Parameters
    ----------
    result, gains, plant, responses, label
        As :func:`stability_figures`.
    out_dir : path
        Folder for the PNG files (created).
    prefix : str
        File-name prefix (e.g. the quad's name).

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, fig in stability_figures(result, gains, plant, responses, label).items():
        files.append(out / f"{prefix}{name}")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)
    return files
