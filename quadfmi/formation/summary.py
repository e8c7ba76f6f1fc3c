"""What a formation run measured: pair distances, supervisor activity, formation error.

Computed on the fly, over every communication step, as the master steps (:class:`RunSummary`),
or from a result recorded at every step (:func:`summarize`); plus the small readers of a
result that the figures share (:func:`quad_names`, :func:`positions`, :func:`active_intervals`,
:func:`watched_pairs`).

:class:`RunSummary` is an observer for :func:`quadfmi.master.simulate` (``observers=[...]``,
:mod:`quadfmi.master.observers`): it sees every step's outputs, whatever the run records, and keeps
only running minima, the supervisors' switching times and sums of squares, so its memory does not
grow with the run.

* ``pairs``: the minimum distance of every pair of quads and its time (first time reached),
  with a collision flag (below ``collision_distance``);
* ``supervisors``: for every quad with a supervisor, the intervals ``[t_on, t_off]`` during
  which its ``active`` output was true (``t_off`` is the stop time if still active);
* ``formation_error_rms``: per follower, the RMS distance between its position and its slot's
  reference over the last ``1 - settle_fraction`` of the run. A row at ``t`` holds the plant's
  state at ``t`` but the reference sampled at the previous point (the controllers hold their
  outputs over a step), so each state is paired with the reference of the next row. The squares
  are summed row by row in C with Neumaier's compensated sum, so the result does not depend on
  how the master chunks the run (its chunks grow with the wall time they take).

:class:`RunSummary` runs inside the compiled step loop: it sets the master's compiled observer
(``quadfmi/master/native/summary.c``, over ctypes in :mod:`quadfmi.master.accumulator`) to the
formation's columns: the quads' positions as points, the supervisors' ``active`` outputs as
flags, the followers' positions tracked against their references. Up to :data:`ALL_PAIRS_QUADS` quads every pair is
visited at every step, at a few nanoseconds a pair, and ``pairs`` lists every pair, its minimum
bitwise the one :func:`summarize` finds in a result recorded at every step. Above, a cell grid
finds the pairs within :data:`PAIR_REACH` of each other at each step (O(n) a step, not
O(n^2)), and ``pairs`` lists the :data:`CLOSEST_PAIRS` closest of them and each quad's closest
pair (what :func:`minima_per_quad` needs), their minima still bitwise those of every step;
``closest`` names the closest pair and ``pair_reach`` says how many pairs came within reach.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from quadfmi.master.accumulator import SummaryAccumulator

#: Pairs of quads closer than this are reported as colliding (m).
COLLISION_DISTANCE = 0.1
#: Above this many quads the figures, the report and the animation show the closest pairs, not every pair.
MANY_QUADS = 6
#: Up to this many quads the summary keeps every pair; above, the pairs within :data:`PAIR_REACH`
#: (docs/ssp-and-master.md#the-run-summary-of-a-large-formation: every pair costs about 1 % of
#: the step loop up to here, and summary.json stays small).
ALL_PAIRS_QUADS = 64
#: Pairs closer than this at some step are kept above :data:`ALL_PAIRS_QUADS` quads (m): twice the
#: supervisors' default activation distance d* (1.5 m), and more than the generated formations'
#: default slot spacing (2 m), so that each quad's neighbours in its formation are kept.
PAIR_REACH = 3.0
#: The cell grid lists the pairs within :data:`PAIR_REACH` + this (m), and the steps visit only
#: those until a quad has moved half of it (``native/near.h``): at 5 m/s a listing each 0.1 s.
PAIR_SKIN = 1.0
#: The closest pairs listed above :data:`ALL_PAIRS_QUADS` quads (besides each quad's closest pair).
CLOSEST_PAIRS = 100
#: Buckets of the closest pair by time (``closest_by_time`` of summary.json): the smallest of
#: consecutive steps' closest pairs, the steps of each two buckets merged once they are full
#: (a figure's width in pixels holds about a thousand).
CLOSEST_BUCKETS = 1024


class RunSummary:
    """Minimum pair distances, supervisor activity and formation error, accumulated in C.

    Once started, its :attr:`compiled` part is fed every step's row by the master's compiled step
    loop (:class:`quadfmi.master.accumulator.SummaryAccumulator`); :meth:`update` feeds it rows
    from elsewhere (any chunking gives the same result, bitwise). :meth:`finish` keeps the
    result and lets the accumulator go.

    Parameters
    ----------
    start_time, stop_time : float
        The run's time span (the formation error counts from
        ``start_time + settle_fraction (stop_time - start_time)``).
    settle_fraction : float
        Fraction of the run left out of the formation error (the formation settling).
    collision_distance : float
        Distance below which a pair is flagged as colliding (m).
    all_pairs_quads : int
        Up to this many quads every pair is kept; above, those within ``reach``.
    reach : float
        Pairs closer than this at some step are kept above ``all_pairs_quads`` quads (m).
    skin : float
        The margin of the cell grid's listings (m, :class:`~quadfmi.master.accumulator.SummaryAccumulator`).
    closest : int
        The closest pairs listed above ``all_pairs_quads`` quads.
    closest_buckets : int
        Buckets of the closest pair by time (``closest_by_time``; an even number), kept above
        :data:`MANY_QUADS` quads (where the figures and the report show the closest pair).
    """

    def __init__(self, start_time: float, stop_time: float, settle_fraction: float = 0.5,
                 collision_distance: float = COLLISION_DISTANCE, all_pairs_quads: int = ALL_PAIRS_QUADS,
                 reach: float = PAIR_REACH, skin: float = PAIR_SKIN, closest: int = CLOSEST_PAIRS,
                 closest_buckets: int = CLOSEST_BUCKETS):
        if not (reach > 0.0 and math.isfinite(reach) and skin >= 0.0 and math.isfinite(skin)):
            raise ValueError(f"the summary's reach must be a positive distance and its skin one >= 0, "
                             f"got {reach} and {skin}")
        self.settle_time = start_time + settle_fraction * (stop_time - start_time)
        self.collision_distance = collision_distance
        self.all_pairs_quads, self.reach, self.skin, self.closest = all_pairs_quads, reach, skin, closest
        self.closest_buckets = closest_buckets
        self.accumulator = self.compiled = self._kept = None

    def start(self, columns: list[str]) -> None:
        """Find the quads (components ``<quad>_plant`` with a position), supervisors, references."""
        index = {name: i for i, name in enumerate(columns)}
        self.quads = [name[: -len("_plant.x")] for name in columns if name.endswith("_plant.x")]
        position = {q: [index[f"{q}_plant.{axis}"] for axis in "xyz"] for q in self.quads}
        self._supervised = [q for q in self.quads if f"{q}_supervisor.active" in index]
        self._followers = [q for q in self.quads[1:] if f"{q}_reference.x_ref" in index]
        self.accumulator = SummaryAccumulator(
            position=[position[q] for q in self.quads],
            flags=[index[f"{q}_supervisor.active"] for q in self._supervised],
            tracked=[position[q] for q in self._followers],
            target=[[index[f"{q}_reference.{axis}_ref"] for axis in "xyz"] for q in self._followers],
            settle_time=self.settle_time, reach=0.0 if len(self.quads) <= self.all_pairs_quads else self.reach,
            skin=self.skin, closest_buckets=self.closest_buckets if len(self.quads) > MANY_QUADS else 0)
        self.compiled = self.accumulator.compiled
        self._intervals = {q: [] for q in self._supervised}

    def update(self, time: np.ndarray, values: np.ndarray) -> None:
        """Account for the rows ``values`` (rows x columns) at ``time``."""
        self.accumulator.update(time, values)

    def finish(self) -> None:
        """The run is over: keep :meth:`result` and let the accumulator go (the memory of its
        cell grid)."""
        self._kept = self.result()
        self.accumulator = self.compiled = None

    def _switches(self) -> None:
        """Take the supervisors' switches from the accumulator into the intervals."""
        for q, t, on in self.accumulator.drain():
            intervals = self._intervals[self._supervised[q]]
            if on:
                intervals.append([t, None])
            else:
                intervals[-1][1] = t

    def result(self) -> dict:
        """``{"pairs": [...], "supervisors": [...], "formation_error_rms": [...]}``, and above
        :data:`MANY_QUADS` quads ``"closest_by_time"`` (:meth:`closest_by_time`)."""
        if self.accumulator is None:
            return self._kept
        self._switches()
        acc = self.accumulator
        if acc.reach == 0.0:
            pairs = [{"a": a, "b": b, "min_distance": float(d), "t_min": float(t),
                      "collision": bool(d < self.collision_distance)}
                     for (a, b), d, t in zip(itertools.combinations(self.quads, 2), acc.pair_min, acc.pair_time)]
            near = {}
        else:
            pairs, near = self._near_pairs()
        end = acc.last_time
        supervisors = [{"quad": q, "activations": [[on, end if off is None else off]
                                                   for on, off in self._intervals[q]]}
                       for q in self._supervised]
        errors = [{"quad": q, "rms": math.sqrt((acc.sum[f] + acc.compensation[f]) / acc.count[f])
                   if acc.count[f] else math.nan,
                   "from_time": float(acc.from_time[f]) if acc.count[f] else None}
                  for f, q in enumerate(self._followers)]
        by_time = {"closest_by_time": self.closest_by_time()} if len(self.quads) > MANY_QUADS else {}
        return {"pairs": pairs, **near, "supervisors": supervisors, "formation_error_rms": errors, **by_time}

    def closest_by_time(self) -> dict:
        """The closest pair against time: ``steps`` (per bucket, the steps it spans; the last may
        hold fewer), and per bucket ``time``, ``distance``, ``a`` and ``b`` of its step with the
        closest pair (every pair up to :attr:`all_pairs_quads` quads, those within :attr:`reach`
        above; ``distance``, ``a`` and ``b`` None where none was within it, ``time`` that of the
        bucket's first step)."""
        acc = self.accumulator
        got = acc.closest_by_time()
        found = np.isfinite(got["distance"])
        return {"steps": acc.closest_rows, "time": got["time"].tolist(),
                "distance": [float(d) if f else None for d, f in zip(got["distance"], found)],
                "a": [self.quads[a] if f else None for a, f in zip(got["a"], found)],
                "b": [self.quads[b] if f else None for b, f in zip(got["b"], found)]}

    def _near_pairs(self) -> tuple[list[dict], dict]:
        """The pairs listed above :attr:`all_pairs_quads` quads (the :attr:`closest` closest
        within reach and each quad's closest, in combinations order), and ``closest`` and
        ``pair_reach``."""
        near = self.accumulator.near_pairs()
        a, b, distance = near["a"], near["b"], near["min_distance"]
        keep = np.zeros(len(distance), dtype=bool)
        keep[np.argsort(distance, kind="stable")[:self.closest]] = True   # ties: combinations order
        quad, entry = np.concatenate([a, b]), np.tile(np.arange(len(distance)), 2)
        order = np.lexsort((entry, distance[entry], quad))     # per quad its closest, the first of a tie
        first = np.ones(len(order), dtype=bool)
        first[1:] = quad[order][1:] != quad[order][:-1]
        keep[entry[order[first]]] = True
        pairs = [{"a": self.quads[a[e]], "b": self.quads[b[e]], "min_distance": float(distance[e]),
                  "t_min": float(near["t_min"][e]), "collision": bool(distance[e] < self.collision_distance)}
                 for e in np.flatnonzero(keep)]
        closest = min(pairs, key=lambda p: p["min_distance"]) if pairs else None
        n = len(self.quads)
        return pairs, {"closest": closest and {k: closest[k] for k in ("a", "b", "min_distance", "t_min")},
                       "pair_reach": {"reach": self.reach, "pairs": n * (n - 1) // 2, "within_reach": len(distance),
                                      "colliding": int(np.sum(distance < self.collision_distance)),
                                      "listed": len(pairs)}}


def quad_names(result: np.ndarray) -> list[str]:
    """Quads in the result, in order: every component ``<quad>_plant`` with a position output."""
    return [name[: -len("_plant.x")] for name in result.dtype.names if name.endswith("_plant.x")]


def positions(result: np.ndarray, quad: str) -> np.ndarray:
    return np.column_stack([result[f"{quad}_plant.{axis}"] for axis in "xyz"])


def active_intervals(time: np.ndarray, active: np.ndarray) -> list[list[float]]:
    """``[[t_on, t_off], ...]`` of the stretches where ``active`` is true (``t_off`` = end if still on)."""
    active = np.asarray(active, dtype=bool)
    edges = np.flatnonzero(np.diff(active.astype(np.int8)))
    starts = list(edges[active[edges + 1]] + 1)
    ends = list(edges[~active[edges + 1]] + 1)
    if active[0]:
        starts.insert(0, 0)
    intervals = []
    for i, s in enumerate(starts):
        e = ends[i] if i < len(ends) else None
        intervals.append([float(time[s]), float(time[e]) if e is not None else float(time[-1])])
    return intervals


def watched_pairs(ssd, parameters: dict) -> list[tuple[str, str]]:
    """``(quad, neighbour)`` for every enabled neighbour slot of a supervisor (enabled or not).

    ``ssd`` is the system as :func:`quadfmi.ssp.reader.read_system` reads it.
    """
    # a radio between them (``ssp/*-radio``): the plant's x into the radio's slot input, the held
    # copy ``<slot>_x_held`` out of it into the supervisor's slot
    heard = {(c.endElement, c.endConnector): c.startElement for c in ssd.system.connections
             if c.endElement.endswith("_radio") and c.startConnector == "x"}
    pairs = []
    for c in ssd.system.connections:
        if not (c.endElement.endswith("_supervisor") and c.endConnector.endswith("_x")):
            continue
        slot = c.endConnector[: -len("_x")]
        source = c.startElement if c.startConnector == "x" else \
            heard.get((c.startElement, f"{slot}_x")) if c.startConnector == f"{slot}_x_held" else None
        sup = c.endElement
        if source is not None and parameters.get(f"{sup}.{slot}_enabled", True):
            pairs.append((sup[: -len("_supervisor")], source[: -len("_plant")]))
    return pairs


def unwatched_close_pairs(pairs, watched, parameters: dict) -> list[dict]:
    """The pairs that came closer than d* with no enabled supervisor watching either way.

    Parameters
    ----------
    pairs : sequence of dict
        ``{"a", "b", "min_distance", "t_min", ...}`` per pair of quads (:class:`RunSummary`).
    watched : sequence of (str, str)
        :func:`watched_pairs`: ``(quad, neighbour)`` of every enabled neighbour slot.
    parameters : dict
        The values the run applied, ``{"component.variable": value}``: a pair's d* is the larger
        ``d_star`` of its two quads' supervisors (a quad without one has none), a supervisor
        with ``enabled`` false watches nothing.

    Returns
    -------
    list of dict
        ``{"a", "b", "min_distance", "t_min", "d_star"}``, in the order of ``pairs``.
    """
    enabled = {frozenset(pair) for pair in watched if parameters.get(f"{pair[0]}_supervisor.enabled", True)}
    out = []
    for p in pairs:
        d_star = max((float(parameters[f"{q}_supervisor.d_star"]) for q in (p["a"], p["b"])
                      if f"{q}_supervisor.d_star" in parameters), default=0.0)
        if p["min_distance"] < d_star and frozenset((p["a"], p["b"])) not in enabled:
            out.append({"a": p["a"], "b": p["b"], "min_distance": p["min_distance"], "t_min": p["t_min"],
                        "d_star": d_star})
    return out


def summarize(result: np.ndarray, settle_fraction: float = 0.5) -> dict:
    """Minimum pair distances, supervisor activity and formation error of a co-simulation result.

    ``result`` must be recorded at every communication step (the default of
    :func:`quadfmi.master.simulate`): the formation error pairs each state with the reference
    recorded one row later.
    """
    time = result["time"]
    quads = quad_names(result)
    pairs = []
    for a, b in itertools.combinations(quads, 2):
        distance = np.linalg.norm(positions(result, a) - positions(result, b), axis=1)
        i = int(np.argmin(distance))
        pairs.append({"a": a, "b": b, "min_distance": float(distance[i]), "t_min": float(time[i]),
                      "collision": bool(distance[i] < COLLISION_DISTANCE)})
    supervisors = [{"quad": q, "activations": active_intervals(time, result[f"{q}_supervisor.active"])}
                   for q in quads if f"{q}_supervisor.active" in result.dtype.names]
    # A row at t holds the FMU outputs at communication point t: the plant's state at t, but the
    # reference sampled at the previous point (the controllers hold their outputs over a step).
    # So the reference for the state of row i is found in row i + 1.
    settled = (time >= time[0] + settle_fraction * (time[-1] - time[0]))[:-1]
    errors = []
    for q in quads[1:]:
        reference = np.column_stack([result[f"{q}_reference.{axis}_ref"] for axis in "xyz"])[1:]
        e = np.linalg.norm(positions(result, q)[:-1] - reference, axis=1)[settled]
        errors.append({"quad": q, "rms": float(np.sqrt(np.mean(e ** 2))), "from_time": float(time[:-1][settled][0])})
    return {"pairs": pairs, "supervisors": supervisors, "formation_error_rms": errors}


def closest_pairs(result: np.ndarray, pairs=None, block_values: int = 1 << 17) -> dict:
    """Row by row, the smallest distance over ``pairs`` of quads and which pair it is.

    Parameters
    ----------
    result : numpy.ndarray
        Rows with ``time`` and every quad's ``<quad>_plant.x/y/z`` (a result, a memory-mapped
        ``results.npy`` or a decimated copy: read ``block_values`` pair distances at a time).
    pairs : sequence of (str, str), optional
        The pairs to look at (default: every pair of quads; above :data:`ALL_PAIRS_QUADS`
        quads found by a k-d tree a row, the same pair and distance).

    Returns
    -------
    dict
        ``time``, ``distance`` (the smallest per row), ``pair`` (per row, its index into
        ``pairs``) and ``pairs`` (the list of ``(a, b)`` looked at).
    """
    quads = quad_names(result)
    if pairs is None and len(quads) > ALL_PAIRS_QUADS:
        return _closest_of_every_pair(result, quads)
    pairs = list(itertools.combinations(quads, 2)) if pairs is None else [tuple(p) for p in pairs]
    index = {q: i for i, q in enumerate(quads)}
    a = np.array([index[p[0]] for p in pairs], dtype=np.intp)
    b = np.array([index[p[1]] for p in pairs], dtype=np.intp)
    n = len(result)
    distance, which = np.empty(n), np.empty(n, dtype=np.intp)
    step = max(1, block_values // max(1, len(pairs)))
    for r in range(0, n, step):
        block = result[r:r + step]
        xyz = np.stack([positions(block, q) for q in quads], axis=1)      # rows x quads x 3
        d = np.linalg.norm(xyz[:, a] - xyz[:, b], axis=2) if len(pairs) else np.full((len(block), 1), np.inf)
        which[r:r + step] = np.argmin(d, axis=1)
        distance[r:r + step] = d[np.arange(len(block)), which[r:r + step]]
    return {"time": np.asarray(result["time"], dtype=float), "distance": distance, "pair": which, "pairs": pairs}


def _closest_of_every_pair(result: np.ndarray, quads: list[str], block_rows: int = 256) -> dict:
    """:func:`closest_pairs` over every pair of a large formation, a k-d tree a row (O(n log n),
    not the n (n - 1) / 2 distances): the pairs within a bound of the smallest distance (up to a
    relative 1e-9) are measured as the all-pairs arithmetic does, and the smallest of them wins,
    the first in :func:`itertools.combinations` order on a tie (as ``argmin`` over every pair).
    The bound is the distance in the row of the previous row's closest pair (a row or two later
    it is still about the closest: few pairs within it), on the first row the tree's nearest
    neighbours' (a query of every quad's, four times the tree's building)."""
    from scipy.spatial import cKDTree

    n, rows = len(quads), len(result)
    distance, which = np.empty(rows), np.empty(rows, dtype=np.intp)
    closest = None                                          # the previous row's closest (i, j)
    for r in range(0, rows, block_rows):
        block = np.stack([positions(result[r:r + block_rows], q) for q in quads], axis=1)   # rows x quads x 3
        for k, xyz in enumerate(block):
            tree = cKDTree(xyz)
            if closest is None:
                neighbour = tree.query(xyz, k=2)[0][:, 1]
                bound = float(neighbour.min())
                ends = np.flatnonzero(neighbour <= bound * (1.0 + 1e-9))   # both ends of every pair within it
            else:
                bound = float(np.linalg.norm(xyz[closest[0]] - xyz[closest[1]]))
                ends = None
            if ends is not None and len(ends) == 2:              # so one pair: no search
                ij = ends[None, :]
            else:
                ij = tree.query_pairs(max(bound * (1.0 + 1e-9), np.finfo(float).tiny), output_type="ndarray")
            i, j = ij[:, 0], ij[:, 1]
            d = np.linalg.norm(xyz[i] - xyz[j], axis=1)
            index = i * n - i * (i + 1) // 2 + (j - i - 1)          # the pair's place in combinations order
            best = np.lexsort((index, d))[0]
            distance[r + k], which[r + k] = d[best], index[best]
            closest = (i[best], j[best])
    return {"time": np.asarray(result["time"], dtype=float), "distance": distance, "pair": which,
            "pairs": list(itertools.combinations(quads, 2))}


def minima_per_quad(quads, pairs: list[dict]) -> dict[str, dict]:
    """Per quad, its closest approach to any other: ``{quad: {"min_distance", "t_min", "other"}}``
    from the ``pairs`` of a summary (every pair)."""
    best = {q: {"min_distance": math.inf, "t_min": math.nan, "other": None} for q in quads}
    for p in pairs:
        for q, other in ((p["a"], p["b"]), (p["b"], p["a"])):
            if q in best and p["min_distance"] < best[q]["min_distance"]:
                best[q] = {"min_distance": p["min_distance"], "t_min": p["t_min"], "other": other}
    return best
