"""Shows: a generated formation that changes shape in flight (docs/shows.md).

A show flies the slots of one layout, then between ``transition_start`` and ``transition_start +
transition_duration`` moves every slot along a straight line (in the path-tangent frame of eq.
15) to a slot of a second shape, on the smoothstep of :func:`quadfmi.laws.reference.smoothstep_jet`
that all quads share.  The slots are paired by the assignment that minimises the sum of squared
distances (CAPT: Turpin, Michael and Kumar, IJRR 2014), and the goal shape is centred on the
start's centre.  For that assignment the difference of two quads' offsets is
``(1 - s) u + s w`` with ``u·w >= 0`` (``u``, ``w`` the pair's start and goal differences: the
optimal assignment never gains by swapping the two goals), so every pair stays at least
:func:`capt_bound` apart, ``D_A D_B / sqrt(D_A² + D_B²)`` for the shapes' smallest spacings; the
tangent frame turns every slot alike, so the distances in the world are the offsets'.

Each follower's supervisor watches the earlier quads (the paper's rule: the higher index
manoeuvres) whose planned paths come closest to its own over the whole show
(:func:`closest_approach`), not the nearest slots of the first shape.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from quadfmi.defaults import TRANSITION_DURATION, TRANSITION_START

from .formations import LAYOUTS, MAX_SPACING, Formation, generate_formation, slot_offsets

#: ``quadfmi formation --path line``: a straight line along x at 1 m/s (the crossing's path).
LINE_PATH = {"path": 1, "start_x": 0.0, "start_y": 0.0, "speed_x": 1.0, "speed_y": 0.0, "altitude": -5.0}


def read_slot_file(path: Path | str, n_quads: int) -> np.ndarray:
    """The slot offsets ``(xi, gamma)`` of a text file: one ``xi, gamma`` pair (m) per line,
    ``#`` comments and blank lines skipped; exactly ``n_quads`` lines, finite, at most
    ``MAX_SPACING`` m from the origin, no two slots equal (a ``ValueError`` naming the file)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"slot file {path}: cannot be read ({exc})") from None
    rows = []
    for number, line in enumerate(lines, start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            values = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            values = []
        if len(values) != 2 or not all(np.isfinite(values)) or np.hypot(*values) > MAX_SPACING:
            raise ValueError(f"slot file {path}, line {number}: {text!r} is not two finite numbers 'xi, gamma' "
                             f"within {MAX_SPACING:g} m")
        rows.append(values)
    if len(rows) != n_quads:
        raise ValueError(f"slot file {path}: {len(rows)} slots for {n_quads} quads")
    slots = np.array(rows, dtype=float).reshape(-1, 2)
    if len(np.unique(slots, axis=0)) != len(slots):
        raise ValueError(f"slot file {path}: two slots are the same point")
    return slots


def shape_offsets(shape: str, n_quads: int, spacing: float) -> np.ndarray:
    """The ``(n_quads, 2)`` slot offsets of a layout name (:data:`LAYOUTS`) or a slot file."""
    if shape in LAYOUTS:
        return np.array(slot_offsets(n_quads, shape, spacing), dtype=float)
    if not Path(shape).is_file():
        raise ValueError(f"shape {shape!r}: neither a layout ({', '.join(LAYOUTS)}) nor a slot file")
    return read_slot_file(shape, n_quads)


def capt_assignment(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The goal index of each start slot minimising the sum of squared distances (CAPT)."""
    from scipy.optimize import linear_sum_assignment

    cost = ((start[:, None, :] - goal[None, :, :]) ** 2).sum(axis=2)
    rows, columns = linear_sum_assignment(cost)
    return columns[np.argsort(rows)]


def closest_approach(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The ``(n, n)`` smallest distance of each pair over synchronised straight paths from
    ``start`` to ``goal`` (row ``i`` to row ``i``): ``min over s in [0, 1] of |(1 - s) u + s w|``."""
    u = start[:, None, :] - start[None, :, :]
    w = goal[:, None, :] - goal[None, :, :]
    d = w - u
    dd = (d * d).sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.clip(np.where(dd > 0.0, -(u * d).sum(axis=2) / dd, 0.0), 0.0, 1.0)
    return np.linalg.norm(u + s[..., None] * d, axis=2)


def smallest_spacing(slots: np.ndarray) -> float:
    """The smallest distance between two slots."""
    from scipy.spatial import cKDTree

    distances, _ = cKDTree(slots).query(slots, k=2)
    return float(distances[:, 1].min())


def capt_bound(start: np.ndarray, goal: np.ndarray) -> float:
    """CAPT's separation bound ``D_A D_B / sqrt(D_A² + D_B²)``: the smallest of
    ``sqrt((1 - s)² D_A² + s² D_B²)`` over ``s``, which bounds every pair from below."""
    a, b = smallest_spacing(start), smallest_spacing(goal)
    return a * b / float(np.hypot(a, b))


def show_formation(n_quads: int, layout: str = "grid", to: str = "disc", spacing: float = 2.0, watch: int = 2,
                   transition_start: float = TRANSITION_START, transition_duration: float = TRANSITION_DURATION,
                   start: str = "slots", name: str | None = None, path: dict | None = None) -> Formation:
    """A show: :func:`~quadfmi.ssp.formations.generate_formation`'s formation flying ``layout``,
    then changing to ``to`` (a layout or a slot file, centred on ``layout``'s centre).

    Parameters
    ----------
    n_quads, layout, spacing, start, path
        As :func:`~quadfmi.ssp.formations.generate_formation` (``start`` ``slots`` by default:
        the show starts formed).
    to : str
        The goal shape: a layout name or a slot file (:func:`read_slot_file`).
    watch : int
        Each follower's supervisor watches the ``watch`` earlier quads whose planned paths come
        closest to its own over the show (:func:`closest_approach`).
    transition_start, transition_duration : float
        ``T0`` and ``TD`` (s) of the reference's transition (``TD > 0``); the flight stops
        ``TD`` after it ends, and at 20 s at the earliest.
    name : str, optional
        System name (default ``<layout>-to-<shape><n_quads>``).

    Returns
    -------
    Formation
        Its quads with their goal offsets, its path with the transition's parameters.
    """
    if not (np.isfinite(transition_start) and transition_start >= 0.0):
        raise ValueError(f"transition start = {transition_start} s must be a time >= 0")
    if not (np.isfinite(transition_duration) and transition_duration > 0.0):
        raise ValueError(f"transition duration = {transition_duration} s must be > 0")
    label = Path(to).stem if to not in LAYOUTS else to
    formation = generate_formation(n_quads, layout, spacing, watch=watch, start=start, path=path,
                                   name=name or f"{layout}-to-{label}{n_quads}")
    first = np.array([q.offset for q in formation.quads], dtype=float)
    goal = shape_offsets(to, n_quads, spacing)
    goal = goal - goal.mean(axis=0) + first.mean(axis=0)
    goal = goal[capt_assignment(first, goal)]
    closest = closest_approach(first, goal)
    names = [q.name for q in formation.quads]
    quads = []
    for i, quad in enumerate(formation.quads):
        earlier = sorted(range(i), key=lambda j: (closest[i, j], j))[:watch]
        quads.append(replace(quad, goal_offset=(float(goal[i, 0]), float(goal[i, 1])),
                             watches=tuple(names[j] for j in earlier)))
    timing = {"transition_start": float(transition_start), "transition_duration": float(transition_duration)}
    stop = max(20.0, transition_start + 2.0 * transition_duration)
    text = (f"{n_quads} quads: a {layout} {spacing:g} m apart changing to a {label} from {transition_start:g} s "
            f"over {transition_duration:g} s, each supervisor watching the {watch} earlier quads whose planned "
            "paths come closest")
    return replace(formation, quads=tuple(quads), path={**formation.path, **timing}, stop_time=stop,
                   description=text)


def planned_offsets(formation: Formation, times: np.ndarray) -> np.ndarray:
    """The ``(len(times), n, 2)`` slot offsets of a show at ``times`` (the reference law's)."""
    from quadfmi.laws.reference import smoothstep_jet

    t0, td = formation.path["transition_start"], formation.path["transition_duration"]
    s = smoothstep_jet(np.clip((np.asarray(times, dtype=float) - t0) / td, 0.0, 1.0))[0]
    first = np.array([q.offset for q in formation.quads], dtype=float)
    goal = np.array([q.goal_offset for q in formation.quads], dtype=float)
    return (1.0 - s)[:, None, None] * first + s[:, None, None] * goal
