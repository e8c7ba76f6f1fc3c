"""The figures as matplotlib objects: titles, markers, captions, legend and label placement.

The formation figures are drawn from real co-simulations of the paper's Examples 1 and 2 (the
same horizons as ``tests/test_cosimulation.py``), the stability figures from the analysis of
the paper's gains and the co-simulated one-quad system.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.transforms import Bbox

from quadfmi.views import plots
from quadfmi.master import simulate
from quadfmi.formation.summary import COLLISION_DISTANCE, MANY_QUADS, positions, summarize, watched_pairs
from quadfmi.ssp.reader import read_parameter_set, read_ssp

HORIZONS = {"example1": 6.0, "example2": 12.0}  # s: past the collision / past both evasions


@pytest.fixture(scope="module", params=sorted(HORIZONS))
def run(request, artefacts):
    """``(set name, result, summary, parameters)`` of one example, the summary made as run.py does."""
    archive = artefacts["arrowhead.ssp"]
    set_name = request.param
    system = read_ssp(archive)
    parameters = read_parameter_set(system, set_name)
    result = simulate(system, parameter_set=set_name, stop_time=HORIZONS[set_name])
    summary = {"ssp": str(archive), "parameter_set": set_name, **summarize(result),
               "watched_pairs": [list(p) for p in watched_pairs(system.ssd, parameters)]}
    return set_name, result, summary, parameters


@pytest.fixture(scope="module")
def figures(run):
    set_name, result, summary, parameters = run
    # follower 2's controls asked for: Example 1's supervisor never acts
    drawn = plots.formation_figures(result, summary, parameters, figures_for=["follower2"])
    for figure in drawn.values():
        figure.canvas.draw()
    yield set_name, result, summary, drawn
    for figure in drawn.values():
        plots.close(figure)


def _marker_box(ax, line) -> Bbox:
    """Display-space box of a one-point marker line (its marker size is in points)."""
    x, y = ax.transData.transform((line.get_xdata()[0], line.get_ydata()[0]))
    half = 0.5 * line.get_markersize() * ax.figure.dpi / 72.0
    return Bbox.from_extents(x - half, y - half, x + half, y + half)


def start_markers_under_legend(ax) -> list[str]:
    """The start markers (``gid`` ``"<quad> start"``) that the axes' legend covers."""
    renderer = ax.figure.canvas.get_renderer()
    legend = ax.get_legend().get_window_extent(renderer)
    return [line.get_gid() for line in ax.get_lines()
            if (line.get_gid() or "").endswith(" start") and legend.overlaps(_marker_box(ax, line))]


def _cut_off(figure, box) -> bool:
    return not (figure.bbox.containsx(box.x0) and figure.bbox.containsx(box.x1)
                and figure.bbox.containsy(box.y0) and figure.bbox.containsy(box.y1))


def label_clashes(ax) -> list[str]:
    """What is wrong with the axes' labels: an x or y label overlapping a tick label, or a
    label or the title cut off by the figure edge."""
    figure = ax.figure
    renderer = figure.canvas.get_renderer()
    clashes = []
    if ax.get_title() and _cut_off(figure, ax.title.get_window_extent(renderer)):
        clashes.append(f"title {ax.get_title()!r} cut off by the figure edge")
    for axis, ticks in ((ax.xaxis, ax.get_xticklabels()), (ax.yaxis, ax.get_yticklabels())):
        label = axis.label
        if not label.get_visible() or not label.get_text():
            continue
        box = label.get_window_extent(renderer)
        clashes += [f"{label.get_text()!r} overlaps tick {tick.get_text()!r}" for tick in ticks
                    if tick.get_visible() and tick.get_text() and box.overlaps(tick.get_window_extent(renderer))]
        if _cut_off(figure, box):
            clashes.append(f"{label.get_text()!r} cut off by the figure edge")
    return clashes


def _collision_markers(ax):
    return [line for line in ax.get_lines() if line.get_marker() == plots.COLLISION_MARKER]


# ------------------------------------------------------------------------------------ formation

def test_titles_name_the_system_and_the_parameter_set(figures, run):
    set_name, result, summary, drawn = figures
    assert set(drawn) == {"top_view.png", "distances.png", "controls_follower2.png"}
    for name, figure in drawn.items():
        assert figure.axes[0].get_title().startswith(f"arrowhead [{set_name}]: "), name
    _, _, _, parameters = run
    named = plots.formation_figures(result, summary, parameters, system="my system", parameter_set="my set",
                                    figures_for=["follower2"])
    try:
        for name, figure in named.items():
            assert figure.axes[0].get_title().startswith("my system [my set]: "), name
    finally:
        for figure in named.values():
            plots.close(figure)


def test_controls_are_drawn_for_the_quads_whose_supervisor_acted_and_those_asked_for(run):
    set_name, result, summary, parameters = run
    left_out: dict = {}
    drawn = plots.formation_figures(result, summary, parameters, left_out=left_out)
    try:
        acted = {s["quad"] for s in summary["supervisors"] if s["activations"]}
        assert acted == (set() if set_name == "example1" else {"follower2"})
        assert {n for n in drawn if n.startswith("controls_")} == {f"controls_{q}.png" for q in acted}
        assert left_out == {}
    finally:
        for figure in drawn.values():
            plots.close(figure)
    # a run that recorded no controls: the figure is left out, naming what it lacks
    positions_only = result[[n for n in result.dtype.names if "_supervisor." not in n]]
    drawn = plots.formation_figures(positions_only, summary, parameters, figures_for=["leader"], left_out=left_out)
    try:
        assert "controls_leader.png" not in drawn and "top_view.png" in drawn
        assert left_out["controls_leader.png"] == [f"leader_supervisor.{v}" for v in ("Ub", "Mx", "My", "Mz")]
    finally:
        for figure in drawn.values():
            plots.close(figure)


def test_collision_point_is_marked_only_where_a_pair_collided(figures):
    """Example 1: the followers' closest approach, found here from the positions, is marked in the
    top view midway between them and in the distance plot at (t_min, d_min). Example 2: none."""
    set_name, result, summary, drawn = figures
    d = np.linalg.norm(positions(result, "follower1") - positions(result, "follower2"), axis=1)
    i = int(np.argmin(d))
    top, dist = drawn["top_view.png"].axes[0], drawn["distances.png"].axes[0]
    if set_name == "example2":
        assert d[i] > COLLISION_DISTANCE
        assert _collision_markers(top) == [] and _collision_markers(dist) == []
        return
    assert d[i] < COLLISION_DISTANCE
    (marker,) = _collision_markers(top)
    midpoint = 0.5 * (positions(result, "follower1")[i] + positions(result, "follower2")[i])
    assert (marker.get_xdata()[0], marker.get_ydata()[0]) == pytest.approx(tuple(midpoint[:2]), abs=1e-12)
    (marker,) = _collision_markers(dist)
    assert (marker.get_xdata()[0], marker.get_ydata()[0]) == pytest.approx((result["time"][i], d[i]), abs=1e-12)
    assert f"{d[i]:.3f} m" in marker.get_label()


def test_active_captions_and_highlights_appear_only_when_a_supervisor_was_active(figures):
    set_name, result, summary, drawn = figures
    activations = next(s for s in summary["supervisors"] if s["quad"] == "follower2")["activations"]
    top = drawn["top_view.png"].axes[0]
    thick = [line.get_label() for line in top.get_lines() if line.get_linewidth() == plots.ACTIVE_LINEWIDTH]
    controls = drawn["controls_follower2.png"].axes
    grey = [[p for p in ax.patches if p.get_facecolor()[:3] == pytest.approx(to_rgb(plots.ACTIVE_GREY))] for ax in controls]
    if set_name == "example1":
        assert activations == []
        assert "thick" not in top.get_title() and thick == []
        assert "grey" not in controls[0].get_title() and all(g == [] for g in grey)
    else:
        assert len(activations) == 2
        assert "(thick: collision avoidance active)" in top.get_title() and thick == ["follower2 evading"]
        assert "grey: collision avoidance active" in controls[0].get_title()
        assert all(len(g) == len(activations) for g in grey)


def test_d_star_line_says_when_the_supervisor_is_off(figures):
    set_name, _, _, drawn = figures
    labels = [line.get_label() for line in drawn["distances.png"].axes[0].get_lines()]
    expected = "d* = 1.5 m (supervisor off)" if set_name == "example1" else "d* = 1.5 m"
    assert expected in labels


def test_no_legend_covers_a_start_marker_or_any_data(figures):
    """Every legend lies outside its axes; in particular none covers a quad's start marker."""
    _, _, _, drawn = figures
    renderer = drawn["top_view.png"].canvas.get_renderer()
    top = drawn["top_view.png"].axes[0]
    starts = [line.get_gid() for line in top.get_lines() if (line.get_gid() or "").endswith(" start")]
    assert starts == ["leader start", "follower1 start", "follower2 start"]
    assert start_markers_under_legend(top) == []
    for name, figure in drawn.items():
        for ax in figure.axes:
            if ax.get_legend() is not None:
                legend = ax.get_legend().get_window_extent(renderer)
                assert not legend.overlaps(ax.get_window_extent(renderer)), name


def test_the_start_marker_check_sees_a_covering_legend(run):
    """The other direction: a legend placed on the leader's start marker is found."""
    _, result, _, _ = run
    figure = plots.top_view(result, ["leader", "follower1", "follower2"], {})
    ax = figure.axes[0]
    figure.canvas.draw()
    leader = next(line for line in ax.get_lines() if line.get_gid() == "leader start")
    at = ax.transAxes.inverted().transform(ax.transData.transform((leader.get_xdata()[0], leader.get_ydata()[0])))
    ax.legend(loc="center", bbox_to_anchor=tuple(at), bbox_transform=ax.transAxes)
    figure.canvas.draw()
    try:
        assert "leader start" in start_markers_under_legend(ax)
    finally:
        plots.close(figure)


def test_axis_labels_clear_their_ticks_and_the_figure_edge(figures):
    """The Mz label (and every other) overlaps none of its tick labels; no label or title is cut off."""
    _, _, _, drawn = figures
    for name, figure in drawn.items():
        for ax in figure.axes:
            assert label_clashes(ax) == [], name


def test_the_label_check_sees_a_label_on_its_ticks_and_a_title_off_the_edge(run):
    _, result, _, _ = run
    figure = plots.controls(result, "follower2", [])
    ax = figure.axes[-1]
    assert ax.get_ylabel() == "Mz [N m]"
    ax.yaxis.set_label_coords(-0.03, 0.5)  # onto the tick labels, left of the spine
    ax.set_title("a title much too long for this figure, running off its right edge " * 2)
    figure.canvas.draw()
    try:
        clashes = label_clashes(ax)
        assert any("overlaps tick" in c for c in clashes)
        assert any(c.startswith("title") and c.endswith("cut off by the figure edge") for c in clashes)
    finally:
        plots.close(figure)


# ------------------------------------------------------------------------------------ stability

@pytest.fixture(scope="module")
def stability_figures(artefacts):
    """The figures of ``quadfmi stability`` for the paper's gains, with the co-simulation checks."""
    from quadfmi.analysis import cosim
    from quadfmi.analysis.report import analyse, stability_figures

    result = analyse(roa_directions=0)
    responses = cosim.compare_linear_and_cosimulation(artefacts)
    responses["step_runs"] = cosim.step_runs(artefacts, None, None, result["sampled"]["largest_stable_step"])
    drawn = stability_figures(result, responses=responses, label="paper's gains")
    for figure in drawn.values():
        figure.canvas.draw()
    yield responses, drawn
    for figure in drawn.values():
        plots.close(figure)


def test_stability_figures_label_every_axis_with_its_unit(stability_figures):
    _, drawn = stability_figures
    assert set(drawn) == {"poles.png", "spectral_radius.png", "linear_vs_cosim.png", "step_runs.png"}
    for name, figure in drawn.items():
        assert figure.axes[0].get_title().split("\n")[0] == "paper's gains", name
        for ax in figure.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                if label:
                    assert label.endswith("]") and "[" in label, (name, label)
            assert label_clashes(ax) == [], name
    assert [ax.get_ylabel() for ax in drawn["step_runs.png"].axes] == [
        "max |position - reference| [m]", "max |Euler angle| [rad]"]


def test_step_runs_figure_plots_the_position_and_angle_deviations(stability_figures):
    """The step-response panels show, per run, the largest position deviation in m and the largest
    Euler angle in rad of the co-simulated plant, recomputed here from the run's state arrays."""
    responses, drawn = stability_figures
    position_ax, angle_ax = drawn["step_runs.png"].axes
    for ax, rows in ((position_ax, slice(0, 3)), (angle_ax, slice(6, 9))):
        cosim_lines = [line for line in ax.get_lines() if line.get_label().startswith("co-sim")]
        assert len(cosim_lines) == len(responses["step_runs"])
        for line, run in zip(cosim_lines, responses["step_runs"]):
            np.testing.assert_array_equal(line.get_ydata(), np.abs(run["cosim_states"][rows]).max(axis=0))
    # the bounded run ends below its start in m, the diverging one far above
    bounded, diverged = (line.get_ydata() for line in position_ax.get_lines() if line.get_label().startswith("co-sim"))
    assert bounded[-1] < bounded[0] and diverged[-1] > 10 * diverged[0]


# ------------------------------------------------------------------------------ many quads, colours

def grid_flight(n: int, collisions: int = 0):
    """A flight of ``n`` quads on a grid moving in x over 1 s; the first ``collisions`` pairs of
    neighbours in a row meet (their closest approach 0.01 m at t = 0.5 s): as summary.json lists them."""
    from quadfmi.views.flight import Flight

    time = np.linspace(0.0, 1.0, 11)
    quads = ["leader"] + [f"follower{k}" for k in range(1, n)]
    start = np.array([[2.0 * (k % 8), 2.0 * (k // 8), 1.0] for k in range(n)])
    positions = start[None] + np.array([1.0, 0.0, 0.0]) * time[:, None, None]
    pairs = [{"a": quads[2 * k], "b": quads[2 * k + 1], "min_distance": 0.01, "t_min": 0.5, "collision": True}
             for k in range(collisions)]
    return Flight(time, quads, positions, np.zeros((len(time), n), dtype=bool), np.full((len(time), n), np.nan)), pairs


def with_leader_path(flight) -> np.ndarray:
    result = flight.as_result()
    names = list(result.dtype.names) + [f"{flight.quads[0]}_reference.{a}_ref" for a in ("x", "y")]
    out = np.empty(len(result), dtype=[(n, np.float64) for n in names])
    for name in result.dtype.names:
        out[name] = result[name]
    out[f"{flight.quads[0]}_reference.x_ref"], out[f"{flight.quads[0]}_reference.y_ref"] = result["leader_plant.x"], 0.0
    return out


def test_the_top_view_legend_of_48_quads_with_collisions_fits_the_figure():
    """It was cut off at the left ("ader path"): one line per collision outgrew the figure."""
    flight, pairs = grid_flight(48, collisions=8)
    figure = plots.top_view(with_leader_path(flight), flight.quads, {}, collisions=pairs)
    try:
        figure.canvas.draw()
        legend = figure.axes[0].get_legend()
        assert not _cut_off(figure, legend.get_window_extent(figure.canvas.get_renderer()))
        assert [t.get_text() for t in legend.get_texts()] == ["leader path", "8 collisions (each pair's closest approach)"]
    finally:
        plots.close(figure)


def test_the_cut_off_check_sees_a_legend_past_the_left_edge(run):
    _, result, _, _ = run
    figure = plots.top_view(result, ["leader", "follower1", "follower2"], {})
    ax = figure.axes[0]
    figure.set_layout_engine("none")                                # no layout making room for it
    ax.legend(loc="upper right", bbox_to_anchor=(0.0, -0.1))       # its right end at the axes' left
    figure.canvas.draw()
    try:
        assert _cut_off(figure, ax.get_legend().get_window_extent(figure.canvas.get_renderer()))
    finally:
        plots.close(figure)


@pytest.mark.parametrize("n", [3, 6, 7, 48])
def test_each_quad_has_one_colour_in_the_figures_the_report_and_the_animation(n):
    from matplotlib.colors import to_hex

    from quadfmi.views import animate, report
    from quadfmi.views.flight import quad_colours

    flight, _ = grid_flight(n)
    figure = plots.top_view(with_leader_path(flight), flight.quads, {})
    if n <= MANY_QUADS:     # a start marker per quad, a path trace per quad
        starts = {line.get_gid(): to_hex(line.get_color()) for line in figure.axes[0].get_lines() if line.get_gid()}
        in_png = [starts[f"{quad} start"] for quad in flight.quads]
        in_report = [trace.line.color for trace in report.paths_figure(flight).data[:n]]
    else:                   # one scatter of the start markers, one path trace coloured by quad index
        starts = next(c for c in figure.axes[0].collections if c.get_gid() == "starts")
        in_png = [to_hex(c) for c in starts.get_facecolors()]
        line = report.paths_figure(flight).data[0].line
        scale = dict((round(v * (n - 1)), c) for v, c in line.colorscale)
        in_report = [scale[q] for q in dict.fromkeys(np.asarray(line.color).tolist())]
    plots.close(figure)
    video, _ = animate._figure(flight, flight, "top", 20)
    markers = next(c for c in video.axes[0].collections if c.get_offsets().shape == (n, 2) and len(c.get_facecolors()) == n)
    in_video = [to_hex(c) for c in markers.get_facecolors()]
    plots.close(video)
    assert in_png == in_report == in_video == quad_colours(n)
    assert len(set(in_png)) == n                                    # and no two quads share one
