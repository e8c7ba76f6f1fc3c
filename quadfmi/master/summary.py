"""What a formation run measured: pair distances, supervisor activity, formation error.

Computed on the fly, over every communication step, as the master steps (:class:`RunSummary`),
or from a result recorded at every step (:func:`summarize`); plus the small readers of a
result that the figures share (:func:`quad_names`, :func:`positions`, :func:`active_intervals`,
:func:`watched_pairs`).

:class:`RunSummary` is an observer for :func:`quadfmi.master.simulate` (``observers=[...]``): it
sees every step's outputs, whatever the run records, and keeps only running minima, the
supervisors' switching times and sums of squares, so its memory does not grow with the run.

* ``pairs``: the minimum distance of every pair of quads and its time (first time reached),
  with a collision flag (below ``collision_distance``);
* ``supervisors``: for every quad with a supervisor, the intervals ``[t_on, t_off]`` during
  which its ``active`` output was true (``t_off`` is the stop time if still active);
* ``formation_error_rms``: per follower, the RMS distance between its position and its slot's
  reference over the last ``1 - settle_fraction`` of the run. A row at ``t`` holds the plant's
  state at ``t`` but the reference sampled at the previous point (the controllers hold their
  outputs over a step), so each state is paired with the reference of the next row. The squares
  are summed in blocks of ``SUM_BLOCK`` steps counted from the start of the sum (each block with
  ``math.fsum``), so the result does not depend on how the master chunks the run: the master grows
  its chunks with the wall time they take, and a sum per chunk differed in the last bit from run
  to run of the same system.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

#: Pairs of quads closer than this are reported as colliding (m).
COLLISION_DISTANCE = 0.1
#: Steps per block of the formation error's sum of squares (blocks fixed from the start).
SUM_BLOCK = 4096


class RunSummary:
    """Minimum pair distances, supervisor activity and formation error, accumulated per chunk.

    Parameters
    ----------
    start_time, stop_time : float
        The run's time span (the formation error counts from
        ``start_time + settle_fraction (stop_time - start_time)``).
    settle_fraction : float
        Fraction of the run left out of the formation error (the formation settling).
    collision_distance : float
        Distance below which a pair is flagged as colliding (m).
    """

    def __init__(self, start_time: float, stop_time: float, settle_fraction: float = 0.5,
                 collision_distance: float = COLLISION_DISTANCE):
        self.settle_time = start_time + settle_fraction * (stop_time - start_time)
        self.collision_distance = collision_distance

    def start(self, columns: list[str]) -> None:
        """Find the quads (components ``<quad>_plant`` with a position), supervisors, references."""
        index = {name: i for i, name in enumerate(columns)}
        self.quads = [name[: -len("_plant.x")] for name in columns if name.endswith("_plant.x")]
        self._position = {q: [index[f"{q}_plant.{axis}"] for axis in "xyz"] for q in self.quads}
        self._pairs = [[a, b, math.inf, math.nan] for a, b in itertools.combinations(self.quads, 2)]
        self._active = {q: index[f"{q}_supervisor.active"] for q in self.quads
                        if f"{q}_supervisor.active" in index}
        self._intervals = {q: [] for q in self._active}
        self._on = {q: False for q in self._active}
        self._reference = {q: [index[f"{q}_reference.{axis}_ref"] for axis in "xyz"]
                           for q in self.quads[1:] if f"{q}_reference.x_ref" in index}
        self._squares = {q: 0.0 for q in self._reference}
        self._pending = {q: np.empty(0) for q in self._reference}   # squares of the unfinished block
        self._count = {q: 0 for q in self._reference}
        self._from_time = {q: None for q in self._reference}
        self._last = None            # the previous chunk's last row and time
        self._time = None

    def update(self, time: np.ndarray, values: np.ndarray) -> None:
        """Account for the rows ``values`` (rows x columns) at ``time``."""
        if len(time) == 0:
            return
        for pair in self._pairs:
            d = np.linalg.norm(values[:, self._position[pair[0]]] - values[:, self._position[pair[1]]], axis=1)
            i = int(np.argmin(d))
            if d[i] < pair[2]:
                pair[2], pair[3] = float(d[i]), float(time[i])
        for q, column in self._active.items():
            active = values[:, column] != 0.0
            switches = np.flatnonzero(active != np.concatenate(([self._on[q]], active[:-1])))
            for i in switches:
                if active[i]:
                    self._intervals[q].append([float(time[i]), None])
                else:
                    self._intervals[q][-1][1] = float(time[i])
            self._on[q] = bool(active[-1])
        # states of the previous chunk's last row and of this chunk's rows but the last,
        # against the references of this chunk's rows
        if self._last is not None:
            state_rows = np.vstack([self._last[1][None, :], values[:-1]])
            state_time = np.concatenate(([self._last[0]], time[:-1]))
        else:
            state_rows, state_time = values[:-1], time[:-1]
        settled = state_time >= self.settle_time
        if settled.any():
            ref_rows = values[-len(state_rows):] if len(state_rows) else values[:0]
            for q, ref in self._reference.items():
                e = state_rows[settled][:, self._position[q]] - ref_rows[settled][:, ref]
                pending = np.concatenate([self._pending[q], np.sum(e * e, axis=1)])
                whole = len(pending) // SUM_BLOCK * SUM_BLOCK
                for block in pending[:whole].reshape(-1, SUM_BLOCK):
                    self._squares[q] += math.fsum(block)
                self._pending[q] = pending[whole:]
                self._count[q] += int(np.count_nonzero(settled))
                if self._from_time[q] is None:
                    self._from_time[q] = float(state_time[settled][0])
        self._last = (float(time[-1]), values[-1].copy())
        self._time = float(time[-1])

    def result(self) -> dict:
        """``{"pairs": [...], "supervisors": [...], "formation_error_rms": [...]}``."""
        pairs = [{"a": a, "b": b, "min_distance": d, "t_min": t, "collision": bool(d < self.collision_distance)}
                 for a, b, d, t in self._pairs]
        supervisors = [{"quad": q, "activations": [[on, self._time if off is None else off]
                                                   for on, off in self._intervals[q]]}
                       for q in self._active]
        errors = [{"quad": q, "rms": math.sqrt((self._squares[q] + math.fsum(self._pending[q])) / self._count[q]) if self._count[q] else math.nan,
                   "from_time": self._from_time[q]}
                  for q in self._reference]
        return {"pairs": pairs, "supervisors": supervisors, "formation_error_rms": errors}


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

    ``ssd`` is the system as :func:`quadfmi.master.read_system` reads it.
    """
    pairs = []
    for c in ssd.system.connections:
        if c.endElement.endswith("_supervisor") and c.endConnector.endswith("_x") and c.startConnector == "x":
            slot = c.endConnector[: -len("_x")]
            sup = c.endElement
            if parameters.get(f"{sup}.{slot}_enabled", True):
                pairs.append((sup[: -len("_supervisor")], c.startElement[: -len("_plant")]))
    return pairs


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
