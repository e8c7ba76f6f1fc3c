"""``report.html``: a results folder as one self-contained, offline interactive page (plotly).

The page embeds plotly's JavaScript and every number it shows; it fetches nothing. It holds, each
in a ``div`` of its own id:

``paths``
    The 3-D paths of the quads (thick where a supervisor is active; above
    :data:`~quadfmi.formation.summary.MANY_QUADS` quads one trace for all of them, at most
    :data:`LARGE_PATH_POINTS` points), and one marker trace with every quad's position, moved by
    a time slider and a play button (:data:`SLIDER_FRAMES` positions, on the drawn samples:
    frames of the marker trace alone). The numbers are float32 typed arrays (:func:`_r`).
``distances``
    Every pair's distance against time with the ``d*``, ``d_s`` and collision lines; above
    :data:`quadfmi.formation.summary.MANY_QUADS` quads the closest pair and the closest watched pair
    instead (the pair named on hover).
``activations``
    The intervals during which each supervisor was active (from ``summary.json``: every step).
``error``
    Each follower's distance to its slot's reference; the largest and the mean over the
    followers for large formations.

and a summary table (the run's settings and speed, each rounded to what it means:
:data:`SETTINGS`; the closest pairs, the activations, the formation error RMS).

A comparison's folder (``quadfmi compare A B --out DIR``: ``compare.json``) gets a ``report.html``
of its own (:func:`write_comparison_report`), its section ``comparison`` (:func:`comparison_html`):
A and B, the deviation against time in the ``deviation`` div (logarithmic, with the tolerance),
the deviation table and the two runs side by side. The quads have
the colours of :func:`quadfmi.views.flight.quad_colours`, as in the figures and the animation. The curves are the run sampled at up to :data:`REPORT_SAMPLES` times, each
the recorded row nearest to its time, read in bounded memory (:mod:`quadfmi.views.flight`).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from quadfmi.formation.summary import COLLISION_DISTANCE, MANY_QUADS, closest_pairs
from quadfmi.views.flight import (Flight, box_aspect, pair_distances, pairs_of, quad_colours, read_flight,
                                  results_file, row_count, time_span, watched_pairs_of)

#: Samples of the paths and curves.
REPORT_SAMPLES = 1000
#: Positions of the time slider (and frames of the play button).
SLIDER_FRAMES = 101
#: Points of the paths of a large formation (above MANY_QUADS quads), over all its quads: the
#: page's size and drawing time grow with them (a thousand quads' report of 2 s drew in chromium
#: in 15 s with 100,000 and in 12 s with 30,000, beside 5 s for an empty page, at load 10).
LARGE_PATH_POINTS = 50_000
#: Rows of the summary table's pair and formation-error lists for large formations.
TABLE_ROWS = 10
#: Decimals kept in the page (0.1 mm, 0.1 ms).
DECIMALS = 4
#: The settings of the summary table and how each is shown: the times a run was given as given,
#: the wall time to the millisecond (runs differ by more), the real-time factor to three digits.
SETTINGS = {"ssp": "{}", "parameter_set": "{}", "stop_time": "{:g} s", "step": "{:g} s",
            "output_interval": "{:g} s", "wall_time": "{:.3f} s", "real_time_factor": "{:.3g}"}
_ANIMATE = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
#: The play and pause buttons above the paths. Plotly's own animate buttons leave the promise of an
#: interrupted animation (Pause, or the slider while playing) rejected and unhandled, an error in
#: the console: these catch it.
_PLAY_BUTTONS = """<div><button id="paths-play">Play</button> <button id="paths-pause">Pause</button></div>"""
_PLAY_SCRIPT = """
const gd = document.getElementById('{plot_id}');
document.getElementById('paths-play').onclick = () => Plotly.animate(gd, null,
    {mode: 'immediate', fromcurrent: true, frame: {duration: 80, redraw: true}, transition: {duration: 0}})
    .catch(() => {});
document.getElementById('paths-pause').onclick = () => Plotly.animate(gd, [null],
    {mode: 'immediate', frame: {duration: 0, redraw: false}, transition: {duration: 0}}).catch(() => {});
"""


def _r(values) -> np.ndarray:
    """Values rounded to :data:`DECIMALS`, as float32 (plotly writes NumPy arrays into the page as
    base64 typed arrays: 5.3 characters a number, decoded at once, where JSON text takes about 8
    and is parsed; float32 keeps 0.1 mm up to 800 m and 0.1 ms up to 800 s; NaN is a gap)."""
    return np.round(np.asarray(values, dtype=float), DECIMALS).astype(np.float32)


def slider_indices(n_samples: int) -> np.ndarray:
    """The samples the slider's positions stand at: :data:`SLIDER_FRAMES` evenly spread."""
    return np.unique(np.linspace(0, n_samples - 1, min(SLIDER_FRAMES, n_samples)).round().astype(int))


def _one_trace_per_quad(flight: Flight, go) -> list:
    """The paths of a small formation: a line trace per quad (its name in the legend), and a
    thick one per quad whose supervisor acted over its evading stretches."""
    colours, traces = quad_colours(len(flight.quads)), []
    for q, (quad, colour) in enumerate(zip(flight.quads, colours)):
        x, y, z = (_r(flight.positions[:, q, a]) for a in range(3))
        traces.append(go.Scatter3d(x=x, y=y, z=z, mode="lines", name=quad, legendgroup=quad,
                                   line={"color": colour, "width": 3}, hoverinfo="name"))
    for q, (quad, colour) in enumerate(zip(flight.quads, colours)):
        if flight.active[:, q].any():
            on = flight.active[:, q]
            x, y, z = (_r(np.where(on, flight.positions[:, q, a], np.nan)) for a in range(3))
            traces.append(go.Scatter3d(x=x, y=y, z=z, mode="lines", name=f"{quad} evading",
                                       legendgroup=quad, line={"color": colour, "width": 10}))
    return traces


def _one_trace_for_all(flight: Flight, go) -> list:
    """The paths of a large formation: one line trace for every quad (each quad's path its own
    line, the quads apart by a gap, coloured by index along :func:`quad_colours`' colour scale),
    each path at up to :data:`LARGE_PATH_POINTS` / quads samples; one thick trace of the evading
    stretches of the quads whose supervisor acted, if any."""
    n = len(flight.quads)
    rows = np.unique(np.linspace(0, len(flight.time) - 1, max(2, min(len(flight.time), LARGE_PATH_POINTS // n)))
                     .round().astype(int))
    scale = [[q / (n - 1), colour] for q, colour in enumerate(quad_colours(n))]

    def joined(values: np.ndarray, quads: np.ndarray, width: float) -> dict:
        """The ``(samples, quads, 3)`` paths of ``quads`` as one line, a gap after each quad's."""
        gapped = np.concatenate([values, np.full((1, len(quads), 3), np.nan)]).transpose(1, 0, 2).reshape(-1, 3)
        return {**{axis: _r(gapped[:, a]) for a, axis in enumerate("xyz")}, "mode": "lines", "hoverinfo": "skip",
                "line": {"color": np.repeat(quads, len(values) + 1).astype(np.uint16), "colorscale": scale,
                         "cmin": 0, "cmax": n - 1, "width": width}}

    traces = [go.Scatter3d(**joined(flight.positions[rows], np.arange(n), 2), name=f"paths of {n} quads")]
    acted = np.flatnonzero(flight.active[rows].any(axis=0))
    if len(acted):
        on = flight.active[rows][:, acted, None]
        traces.append(go.Scatter3d(**joined(np.where(on, flight.positions[rows][:, acted], np.nan), acted, 8),
                                   name="evading (supervisor active)"))
    return traces


def paths_figure(flight: Flight):
    """The 3-D paths, the markers and their time slider (traces: the paths, one per quad up to
    :data:`~quadfmi.formation.summary.MANY_QUADS` quads, one for all above; the evading stretches;
    last the markers, one trace of every quad, which the slider's frames move)."""
    import plotly.graph_objects as go

    colours = quad_colours(len(flight.quads))
    many = len(flight.quads) > MANY_QUADS
    fig = go.Figure(data=_one_trace_for_all(flight, go) if many else _one_trace_per_quad(flight, go))
    frames = slider_indices(len(flight.time))

    def markers(k: int) -> dict:
        return {"x": _r(flight.positions[k, :, 0]), "y": _r(flight.positions[k, :, 1]),
                "z": _r(flight.positions[k, :, 2])}

    fig.add_trace(go.Scatter3d(**markers(frames[0]), mode="markers", name="quads at the slider's time",
                               text=flight.quads, hoverinfo="text",
                               marker={"color": colours, "size": 3 if many else 5,
                                       "line": {"color": "black", "width": 0 if many else 1}}))
    marker_trace = len(fig.data) - 1
    names = [f"{flight.time[k]:.{DECIMALS}f}" for k in frames]
    fig.frames = [go.Frame(name=name, data=[{"type": "scatter3d", **markers(k)}], traces=[marker_trace]) for name, k in zip(names, frames)]
    fig.update_layout(
        scene={"aspectmode": "manual", "aspectratio": dict(zip("xyz", box_aspect(flight.positions))),
               "camera": {"eye": {"x": 0.9, "y": 0.9, "z": 0.7}},
               "xaxis_title": "x [m]", "yaxis_title": "y [m]", "zaxis_title": "z [m]"},
        sliders=[{"active": 0, "currentvalue": {"prefix": "t = ", "suffix": " s"}, "pad": {"t": 30},
                  "steps": [{"label": f"{float(n):.2f}", "method": "animate", "args": [[n], _ANIMATE]}
                            for n in names]}],
        height=700, showlegend=True, title="Paths (thick: supervisor active); the slider moves the markers")
    return fig


def _radius_lines(fig, flight: Flight) -> None:
    sup = flight.supervision.values()
    for value in sorted({s["d_star"] for s in sup if s["method"] == 0}):
        fig.add_hline(y=value, line_dash="dash", line_color="black", annotation_text=f"d* = {value:g} m")
    for value in sorted({s["d_s"] for s in sup if s["method"] != 0}):
        fig.add_hline(y=value, line_dash="dashdot", line_color="black", annotation_text=f"d_s = {value:g} m")
    fig.add_hline(y=COLLISION_DISTANCE, line_dash="dot", line_color="red",
                  annotation_text=f"collision < {COLLISION_DISTANCE:g} m")


def distances_figure(flight: Flight):
    """Every pair's distance (one trace per pair), or for a large formation the closest pair and
    the closest watched pair (two traces, one if nobody watches), with the radius lines."""
    import plotly.graph_objects as go

    fig = go.Figure()
    pairs, t = pairs_of(flight), _r(flight.time)
    if len(flight.quads) <= MANY_QUADS:
        d = pair_distances(flight.positions, pairs)
        for k, (a, b) in enumerate(pairs):
            fig.add_trace(go.Scatter(x=t, y=_r(d[:, k]), mode="lines",
                                     name=f"d({flight.quads[a]}, {flight.quads[b]})"))
        what = "Distance between every pair"
    else:
        result, by_time = flight.as_result(), flight.summary.get("closest_by_time")

        def recorded(chosen):
            closest = closest_pairs(result, chosen)
            return t, _r(closest["distance"]), ["%s - %s" % closest["pairs"][i] for i in closest["pair"]]

        if by_time is None:
            curves = [("closest pair", *recorded(None))]
        else:                                               # every step's, from the run summary
            curves = [("closest pair", _r(np.asarray(by_time["time"], dtype=float)),
                       _r(np.array(by_time["distance"], dtype=float)),
                       [f"{a} - {b}" for a, b in zip(by_time["a"], by_time["b"])])]
        watched = watched_pairs_of(flight)
        if watched:
            curves.append(("closest watched pair", *recorded(watched)))
        for label, x, y, text in curves:
            fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=label, text=text,
                                     hovertemplate="t = %{x} s: %{y} m, %{text}"))
        what = f"Closest pairs of {len(flight.quads)} quads"
    _radius_lines(fig, flight)
    fig.update_layout(title=what, xaxis_title="t [s]", yaxis_title="distance [m]", yaxis_rangemode="tozero")
    return fig


def activations_figure(flight: Flight):
    """One trace of every supervisor's active intervals (none if no supervisor acted)."""
    import plotly.graph_objects as go

    fig = go.Figure()
    x, y = [], []
    for s in flight.summary.get("supervisors", []):
        for t_on, t_off in s["activations"]:
            x += [t_on, t_off, None]
            y += [s["quad"], s["quad"], None]
    if x:
        fig.add_trace(go.Scatter(x=x, y=y, mode="lines", line={"width": 12, "color": "firebrick"},
                                 name="supervisor active"))
    else:
        fig.add_annotation(text="no supervisor was active", showarrow=False, x=0.5, y=0.5,
                           xref="paper", yref="paper")
    fig.update_layout(title="Supervisors active (collision avoidance)", xaxis_title="t [s]",
                      xaxis_range=[float(flight.time[0]), float(flight.time[-1])], height=300)
    return fig


def error_figure(flight: Flight):
    """Each follower's formation error (one trace each), or their largest and mean (two traces)."""
    import plotly.graph_objects as go

    fig = go.Figure()
    t = _r(flight.time)
    followers = [q for q in range(len(flight.quads)) if not np.isnan(flight.error[:, q]).all()]
    if len(flight.quads) <= MANY_QUADS:
        for q in followers:
            fig.add_trace(go.Scatter(x=t, y=_r(flight.error[:, q]), mode="lines", name=flight.quads[q]))
    elif followers:
        errors = flight.error[:, followers]
        fig.add_trace(go.Scatter(x=t, y=_r(errors.max(axis=1)), mode="lines", name="largest"))
        fig.add_trace(go.Scatter(x=t, y=_r(errors.mean(axis=1)), mode="lines", name="mean"))
    fig.update_layout(title="Formation error: distance to the slot's reference", xaxis_title="t [s]",
                      yaxis_title="error [m]", yaxis_rangemode="tozero")
    return fig


def _table(header: list[str], rows: list[list]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def summary_html(summary: dict, quads: int) -> str:
    """The summary tables: settings, closest pairs, activations, formation error RMS."""
    settings = [[k, form.format(summary[k])] for k, form in SETTINGS.items() if k in summary]
    pairs = sorted(summary.get("pairs", []), key=lambda p: p["min_distance"])
    shown = pairs if quads <= MANY_QUADS else pairs[:TABLE_ROWS]
    pair_rows = [[p["a"], p["b"], f"{p['min_distance']:.3f}", f"{p['t_min']:.3f}",
                  "yes" if p["collision"] else "no"] for p in shown]
    active = [[s["quad"], ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in s["activations"])]
              for s in summary.get("supervisors", []) if s["activations"]]
    errors = sorted(summary.get("formation_error_rms", []), key=lambda e: -(e["rms"] or 0.0))
    errors = errors if quads <= MANY_QUADS else errors[:TABLE_ROWS]
    parts = ["<h2>Summary</h2>", _table(["setting", "value"], settings),
             f"<h3>Closest pairs ({len(shown)} of {len(pairs)})</h3>",
             _table(["a", "b", "min distance [m]", "at t [s]", f"collision (< {COLLISION_DISTANCE:g} m)"], pair_rows),
             f"<h3>Supervisors active ({len(active)})</h3>", _table(["quad", "intervals [s]"], active),
             f"<h3>Formation error RMS ({len(errors)} largest)</h3>",
             _table(["quad", "RMS [m]", "from t [s]"],
                    [[e["quad"], "-" if e["rms"] is None else f"{e['rms']:.4f}", f"{e['from_time']:g}"]
                     for e in errors])]
    return "\n".join(parts)


_STYLE = ("body{font-family:sans-serif;margin:1em 2em}table{border-collapse:collapse;margin-bottom:1em}"
          "td,th{border:1px solid #bbb;padding:2px 8px;text-align:left}")


def _div(name: str, fig, post_script: str | None = None) -> str:
    import plotly.io as pio

    fig.update_layout(template="plotly_white")
    return pio.to_html(fig, full_html=False, include_plotlyjs=False, auto_play=False, div_id=name,
                       config={"displaylogo": False}, default_height=fig.layout.height or 450,
                       post_script=post_script)


def _page(title: str, body: list[str]) -> str:
    from plotly.offline import get_plotlyjs

    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{title}</title>"
            f"<style>{_STYLE}</style>\n<script type=\"text/javascript\">{get_plotlyjs()}</script></head>\n"
            f"<body><h1>{title}</h1>\n" + "\n".join(body) + "\n</body></html>\n")


def deviation_figure(comparison: dict):
    """The deviation against time of a comparison (``compare.json``): one trace per curve, the
    tolerance as a dashed line."""
    import plotly.graph_objects as go

    curves = comparison["curves"]
    fig = go.Figure()
    for label, values in curves.items():
        if label != "time":
            fig.add_trace(go.Scatter(x=curves["time"], y=values, mode="lines", name=label))
    fig.add_hline(y=comparison["tolerance"], line_dash="dash", line_color="red",
                  annotation_text=f"tolerance {comparison['tolerance']:g}")
    fig.update_layout(title="deviation of B from A", xaxis_title="t [s]", yaxis_title="|A - B|", yaxis_type="log")
    return fig


def comparison_html(comparison: dict) -> str:
    """The comparison section: A and B, the deviation table (every common variable, the most
    deviating first), the deviation figure and the runs side by side."""
    rows = [[r["variable"], f"{r['max_abs']:.3e}", f"{r['t_max']:.3f}", f"{r['max_rel']:.3e}",
             "-" if r["first_over"] is None else f"{r['first_over']:.6g}"] for r in comparison["variables"]]
    verdict = (f"{len(comparison['over'])} of {len(rows)} variables over the tolerance "
               f"{comparison['tolerance']:g}" if comparison["over"] else
               f"every variable within the tolerance {comparison['tolerance']:g}")
    return "\n".join([
        "<h2 id=\"comparison\">Comparison</h2>",
        f"<p>A = {html.escape(comparison['a'])}<br>B = {html.escape(comparison['b'])}<br>"
        f"{comparison['points']} common points: {html.escape(verdict)}</p>",
        _div("deviation", deviation_figure(comparison)),
        _table(["variable", "max |A-B|", "at t [s]", "relative", "over from t [s]"], rows),
        "<h3>The runs beside</h3>", "<pre>" + html.escape("\n".join(comparison["beside"])) + "</pre>"])


def report_html(flight: Flight) -> str:
    """The whole page: plotly's JavaScript, the four figures, the summary tables."""
    summary = flight.summary
    system = summary.get("system") or Path(summary.get("ssp", "flight")).stem
    title = html.escape(f"{system} [{summary.get('parameter_set', '')}]: "
                        f"{len(flight.quads)} quads, {flight.time[-1]:g} s")
    figures = {"paths": paths_figure(flight), "distances": distances_figure(flight),
               "activations": activations_figure(flight), "error": error_figure(flight)}
    divs = [_PLAY_BUTTONS] + [_div(name, fig, _PLAY_SCRIPT if name == "paths" else None)
                              for name, fig in figures.items()]
    return _page(title, divs + [summary_html(summary, len(flight.quads))])


def write_report(folder: Path | str, out: Path | str | None = None) -> Path:
    """Write the report of a results folder (default ``<folder>/report.html``); return its path.

    Written beside itself and renamed into place: complete or absent.
    """
    from quadfmi.output import write_file_atomically

    start, stop = time_span(results_file(folder))
    flight = read_flight(folder, np.linspace(start, stop, row_count(folder, REPORT_SAMPLES)))
    return write_file_atomically(Path(out) if out is not None else Path(folder) / "report.html",
                                 report_html(flight))


def write_comparison_report(folder: Path | str) -> Path:
    """Write ``<folder>/report.html`` of a comparison's own folder (its ``compare.json``): the
    comparison section alone."""
    from quadfmi.output import write_file_atomically

    comparison = json.loads((Path(folder) / "compare.json").read_text())
    title = html.escape(f"comparison: {Path(comparison['b']).parent.name} against {Path(comparison['a']).parent.name}")
    return write_file_atomically(Path(folder) / "report.html", _page(title, [comparison_html(comparison)]))
