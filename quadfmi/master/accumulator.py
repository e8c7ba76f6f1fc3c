"""A compiled observer of a run: ``native/summary.c`` (in the step loop's library) over ctypes.

:class:`SummaryAccumulator` is an observer (:mod:`quadfmi.master.observers`) that the step loop
feeds in C, configured with column indices by the layer that knows what the columns mean (the
formation's run summary, :class:`quadfmi.formation.summary.RunSummary`): the minimum distance of
every pair of points (a position is a triple of columns), the switches of flag columns and the
sums of squared distances of tracked points from their targets. The pair minima are kept for every
pair (``reach=0``) or, with a reach, for the pairs a cell grid finds within it
(:meth:`SummaryAccumulator.near_pairs`).
"""

from __future__ import annotations

import ctypes

import numpy as np

from quadfmi.master.observers import CompiledObserver
from quadfmi.master.steploop import library

_double_p = ctypes.POINTER(ctypes.c_double)
_long_p = ctypes.POINTER(ctypes.c_long)
_ubyte_p = ctypes.POINTER(ctypes.c_ubyte)


class Summary(ctypes.Structure):
    """The run summary the loop accumulates (``Summary`` of summary.h)."""

    _fields_ = [("n_points", ctypes.c_long), ("position", _long_p), ("xyz", _double_p),
                ("pair_min", _double_p), ("pair_min_sq", _double_p), ("pair_time", _double_p),
                ("n_flags", ctypes.c_long), ("flag_column", _long_p), ("flag_on", _ubyte_p),
                ("max_events", ctypes.c_long), ("n_events", ctypes.c_long),
                ("event_flag", _long_p), ("event_time", _double_p), ("event_on", _ubyte_p),
                ("n_tracked", ctypes.c_long), ("tracked_position", _long_p), ("target", _long_p),
                ("settle_time", ctypes.c_double), ("previous_position", _double_p),
                ("have_previous", ctypes.c_long), ("previous_time", ctypes.c_double),
                ("sum", _double_p), ("compensation", _double_p), ("count", _long_p),
                ("from_time", _double_p), ("last_time", ctypes.c_double),
                ("reach", ctypes.c_double), ("skin", ctypes.c_double), ("near", ctypes.c_void_p),
                ("closest_capacity", ctypes.c_long), ("closest_rows", ctypes.c_long),
                ("closest_count", ctypes.c_long), ("closest_in_last", ctypes.c_long),
                ("closest_distance", _double_p), ("closest_key", _long_p), ("closest_time", _double_p),
                ("status", ctypes.c_int)]


def _summary_library() -> ctypes.CDLL:
    lib = library()
    lib.quadfmi_summary_row.restype = ctypes.c_int
    lib.quadfmi_summary_row.argtypes = [ctypes.c_void_p, _double_p, ctypes.c_double]
    lib.quadfmi_summary_rows.restype = ctypes.c_int
    lib.quadfmi_summary_rows.argtypes = [ctypes.c_void_p, _double_p, ctypes.c_long, ctypes.c_long, _double_p]
    lib.quadfmi_summary_release.restype = None
    lib.quadfmi_summary_release.argtypes = [ctypes.c_void_p]
    for name in ("quadfmi_summary_near_count", "quadfmi_summary_near_listings"):
        getattr(lib, name).restype = ctypes.c_long
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.quadfmi_summary_near_pairs.restype = None
    lib.quadfmi_summary_near_pairs.argtypes = [ctypes.c_void_p, _long_p, _double_p, _double_p]
    return lib


class SummaryAccumulator:
    """Pair minima, flag switches and tracking-error sums, accumulated in C (summary.c), by the
    step loop itself (:attr:`compiled`) or over given rows (:meth:`update`).

    Parameters
    ----------
    position : array of int, points x 3
        The table columns of each point's x, y, z (pairs are taken in ``itertools.combinations``
        order of the points).
    flags : array of int
        The columns whose switches (nonzero: on) are kept.
    tracked, target : array of int, tracked points x 3
        Each tracked point's position columns and its target's: the position of a row is held
        against the target of the next (the target's component holds it over a step).
    settle_time : float
        The tracking error sums the rows whose position time is at or after it.
    reach : float
        0: the minimum of every pair (:attr:`pair_min`, :attr:`pair_time`); > 0: only of the pairs
        at most ``reach`` apart (m) at some row, found by a cell grid (:meth:`near_pairs`).
    skin : float
        With a reach: the grid lists the pairs within ``reach + skin`` (m), and the rows visit only
        those until a point has moved ``skin / 2`` (``native/near.h``); 0 lists them every row.
    closest_buckets : int
        Room for the closest pair by time (:meth:`closest_by_time`): the smallest distance of
        consecutive rows in at most this many buckets (an even number), each two merged into one
        once they are full; 0 keeps none.
    """

    #: room for flag switches between two drains
    MAX_EVENTS = 1 << 16

    def __init__(self, position, flags, tracked, target, settle_time: float,
                 reach: float = 0.0, skin: float = 0.0, closest_buckets: int = 0):
        for name, value in (("reach", reach), ("skin", skin)):
            if not (value >= 0.0 and np.isfinite(value)):
                raise ValueError(f"the summary's {name} must be a finite distance >= 0, got {value}")
        if closest_buckets < 0 or closest_buckets % 2:
            raise ValueError(f"the summary's closest_buckets must be an even number >= 0, got {closest_buckets}")
        self._lib = _summary_library()
        position = np.ascontiguousarray(np.reshape(position, (-1, 3)), dtype=np.int_)
        n, n_flags = len(position), len(flags)
        n_tracked = len(tracked)
        n_pairs = n * (n - 1) // 2 if reach == 0.0 else 0
        self.pair_min = np.full(n_pairs, np.inf)
        self.pair_time = np.full(n_pairs, np.nan)
        self.flag_on = np.zeros(n_flags, dtype=np.uint8)
        self.sum, self.compensation = np.zeros(n_tracked), np.zeros(n_tracked)
        self.count = np.zeros(n_tracked, dtype=np.int_)
        self.from_time = np.full(n_tracked, np.nan)
        self._events = (np.zeros(self.MAX_EVENTS, dtype=np.int_), np.zeros(self.MAX_EVENTS),
                        np.zeros(self.MAX_EVENTS, dtype=np.uint8))
        self._closest = (np.full(closest_buckets, np.inf), np.full(closest_buckets, -1, dtype=np.int_),
                         np.full(closest_buckets, np.nan))
        self._keep = [position, self.pair_min, self.pair_time, self.flag_on, self.sum,
                      self.compensation, self.count, self.from_time, *self._events, *self._closest]

        def p(array, dtype, kind):
            array = np.ascontiguousarray(array, dtype=dtype)
            self._keep.append(array)
            return array.ctypes.data_as(kind)

        self._summary = Summary(
            n_points=n, position=p(position, np.int_, _long_p), xyz=p(np.zeros(3 * n), float, _double_p),
            pair_min=self.pair_min.ctypes.data_as(_double_p), pair_min_sq=p(np.full(n_pairs, np.inf), float, _double_p),
            pair_time=self.pair_time.ctypes.data_as(_double_p), n_flags=n_flags,
            flag_column=p(flags, np.int_, _long_p), flag_on=self.flag_on.ctypes.data_as(_ubyte_p),
            max_events=self.MAX_EVENTS, n_events=0, event_flag=self._events[0].ctypes.data_as(_long_p),
            event_time=self._events[1].ctypes.data_as(_double_p), event_on=self._events[2].ctypes.data_as(_ubyte_p),
            n_tracked=n_tracked, tracked_position=p(tracked, np.int_, _long_p),
            target=p(target, np.int_, _long_p), settle_time=float(settle_time),
            previous_position=p(np.zeros(3 * n_tracked), float, _double_p), have_previous=0,
            previous_time=np.nan, sum=self.sum.ctypes.data_as(_double_p),
            compensation=self.compensation.ctypes.data_as(_double_p), count=self.count.ctypes.data_as(_long_p),
            from_time=self.from_time.ctypes.data_as(_double_p), last_time=np.nan, reach=float(reach),
            skin=float(skin), closest_capacity=closest_buckets, closest_rows=1, closest_count=0,
            closest_in_last=0, closest_distance=self._closest[0].ctypes.data_as(_double_p),
            closest_key=self._closest[1].ctypes.data_as(_long_p),
            closest_time=self._closest[2].ctypes.data_as(_double_p))
        self.pointer = ctypes.cast(ctypes.byref(self._summary), ctypes.c_void_p)
        self._set_aside: list = []
        #: what the step loop calls: at most ``steps_per_chunk`` steps between drains (each step
        #: switches each flag at most once)
        self.compiled = CompiledObserver(self._lib.quadfmi_summary_row, self.pointer,
                                         steps_per_chunk=self.MAX_EVENTS // max(1, n_flags),
                                         after_chunk=self.set_aside)

    def __del__(self):
        if getattr(self, "_summary", None) is not None:
            self._lib.quadfmi_summary_release(self.pointer)

    @property
    def last_time(self) -> float:
        """The time of the last row accounted for (NaN before the first)."""
        return self._summary.last_time

    @property
    def reach(self) -> float:
        """The distance within which pairs are kept (0: every pair)."""
        return self._summary.reach

    @property
    def listings(self) -> int:
        """How often the cell grid listed the pairs within ``reach + skin`` (0 without a reach)."""
        return self._lib.quadfmi_summary_near_listings(self.pointer)

    def near_pairs(self) -> dict[str, np.ndarray]:
        """The pairs at most :attr:`reach` apart at some row so far, in ``itertools.combinations``
        order: ``a``, ``b`` (point indices, ``a < b``), ``min_distance`` and ``t_min`` (its first
        time), each the same as :attr:`pair_min` and :attr:`pair_time` would hold, bitwise."""
        n = self._lib.quadfmi_summary_near_count(self.pointer)
        key, distance, time = np.empty(n, dtype=np.int_), np.empty(n), np.empty(n)
        self._lib.quadfmi_summary_near_pairs(self.pointer, key.ctypes.data_as(_long_p),
                                             distance.ctypes.data_as(_double_p), time.ctypes.data_as(_double_p))
        order = np.argsort(key, kind="stable")
        points = self._summary.n_points
        return {"a": key[order] // points, "b": key[order] % points, "min_distance": distance[order],
                "t_min": time[order]}

    def closest_by_time(self) -> dict[str, np.ndarray]:
        """The closest pair by time so far: per bucket of :attr:`closest_rows` consecutive rows
        (the last may hold fewer), ``distance`` (the smallest of its rows' closest pairs, +inf
        where no pair was within reach), ``a``, ``b`` (its points; -1 for none) and ``time``
        (of that row; of the bucket's first row for none)."""
        n = self._summary.closest_count
        distance, key, time = (array[:n].copy() for array in self._closest)
        points = self._summary.n_points
        none = key < 0
        return {"distance": distance, "a": np.where(none, -1, key // points), "b": np.where(none, -1, key % points),
                "time": time}

    @property
    def closest_rows(self) -> int:
        """The rows each bucket of :meth:`closest_by_time` spans."""
        return self._summary.closest_rows

    def update(self, time: np.ndarray, values: np.ndarray) -> None:
        """Account for ``values`` (rows x table columns) at ``time`` (in pieces that the switch
        buffer holds, set aside for :meth:`drain`)."""
        values = np.ascontiguousarray(values, dtype=np.float64)
        time = np.ascontiguousarray(time, dtype=np.float64)
        per_drain = self.compiled.steps_per_chunk
        for a in range(0, len(time), per_drain):
            self.set_aside()
            rows = min(len(time), a + per_drain) - a
            self._lib.quadfmi_summary_rows(self.pointer, values[a:].ctypes.data_as(_double_p), rows,
                                           values.shape[1], time[a:].ctypes.data_as(_double_p))
        self.set_aside()

    def set_aside(self) -> None:
        """Empty the switch buffer into a list kept for :meth:`drain` (after each chunk); a
        :class:`MemoryError` if the cell grid ran out of memory."""
        if self._summary.status == -2:
            raise MemoryError("run summary: no memory left for the pairs within reach")
        n = self._summary.n_events
        self._set_aside.extend((int(q), float(t), bool(on)) for q, t, on in zip(*(e[:n] for e in self._events)))
        self._summary.n_events = 0

    def drain(self) -> list[tuple[int, float, bool]]:
        """The switches since the last drain: ``(flag index, time, on)``, in time order."""
        self.set_aside()
        events, self._set_aside = self._set_aside, []
        return events
