"""A results folder read for drawing: sampled at chosen times, in bounded memory whatever its size.

Shared by the animation (:mod:`quadfmi.views.animate`) and the interactive report
(:mod:`quadfmi.views.report`). :func:`read_flight` reads, for a list of times, the recorded row nearest
to each one: ``results.npy`` memory-mapped (only the rows asked for are touched), ``results.csv``
streamed in blocks of :data:`CHUNK_ROWS` rows (only the needed columns parsed, only the chosen
rows kept). ``summary.json`` gives the watched pairs, the supervisors' activation intervals (exact,
from every step) and their radii ``d*`` and ``d_s``; a folder without it is drawn from the results
file alone (the activations then from the recorded ``<quad>_supervisor.active`` columns, no radii).
A ``summary.json`` that lacks what is drawn from it, or a non-finite position or time in the rows
drawn, is one :class:`~quadfmi.errors.UserError` naming the file and the entry.

:func:`quad_colours` is the one palette of the quads, in the figures, the report and the animation.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from stat import S_ISREG

import numpy as np

from quadfmi.errors import UserError
from quadfmi.file_versions import read_once_per_version
from quadfmi.formation.summary import MANY_QUADS
from quadfmi.laws.interfaces import COLLISION_SUPERVISOR
from quadfmi.master.results import FORMATS, load_npy, npy_column, npy_rows

#: Rows per block when a CSV results file is streamed.
CHUNK_ROWS = 65536
#: The supervisor's parameter start values (what an FMU uses when the parameter set is silent).
_SUPERVISOR_STARTS = {v.name: v.start for v in COLLISION_SUPERVISOR.of("parameter")}
#: The entries of ``summary.json`` drawn from: each list's items must have these keys of these kinds.
_SUMMARY_LISTS = {
    "pairs": {"a": "name", "b": "name", "min_distance": "number", "t_min": "number", "collision": "flag"},
    "supervisors": {"quad": "name", "activations": "intervals"},
    "formation_error_rms": {"quad": "name", "rms": "number or null", "from_time": "number"},
}
#: ``summary.json``'s ``closest_by_time`` (the closest pair against time): lists of one length, of these kinds.
_CLOSEST_BY_TIME = {"time": "number", "distance": "number or null", "a": "name or null", "b": "name or null"}
#: The keys of each quad of ``summary.json``'s ``supervision``, and their kinds.
_SUPERVISION_KEYS = {"method": "integer", "d_star": "number", "d_s": "number", "enabled": "flag",
                     "neighbours": "names"}

#: What a quad's controls figure draws (``<quad>_`` before each): its supervisor's thrust and moments.
CONTROLS_COLUMNS = ("supervisor.Ub", "supervisor.M[xyz]")
#: The columns the figures (:mod:`quadfmi.views.plots`) draw: a run keeps a decimated copy of
#: these while it steps, before matplotlib is loaded.
FIGURE_COLUMNS = ("*_plant.[xyz]", "*_reference.[xyz]_ref", "*_supervisor.active",
                  *(f"*_{c}" for c in CONTROLS_COLUMNS))


@dataclass
class Flight:
    """A formation run sampled at chosen times.

    Attributes
    ----------
    time : numpy.ndarray
        ``(n,)`` the recorded time of each sample (the row nearest to the time asked for).
    quads : list of str
        Quad names, in the results file's order (the leader first).
    positions : numpy.ndarray
        ``(n, quads, 3)`` positions ``x, y, z`` (m).
    active : numpy.ndarray
        ``(n, quads)`` True where the quad's supervisor is active (evading).
    error : numpy.ndarray
        ``(n, quads)`` distance of each quad to its slot's reference (m; NaN for the leader and
        for quads whose reference was not recorded).
    reference : numpy.ndarray or None
        ``(n, 2)`` the leader's reference path ``x_ref, y_ref`` if recorded.
    supervision : dict
        ``{quad: {"method", "d_star", "d_s", "enabled", "neighbours"}}`` of every watching quad.
    summary : dict
        ``summary.json`` (empty when the folder has none).
    """

    time: np.ndarray
    quads: list
    positions: np.ndarray
    active: np.ndarray
    error: np.ndarray
    reference: np.ndarray | None = None
    supervision: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)

    def index(self, quad: str) -> int:
        return self.quads.index(quad)

    def as_result(self) -> np.ndarray:
        """``time`` and every quad's ``<quad>_plant.x/y/z`` as a structured array, the form
        :mod:`quadfmi.formation.summary`'s functions read."""
        names = ["time"] + [f"{q}_plant.{a}" for q in self.quads for a in "xyz"]
        result = np.empty(len(self.time), dtype=[(n, np.float64) for n in names])
        result["time"] = self.time
        for q, quad in enumerate(self.quads):
            for a, axis in enumerate("xyz"):
                result[f"{quad}_plant.{axis}"] = self.positions[:, q, a]
        return result

    def take(self, rows) -> "Flight":
        """The samples ``rows`` (a slice or indices) of this flight."""
        reference = None if self.reference is None else self.reference[rows]
        return Flight(self.time[rows], self.quads, self.positions[rows], self.active[rows],
                      self.error[rows], reference, self.supervision, self.summary)


def supervision(watched_pairs, parameters: dict) -> dict:
    """``{quad: {"method", "d_star", "d_s", "enabled", "neighbours"}}`` of every quad that watches.

    Parameters
    ----------
    watched_pairs : sequence of (str, str)
        ``(quad, neighbour)`` as :func:`quadfmi.summary.watched_pairs` gives them.
    parameters : dict
        The applied parameter set, ``{"component.variable": value}``; a parameter it does not set
        has the supervisor FMU's start value.
    """
    out: dict = {}
    for quad, neighbour in watched_pairs:
        if quad not in out:
            value = {name: parameters.get(f"{quad}_supervisor.{name}", _SUPERVISOR_STARTS[name])
                     for name in ("method", "d_star", "d_s", "enabled")}
            out[quad] = {"method": int(value["method"]), "d_star": float(value["d_star"]),
                         "d_s": float(value["d_s"]), "enabled": bool(value["enabled"]), "neighbours": []}
        out[quad]["neighbours"].append(neighbour)
    return out


def results_file(folder: Path | str) -> Path:
    """The results file of a results folder (``summary.json``'s ``results``, else the one there is)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"results folder {folder}: no such folder")
    summary = load_summary(folder)
    names = [summary["results"]] if "results" in summary else [f"results{s}" for s in FORMATS]
    for name in names:
        if (folder / name).is_file():
            return folder / name
    raise UserError(f"results folder {folder}: no {' or '.join(names)}")


#: :func:`load_summary`'s readings, by file version (:func:`quadfmi.file_versions.read_once_per_version`)
_SUMMARIES: dict = {}


def load_summary(folder: Path | str) -> dict:
    """``summary.json`` of ``folder`` ({} if it has none), checked (:func:`check_summary`).

    Read once for each version of the file (its inode, size and modification time): the views
    of one folder read it several times, half a megabyte at a thousand quads. The dict returned
    is shared by those readings: not to be changed.
    """
    path = Path(folder) / "summary.json"
    try:
        regular = S_ISREG(path.stat().st_mode)
    except OSError:
        return {}
    return read_once_per_version(_SUMMARIES, path, _read_summary) if regular else {}


def _read_summary(path: Path) -> dict:
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: unreadable ({exc})") from None
    check_summary(summary, path)
    return summary


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_finite_number(value) -> bool:
    """A number that is finite (an integer always is: ``math.isfinite`` cannot take a huge one)."""
    return _is_number(value) and (isinstance(value, int) or math.isfinite(value))


#: What each kind of :data:`_SUMMARY_LISTS` and :data:`_SUPERVISION_KEYS` accepts of a JSON value.
_KINDS = {
    "name": lambda v: isinstance(v, str),
    "names": lambda v: isinstance(v, list) and all(isinstance(n, str) for n in v),
    "flag": lambda v: isinstance(v, bool),
    "number": _is_number,
    "number or null": lambda v: v is None or _is_number(v),
    "name or null": lambda v: v is None or isinstance(v, str),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "intervals": lambda v: isinstance(v, list) and all(
        isinstance(i, list) and len(i) == 2 and all(_is_finite_number(t) for t in i) for i in v),
}


def check_summary(summary, path: Path) -> None:
    """Raise :class:`~quadfmi.errors.UserError`, naming ``path`` and the entry, unless ``summary``
    holds what the drawings read from it as ``quadfmi run`` writes it: the lists of
    :data:`_SUMMARY_LISTS`, ``supervision``, ``closest_by_time`` (:data:`_CLOSEST_BY_TIME`), a
    finite ``stop_time``, a positive ``step`` and ``output_interval``."""
    def fail(what: str):
        raise UserError(f"{path}: {what} (not a summary as quadfmi run writes it)")

    if not isinstance(summary, dict):
        fail("not a JSON object")
    for name, keys in _SUMMARY_LISTS.items():
        items = summary.get(name, [])
        if not isinstance(items, list):
            fail(f"{name} is not a list")
        for k, item in enumerate(items):
            for key, kind in keys.items():
                if not isinstance(item, dict) or not _KINDS[kind](item.get(key)):
                    fail(f"{name}[{k}] has no {key} ({kind})")
    supervision = summary.get("supervision", {})
    if not isinstance(supervision, dict):
        fail("supervision is not an object of quads")
    for quad, entry in supervision.items():
        for key, kind in _SUPERVISION_KEYS.items():
            if not isinstance(entry, dict) or not _KINDS[kind](entry.get(key)):
                fail(f"supervision {quad!r} has no {key} ({kind})")
    by_time = summary.get("closest_by_time", {})
    if not isinstance(by_time, dict):
        fail("closest_by_time is not an object")
    for key, kind in _CLOSEST_BY_TIME.items():
        values = by_time.get(key, [])
        if not isinstance(values, list) or not all(_KINDS[kind](v) for v in values):
            fail(f"closest_by_time's {key} is not a list ({kind} each)")
    if len({len(by_time.get(key, [])) for key in _CLOSEST_BY_TIME}) > 1:
        fail("closest_by_time's lists differ in length")
    for key, positive in (("stop_time", False), ("step", True), ("output_interval", True)):
        value = summary.get(key, 1.0)
        if not _is_finite_number(value) or positive and value <= 0:
            fail(f"{key} is {value!r}, not a {'positive ' if positive else ''}number of seconds")
    if not isinstance(summary.get("results", ""), str):
        fail("results is not a file name")


def columns_of(path: Path) -> list[str]:
    """The column names of a results file (``time`` first), read from its header only."""
    try:
        if path.suffix.lower() == ".npy":
            return list(load_npy(path).dtype.names or ())
        with open(path, newline="") as f:
            return next(csv.reader(f), [])
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not a readable results file ({exc})") from None


def positions_recorded(names) -> list[str]:
    """The quads of the columns ``names`` if each one's position ``x, y, z`` is recorded, else []."""
    quads = [n[: -len("_plant.x")] for n in names if n.endswith("_plant.x")]
    named = set(names)
    return quads if all(f"{q}_plant.{a}" in named for q in quads for a in "yz") else []


def _nearest(row_time: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Index of the row nearest to each target (``row_time`` ascending, ties to the earlier row)."""
    i = np.clip(np.searchsorted(row_time, targets), 1, max(len(row_time) - 1, 1))
    if len(row_time) == 1:
        return np.zeros(len(targets), dtype=int)
    earlier = np.abs(targets - row_time[i - 1]) <= np.abs(row_time[i] - targets)
    return np.where(earlier, i - 1, i)


def _nearest_mapped(row_time: np.ndarray, targets: np.ndarray, coarse: int = 65536) -> np.ndarray:
    """:func:`_nearest` for a memory-mapped time column, touching only a few of its pages: every
    ``stride``-th time first, then the stretch of ``stride`` rows around each target."""
    n = len(row_time)
    stride = max(1, -(-n // coarse))
    marks = np.arange(0, n, stride)
    block = np.clip(np.searchsorted(np.asarray(row_time[marks]), targets, side="right") - 1, 0, len(marks) - 1)
    index = np.empty(len(targets), dtype=np.intp)
    for b in np.unique(block):
        low = max(marks[b] - 1, 0)                  # the row before the stretch may be the nearest
        stretch = np.asarray(row_time[low:min(marks[b] + stride + 1, n)])
        chosen = block == b
        index[chosen] = low + _nearest(stretch, targets[chosen])
    return index


def sample_rows(path: Path, times, columns: list[str]) -> np.ndarray:
    """The rows nearest to ``times`` (any order, returned in that order), ``(len(times), columns)``
    floats: the ``.npy`` memory-mapped, the ``.csv`` streamed, neither read whole."""
    times = np.asarray(times, dtype=float)
    order = np.argsort(times, kind="stable")
    targets = times[order]
    if path.suffix.lower() == ".npy":
        time = npy_column(path, "time")       # file reads, not a memory map: nothing stays resident
        if len(time) == 0:
            raise UserError(f"{path}: holds no rows")
        rows = npy_rows(path, _nearest_mapped(time, targets))
        picked = np.column_stack([np.asarray(rows[c], dtype=float) for c in columns])
    else:
        picked = _sample_csv(path, targets, columns)
    out = np.empty_like(picked)
    out[order] = picked
    return out


def _sample_csv(path: Path, targets: np.ndarray, columns: list[str]) -> np.ndarray:
    """:func:`sample_rows` of a CSV file: blocks of rows, the previous block's last row carried
    over, so each target is resolved once the rows around it have been seen."""
    import pandas as pd

    picked = np.empty((len(targets), len(columns)))
    done, tail = 0, None
    try:
        blocks = pd.read_csv(path, usecols=["time", *columns], chunksize=CHUNK_ROWS, dtype=float)
        for block in blocks:
            block = block[["time", *columns]].to_numpy()
            if tail is not None:
                block = np.vstack([tail, block])
            resolved = done + int(np.searchsorted(targets[done:], block[-1, 0], side="right"))
            picked[done:resolved] = block[_nearest(block[:, 0], targets[done:resolved]), 1:]
            done, tail = resolved, block[-1:]
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not a readable results file ({exc})") from None
    if tail is None:
        raise UserError(f"{path}: holds no rows")
    picked[done:] = tail[0, 1:]
    return picked


def time_span(path: Path) -> tuple[float, float]:
    """First and last recorded time of a results file (a CSV's last line read from its end)."""
    if path.suffix.lower() == ".npy":
        t = load_npy(path)["time"]
        if len(t) == 0:
            raise UserError(f"{path}: holds no rows")
        return _span(path, float(t[0]), float(t[-1]))
    with open(path, "rb") as f:
        f.readline()
        first = f.readline()
        end, size = f.seek(0, 2), 65536
        while True:                     # back from the end until the last line is whole
            f.seek(max(end - size, 0))
            tail = f.read().rstrip(b"\n")
            if b"\n" in tail or size >= end:
                break
            size *= 4
        last = tail.rsplit(b"\n", 1)[-1]
    try:
        return _span(path, float(first.split(b",")[0]), float(last.split(b",")[0]))
    except ValueError:
        raise UserError(f"{path}: holds no rows") from None


def _span(path: Path, start: float, stop: float) -> tuple[float, float]:
    if not (np.isfinite(start) and np.isfinite(stop) and stop >= start):
        raise UserError(f"{path}: its time runs from {start} to {stop} s, not a finite span")
    return start, stop


def row_count(folder: Path | str, at_most: int) -> int:
    """``at_most``, or fewer when the folder's results hold fewer rows (by ``summary.json``'s
    stop time and output interval): samples that would repeat a row are not asked for."""
    summary = load_summary(folder)
    if "output_interval" in summary and "stop_time" in summary:
        start, stop = time_span(results_file(folder))
        return max(min(at_most, int(round((stop - start) / summary["output_interval"])) + 1), 2)
    return at_most


def active_mask(time: np.ndarray, intervals) -> np.ndarray:
    """True at the times inside any of the ``[[t_on, t_off], ...]`` intervals (ends included)."""
    mask = np.zeros(time.shape, dtype=bool)
    for t_on, t_off in intervals:
        mask |= (time >= t_on) & (time <= t_off)
    return mask


def read_flight(folder: Path | str, times) -> Flight:
    """A results folder sampled at ``times`` (each the nearest recorded row).

    The formation error of a follower is its distance to its reference, the reference advanced
    by one communication step ``h`` with its velocity (a row at ``t`` holds the reference
    sampled at ``t - h``: the controllers hold their outputs over a step).
    """
    path = results_file(folder)
    summary = load_summary(folder)
    columns = columns_of(path)
    names, quads = set(columns), positions_recorded(columns)
    if not quads:
        raise UserError(f"{path}: records no quad positions (<quad>_plant.x, .y, .z)")
    wanted = [f"{q}_plant.{a}" for q in quads for a in "xyz"]
    referenced = [q for q in quads[1:] if all(f"{q}_reference.{a}_ref" in names for a in ("x", "y", "z", "vx", "vy", "vz"))]
    wanted += [f"{q}_reference.{a}_ref" for q in referenced for a in ("x", "y", "z", "vx", "vy", "vz")]
    leader_path = [f"{quads[0]}_reference.{a}_ref" for a in "xy"]
    leader_path = leader_path if set(leader_path) <= names else []
    activations = {s["quad"]: s["activations"] for s in summary.get("supervisors", [])}
    from_columns = [] if summary else [q for q in quads if f"{q}_supervisor.active" in names]
    rows = sample_rows(path, times, ["time"] + wanted + leader_path
                       + [f"{q}_supervisor.active" for q in from_columns])
    time, n = rows[:, 0], len(quads)
    positions = rows[:, 1:1 + 3 * n].reshape(len(time), n, 3)
    _check_finite(path, time, positions, quads)
    error = np.full((len(time), n), np.nan)
    step = float(summary.get("step", 0.0))
    for k, q in enumerate(referenced):
        ref = rows[:, 1 + 3 * n + 6 * k:1 + 3 * n + 6 * k + 6]
        error[:, quads.index(q)] = np.linalg.norm(positions[:, quads.index(q)] - ref[:, :3] - step * ref[:, 3:], axis=1)
    column = 1 + 3 * n + 6 * len(referenced)
    reference = rows[:, column:column + 2] if leader_path else None
    active = np.zeros((len(time), n), dtype=bool)
    for i, q in enumerate(quads):
        active[:, i] = active_mask(time, activations.get(q, []))
    for k, q in enumerate(from_columns):
        active[:, quads.index(q)] = rows[:, column + len(leader_path) + k] != 0.0
    return Flight(time, quads, positions, active, error, reference,
                  summary.get("supervision", {}), summary)


def _check_finite(path: Path, time: np.ndarray, positions: np.ndarray, quads: list) -> None:
    """A :class:`~quadfmi.errors.UserError` naming the first sample whose time or position is not finite."""
    bad = ~np.isfinite(positions).all(axis=(1, 2)) | ~np.isfinite(time)
    if bad.any():
        k = int(np.argmax(bad))
        where = [(f"{quads[q]}_plant.{'xyz'[a]}", positions[k, q, a]) for q in range(len(quads)) for a in range(3)
                 if not np.isfinite(positions[k, q, a])] or [("time", time[k])]
        raise UserError(f"{path}: {where[0][0]} is {where[0][1]} in the row of t = {time[k]} s "
                        "(a flight with non-finite values cannot be drawn)")


def quad_colours(n: int) -> list[str]:
    """The colour of each of ``n`` quads, as ``#rrggbb``: matplotlib's default cycle (``C0``, ``C1``,
    ...) up to :data:`~quadfmi.formation.summary.MANY_QUADS` quads, above by index along viridis
    (the colour bar of the figures)."""
    import matplotlib
    from matplotlib.colors import to_hex

    if n <= MANY_QUADS:
        return [to_hex(f"C{i}") for i in range(n)]
    return [to_hex(c) for c in matplotlib.colormaps["viridis"](np.linspace(0.0, 1.0, n))]


def box_aspect(positions: np.ndarray) -> tuple[float, float, float]:
    """A 3-D view's box: x and y to scale, z at least a third of the larger (flights are flat)."""
    span = np.maximum(np.nanmax(positions, axis=(0, 1)) - np.nanmin(positions, axis=(0, 1)), 1e-3)
    x, y, z = span / span[:2].max()
    return float(x), float(y), float(min(max(z, 1.0 / 3.0), 1.0))


def pairs_of(flight: Flight) -> list[tuple[int, int]]:
    """Every pair of quads, as index pairs."""
    return list(itertools.combinations(range(len(flight.quads)), 2))


def watched_pairs_of(flight: Flight) -> list[tuple[str, str]]:
    """The watched pairs (each once, whoever watches), in the quads' order."""
    pairs = {tuple(sorted((flight.index(q), flight.index(n))))
             for q, s in flight.supervision.items() for n in s["neighbours"] if n in flight.quads}
    return [(flight.quads[a], flight.quads[b]) for a, b in sorted(pairs)]


def pair_distances(positions: np.ndarray, pairs) -> np.ndarray:
    """``(n, len(pairs))`` distances of the index pairs at every sample."""
    a, b = (np.array([p[i] for p in pairs], dtype=int) for i in (0, 1))
    return np.linalg.norm(positions[:, a] - positions[:, b], axis=2)
