"""Figures of a formation run, after the paper's Figs. 4-8 (matplotlib, no screen needed).

Every figure's title names the system (the SSD's own name) and the parameter set it shows.
Legends stand outside the axes, so they cover no trajectory and no start marker; the figures use
matplotlib's constrained layout, so axis labels never overlap tick labels. The quads have the
colours of :func:`quadfmi.views.flight.quad_colours`, as in the report and the animation.

Figures that scale: above :data:`MANY_QUADS` quads the top view colours the quads by index with
a colour bar (no legend entry per quad, and one for all the collisions), and the distances of every pair give way to the
closest pair against time (:func:`closest_pair`), each quad's minimum distance
(:func:`quad_minima`) and the formation error against time (:func:`formation_error`). Controls
figures are drawn for the quads whose supervisor acted (above :data:`MANY_QUADS` quads the
:data:`MAX_CONTROLS` active longest) and for those asked for.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadfmi.formation.summary import (COLLISION_DISTANCE, MANY_QUADS, closest_pairs, minima_per_quad,  # noqa: E402
                                       positions, quad_names)
from quadfmi.laws.barrier import BarrierParameters  # noqa: E402
from quadfmi.views.flight import active_mask, quad_colours  # noqa: E402

#: The barrier filter's d_s when a parameter set does not give it (the FMU's start value).
BARRIER_DEFAULT_D_S = BarrierParameters().d_s

#: Line width of the stretches where a quad's supervisor is active (Figs. 6).
ACTIVE_LINEWIDTH = 4.0
#: Marker of the closest approach of a colliding pair (in the top view and the distance plot).
COLLISION_MARKER = "X"
#: Grey of the intervals during which a supervisor is active (Fig. 8).
ACTIVE_GREY = "0.8"
#: Controls figures drawn unasked for many quads (those whose supervisor was active longest).
MAX_CONTROLS = 3


def figure_title(what: str, system: str | None = None, parameter_set: str | None = None) -> str:
    """``"<system> [<parameter set>]: <what>"``, leaving out the names that are not given."""
    names = " ".join(n for n in (system, f"[{parameter_set}]" if parameter_set else None) if n)
    return f"{names}: {what}" if names else what


def _legend_outside(ax: plt.Axes) -> None:
    """The legend below the axes (and their x label): it can cover no data."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=2, fontsize="small")


def _finish(ax: plt.Axes, xlabel: str, ylabel: str, title: str, grid_axis: str = "both") -> None:
    """Labels, title, y from 0, the legend below, a light grid: the plots of values against t or index."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_ylim(bottom=0.0)
    _legend_outside(ax)
    ax.grid(True, axis=grid_axis, alpha=0.3)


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
    many = len(quads) > MANY_QUADS
    any_active = (_paths_collections if many else _paths_lines)(ax, result, quads, activations)
    if many:
        bar = fig.colorbar(plt.cm.ScalarMappable(plt.Normalize(0, len(quads) - 1), "viridis"), ax=ax,
                           location="right", shrink=0.6)
        bar.set_label(f"quad index (0 = {quads[0]})")
    for k, pair in enumerate(collisions):
        i = int(np.argmin(np.abs(time - pair["t_min"])))
        midpoint = 0.5 * (positions(result, pair["a"])[i] + positions(result, pair["b"])[i])
        label = _collision_label(pair)
        if many:        # one entry for them all: a legend line per pair outgrows the figure
            label = f"{len(collisions)} collisions (each pair's closest approach)" if k == 0 else "_nolegend_"
        ax.plot(midpoint[0], midpoint[1], COLLISION_MARKER, color="red", markersize=12,
                markeredgecolor="k", label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    what = "top view, dots at the start" + ("\n(thick: collision avoidance active)" if any_active else "")
    ax.set_title(figure_title(what, system, parameter_set))
    ax.set_aspect("equal", adjustable="datalim")
    _legend_outside(ax)
    ax.grid(True, alpha=0.3)
    return fig


def _paths_lines(ax: plt.Axes, result: np.ndarray, quads: list[str], activations: dict) -> bool:
    """The top view's paths of a small formation: a line and a start marker per quad (each in
    the legend), and a thick line over each quad's evading stretches; whether any quad evaded."""
    any_active = False
    for quad, colour in zip(quads, quad_colours(len(quads))):
        x, y = result[f"{quad}_plant.x"], result[f"{quad}_plant.y"]
        (line,) = ax.plot(x, y, color=colour, label=quad)
        ax.plot(x[0], y[0], "o", color=line.get_color(), gid=f"{quad} start")
        active = active_mask(result["time"], activations.get(quad, []))
        if active.any():
            any_active = True
            ax.plot(np.where(active, x, np.nan), np.where(active, y, np.nan), color=line.get_color(),
                    linewidth=ACTIVE_LINEWIDTH, solid_capstyle="butt", label=f"{quad} evading")
    return any_active


def _paths_collections(ax: plt.Axes, result: np.ndarray, quads: list[str], activations: dict) -> bool:
    """The top view's paths of a large formation as collections, drawn at once whatever the
    number of quads: the paths (a LineCollection), the start markers (one scatter, gid
    ``"starts"``), the evading stretches (a thick LineCollection, one legend entry); whether any
    quad evaded."""
    from matplotlib.collections import LineCollection

    colours = np.array(quad_colours(len(quads)))
    xy = [np.column_stack([result[f"{q}_plant.x"], result[f"{q}_plant.y"]]) for q in quads]
    ax.add_collection(LineCollection(xy, colors=colours, linewidths=0.8, label="_nolegend_"))
    ax.scatter([p[0, 0] for p in xy], [p[0, 1] for p in xy], s=9, c=colours, gid="starts", zorder=3)
    masks = [active_mask(result["time"], activations.get(q, [])) for q in quads]
    acted = [i for i, on in enumerate(masks) if on.any()]
    if acted:
        ax.add_collection(LineCollection([np.where(masks[i][:, None], xy[i], np.nan) for i in acted],
                                         colors=colours[acted], linewidths=ACTIVE_LINEWIDTH, capstyle="butt",
                                         label="evading (supervisor active)"))
    ax.autoscale_view()
    return bool(acted)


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
    what = "distance between every pair" if watchers is not None else "distance between watched pairs"
    _finish(ax, "t [s]", "distance [m]", figure_title(what, system, parameter_set))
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


def closest_pair(result: np.ndarray, pairs: list[dict], watched: list[tuple[str, str]], *,
                 by_time: dict | None = None, reach: float | None = None,
                 system: str | None = None, parameter_set: str | None = None) -> plt.Figure:
    """The smallest distance over all pairs, and over the watched pairs, against time.

    Parameters
    ----------
    result : numpy.ndarray
        Recorded rows with every quad's position (a decimated copy will do).
    pairs : list of dict
        Every pair as in ``summary.json`` (its minimum over every step): the closest one is
        marked and named at its minimum.
    watched : list of (str, str)
        The pairs some supervisor watches.
    by_time : dict, optional
        The run summary's ``closest_by_time`` (every step's closest pair, the smallest of each
        bucket of steps): drawn instead of the closest pair of each recorded row.
    reach : float, optional
        The distance within which ``by_time`` looked (the summary's ``pair_reach``), named.
    system, parameter_set : str, optional
        Named in the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    if by_time is None:
        every = closest_pairs(result)
        ax.plot(every["time"], every["distance"], color="C0", label="closest pair (all pairs)")
    else:
        within = f", within {reach:g} m" if reach else ""
        ax.plot(by_time["time"], [np.nan if d is None else d for d in by_time["distance"]], color="C0",
                label=f"closest pair (all pairs, every step{within})")
    if watched:
        seen = closest_pairs(result, watched)
        ax.plot(seen["time"], seen["distance"], "--", color="C1", label="closest watched pair")
    ax.axhline(COLLISION_DISTANCE, color="red", linestyle=":", label=f"collision: < {COLLISION_DISTANCE:g} m")
    if pairs:
        best = min(pairs, key=lambda p: p["min_distance"])
        ax.plot(best["t_min"], best["min_distance"], COLLISION_MARKER if best["collision"] else "o",
                color="red" if best["collision"] else "k", markersize=9, clip_on=False,
                label=f"closest: {best['a']}-{best['b']} {best['min_distance']:.3f} m at t = {best['t_min']:.2f} s")
        ax.annotate(f"{best['a']}-{best['b']}", (best["t_min"], best["min_distance"]),
                    textcoords="offset points", xytext=(6, 6))
    _finish(ax, "t [s]", "distance [m]", figure_title("closest pair of quads", system, parameter_set))
    return fig


def quad_minima(quads: list[str], pairs: list[dict], *, system: str | None = None,
                parameter_set: str | None = None) -> plt.Figure:
    """Each quad's minimum distance to any other over the run, against its index.

    ``pairs`` as in ``summary.json``; each bar names (in the data) the neighbour it was closest to.
    A quad in none of ``pairs`` (above ``ALL_PAIRS_QUADS`` quads: none came within reach) has no bar.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    minima = minima_per_quad(quads, pairs)
    d = np.array([minima[q]["min_distance"] for q in quads])
    d[np.isinf(d)] = np.nan
    # one collection of bars (vertical lines), not a patch a quad: a thousand patches took seconds
    ax.vlines(np.arange(len(quads)), 0.0, d, colors=np.where(d < COLLISION_DISTANCE, "red", "C0"),
              linewidth=max(0.5, 300.0 / len(quads)))
    ax.axhline(COLLISION_DISTANCE, color="red", linestyle=":", label=f"collision: < {COLLISION_DISTANCE:g} m")
    _finish(ax, f"quad index (0 = {quads[0]})", "minimum distance to any other [m]",
            figure_title("each quad's closest approach", system, parameter_set), grid_axis="y")
    return fig


def formation_error(result: np.ndarray, followers: list[str], *, system: str | None = None,
                    parameter_set: str | None = None) -> plt.Figure:
    """Distance of each follower to its slot's reference against time (RMS and largest over the
    followers above :data:`MANY_QUADS` quads), the reference as recorded in the same row."""
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    time = result["time"]
    e = np.column_stack([np.linalg.norm(positions(result, q) - np.column_stack(
        [result[f"{q}_reference.{axis}_ref"] for axis in "xyz"]), axis=1) for q in followers])
    if len(followers) > MANY_QUADS:
        ax.plot(time, np.sqrt(np.mean(e * e, axis=1)), label=f"RMS over the {len(followers)} followers")
        ax.plot(time, e.max(axis=1), "--", label="largest")
    else:
        for i, q in enumerate(followers):
            ax.plot(time, e[:, i], label=q)
    _finish(ax, "t [s]", "formation error [m]", figure_title("distance to the formation slot", system, parameter_set))
    return fig


def formation_figures(result: np.ndarray, summary: dict, parameters: dict, *, system: str | None = None,
                      parameter_set: str | None = None, figures_for=(),
                      left_out: dict | None = None) -> dict[str, plt.Figure]:
    """All figures of a run, by file name.

    Parameters
    ----------
    result : numpy.ndarray
        The master's structured result, or a decimated copy of it (:data:`quadfmi.views.flight.FIGURE_COLUMNS`).
    summary : dict
        The run's summary (``pairs``, ``supervisors``, ``watched_pairs``; ``system`` (or the stem
        of ``ssp``) and ``parameter_set`` name the system and the set unless given below).
    parameters : dict
        The applied parameter set, ``{"component.variable": value}``.
    system : str, optional
        System name for the titles (default: ``summary["system"]``, else the stem of ``summary["ssp"]``).
    parameter_set : str, optional
        Parameter-set name for the titles (default: ``summary["parameter_set"]``).
    figures_for : sequence of str
        Quads whose controls are drawn although their supervisor never acted.
    left_out : dict, optional
        Filled with ``{file name: the columns it lacks}`` for the figures ``result`` cannot give.

    Returns
    -------
    dict
        ``{"top_view.png": Figure, ...}``: up to :data:`MANY_QUADS` quads ``distances.png`` (every
        pair), above it ``closest_pair.png``, ``min_distance.png`` and ``formation_error.png``;
        ``controls_<quad>.png`` for each quad whose supervisor acted or that ``figures_for``
        names; only those whose columns ``result`` holds (a run may record only some outputs).
    """
    return {name: draw() for name, draw in _drawable(result, summary, parameters, system, parameter_set,
                                                     figures_for, left_out)}


def _drawable(result, summary, parameters, system, parameter_set, figures_for, left_out) -> list:
    """``[(file name, function drawing it)]`` of the figures whose columns ``result`` holds; the
    others go to ``left_out`` (if given) with the columns they lack."""
    if system is None:
        system = summary.get("system") or (Path(summary["ssp"]).stem if summary.get("ssp") else None)
    if parameter_set is None:
        parameter_set = summary.get("parameter_set")
    names = {"system": system, "parameter_set": parameter_set}
    recorded = set(result.dtype.names)
    drawable = []
    for name, (columns, draw) in _planned(result, summary, parameters, set(figures_for), names).items():
        missing = [c for c in columns if c not in recorded]
        if not missing:
            drawable.append((name, draw))
        elif left_out is not None:
            left_out[name] = missing
    return drawable


def controlled_quads(quads: list[str], activations: dict, figures_for=()) -> list[str]:
    """The quads whose controls are drawn: those ``figures_for`` names and those whose supervisor
    acted, for many quads only the :data:`MAX_CONTROLS` that were active longest, in quad order."""
    acted = [q for q in quads if activations.get(q)]
    if len(quads) > MANY_QUADS:
        active_for = {q: sum(off - on for on, off in activations[q]) for q in acted}
        acted = sorted(acted, key=lambda q: -active_for[q])[:MAX_CONTROLS]
    return [q for q in quads if q in acted or q in figures_for]


def _planned(result, summary: dict, parameters: dict, figures_for: set, names: dict) -> dict:
    """``{file name: (the columns it needs, a function drawing it)}`` for the run's figures."""
    quads = quad_names(result) or [s["quad"] for s in summary["supervisors"]]
    activations = {s["quad"]: s["activations"] for s in summary["supervisors"]}
    collisions = [p for p in summary["pairs"] if p.get("collision")]
    pairs = [tuple(p) for p in summary["watched_pairs"]]
    watchers: dict = {}
    for quad, other in pairs:
        watchers.setdefault(frozenset((quad, other)), []).append(quad)
    # methods 1 and 2 (the barrier filter, the age-aware one) keep d_s; method 0 (the paper's rule) d*
    barrier = {q for q, _ in pairs if parameters.get(f"{q}_supervisor.method", 0) != 0}
    d_star = {q: parameters.get(f"{q}_supervisor.d_star") for q, _ in pairs
              if f"{q}_supervisor.d_star" in parameters and q not in barrier}
    d_s = {q: parameters.get(f"{q}_supervisor.d_s", BARRIER_DEFAULT_D_S) for q in barrier}
    off = frozenset(q for q in d_star if not parameters.get(f"{q}_supervisor.enabled", True))
    xyz = [f"{q}_plant.{axis}" for q in quads for axis in "xyz"]
    planned = {}
    if quads:
        planned["top_view.png"] = (
            [f"{quads[0]}_reference.x_ref", f"{quads[0]}_reference.y_ref", *xyz],
            lambda: top_view(result, quads, activations, collisions=collisions, **names))
    if 1 < len(quads) <= MANY_QUADS:
        planned["distances.png"] = (xyz, lambda: distances(
            result, list(itertools.combinations(quads, 2)), d_star, collisions=collisions,
            supervisors_off=off, watchers=watchers, d_s=d_s, **names))
    elif len(quads) > MANY_QUADS:
        followers = [f"{q}_reference.{axis}_ref" for q in quads[1:] for axis in "xyz"]
        planned["closest_pair.png"] = (xyz, lambda: closest_pair(
            result, summary["pairs"], pairs, by_time=summary.get("closest_by_time"),
            reach=summary.get("pair_reach", {}).get("reach"), **names))
        planned["min_distance.png"] = ([], lambda: quad_minima(quads, summary["pairs"], **names))
        planned["formation_error.png"] = (xyz + followers, lambda: formation_error(result, quads[1:], **names))
    for quad in controlled_quads(quads, activations, figures_for):
        planned[f"controls_{quad}.png"] = (
            [f"{quad}_supervisor.{v}" for v in ("Ub", "Mx", "My", "Mz")],
            lambda quad=quad: controls(result, quad, activations.get(quad, []), **names))
    return planned


def save_formation_figures(folder: Path | str, result: np.ndarray, summary: dict, parameters: dict, *,
                           system: str | None = None, parameter_set: str | None = None, figures_for=(),
                           left_out: dict | None = None, dpi: int = 120) -> list[str]:
    """Draw the figures of :func:`formation_figures` (same arguments) one at a time into
    ``folder`` as PNG files at ``dpi``, each closed once written (so few are open at once);
    return their file names, sorted."""
    written = []
    for name, draw in _drawable(result, summary, parameters, system, parameter_set, figures_for, left_out):
        figure = draw()
        try:
            figure.savefig(Path(folder) / name, dpi=dpi, format="png")
        finally:
            close(figure)
        written.append(name)
    return sorted(written)


def close(figure: plt.Figure) -> None:
    plt.close(figure)
