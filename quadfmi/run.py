"""`quadfmi run`: co-simulate a formation, write results, summary and figures.

Library entry point: :func:`run_formation`. The output folder is written as a whole
(:func:`quadfmi.output.results_folder`: staged beside it, then renamed onto it), so a failed or
interrupted run leaves no partial folder and a rerun no stale files; results of a failed run are
never written at all. Its manifest (:data:`quadfmi.output.MANIFEST`) lists its files: a rerun
replaces a folder that holds only those, and refuses one that holds anything else. An animation
that ``quadfmi animate`` added to the folder is redrawn by the rerun, with the options it was
drawn with (it never shows an earlier run's flight, and is never deleted). Its files:

``results.csv`` (or ``results.npy``)
    ``time`` then one ``component.variable`` column per recorded output (all, or those matching
    ``outputs``), sampled every ``output_interval``, streamed to disk as the master steps
    (:mod:`quadfmi.master.results`: fmpy's CSV layout, or NumPy's ``.npy`` for long or wide runs).
    Above :data:`WIDE_RECORDING` outputs (100 quads, about 40 with the radio) the defaults are
    ``results.npy`` of what the views need (:data:`VIEW_OUTPUTS`).
``summary.json``
    ``pairs`` (minimum distance of every pair of quads and when), ``supervisors``
    (intervals during which each supervisor was active), ``formation_error_rms``
    (per follower, over the second half of the run), all computed over every step as the master
    steps (:class:`quadfmi.formation.summary.RunSummary`), and the run's settings and speed.
``top_view.png``, ``distances.png``, ``controls_<quad>.png``
    The paper's Figs. 4/6, 5/7 and 8, drawn from the recorded rows (left out, and said so in the
    summary, when the recorded outputs lack what a figure shows).
``report.html``, ``flight.mp4``
    The interactive report (:mod:`quadfmi.views.report`, unless ``report=False``) and the animation
    (:mod:`quadfmi.views.animate`, if ``animate=True``).
"""

from __future__ import annotations

import errno
import json
from pathlib import Path

from quadfmi.engines.recording import simulator
from quadfmi.errors import SimulationError, SSPError, UserError
from quadfmi.formation.summary import RunSummary, unwatched_close_pairs, watched_pairs
from quadfmi.garbage import collection_paused, paused_to_the_end
from quadfmi.master.plan import RunPlan
from quadfmi.master.results import Decimated
from quadfmi.output import check_output_folder, results_folder
from quadfmi.progress import ProgressBar, size_text
from quadfmi.run_plan import (MAX_STEPS, VIEW_OUTPUTS, WIDE_RECORDING, check_steps, default_recording,  # noqa: F401
                              plan_run)
from quadfmi.views.flight import FIGURE_COLUMNS, columns_of, positions_recorded, supervision

#: Results files above this size (bytes) are announced by a one-line warning before the run.
WARN_BYTES = 1 << 30
#: Bytes a value takes in a results file (``.csv``: a shortest round-trip float and its comma,
#: about 20 characters; a Boolean 2), for the estimate made before the run.
CSV_FLOAT_BYTES, CSV_BOOLEAN_BYTES = 20, 2
#: Rows of the decimated copy the figures are drawn from (whatever the length of the run).
FIGURE_ROWS = 4096


def results_bytes(results_format: str, rows: int, dtype) -> int:
    """The size a results file of ``rows`` rows of ``dtype`` takes (``npy`` exact, ``csv`` about)."""
    if results_format == "npy":
        return rows * dtype.itemsize
    booleans = sum(dtype[name] == bool for name in dtype.names)
    return rows * (CSV_FLOAT_BYTES * (len(dtype.names) - booleans) + CSV_BOOLEAN_BYTES * booleans)


def check_room(steps: int, size: int, folder: Path, force: bool = False) -> None:
    """Refuse (:class:`~quadfmi.errors.UserError`) a run whose results (``size`` bytes) would not
    fit the free space of ``folder`` (the staged results folder: named by its parent), unless ``force``; warn in one line above :data:`WARN_BYTES`."""
    import shutil
    import warnings

    free = shutil.disk_usage(folder).free
    if size > free and not force:
        raise UserError(f"the results would take about {size_text(size)} and {folder.parent} has {size_text(free)} free "
                        "(--output-interval or --outputs record less; --force to run anyway)")
    if size > WARN_BYTES:
        warnings.warn(f"the results will take about {size_text(size)} ({steps:.3g} steps); "
                      "--output-interval or --outputs record less")


def _write_views(staging: Path, summary: dict, report: bool, animate: bool, progress, redrawn: dict) -> None:
    """``summary.json``, then ``report.html`` and ``flight.mp4`` drawn from the folder (neither when
    the quads' positions were not recorded), then the animations ``redrawn`` names
    (``{file name: {"options": animate's options}}``, the earlier folder's)."""
    drawable = bool(positions_recorded(columns_of(staging / summary["results"])))
    summary["report"] = "report.html" if report and drawable else None
    summary["animation"] = "flight.mp4" if animate and drawable else None
    (staging / "summary.json").write_text(json.dumps(summary, indent=2))
    if summary["report"]:
        from quadfmi.views.report import write_report

        write_report(staging)
    from quadfmi.views.animate import animate as write_animation
    from quadfmi.output import record_file

    if summary["animation"]:
        write_animation(staging, progress=progress)
        record_file(staging, summary["animation"], "quadfmi run", digest=False)   # the run's, not animate's
    for name, entry in redrawn.items():
        if name != summary["animation"]:
            if not drawable:
                raise UserError(f"{name}: drawn by quadfmi animate into the earlier results, and this run records "
                                "no quad positions to redraw it from; move it away first")
            write_animation(staging, out=staging / name, progress=progress, **entry["options"])


def run_formation(ssp, parameter_set: str | None = None, stop_time: float | None = None,
                  step: float | None = None, start_values: dict | None = None, out_dir=None,
                  output_interval: float | None = None, outputs=None, results_format: str | None = None,
                  figures: bool = True, progress=None, figures_for=(), force: bool = False,
                  report: bool = True, animate: bool = False, threads: int | None = None,
                  algorithm: str | None = None, scenario=None, engine: str | None = None) -> dict:
    """Co-simulate an SSP, write ``results.csv``, ``summary.json`` and the figures; return the summary.

    Everything the user gave is checked before the simulation starts (the archive, the parameter
    set, the stop time and step, the output folder, the number of steps against
    :data:`MAX_STEPS`: :func:`check_steps`); the start values and the free disk space
    (:func:`check_room`) when the FMUs are loaded, before the first step. Memory stays bounded whatever the length of the run: the results stream to
    their file, the summary is accumulated by the step loop and the figures are drawn from a
    decimated copy of the recorded rows (:data:`FIGURE_ROWS`). A results file that the disk
    cannot hold is a :class:`~quadfmi.errors.SimulationError` (nothing is kept).

    Parameters
    ----------
    ssp : path or RunPlan
        ``.ssp`` archive or SSP source folder (packed with the built FMUs first), with the run's
        options from ``parameter_set`` to ``engine`` (:func:`plan_run`); or the run's plan,
        then none of them may be given.
    parameter_set, stop_time, step, start_values
        As in :func:`quadfmi.master.simulate`; the summary names the set applied (the first when
        ``parameter_set`` is None).
    out_dir : path, optional
        Output folder (default ``results/<ssp>-<set>``): missing, empty or an earlier results
        folder holding nothing its manifest does not list.
    output_interval : float, optional
        Sampling interval of the results file (the summary uses every step); default
        :data:`quadfmi.defaults.RUN_OUTPUT_INTERVAL`.
    outputs : sequence of str, optional
        Glob patterns of the recorded ``component.variable`` columns (default: all; above
        :data:`WIDE_RECORDING` outputs :data:`VIEW_OUTPUTS`).
    results_format : {"csv", "npy"}, optional
        ``results.csv`` (fmpy's CSV) or ``results.npy`` (NumPy, for long or wide runs); default
        ``csv``, above :data:`WIDE_RECORDING` outputs ``npy``.
    figures : bool
        Write the figures.
    report : bool
        Write ``report.html`` (:func:`quadfmi.views.report.write_report`).
    animate : bool
        Write ``flight.mp4`` (:func:`quadfmi.views.animate.animate`, its defaults).
    threads : int, optional
        Threads of the step loop (:func:`quadfmi.master.simulate`; default
        :data:`quadfmi.defaults.THREADS`).
    algorithm : {"gauss-seidel", "jacobi"}, optional
        The coupling algorithm (:func:`quadfmi.master.simulate`; default Gauss-Seidel).
    scenario : path, optional
        A scenario file (:mod:`quadfmi.master.scenario`), read and checked before the first step;
        its events as carried out are the summary's ``events``.
    engine : {"master", "libcosim", "ecos", "fmpy"}, optional
        The engine that runs it (:func:`quadfmi.engines.recording.simulator`; default the master).
    progress : callable, optional
        Progress callback, see :func:`quadfmi.master.simulate`; if it has a ``plan`` method,
        that is given the run's plan before the first step too.
    figures_for : sequence of str
        Quads whose controls figure is drawn although their supervisor never acted.
    force : bool
        Run even past :data:`MAX_STEPS` or the free disk space.

    Raises
    ------
    quadfmi.errors.SSPError, quadfmi.errors.UserError
        Bad input (before the run).
    quadfmi.errors.SimulationError
        The run failed, or the disk filled up (nothing is written).
    """
    options = dict(parameter_set=parameter_set, stop_time=stop_time, step=step, start_values=start_values,
                   output_interval=output_interval, outputs=outputs, results_format=results_format,
                   threads=threads, algorithm=algorithm, scenario=scenario, engine=engine)
    # the whole command: reading, set-up, loop and views keep what they make (garbage.py)
    with collection_paused():
        run = simulator(ssp.engine if isinstance(ssp, RunPlan) else engine)   # an unknown engine: first
        plan = plan_run(ssp, **options, figures_for=figures_for)
        return _run_planned(run, plan, out_dir=out_dir, figures=figures, progress=progress,
                            figures_for=figures_for, force=force, report=report, animate=animate)


def _run_planned(run, plan: RunPlan, out_dir, figures: bool, progress, figures_for, force: bool,
                 report: bool, animate: bool) -> dict:
    """:func:`run_formation` of a plan, by ``run`` (the engine's simulator)."""
    check_steps(plan.n_steps, force)
    archive, system, start = plan.ssp, plan.system, plan.start
    quads = {e.name[: -len("_plant")] for e in system.ssd.system.elements if e.name.endswith("_plant")}
    for quad in figures_for:
        if quad not in quads:
            raise UserError(f"--figures-for {quad}: {archive} has no quad {quad!r} "
                            f"(quads: {', '.join(sorted(quads))})")
    out = Path(out_dir) if out_dir is not None else Path("results") / f"{archive.stem}-{plan.set_label}"
    redrawn = _animations(out, check_output_folder(out))
    stats: dict = {}
    on_the_fly = RunSummary(start, plan.stop)
    decimated = Decimated(FIGURE_ROWS, FIGURE_COLUMNS) if figures else None
    with results_folder(out, writer="quadfmi run") as staging:
        results_file = staging / f"results.{plan.results_format}"

        def sized(info):
            size = results_bytes(plan.results_format, info["rows"], info["dtype"])
            check_room(info["steps"], size, staging, force)
            if hasattr(progress, "plan"):
                progress.plan(info["steps"], size)

        try:
            observers = [on_the_fly, decimated] if figures else [on_the_fly]
            run(plan, results_file=results_file, observers=observers, progress=progress, stats=stats, plan=sized)
            summary, parameters = _summary(plan, stats, on_the_fly, results_file)
            summary["unwatched_close_pairs"] = unwatched_close_pairs(summary["pairs"], summary["watched_pairs"], parameters)
            if figures:
                _write_figures(staging, decimated.rows(), summary, parameters, figures_for)
            _write_views(staging, summary, report, animate, progress, redrawn)
        except OSError as exc:
            if exc.errno not in _DISK_FULL:
                raise
            raise SimulationError(f"results folder {out}: {exc.strerror} while writing "
                                  f"{Path(exc.filename).name if exc.filename else 'the results'}; "
                                  "nothing was kept") from None
    summary["out_dir"] = str(out)
    return summary


def _summary(plan: RunPlan, stats: dict, on_the_fly: RunSummary, results_file: Path) -> tuple[dict, dict]:
    """``summary.json`` of a run of ``plan`` (before the figures and views), and the parameters
    as the run set them."""
    system, parameters = plan.system, stats["applied"]     # the set and the start values, as set
    summary = {"ssp": str(plan.ssp), "system": system.ssd.name, "parameter_set": plan.set_label,
               "start_values": dict(plan.start_values), "engine": plan.engine,
               "stop_time": plan.stop, "step": plan.step, **on_the_fly.result(),
               "watched_pairs": [list(p) for p in watched_pairs(system.ssd, parameters)],
               "supervision": supervision(watched_pairs(system.ssd, parameters), parameters),
               "results": results_file.name, "outputs": None if plan.outputs is None else list(plan.outputs),
               "output_interval": plan.output_interval,
               **{key: stats[key] for key in ("wall_time", "fmu_time", "setup_time", "threads",
                                              "algorithm", "events")},
               "real_time_factor": plan.n_steps * plan.step / stats["wall_time"]}
    return summary, parameters


#: The options of :func:`quadfmi.views.animate.animate` a manifest records for each animation.
_ANIMATION_OPTIONS = {"fps", "speed", "view", "dpi"}


def _animations(folder: Path, files: dict) -> dict:
    """The entries of the manifest ``files`` of ``folder`` that ``quadfmi animate`` wrote, their
    options checked (one line naming the manifest when they are not animate's)."""
    from quadfmi.output import MANIFEST

    drawn = {name: entry for name, entry in files.items() if entry.get("written_by") == "quadfmi animate"}
    for name, entry in drawn.items():
        options = entry.get("options")
        if not isinstance(options, dict) or not set(options) <= _ANIMATION_OPTIONS:
            raise UserError(f"{folder / MANIFEST}: {name} has no options of quadfmi animate to redraw it with")
    return drawn


def _write_figures(folder: Path, rows, summary: dict, parameters: dict, figures_for) -> None:
    """Draw the figures into ``folder``; name them in ``summary["figures"]``, and those left out
    (columns not recorded, controls of quads not drawn) in ``summary["figures_left_out"]``."""
    from quadfmi.views import plots

    missing: dict = {}
    summary["figures"] = plots.save_formation_figures(folder, rows, summary, parameters,
                                                      figures_for=figures_for, left_out=missing)
    left_out = {name: f"needs {', '.join(columns[:3])}{' ...' if len(columns) > 3 else ''} (not recorded)"
                for name, columns in missing.items()}
    unshown = [s["quad"] for s in summary["supervisors"]
               if s["activations"] and f"controls_{s['quad']}.png" not in summary["figures"]
               and f"controls_{s['quad']}.png" not in missing]
    if unshown:
        left_out["controls_<quad>.png"] = (f"{len(unshown)} more quads whose supervisor acted "
                                           f"({', '.join(unshown[:3])}{', ...' if len(unshown) > 3 else ''}); "
                                           "--figures-for QUAD draws one")
    if left_out:
        summary["figures_left_out"] = left_out


#: What a write returns when the disk (or the file-size limit) is full.
_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


#: Pairs listed on stdout (the closest ones; summary.json keeps every pair, or above
#: :data:`quadfmi.formation.summary.ALL_PAIRS_QUADS` quads those within reach).
LISTED_PAIRS = 10


def format_summary(summary: dict) -> str:
    """The run in a few lines: the closest :data:`LISTED_PAIRS` pairs, the supervisors that acted,
    the formation error (followers' RMS, or its range for many), counts of the rest."""
    lines = [f"{summary['ssp']} [{summary['parameter_set']}]: "
             f"{summary['stop_time']:g} s at h = {summary['step']:g} s, "
             f"wall {summary['wall_time']:.1f} s (real-time factor {summary['real_time_factor']:.1f}, "
             f"{summary['threads']} thread{'s' if summary['threads'] > 1 else ''}), "
             f"set-up {summary['setup_time']:.2f} s"]
    pairs = sorted(summary["pairs"], key=lambda p: p["min_distance"])
    collisions = sum(p["collision"] for p in pairs)
    near = summary.get("pair_reach")
    if near and not near["within_reach"]:
        lines.append(f"  no pair of the {near['pairs']} came within {near['reach']:g} m")
    elif near:
        lines.append(f"  {near['within_reach']} of {near['pairs']} pairs within {near['reach']:g} m at some step, "
                     f"{near['colliding']} colliding; the {min(LISTED_PAIRS, len(pairs))} closest "
                     f"(summary.json: {near['listed']}, the closest and each quad's closest):")
    elif len(pairs) > LISTED_PAIRS:
        lines.append(f"  {len(pairs)} pairs, {collisions} colliding; the {LISTED_PAIRS} closest "
                     "(every pair in summary.json):")
    unwatched = summary.get("unwatched_close_pairs", [])
    unseen = {(p["a"], p["b"]) for p in unwatched}
    for p in pairs[:LISTED_PAIRS]:
        flag = ("  COLLISION" if p["collision"] else "") + ("  (unwatched)" if (p["a"], p["b"]) in unseen else "")
        lines.append(f"  d({p['a']}, {p['b']}): min {p['min_distance']:.3f} m at t = {p['t_min']:.3f} s{flag}")
    if unwatched:
        closest = min(unwatched, key=lambda p: p["min_distance"])
        watching = summary["supervision"].values()
        why = (" (no supervisor watches any pair)" if not watching else " (supervision is off in this set)"
               if not any(s["enabled"] for s in watching) else "")
        lines.append(f"  {len(unwatched)} pair{'s' if len(unwatched) > 1 else ''} came closer than d* with no "
                     f"supervisor watching{why}; closest "
                     f"d({closest['a']}, {closest['b']}) = {closest['min_distance']:.3f} m (in summary.json)")
    acted = [s for s in summary["supervisors"] if s["activations"]]
    for s in acted[:LISTED_PAIRS]:
        spans = ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in s["activations"][:3])
        more = f", ... ({len(s['activations'])} in all)" if len(s["activations"]) > 3 else ""
        lines.append(f"  {s['quad']} supervisor active {len(s['activations'])}x: {spans}{more} s")
    if len(acted) > LISTED_PAIRS:
        lines.append(f"  ... {len(acted)} of {len(summary['supervisors'])} supervisors acted")
    errors = summary["formation_error_rms"]
    for e in errors if len(errors) <= LISTED_PAIRS else []:
        lines.append(f"  {e['quad']} formation error RMS (t >= {e['from_time']:g} s): {e['rms']:.4f} m")
    if len(errors) > LISTED_PAIRS:
        worst = max(errors, key=lambda e: e["rms"])
        lines.append(f"  formation error RMS of {len(errors)} followers (t >= {worst['from_time']:g} s): "
                     f"{min(e['rms'] for e in errors):.4f} to {worst['rms']:.4f} m ({worst['quad']})")
    if summary.get("outputs"):
        lines.append(f"  recorded {' '.join(summary['outputs'])} (--outputs '*' records every output)")
    for name, why in summary.get("figures_left_out", {}).items():
        lines.append(f"  figure {name} left out: {why}")
    lines.append(f"  results in {summary['out_dir']}")
    return "\n".join(lines)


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
    paused_to_the_end()
    summary = run_formation(args.ssp, parameter_set=args.parameter_set, stop_time=args.stop_time,
                            step=args.step, start_values=parse_start_values(args.start_value),
                            out_dir=args.out, output_interval=args.output_interval,
                            outputs=args.outputs, results_format=args.results_format,
                            figures=not args.no_figures, progress=ProgressBar(),
                            figures_for=args.figures_for or (), force=args.force,
                            report=not args.no_report, animate=args.animate, threads=args.threads,
                            algorithm=args.algorithm, scenario=args.scenario,
                            engine=getattr(args, "engine", None))
    print(format_summary(summary))
    return 0
