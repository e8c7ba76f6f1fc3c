"""`quadfmi run`: co-simulate a formation, write results, summary and figures.

Library entry point: :func:`run_formation`. Files written into the output folder
(each written to a temporary name and renamed, so a failed run leaves none
half-written, and results of a failed run are never written at all):

``results.csv``
    ``time`` then one ``component.variable`` column per output (fmpy's CSV format),
    sampled every ``output_interval``.
``summary.json``
    ``pairs`` (minimum distance of every pair of quads and when), ``supervisors``
    (intervals during which each supervisor was active), ``formation_error_rms``
    (per follower, over the second half of the run), and the run's settings and speed.
``top_view.png``, ``distances.png``, ``controls_<quad>.png``
    The paper's Figs. 4/6, 5/7 and 8.
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from quadfmi.build import PROJECT_DIR, build
from quadfmi.master import SimulationError, SSPError, read_system, read_parameter_set, simulate
from quadfmi.ssp import SSD_NAME, pack_ssp

#: Pairs of quads closer than this are reported as colliding (m).
COLLISION_DISTANCE = 0.1


def resolve_ssp(path: Path | str) -> Path:
    """An ``.ssp`` archive for ``path``: the archive itself, or a source folder packed with the built FMUs."""
    path = Path(path)
    if path.is_dir():
        if not (path / SSD_NAME).exists():
            raise SSPError(f"{path}: a folder but not an SSP source (no {SSD_NAME})")
        artefacts = build(PROJECT_DIR / "build")
        archive = artefacts.get(f"{path.name}.ssp")
        if archive is None or path.resolve() != (PROJECT_DIR / "ssp" / path.name).resolve():
            archive = pack_ssp(path, PROJECT_DIR / "build" / "fmus", PROJECT_DIR / "build" / "ssp" / f"{path.name}.ssp")
        return archive
    if not path.exists():
        raise SSPError(f"{path}: no such file or folder")
    return path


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


def _atomic_write(path: Path, write) -> None:
    """Write through ``write(tmp_path)`` then rename onto ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def run_formation(ssp, parameter_set: str | None = None, stop_time: float | None = None,
                  step: float | None = None, out_dir=None, output_interval: float = 0.01,
                  figures: bool = True, progress=None) -> dict:
    """Co-simulate an SSP, write ``results.csv``, ``summary.json`` and the figures; return the summary.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive or SSP source folder (packed with the built FMUs first).
    parameter_set, stop_time, step
        As in :func:`quadfmi.master.simulate`.
    out_dir : path, optional
        Output folder (default ``results/<ssp>-<set>``).
    output_interval : float
        Sampling interval of ``results.csv`` (the summary uses every step).
    figures : bool
        Write the figures.
    progress : callable, optional
        Progress callback, see :func:`quadfmi.master.simulate`.
    """
    archive = resolve_ssp(ssp)
    ssd = read_system(archive)
    parameters = read_parameter_set(archive, parameter_set, ssd=ssd)  # an unknown set fails here
    stats: dict = {}
    result = simulate(archive, parameter_set=parameter_set, stop_time=stop_time, step=step,
                      progress=progress, stats=stats)
    step = stats["step"]
    set_name = parameter_set or "default"
    out = Path(out_dir) if out_dir is not None else Path("results") / f"{archive.stem}-{set_name}"
    out.mkdir(parents=True, exist_ok=True)

    summary = {"ssp": str(archive), "parameter_set": parameter_set, "stop_time": float(result["time"][-1]),
               "step": step, **summarize(result),
               "watched_pairs": [list(p) for p in watched_pairs(ssd, parameters)],
               "wall_time": stats["wall_time"], "fmu_time": stats["fmu_time"],
               "real_time_factor": (result["time"][-1] - result["time"][0]) / stats["wall_time"]}
    every = max(1, round(output_interval / step))
    from fmpy.util import write_csv

    _atomic_write(out / "results.csv", lambda tmp: write_csv(tmp, result[::every]))
    if figures:
        from quadfmi import plots

        for name, figure in plots.formation_figures(result, summary, parameters).items():
            _atomic_write(out / name, lambda tmp, f=figure: f.savefig(tmp, dpi=120, format="png"))
            plots.close(figure)
    _atomic_write(out / "summary.json", lambda tmp: Path(tmp).write_text(json.dumps(summary, indent=2)))
    summary["out_dir"] = str(out)
    return summary


def format_summary(summary: dict) -> str:
    lines = [f"{summary['ssp']} [{summary['parameter_set'] or 'default'}]: "
             f"{summary['stop_time']:g} s at h = {summary['step']:g} s, "
             f"wall {summary['wall_time']:.1f} s (real-time factor {summary['real_time_factor']:.1f})"]
    for p in summary["pairs"]:
        flag = "  COLLISION" if p["collision"] else ""
        lines.append(f"  d({p['a']}, {p['b']}): min {p['min_distance']:.3f} m at t = {p['t_min']:.3f} s{flag}")
    for s in summary["supervisors"]:
        if s["activations"]:
            spans = ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in s["activations"])
            lines.append(f"  {s['quad']} supervisor active {len(s['activations'])}x: {spans} s")
    for e in summary["formation_error_rms"]:
        lines.append(f"  {e['quad']} formation error RMS (t >= {e['from_time']:g} s): {e['rms']:.4f} m")
    lines.append(f"  results in {summary['out_dir']}")
    return "\n".join(lines)


class _ProgressBar:
    def __init__(self, stream=sys.stderr, width=40):
        self.stream, self.width = stream, width

    def __call__(self, fraction: float) -> None:
        filled = int(round(self.width * fraction))
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%")
        if fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()


def run_cli(args) -> int:
    from quadfmi.cli import UserError

    try:
        summary = run_formation(args.ssp, parameter_set=args.parameter_set, stop_time=args.stop_time,
                                step=args.step, out_dir=args.out, figures=not args.no_figures,
                                progress=_ProgressBar())
    except SSPError as exc:
        raise UserError(str(exc)) from exc
    except SimulationError as exc:
        print(f"\nquadfmi run: simulation failed: {exc}", file=sys.stderr)
        return 1
    print(format_summary(summary))
    return 0
