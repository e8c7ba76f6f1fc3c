"""The run summary's cell grid (``quadfmi/master/native/summary.c``) against every pair.

Above :data:`quadfmi.formation.summary.ALL_PAIRS_QUADS` quads the summary keeps only the pairs a
cell grid finds within reach. It must find every pair whose distance, as computed, is at most
the reach at some row, and no other, each with the minimum and the time every pair's loop finds
(bitwise: the same arithmetic on the same rows).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from quadfmi.master import simulate
from quadfmi.master.accumulator import SummaryAccumulator
from quadfmi.formation.summary import RunSummary, minima_per_quad, summarize
from quadfmi.ssp.formations import generate_formation
from quadfmi.ssp.writer import pack_ssp, write_formation_sources


def accumulate(rows: np.ndarray, reach: float, skin: float = 0.0) -> SummaryAccumulator:
    """An accumulator over ``rows`` (rows x 3 n: x, y, z of each quad), every pair or within ``reach``."""
    n = rows.shape[1] // 3
    acc = SummaryAccumulator(np.arange(3 * n).reshape(n, 3), [], [], [], 0.0, reach=reach, skin=skin)
    acc.update(np.arange(len(rows)) * 1e-3, rows)
    return acc


def assert_grid_is_brute_force(rows: np.ndarray, reach: float, skin: float = 0.0) -> SummaryAccumulator:
    """The grid's pairs are exactly those every pair's loop finds at most ``reach`` apart, with the
    same minima and times; returns the grid's accumulator."""
    brute, grid = accumulate(rows, 0.0), accumulate(rows, reach, skin)
    n = rows.shape[1] // 3
    pairs = np.array(list(itertools.combinations(range(n), 2))).reshape(-1, 2)
    within = brute.pair_min <= reach
    near = grid.near_pairs()
    assert list(zip(near["a"], near["b"])) == [tuple(p) for p in pairs[within]]
    assert near["min_distance"].tolist() == brute.pair_min[within].tolist()
    assert near["t_min"].tolist() == brute.pair_time[within].tolist()
    return grid


@pytest.mark.parametrize("seed, skin", [(1, 0.0), (2, 0.3), (3, 1.0)])
def test_cell_grid_equals_every_pair_on_random_formations(seed, skin):
    """120 quads wandering over a box around the origin (negative coordinates half the time),
    40 rows: the pairs within 2.5 m are those of every pair's loop, minima and times bitwise,
    listed anew every row (no skin) or as the quads move off their listing (skin)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-15.0, 15.0, size=(1, 360)) * np.tile([1.0, 1.0, 0.2], 120)
    rows = start + np.cumsum(rng.normal(scale=0.05, size=(40, 360)), axis=0)
    grid = assert_grid_is_brute_force(rows, reach=2.5, skin=skin)
    assert len(grid.near_pairs()["a"]) > 50
    assert (grid.listings == 40) == (skin == 0.0) and 1 < grid.listings


def test_quads_on_cell_boundaries():
    """A lattice at exactly the reach's spacing (every quad on the boundaries of cells of the
    reach's size, neighbours at the reach as computed, or a rounding off it) over negative and
    positive coordinates, and the same lattice shifted by a half cell."""
    for reach in (3.0, 0.1, 1.5):
        lattice = np.array(list(itertools.product(range(-3, 3), range(-3, 3), range(-1, 2)))) * reach
        for shift in (0.0, 0.5 * reach):
            rows = (lattice + shift).reshape(1, -1)
            assert len(assert_grid_is_brute_force(rows, reach).near_pairs()["a"]) > 100


def test_quads_closing_in_from_beyond_the_listing():
    """Two quads 3.5 m + 1 cm apart, not listed within reach + skin (3 m + 0.5 m), close in by
    0.45 skin each (no listing anew: neither moved half the skin) and then by 0.1 skin each: the
    grid lists anew as they pass half the skin, and finds them 2.96 m apart."""
    reach, skin = 3.0, 0.5
    x = np.array([0.0, 0.45, 0.55]) * skin
    rows = np.column_stack([x, 0 * x, 0 * x, reach + skin + 0.01 - x, 0 * x, 0 * x])
    grid = assert_grid_is_brute_force(rows, reach, skin)
    assert grid.listings == 2 and grid.near_pairs()["min_distance"].tolist() == [pytest.approx(2.96)]


def pair_found(a, b, reach: float) -> bool:
    """Whether the grid keeps the pair of quads at ``a`` and ``b`` (one row)."""
    grid = accumulate(np.array([[*a, *b]], dtype=float), reach)
    return len(grid.near_pairs()["a"]) == 1


def distance(a, b) -> float:
    """The pair's distance as every pair's loop computes it."""
    return float(accumulate(np.array([[*a, *b]], dtype=float), 0.0).pair_min[0])


def test_a_pair_just_inside_reach_is_found_one_just_outside_is_not():
    """At negative coordinates and across the cells' boundary at zero: along x, 3 m and one unit
    in the last place less are inside a 3 m reach, one more is outside; on the diagonal (1, 2, 2),
    exactly 3 m in binary, across zero on every axis, inside, and one unit further on z outside."""
    b = (0.0, -7.0, -1.0)
    on, nearer, further = ((x, -7.0, -1.0) for x in (-3.0, math.nextafter(-3.0, 0.0), math.nextafter(-3.0, -4.0)))
    assert distance(nearer, b) < distance(on, b) == 3.0 < distance(further, b)
    assert pair_found(on, b, reach=3.0) and pair_found(nearer, b, reach=3.0)
    assert not pair_found(further, b, reach=3.0)
    assert not pair_found(on, b, reach=math.nextafter(3.0, 0.0))
    b = (0.5, 1.0, 0.0)
    on, further = (-0.5, -1.0, -2.0), (-0.5, -1.0, math.nextafter(-2.0, -3.0))
    assert distance(on, b) == 3.0 < distance(further, b)
    assert pair_found(on, b, reach=3.0) and not pair_found(further, b, reach=3.0)
    # 3 m + 1e-17 m rounds to 3 m: found, though cells of exactly the reach would hold the two
    # quads two cells apart (-1 and 1)
    assert distance((-1e-17, 0.0, 0.0), (3.0, 0.0, 0.0)) == 3.0
    assert pair_found((-1e-17, 0.0, 0.0), (3.0, 0.0, 0.0), reach=3.0)


def summary_of(rows: np.ndarray, **options) -> dict:
    """:class:`RunSummary`'s result over ``rows`` (x, y, z of quads ``q0``, ``q1``, ...)."""
    n = rows.shape[1] // 3
    columns = [f"q{i}_plant.{axis}" for i in range(n) for axis in "xyz"]
    summary = RunSummary(0.0, 1.0, **options)
    summary.start(columns)
    summary.update(np.arange(len(rows)) * 1e-3, rows)
    return summary.result()


def test_the_summary_above_all_pairs_lists_the_closest_and_each_quads_closest():
    """200 quads: ``pairs`` holds the 20 closest pairs and each quad's closest within reach, as
    every pair's summary has them; ``closest`` is its minimum; ``pair_reach`` counts."""
    rng = np.random.default_rng(7)
    rows = rng.uniform(-12.0, 12.0, size=(1, 600)) + np.cumsum(rng.normal(scale=0.02, size=(30, 600)), axis=0)
    every = summary_of(rows, all_pairs_quads=200)          # 200 quads: still every pair
    grid = summary_of(rows, all_pairs_quads=199, reach=2.0, closest=20)
    by_name = {(p["a"], p["b"]): p for p in every["pairs"]}
    assert all(by_name[(p["a"], p["b"])] == p for p in grid["pairs"])
    ranked = sorted(every["pairs"], key=lambda p: p["min_distance"])
    assert all(p in grid["pairs"] for p in ranked[:20])
    best = ranked[0]
    assert grid["closest"] == {k: best[k] for k in ("a", "b", "min_distance", "t_min")}
    quads = [f"q{i}" for i in range(200)]
    near_quads = {q for q, m in minima_per_quad(quads, every["pairs"]).items() if m["min_distance"] <= 2.0}
    assert 50 < len(near_quads) < 200
    expected = minima_per_quad(quads, every["pairs"])
    got = minima_per_quad(quads, grid["pairs"])
    assert {q: got[q] for q in near_quads} == {q: expected[q] for q in near_quads}
    assert all(got[q]["other"] is None for q in set(quads) - near_quads)
    within = sum(p["min_distance"] <= 2.0 for p in every["pairs"])
    assert grid["pair_reach"] == {"reach": 2.0, "pairs": 19900, "within_reach": within, "colliding":
                                  sum(p["collision"] for p in every["pairs"]), "listed": len(grid["pairs"])}
    assert "closest" not in every and "pair_reach" not in every


def test_the_step_loop_with_the_cell_grid(artefacts, tmp_path):
    """A generated 9-quad grid (2 m apart) co-simulated for 0.3 s with the summary's cell grid in
    the compiled loop: its pairs are summarize()'s over every step within the 3 m reach."""
    formation = generate_formation(9, layout="grid")
    source = write_formation_sources(formation, tmp_path / formation.name)
    archive = pack_ssp(source, artefacts["QuadPlant.fmu"].parent, tmp_path / "grid9.ssp")
    summary = RunSummary(0.0, 0.3, all_pairs_quads=0, reach=3.0)
    result = simulate(archive, parameter_set="example2", stop_time=0.3, observers=[summary])
    expected = [p for p in summarize(result)["pairs"] if p["min_distance"] <= 3.0]
    got = summary.result()
    assert got["pair_reach"]["within_reach"] == len(expected) >= 12
    assert got["pairs"] == expected                  # 9 quads, at most 9 + 100 listed: all of them


def test_no_pair_within_reach():
    """Quads 5 m apart under a 3 m reach: no pair listed, ``closest`` null, the counts say so."""
    rows = (np.arange(70)[:, None] * [5.0, 0.0, 0.0]).reshape(1, -1).repeat(3, axis=0)
    got = summary_of(rows, all_pairs_quads=64)
    assert got["pairs"] == [] and got["closest"] is None
    assert got["pair_reach"] == {"reach": 3.0, "pairs": 2415, "within_reach": 0, "colliding": 0, "listed": 0}
    near = summary_of(rows - np.tile([0.0, 0.0, 0.0] * 69 + [2.01, 0.0, 0.0], (3, 1)), all_pairs_quads=64)
    assert [(p["a"], p["b"]) for p in near["pairs"]] == [("q68", "q69")]
    assert near["closest"]["min_distance"] == pytest.approx(2.99)


def closest_by_brute_force(rows: np.ndarray, reach: float = math.inf):
    """Per row: the smallest distance of every pair (NumPy's norm) and its pair, the first in
    ``itertools.combinations`` order on a tie; ``inf`` and ``(-1, -1)`` beyond ``reach``."""
    n = rows.shape[1] // 3
    pairs = np.array(list(itertools.combinations(range(n), 2)))
    xyz = rows.reshape(len(rows), n, 3)
    d = np.linalg.norm(xyz[:, pairs[:, 0]] - xyz[:, pairs[:, 1]], axis=2)
    k = np.argmin(d, axis=1)
    best = d[np.arange(len(rows)), k]
    none = best > reach
    return np.where(none, np.inf, best), np.where(none, -1, pairs[k, 0]), np.where(none, -1, pairs[k, 1])


@pytest.mark.parametrize("reach", [0.0, 2.5])
def test_the_closest_pair_by_time_is_every_rows_closest_in_buckets(reach):
    """60 quads, 100 rows, room for 8 buckets: after 100 rows the buckets span 16 rows each (1,
    then merged into 2, 4, 8, 16 as they filled), each bucket's distance, pair and time those of
    its closest row (every pair's NumPy norm, bitwise; the earlier row on a tie) whether every
    pair is visited or the cell grid's within reach (beyond it: none). And both ways: a bucket
    whose rows have no pair within reach says so."""
    rng = np.random.default_rng(7)
    start = rng.uniform(-8.0, 8.0, size=(1, 180)) * np.tile([1.0, 1.0, 0.2], 60)
    rows = start + np.cumsum(rng.normal(scale=0.05, size=(100, 180)), axis=0)
    rows[48:64] += np.arange(60).repeat(3) * 50.0          # the fourth bucket's rows: spread apart
    acc = SummaryAccumulator(np.arange(180).reshape(60, 3), [], [], [], 0.0, reach=reach, skin=0.3,
                             closest_buckets=8)
    times = np.arange(100) * 1e-3
    acc.update(times, rows)
    assert acc.closest_rows == 16
    got = acc.closest_by_time()
    distance, a, b = closest_by_brute_force(rows, reach if reach else math.inf)
    assert len(got["distance"]) == 7                      # 6 full buckets of 16 rows and 4 rows
    for k in range(7):
        span = slice(16 * k, min(100, 16 * (k + 1)))
        r = span.start + int(np.argmin(distance[span]))   # the first of the smallest
        assert got["distance"][k] == distance[r]
        assert (got["a"][k], got["b"][k]) == ((a[r], b[r]) if np.isfinite(distance[r]) else (-1, -1))
        assert got["time"][k] == (times[r] if np.isfinite(distance[r]) else times[span.start])
    assert np.isinf(got["distance"][3]) == bool(reach) and np.isfinite(got["distance"][[0, 1, 2, 4, 5, 6]]).all()


def test_the_closest_pair_by_time_takes_the_earlier_of_equal_rows():
    """Two quads at a fixed distance for 12 rows, 4 buckets: each bucket keeps its first row."""
    rows = np.tile([0.0, 0.0, 0.0, 1.5, 0.0, 0.0], (12, 1))
    acc = SummaryAccumulator(np.arange(6).reshape(2, 3), [], [], [], 0.0, closest_buckets=4)
    acc.update(np.arange(12) * 0.5, rows)
    got = acc.closest_by_time()
    assert acc.closest_rows == 4 and got["time"].tolist() == [0.0, 2.0, 4.0]
    assert got["distance"].tolist() == [1.5] * 3 and got["a"].tolist() == [0] * 3 and got["b"].tolist() == [1] * 3


def test_the_summary_names_the_closest_pair_by_time_above_six_quads_only():
    """``closest_by_time`` is in the summary where the views draw it (above ``MANY_QUADS``
    quads), with the quads' names and nulls where no pair was within reach, and not below
    (it would be most of a three-quad run's summary.json)."""
    rng = np.random.default_rng(3)
    seven = rng.uniform(-4.0, 4.0, size=(1, 21)).repeat(12, axis=0)
    assert "closest_by_time" not in summary_of(seven[:, :18])          # six quads
    got = summary_of(seven, closest_buckets=4)["closest_by_time"]
    distance, a, b = closest_by_brute_force(seven)
    assert got["steps"] == 4 and got["time"] == [0.0, 0.004, 0.008]   # equal rows: each bucket's first
    assert got["distance"] == [distance[0]] * 3 and got["a"] == [f"q{a[0]}"] * 3 and got["b"] == [f"q{b[0]}"] * 3
    far = summary_of(np.arange(21.0)[None, :].repeat(3, axis=0) * 10.0, all_pairs_quads=2)["closest_by_time"]
    assert far["distance"] == [None] * 3 and far["a"] == far["b"] == [None] * 3
