"""Figures of a formation run, after the paper's Figs. 4-8 (matplotlib, no screen needed).

Every figure's title names the system and the parameter set it shows. Legends stand outside the
axes, so they cover no trajectory and no start marker; the figures use matplotlib's constrained
layout, so axis labels never overlap tick labels.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadfmi.laws.barrier import BarrierParameters  # noqa: E402
from quadfmi.master.summary import COLLISION_DISTANCE, positions, quad_names  # noqa: E402

#: The barrier filter's d_s when a parameter set does not give it (the FMU's start value).
BARRIER_DEFAULT_D_S = BarrierParameters().d_s

#: Line width of the stretches where a quad's supervisor is active (Figs. 6).
ACTIVE_LINEWIDTH = 4.0
#: Marker of the closest approach of a colliding pair (in the top view and the distance plot).
COLLISION_MARKER = "X"
#: Grey of the intervals during which a supervisor is active (Fig. 8).
ACTIVE_GREY = "0.8"


def _mask(time: np.ndarray, intervals) -> np.ndarray:
    mask = np.zeros(time.shape, dtype=bool)
    for t_on, t_off in intervals:
        mask |= (time >= t_on) & (time <= t_off)
    return mask


def figure_title(what: str, system: str | None = None, parameter_set: str | None = None) -> str:
    """``"<system> [<parameter set>]: <what>"``, leaving out the names that are not given."""
    names = " ".join(n for n in (system, f"[{parameter_set}]" if parameter_set else None) if n)
    return f"{names}: {what}" if names else what


def _legend_outside(ax: plt.Axes) -> None:
    """The legend below the axes (and their x label): it can cover no data."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=2, fontsize="small")


def _collision_label(pair: dict) -> str:
    return (f"collision {pair['a']}-{pair['b']}: {pair['min_distance']:.3f} m "
            f"at t = {pair['t_min']:.2f} s")


def top_view(result: np.ndarray, quads: list[str], activations: dict[str, list], *,
             system: str | None = None, parameter_set: str | None = None,
             collisions: list[dict] = ()) -> plt.Figure:
    """Top view of the trajectories (Figs. 4 and 6).

    Parameters
    ----------
    result : numpy.ndarray
        The master's structured result (``time``, ``<quad>_plant.x`` ...).
    quads : list of str
        Quad names, the leader first (its reference is drawn as the leader path).
    activations : dict
        ``{quad: [[t_on, t_off], ...]}``: stretches drawn thick (supervisor active).
    system, parameter_set : str, optional
        Named in the title.
    collisions : list of dict
        Pairs as in ``summary.json`` (``a, b, min_distance, t_min``): each one's closest
        approach is marked with :data:`COLLISION_MARKER` midway between the two quads.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(7, 7.5), layout="constrained")
    time = result["time"]
    ax.plot(result[f"{quads[0]}_reference.x_ref"], result[f"{quads[0]}_reference.y_ref"],
            ":", color="0.6", label="leader path")
    any_active = False
    for quad in quads:
        x, y = result[f"{quad}_plant.x"], result[f"{quad}_plant.y"]
        (line,) = ax.plot(x, y, label=quad)
        ax.plot(x[0], y[0], "o", color=line.get_color(), gid=f"{quad} start")
        active = _mask(time, activations.get(quad, []))
        if active.any():
            any_active = True
            ax.plot(np.where(active, x, np.nan), np.where(active, y, np.nan), color=line.get_color(),
                    linewidth=ACTIVE_LINEWIDTH, solid_capstyle="butt", label=f"{quad} evading")
    for pair in collisions:
        i = int(np.argmin(np.abs(time - pair["t_min"])))
        midpoint = 0.5 * (positions(result, pair["a"])[i] + positions(result, pair["b"])[i])
        ax.plot(midpoint[0], midpoint[1], COLLISION_MARKER, color="red", markersize=12,
                markeredgecolor="k", label=_collision_label(pair))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    what = "top view, dots at the start" + ("\n(thick: collision avoidance active)" if any_active else "")
    ax.set_title(figure_title(what, system, parameter_set))
    ax.set_aspect("equal", adjustable="datalim")
    _legend_outside(ax)
    ax.grid(True, alpha=0.3)
    return fig


def distances(result: np.ndarray, pairs: list[tuple[str, str]], d_star: dict[str, float], *,
              system: str | None = None, parameter_set: str | None = None,
              collisions: list[dict] = (), supervisors_off: frozenset = frozenset(),
              watchers: dict | None = None, d_s: dict[str, float] | None = None) -> plt.Figure:
    """Distance of each pair against time with the ``d*``, ``d_s`` and collision lines (Figs. 5, 7).

    Parameters
    ----------
    result : numpy.ndarray
        The master's structured result.
    pairs : list of (str, str)
        Pairs to draw (:func:`formation_figures` draws every pair of quads).
    d_star : dict
        ``{quad: d*}`` of the supervisors watching under the paper's rule; one dashed line per
        distinct value.
    system, parameter_set : str, optional
        Named in the title.
    collisions : list of dict
        Colliding pairs as in ``summary.json``; the closest approach of each drawn one is marked.
    supervisors_off : frozenset of str
        Quads whose supervisor is disabled: a ``d*`` line only they have says so in its label.
    watchers : dict, optional
        ``{frozenset(pair): [quads whose supervisor watches it]}``: named in each pair's label; a
        pair nobody watches is drawn dotted.
    d_s : dict, optional
        ``{quad: d_s}`` of the supervisors running the barrier filter; one dash-dotted line per value.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    time = result["time"]
    for quad, other in pairs:
        d = np.linalg.norm(positions(result, quad) - positions(result, other), axis=1)
        label, style = f"d({quad}, {other})", "-"
        if watchers is not None:
            by = watchers.get(frozenset((quad, other)), [])
            label += f", watched by {' and '.join(by)}" if by else ", not watched"
            style = "-" if by else ":"
        ax.plot(time, d, style, label=label)
    for value in sorted(set(d_star.values())):
        off = all(q in supervisors_off for q, v in d_star.items() if v == value)
        ax.axhline(value, color="k", linestyle="--",
                   label=f"d* = {value:g} m" + (" (supervisor off)" if off else ""))
    for value in sorted(set((d_s or {}).values())):
        ax.axhline(value, color="k", linestyle="-.", label=f"d_s = {value:g} m (barrier filter)")
    ax.axhline(COLLISION_DISTANCE, color="red", linestyle=":", label=f"collision: < {COLLISION_DISTANCE:g} m")
    drawn = {frozenset(p) for p in pairs}
    for pair in collisions:
        if frozenset((pair["a"], pair["b"])) in drawn:
            ax.plot(pair["t_min"], pair["min_distance"], COLLISION_MARKER, color="red", markersize=12,
                    markeredgecolor="k", clip_on=False, label=_collision_label(pair))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    what = "distance between every pair" if watchers is not None else "distance between watched pairs"
    ax.set_title(figure_title(what, system, parameter_set))
    ax.set_ylim(bottom=0.0)
    _legend_outside(ax)
    ax.grid(True, alpha=0.3)
    return fig


def controls(result: np.ndarray, quad: str, intervals: list, *, system: str | None = None,
             parameter_set: str | None = None) -> plt.Figure:
    """Thrust and torques applied to ``quad``, its supervisor's active intervals in grey (Fig. 8).

    Parameters
    ----------
    result : numpy.ndarray
        The master's structured result (``<quad>_supervisor.Ub`` ...).
    quad : str
        The quad.
    intervals : list
        ``[[t_on, t_off], ...]`` of its supervisor, shaded grey.
    system, parameter_set : str, optional
        Named in the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7, 8), layout="constrained")
    time = result["time"]
    for ax, (name, unit) in zip(axes, (("Ub", "N"), ("Mx", "N m"), ("My", "N m"), ("Mz", "N m"))):
        ax.plot(time, result[f"{quad}_supervisor.{name}"], color="C0")
        for t_on, t_off in intervals:
            ax.axvspan(t_on, t_off, color=ACTIVE_GREY, zorder=0)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    fig.align_ylabels(axes)
    what = f"{quad}: control signals" + ("\n(grey: collision avoidance active)" if intervals else "")
    axes[0].set_title(figure_title(what, system, parameter_set))
    axes[-1].set_xlabel("t [s]")
    return fig


def formation_figures(result: np.ndarray, summary: dict, parameters: dict, *, system: str | None = None,
                      parameter_set: str | None = None) -> dict[str, plt.Figure]:
    """All figures of a run, by file name.

    Parameters
    ----------
    result : numpy.ndarray
        The master's structured result.
    summary : dict
        The run's summary (``pairs``, ``supervisors``, ``watched_pairs``; ``ssp`` and
        ``parameter_set`` name the system and the set unless given below).
    parameters : dict
        The applied parameter set, ``{"component.variable": value}``.
    system : str, optional
        System name for the titles (default: the stem of ``summary["ssp"]``).
    parameter_set : str, optional
        Parameter-set name for the titles (default: ``summary["parameter_set"]``).

    Returns
    -------
    dict
        ``{"top_view.png": Figure, "distances.png": ..., "controls_<quad>.png": ...}``: the figures
        whose columns ``result`` holds (a run may record only some outputs).
    """
    recorded = set(result.dtype.names)

    def holds(*columns: str) -> bool:
        return recorded.issuperset(columns)

    if system is None and summary.get("ssp"):
        system = Path(summary["ssp"]).stem
    if parameter_set is None:
        parameter_set = summary.get("parameter_set")
    names = {"system": system, "parameter_set": parameter_set}
    quads = quad_names(result)
    activations = {s["quad"]: s["activations"] for s in summary["supervisors"]}
    collisions = [p for p in summary["pairs"] if p.get("collision")]
    pairs = [tuple(p) for p in summary["watched_pairs"]]
    watchers: dict = {}
    for quad, other in pairs:
        watchers.setdefault(frozenset((quad, other)), []).append(quad)
    barrier = {q for q, _ in pairs if parameters.get(f"{q}_supervisor.method", 0) == 1}
    d_star = {q: parameters.get(f"{q}_supervisor.d_star") for q, _ in pairs
              if f"{q}_supervisor.d_star" in parameters and q not in barrier}
    d_s = {q: parameters.get(f"{q}_supervisor.d_s", BARRIER_DEFAULT_D_S) for q in barrier}
    off = frozenset(q for q in d_star if not parameters.get(f"{q}_supervisor.enabled", True))
    figures = {}
    if quads and holds(f"{quads[0]}_reference.x_ref", f"{quads[0]}_reference.y_ref",
                       *(f"{q}_plant.y" for q in quads)):
        figures["top_view.png"] = top_view(result, quads, activations, collisions=collisions, **names)
    if len(quads) > 1 and holds(*(f"{q}_plant.{axis}" for q in quads for axis in "xyz")):
        figures["distances.png"] = distances(result, list(itertools.combinations(quads, 2)), d_star,
                                             collisions=collisions, supervisors_off=off,
                                             watchers=watchers, d_s=d_s, **names)
    for quad in sorted({q for q, _ in pairs if q in quads}, key=quads.index):
        if holds(*(f"{quad}_supervisor.{v}" for v in ("Ub", "Mx", "My", "Mz"))):
            figures[f"controls_{quad}.png"] = controls(result, quad, activations.get(quad, []), **names)
    return figures


def close(figure: plt.Figure) -> None:
    plt.close(figure)
