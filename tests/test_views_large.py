"""The views of a large formation: the closest pair of every row by a k-d tree, the top view and
the 3-D animation as collections, the report's paths as one trace moved by frames (no FMUs: the
flights are made here)."""

import itertools

import numpy as np
import pytest

from quadfmi.formation.summary import ALL_PAIRS_QUADS, closest_pairs
from quadfmi.views import animate, plots, report
from quadfmi.views.flight import Flight
from quadfmi.ssp.formations import slot_offsets


def flight_of(n: int, rows: int = 21, jitter: float = 0.0, seed: int = 0) -> Flight:
    """``n`` quads on the generated grid's slots (2 m apart) moving in x over 1 s, each position
    jittered by ``jitter`` m (0: the grid's exact ties); the quads 3 and 4 evade over the second half."""
    rng = np.random.default_rng(seed)
    time = np.linspace(0.0, 1.0, rows)
    slots = np.column_stack([np.array(slot_offsets(n, "grid", 2.0)), np.full(n, -5.0)])
    positions = slots[None] + np.array([1.0, 0.0, 0.0]) * time[:, None, None]
    positions = positions + (rng.normal(scale=jitter, size=positions.shape) if jitter else 0.0)
    active = np.zeros((rows, n), dtype=bool)
    active[rows // 2:, [3, 4]] = True
    quads = ["leader"] + [f"follower{k}" for k in range(1, n)]
    return Flight(time, quads, positions, active, np.full((rows, n), np.nan))


@pytest.mark.parametrize("jitter", [0.0, 0.05, 0.7])
def test_the_closest_pair_of_a_large_formation_is_the_one_of_every_pair(jitter):
    """Above ALL_PAIRS_QUADS quads the k-d tree gives, row by row, the pair and the distance that
    the n (n - 1) / 2 distances give: on the exact grid (hundreds of equal distances: the first
    pair in combinations order wins, as argmin) and jittered."""
    result = flight_of(ALL_PAIRS_QUADS + 16, jitter=jitter).as_result()
    quads = [name[: -len("_plant.x")] for name in result.dtype.names if name.endswith("_plant.x")]
    fast = closest_pairs(result)
    every = closest_pairs(result, list(itertools.combinations(quads, 2)))
    assert fast["pairs"] == every["pairs"]
    assert np.array_equal(fast["distance"], every["distance"])             # bitwise: the same arithmetic
    assert np.array_equal(fast["pair"], every["pair"])


def test_the_report_draws_a_large_formation_as_one_path_trace_with_gaps():
    flight = flight_of(200, rows=101)
    n, figure = len(flight.quads), report.paths_figure(flight)
    paths, evading, markers = figure.data
    per_quad = len(paths.x) // n
    assert per_quad - 1 <= report.LARGE_PATH_POINTS // n                 # the samples, and a gap a quad
    xyz = np.column_stack([paths.x, paths.y, paths.z]).reshape(n, per_quad, 3)
    assert np.isnan(xyz[:, -1]).all() and not np.isnan(xyz[:, :-1]).any()
    rows = np.unique(np.linspace(0, len(flight.time) - 1, per_quad - 1).round().astype(int))
    assert xyz[:, :-1] == pytest.approx(flight.positions[rows].transpose(1, 0, 2), abs=1e-4)
    assert np.array_equal(np.asarray(paths.line.color).reshape(n, per_quad), np.repeat(np.arange(n), per_quad)
                          .reshape(n, per_quad))                           # each quad its own colour
    assert sorted(set(np.asarray(evading.line.color).tolist())) == [3, 4]  # only the quads that evaded
    assert len(figure.frames) == report.SLIDER_FRAMES
    last = figure.frames[-1].data[0]
    assert np.column_stack([last.x, last.y, last.z]) == pytest.approx(flight.positions[-1], abs=1e-4)
    assert markers.x == pytest.approx(flight.positions[0, :, 0], abs=1e-4)


def test_the_top_view_of_a_large_formation_is_drawn_as_collections():
    flight = flight_of(300)
    result = flight.as_result()
    names = list(result.dtype.names) + ["leader_reference.x_ref", "leader_reference.y_ref"]
    rows = np.zeros(len(result), dtype=[(name, float) for name in names])
    for name in result.dtype.names:
        rows[name] = result[name]
    figure = plots.top_view(rows, flight.quads, {"follower3": [[0.5, 1.0]], "follower4": [[0.5, 1.0]]})
    try:
        ax = figure.axes[0]
        assert len(ax.get_lines()) == 1                                     # the leader's path alone
        paths, starts, evading = ax.collections
        assert len(paths.get_segments()) == 300
        assert paths.get_segments()[7] == pytest.approx(flight.positions[:, 7, :2])
        assert np.asarray(starts.get_offsets()) == pytest.approx(flight.positions[0, :, :2])
        assert len(evading.get_segments()) == 2 and evading.get_label() == "evading (supervisor active)"
    finally:
        plots.close(figure)


def test_the_3d_animation_of_a_large_formation_moves_collections_not_artists_per_quad():
    small, large = flight_of(48), flight_of(400)
    counts = []
    for flight in (small, large):
        figure, draw = animate._figure(flight, flight, "3d", 20)
        try:
            counts.append(len(figure.axes[0].collections) + len(figure.axes[0].get_lines()))
            draw(len(flight.time) - 1)
            markers = next(c for c in figure.axes[0].collections if hasattr(c, "_offsets3d"))
            assert np.column_stack(markers._offsets3d) == pytest.approx(flight.positions[-1])
        finally:
            plots.close(figure)
    assert counts[0] == counts[1]                                           # as many artists at 400 as at 48
