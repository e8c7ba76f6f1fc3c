"""The sweep: :func:`sweep` and :func:`read_sweep`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Mapping, Sequence

from quadfmi.build import resolve_ssp
from quadfmi.formation.summary import COLLISION_DISTANCE
from quadfmi.master.plan import make_plan
from quadfmi.ssp.reader import read_ssp
from quadfmi.sweep.figure import sweep_figure
from quadfmi.sweep.points import SweepError, check_distribution, sweep_points
from quadfmi.sweep.table import (SWEEP_CSV, SWEEP_FIGURE, done_runs, package_versions, system_layout, table_columns,
                                 write_description)
from quadfmi.sweep.workers import ArchiveOnWorker, run_on_cluster

def sweep(ssp, parameter_set: str | None = None, vary: Mapping[str, Sequence] | None = None,
          sample: Mapping[str, Mapping] | None = None, samples: int | None = None, seed: int = 0,
          stop_time: float | None = None, step: float | None = None, client=None,
          scheduler: str | None = None, workers: int | None = None, out_dir=None,
          collision_distance: float = COLLISION_DISTANCE, metric: str = "min_distance",
          figure: bool = True, progress: Callable[[int, int], None] | None = None, threads: int | None = None):
    """Run a parameter sweep or Monte Carlo study of an SSP system on Dask.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive or SSP source folder (packed with the built FMUs first).
    parameter_set : str, optional
        The parameter set every run starts from (default: the first).
    vary : mapping, optional
        ``{"component.variable": [values, ...]}``; the runs cover the full grid.
    sample : mapping, optional
        ``{"component.variable": {"distribution": "uniform", "a": .., "b": ..}}`` or
        ``{"distribution": "normal", "mu": .., "sigma": ..}``, drawn ``samples`` times with
        ``seed`` (see :func:`sweep_points`); combined with ``vary``, every grid point gets the
        same draws.
    samples, seed : int
        Number of draws, and the seed of ``numpy.random.default_rng``.
    stop_time, step : float, optional
        As in :func:`quadfmi.master.simulate` (default: the SSD's ``DefaultExperiment``).
    client : distributed.Client, optional
        Use this client's cluster (it is not closed).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``), when no ``client`` is given.
    workers : int, optional
        Worker processes of the ``LocalCluster`` started otherwise (default: one per core).
    out_dir : path, optional
        Output folder (default ``results/sweep-<ssp>-<set>``, ``<set>`` the set applied or
        :data:`quadfmi.defaults.NO_PARAMETER_SET`); a folder holding this sweep's
        ``sweep.csv`` is resumed.
    collision_distance : float
        A pair closer than this (m) is flagged ``collided``.
    metric : str
        The ``sweep.csv`` column the figure shows (e.g. ``"follower1-follower2.min_distance"``).
    figure : bool
        Write ``sweep.png``.
    progress : callable, optional
        Called as ``progress(done, total)`` before the first run and after each run that ends.
    threads : int, optional
        Threads of each run (:func:`quadfmi.master.simulate`; default
        :data:`quadfmi.defaults.THREADS`: the workers occupy the cores).

    Returns
    -------
    pandas.DataFrame
        Every row of ``sweep.csv`` (the runs of earlier, resumed calls too), sorted by ``run``.

    Raises
    ------
    SweepError, SSPError
        Bad settings, an unknown component or variable, an output folder of another sweep:
        raised before any run, nothing written.
    KeyboardInterrupt
        Ctrl-C: the runs in flight are cancelled, every finished row stays in ``sweep.csv``.
    """
    if workers is not None and workers < 1:
        raise SweepError(f"--workers {workers}: a sweep needs at least 1 worker process")
    archive = resolve_ssp(ssp)
    plan = _points_plan(read_ssp(archive), parameter_set, stop_time, step, threads)   # checked: before any run
    system = plan.system
    vary = {name: list(values) for name, values in (vary or {}).items()}
    sample = {name: check_distribution(name, spec) for name, spec in (sample or {}).items()}
    points = sweep_points(vary, sample, samples, seed)
    varied = [*vary, *sample]
    _check_variables(archive, system.ssd, varied)
    columns = table_columns(varied, system_layout(system.ssd))
    figures = [c for c in columns[len(varied) + 3:-2] if not c.endswith("collided")]
    if metric not in figures:
        raise SweepError(f"metric {metric!r} is not a figure of sweep.csv (choose from {', '.join(figures)})")
    data = archive.read_bytes()
    plugin = ArchiveOnWorker(data, archive.name)
    out = Path(out_dir) if out_dir is not None else Path("results") / f"sweep-{archive.stem}-{plan.set_label}"
    description = {"ssp": archive.name, "ssp_sha256": plugin.digest, "parameter_set": plan.parameter_set,
                   "stop_time": plan.stop, "step": plan.step, "vary": vary, "sample": sample,
                   "samples": samples if sample else None, "seed": seed if sample else None,
                   "collision_distance": collision_distance, "runs": len(points),
                   "collided": f"a pair's minimum distance below {collision_distance} m", "threads": plan.threads,
                   "versions": package_versions()}
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / SWEEP_CSV
    write_description(out, description)      # a folder of another sweep is refused here, untouched
    done = done_runs(csv_path, columns)
    todo = [i for i in range(len(points)) if i not in done]
    if progress is not None:
        progress(len(points) - len(todo), len(points))
    if todo:
        run_on_cluster(todo, points, csv_path, columns, plugin, plan, collision_distance,
                        client=client, scheduler=scheduler, workers=workers,
                        progress=progress, total=len(points))
    table = read_sweep(out)
    if figure:
        _save_figure(out, table, list(vary), bool(sample), metric, collision_distance, archive.stem,
                     plan.parameter_set)
    table.attrs["out_dir"] = str(out)
    return table


def _save_figure(out: Path, table, vary: list, sampled: bool, metric: str, collision_distance: float,
                 system: str, parameter_set: str | None) -> None:
    """``sweep.png`` of ``table`` into ``out``, staged beside it and renamed onto it."""
    from quadfmi.views import plots

    drawn = sweep_figure(table, vary=vary, sampled=sampled, metric=metric, collision_distance=collision_distance,
                         system=system, parameter_set=parameter_set)
    staging = out / f".{SWEEP_FIGURE}.partial-{os.getpid()}"
    try:
        drawn.savefig(staging, dpi=120, format="png")
        os.replace(staging, out / SWEEP_FIGURE)
    finally:
        staging.unlink(missing_ok=True)
        plots.close(drawn)


#: What a sweep's run records: the summary sees every step, the first and last rows of the
#: positions and slots give each quad's distance to its slot at the end.
RECORDED = ("*_plant.[xyz]", "*_reference.[xyz]_ref")


def _points_plan(system, parameter_set, stop_time, step, threads):
    """The plan every point of a sweep of ``system`` starts from (its start values are the
    point's): recording :data:`RECORDED` at the start and the stop time only."""
    plan = make_plan(system, parameter_set=parameter_set, stop_time=stop_time, step=step, threads=threads,
                     outputs=RECORDED)
    return plan.replace(output_interval=plan.n_steps * plan.step)


def read_sweep(out_dir):
    """The rows of ``<out_dir>/sweep.csv`` as a pandas DataFrame sorted by ``run``.

    Empty fields (the figures of a failed run) are NaN, except in ``message`` and ``worker``,
    which stay strings; floats are read back exactly as the runs gave them.
    """
    import pandas as pd

    path = Path(out_dir) / SWEEP_CSV
    columns = pd.read_csv(path, nrows=0).columns
    table = pd.read_csv(path, keep_default_na=False,
                        na_values={c: [""] for c in columns if c not in ("message", "worker")})
    return table.sort_values("run", ignore_index=True)


def _check_variables(archive: Path, ssd, names: list[str]) -> None:
    """Every varied ``component.variable`` names a component of the system and a variable of its FMU."""
    import io
    import zipfile

    from fmpy import read_model_description

    sources = {element.name: element.source for element in ssd.system.elements}
    known: dict[str, set] = {}
    for name in names:
        component, _, variable = name.partition(".")
        if component not in sources:
            raise SweepError(f"{archive}: {name}: no component {component!r} "
                             f"(components: {', '.join(sources)})")
        source = sources[component]
        if source not in known:
            with zipfile.ZipFile(archive) as zf:       # read from memory: no folder to make and remove
                md = read_model_description(io.BytesIO(zf.read(source)), validate=False)
            known[source] = {v.name for v in md.modelVariables}
        if variable not in known[source]:
            raise SweepError(f"{archive}: {name}: component {component} ({source}) has no variable {variable!r}")
