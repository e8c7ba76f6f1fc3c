"""`quadfmi run`: co-simulate a formation, write results, summary and figures.

Library entry point: :func:`run_formation`. The output folder is written as a whole
(:func:`quadfmi.output.results_folder`: staged beside it, then renamed onto it), so a failed or
interrupted run leaves no partial folder and a rerun no stale files; results of a failed run are
never written at all. Its files:

``results.csv`` (or ``results.npy``)
    ``time`` then one ``component.variable`` column per recorded output (all, or those matching
    ``outputs``), sampled every ``output_interval``, streamed to disk as the master steps
    (:mod:`quadfmi.master.results`: fmpy's CSV layout, or NumPy's ``.npy`` for long or wide runs).
``summary.json``
    ``pairs`` (minimum distance of every pair of quads and when), ``supervisors``
    (intervals during which each supervisor was active), ``formation_error_rms``
    (per follower, over the second half of the run), all computed over every step as the master
    steps (:class:`quadfmi.master.summary.RunSummary`), and the run's settings and speed.
``top_view.png``, ``distances.png``, ``controls_<quad>.png``
    The paper's Figs. 4/6, 5/7 and 8, drawn from the recorded rows (left out, and said so in the
    summary, when the recorded outputs lack what a figure shows).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from quadfmi.errors import SSPError
from quadfmi.fmu.build import build
from quadfmi.fmu.build_cache import inputs_digest
from quadfmi.master import simulate
from quadfmi.master.results import FORMATS
from quadfmi.master.summary import RunSummary, watched_pairs
from quadfmi.output import check_output_folder, results_folder
from quadfmi.paths import PROJECT_DIR
from quadfmi.ssp.reader import choose_parameter_set, communication_steps, parameter_sets, read_parameter_set, read_system
from quadfmi.ssp.writer import SSD_NAME, pack_ssp, referenced_fmus

def resolve_ssp(path: Path | str) -> Path:
    """An ``.ssp`` archive for ``path``: the archive itself, or a source folder packed with the built FMUs.

    A folder of the project's ``ssp/`` is the archive ``quadfmi build`` packs, ``build/ssp/<name>.ssp``.
    Any other source folder is packed into ``build/ssp-sources/<name>-<digest>.ssp``, keyed by the
    SHA-256 of its path and contents and of the FMUs it names: never onto the project's archive of
    the same name, and never reused once a file of it changed.
    """
    path = Path(path)
    if path.is_dir():
        if not (path / SSD_NAME).exists():
            raise SSPError(f"{path}: a folder but not an SSP source (no {SSD_NAME})")
        build_dir = PROJECT_DIR / "build"
        artefacts = build(build_dir)
        if path.resolve() == (PROJECT_DIR / "ssp" / path.name).resolve():
            return artefacts[f"{path.name}.ssp"]
        fmus = [build_dir / "fmus" / Path(s).name for s in referenced_fmus(path / SSD_NAME)]
        digest = inputs_digest([p for p in path.rglob("*") if p.is_file()] + [f for f in fmus if f.exists()])
        archive = build_dir / "ssp-sources" / f"{path.name}-{digest[:16]}.ssp"
        return archive if archive.exists() else pack_ssp(path, build_dir / "fmus", archive)
    if not path.exists():
        raise SSPError(f"{path}: no such file or folder")
    return path


def run_formation(ssp, parameter_set: str | None = None, stop_time: float | None = None,
                  step: float | None = None, start_values: dict | None = None, out_dir=None,
                  output_interval: float = 0.01, outputs=None, results_format: str = "csv",
                  figures: bool = True, progress=None) -> dict:
    """Co-simulate an SSP, write ``results.csv``, ``summary.json`` and the figures; return the summary.

    Everything the user gave is checked before the simulation starts (the archive, the parameter
    set, the stop time and step, the output folder); the start values when the FMUs are loaded.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive or SSP source folder (packed with the built FMUs first).
    parameter_set, stop_time, step, start_values
        As in :func:`quadfmi.master.simulate`; the summary names the set applied (the first when
        ``parameter_set`` is None).
    out_dir : path, optional
        Output folder (default ``results/<ssp>-<set>``): missing, empty or an earlier results folder.
    output_interval : float
        Sampling interval of the results file (the summary uses every step).
    outputs : sequence of str, optional
        Glob patterns of the recorded ``component.variable`` columns (default: all).
    results_format : {"csv", "npy"}
        ``results.csv`` (fmpy's CSV) or ``results.npy`` (NumPy, for long or wide runs).
    figures : bool
        Write the figures.
    progress : callable, optional
        Progress callback, see :func:`quadfmi.master.simulate`.

    Raises
    ------
    quadfmi.errors.SSPError, quadfmi.errors.UserError
        Bad input (before the run).
    quadfmi.errors.SimulationError
        The run failed (nothing is written).
    """
    archive = resolve_ssp(ssp)
    ssd = read_system(archive)
    applied = choose_parameter_set(archive, parameter_sets(ssd), parameter_set)
    parameters = read_parameter_set(archive, applied, ssd=ssd)
    start, step, n_steps = communication_steps(archive, stop_time, step)
    if f".{results_format}" not in FORMATS:
        raise SSPError(f"results format {results_format!r}: use one of "
                       f"{', '.join(f[1:] for f in FORMATS)}")
    set_label = applied if applied is not None else "none"
    out = Path(out_dir) if out_dir is not None else Path("results") / f"{archive.stem}-{set_label}"
    check_output_folder(out)
    stats: dict = {}
    on_the_fly = RunSummary(start, start + n_steps * step)
    with results_folder(out) as staging:
        results_file = staging / f"results.{results_format}"
        recorded = simulate(archive, parameter_set=applied, stop_time=stop_time, step=step,
                            start_values=start_values, output_interval=output_interval,
                            outputs=outputs, results_file=results_file, observers=[on_the_fly],
                            progress=progress, stats=stats)
        summary = {"ssp": str(archive), "parameter_set": set_label,
                   "start_values": dict(start_values or {}),
                   "stop_time": start + n_steps * step, "step": step, **on_the_fly.result(),
                   "watched_pairs": [list(p) for p in watched_pairs(ssd, parameters)],
                   "results": results_file.name, "output_interval": output_interval,
                   "wall_time": stats["wall_time"], "fmu_time": stats["fmu_time"],
                   "real_time_factor": n_steps * step / stats["wall_time"]}
        if figures:
            from quadfmi import plots

            drawn = plots.formation_figures(recorded, summary, parameters)
            summary["figures"] = sorted(drawn)
            for name, figure in drawn.items():
                try:
                    figure.savefig(staging / name, dpi=120, format="png")
                finally:
                    plots.close(figure)
        (staging / "summary.json").write_text(json.dumps(summary, indent=2))
    summary["out_dir"] = str(out)
    return summary


def format_summary(summary: dict) -> str:
    lines = [f"{summary['ssp']} [{summary['parameter_set']}]: "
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
    """A one-line progress bar on ``stream`` (default: the ``sys.stderr`` of the moment it is
    created, not of the moment this module was imported)."""

    def __init__(self, stream=None, width=40):
        self.stream, self.width = stream if stream is not None else sys.stderr, width

    def __call__(self, fraction: float) -> None:
        filled = int(round(self.width * fraction))
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%")
        if fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()


def parse_start_values(assignments: list[str] | None) -> dict[str, str]:
    """``["comp.var=VALUE", ...]`` -> ``{"comp.var": "VALUE"}`` (the master parses each value by the
    variable's type and names what it cannot use)."""
    values = {}
    for text in assignments or []:
        key, equals, value = text.partition("=")
        component, dot, variable = key.strip().partition(".")
        if not equals or not dot or not component or not variable or not value.strip():
            raise SSPError(f"--start-value {text!r}: expected COMPONENT.VARIABLE=VALUE")
        values[key.strip()] = value.strip()
    return values


def run_cli(args) -> int:
    """Entry point of ``quadfmi run``: errors propagate to :func:`quadfmi.cli.main`."""
    summary = run_formation(args.ssp, parameter_set=args.parameter_set, stop_time=args.stop_time,
                            step=args.step, start_values=parse_start_values(args.start_value),
                            out_dir=args.out, output_interval=args.output_interval,
                            outputs=args.outputs, results_format=args.results_format,
                            figures=not args.no_figures, progress=_ProgressBar())
    print(format_summary(summary))
    return 0
