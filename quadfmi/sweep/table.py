"""The files of a sweep: the columns and rows of ``sweep.csv`` (and its resume), ``sweep.json``."""

from __future__ import annotations

import csv
import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

from quadfmi.output import write_file_atomically
from quadfmi.sweep.points import SweepError

SWEEP_CSV = "sweep.csv"
SWEEP_JSON = "sweep.json"
SWEEP_FIGURE = "sweep.png"
#: The settings that identify a sweep: a resume must agree on all of them.
IDENTITY_KEYS = ("ssp_sha256", "parameter_set", "stop_time", "step", "vary", "sample", "samples",
                 "seed", "collision_distance")


def system_layout(ssd) -> dict:
    """Quads, pairs, supervised quads and followers of a system, in the order RunSummary uses."""
    names = [element.name for element in ssd.system.elements]
    quads = [n[: -len("_plant")] for n in names if n.endswith("_plant")]
    return {"pairs": [f"{a}-{b}" for a, b in itertools.combinations(quads, 2)],
            "supervised": [q for q in quads if f"{q}_supervisor" in names],
            "followers": [q for q in quads[1:] if f"{q}_reference" in names],
            "slotted": [q for q in quads if f"{q}_reference" in names]}


def table_columns(varied: list[str], layout: dict) -> list[str]:
    """The columns of ``sweep.csv``: the run, the values varied, its outcome, per pair, supervised
    quad and follower its figures (``layout``: :func:`system_layout`), the worker."""
    columns = ["run", *varied, "status", "message", "min_distance", "collided"]
    for pair in layout["pairs"]:
        columns += [f"{pair}.min_distance", f"{pair}.t_min", f"{pair}.collided"]
    for quad in layout["supervised"]:
        columns += [f"{quad}.activations", f"{quad}.active_time"]
    columns += [f"{quad}.formation_error_rms" for quad in layout["followers"]]
    columns += [f"{quad}.final_error" for quad in layout["slotted"]]
    return columns + ["wall_seconds", "worker"]


def table_row(index: int, point: dict, outcome: dict) -> dict:
    """The row of ``sweep.csv`` for run ``index`` at ``point`` with its worker's ``outcome``."""
    row = {"run": index, **point, "status": outcome["status"], "message": outcome.get("message", ""),
           "wall_seconds": outcome["wall_seconds"], "worker": outcome["worker"]}
    summary = outcome.get("summary")
    if summary is None:
        return row
    pairs = summary["pairs"]
    closest = min(pairs, key=lambda p: p["min_distance"]) if pairs else None
    row["min_distance"] = closest["min_distance"] if closest else math.nan
    row["collided"] = any(p["collision"] for p in pairs)
    for p in pairs:
        pair = f"{p['a']}-{p['b']}"
        row.update({f"{pair}.min_distance": p["min_distance"], f"{pair}.t_min": p["t_min"],
                    f"{pair}.collided": p["collision"]})
    for s in summary["supervisors"]:
        row[f"{s['quad']}.activations"] = len(s["activations"])
        row[f"{s['quad']}.active_time"] = float(sum(off - on for on, off in s["activations"]))
    for e in summary["formation_error_rms"]:
        row[f"{e['quad']}.formation_error_rms"] = e["rms"]
    for e in summary.get("final_error", ()):
        row[f"{e['quad']}.final_error"] = e["error"]
    return row


def done_runs(path: Path, columns: list[str]) -> set[int]:
    """Runs with a complete row in ``sweep.csv``; a torn last line (a kill mid-write) is cut off."""
    if not path.exists():
        return set()
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
        path.write_text(text)
    lines = list(csv.reader(text.splitlines()))
    if not lines:
        return set()
    if lines[0] != columns:
        raise SweepError(f"{path}: its columns are not this sweep's (expected {', '.join(columns)}); "
                         "use another output folder")
    return {int(fields[0]) for fields in lines[1:] if len(fields) == len(columns)}


def package_versions() -> dict:
    """The versions of the packages a sweep's results depend on (kept in ``sweep.json``)."""
    import dask
    import distributed
    import fmpy

    import quadfmi

    return {"quadfmi": quadfmi.__version__, "fmpy": fmpy.__version__, "dask": dask.__version__,
            "distributed": distributed.__version__, "numpy": np.__version__,
            "python": sys.version.split()[0]}


def write_description(out: Path, description: dict) -> None:
    """Write ``sweep.json``, or check that the one there describes the same sweep (a resume)."""
    path = out / SWEEP_JSON
    if path.exists():
        try:
            before = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise SweepError(f"{path}: not readable JSON ({exc}); use another output folder") from exc
        differ = [k for k in IDENTITY_KEYS if before.get(k) != description[k]]
        if differ:
            raise SweepError(f"{path}: describes another sweep (differs in {', '.join(differ)}); "
                             "use another output folder, or remove it to start over")
    write_file_atomically(path, json.dumps(description, indent=2) + "\n")
