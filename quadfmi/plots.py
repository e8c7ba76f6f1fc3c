"""Figures of a formation run, after the paper's Figs. 4-8 (matplotlib, no screen needed)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadfmi.summary import positions, quad_names  # noqa: E402

#: Line width of the stretches where a quad's supervisor is active (Figs. 6).
ACTIVE_LINEWIDTH = 4.0


def _mask(time: np.ndarray, intervals) -> np.ndarray:
    mask = np.zeros(time.shape, dtype=bool)
    for t_on, t_off in intervals:
        mask |= (time >= t_on) & (time <= t_off)
    return mask


def top_view(result: np.ndarray, quads: list[str], activations: dict[str, list]) -> plt.Figure:
    """Top view of the trajectories (Figs. 4 and 6); supervisor-active stretches drawn thick."""
    fig, ax = plt.subplots(figsize=(7, 6))
    time = result["time"]
    ax.plot(result[f"{quads[0]}_reference.x_ref"], result[f"{quads[0]}_reference.y_ref"],
            ":", color="0.6", label="leader path")
    for quad in quads:
        x, y = result[f"{quad}_plant.x"], result[f"{quad}_plant.y"]
        (line,) = ax.plot(x, y, label=quad)
        ax.plot(x[0], y[0], "o", color=line.get_color())
        active = _mask(time, activations.get(quad, []))
        if active.any():
            ax.plot(np.where(active, x, np.nan), np.where(active, y, np.nan), color=line.get_color(),
                    linewidth=ACTIVE_LINEWIDTH, solid_capstyle="butt", label=f"{quad} evading")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Top view (thick: collision avoidance active)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def distances(result: np.ndarray, pairs: list[tuple[str, str]], d_star: dict[str, float]) -> plt.Figure:
    """Distance of each watched pair against time with the ``d*`` line (Figs. 5 and 7)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    time = result["time"]
    for quad, other in pairs:
        d = np.linalg.norm(positions(result, quad) - positions(result, other), axis=1)
        ax.plot(time, d, label=f"d({quad}, {other})")
    for value in sorted(set(d_star.values())):
        ax.axhline(value, color="k", linestyle="--", label=f"d* = {value:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title("Distance between watched pairs")
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def controls(result: np.ndarray, quad: str, intervals: list) -> plt.Figure:
    """Thrust and torques applied to ``quad`` with its supervisor's active intervals in grey (Fig. 8)."""
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7, 8))
    time = result["time"]
    for ax, (name, unit) in zip(axes, (("Ub", "N"), ("Mx", "N m"), ("My", "N m"), ("Mz", "N m"))):
        ax.plot(time, result[f"{quad}_supervisor.{name}"], color="C0")
        for t_on, t_off in intervals:
            ax.axvspan(t_on, t_off, color="0.8", zorder=0)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{quad}: control signals (grey: collision avoidance active)")
    axes[-1].set_xlabel("t [s]")
    return fig


def formation_figures(result: np.ndarray, summary: dict, parameters: dict) -> dict[str, plt.Figure]:
    """All figures of a run, by file name."""
    quads = quad_names(result)
    activations = {s["quad"]: s["activations"] for s in summary["supervisors"]}
    pairs = [tuple(p) for p in summary["watched_pairs"]]
    d_star = {q: parameters.get(f"{q}_supervisor.d_star") for q, _ in pairs
              if f"{q}_supervisor.d_star" in parameters}
    figures = {"top_view.png": top_view(result, quads, activations)}
    if pairs:
        figures["distances.png"] = distances(result, pairs, d_star)
    for quad in sorted({q for q, _ in pairs}, key=quads.index):
        figures[f"controls_{quad}.png"] = controls(result, quad, activations.get(quad, []))
    return figures


def close(figure: plt.Figure) -> None:
    plt.close(figure)
