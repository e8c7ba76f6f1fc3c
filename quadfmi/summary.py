"""What a formation run measured: pair distances, supervisor activity, formation error.

The numbers of ``summary.json`` (:func:`summarize`) from a co-simulation result (the structured
array of :func:`quadfmi.master.simulate`), and the small readers the figures share.
"""

from __future__ import annotations

import itertools

import numpy as np

#: Pairs of quads closer than this are reported as colliding (m).
COLLISION_DISTANCE = 0.1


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
