"""`quadfmi sweep`: parameter sweeps and Monte Carlo studies of a formation on Dask.

Library entry point: :func:`sweep`. Every run is one :func:`quadfmi.master.simulate` of the
same ``.ssp`` with the varied values given as start values, summarised on the fly by
:class:`quadfmi.summary.RunSummary` (pair minima, supervisor activity, formation error; the
master records almost nothing else). The runs go to a Dask cluster: by default a
``LocalCluster`` of worker processes, one per core and one thread each, or an existing cluster
(``scheduler="tcp://host:port"`` or ``client=``). The archive travels to the workers inside a
worker plugin (:class:`ArchiveOnWorker`, no shared file system assumed): each worker writes it
once into a temporary folder, removed when the worker closes, and every run on that worker
reads it from there.

Files written into the output folder:

``sweep.json``
    What the sweep is (the SSP's name and SHA-256 digest, the parameter set, stop time and step,
    the grid, the distributions, the number of samples and the seed, the collision threshold) and
    the versions of quadfmi, fmpy, dask, distributed and numpy. Written before the first run.
``sweep.csv``
    One row per run, appended and flushed as each run finishes, in the order they finish (the
    ``run`` column is the point's index). Columns: ``run``, the varied values, ``status``
    (``ok`` / ``error``) and ``message``, ``min_distance`` and ``collided`` over all pairs, per
    pair ``<a>-<b>.min_distance``, ``.t_min`` and ``.collided`` (distance below
    ``collision_distance`` of ``sweep.json``), per supervised quad ``<quad>.activations`` (count)
    and ``.active_time`` (s), per follower ``<quad>.formation_error_rms`` (m, second half of the
    run), ``wall_seconds`` (the run on its worker) and ``worker``.
``sweep.png``
    The metric against one varied parameter (a line), two (a heatmap) or, for sampled studies,
    its histogram with the collision rate.

Resume: with the same settings, a second call (the same command) reads ``sweep.csv`` and runs
only the points without a row; a killed sweep loses at most the runs in flight, because a row is
on disk as soon as its run ends. A run that fails is recorded with ``status = error`` and its
message, and the sweep goes on.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import shutil
import socket
import sys
import tempfile
import time as _time
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

# Everything the sweep takes from the master, the run summary and `quadfmi run`.
from quadfmi.errors import SSPError, UserError
from quadfmi.interrupts import sigint_held
from quadfmi.master import UnpackedArchive, communication_steps, read_system, simulate
from quadfmi.output import write_file_atomically
from quadfmi.run import resolve_ssp
from quadfmi.summary import COLLISION_DISTANCE, RunSummary

SWEEP_CSV = "sweep.csv"
SWEEP_JSON = "sweep.json"
SWEEP_FIGURE = "sweep.png"
DISTRIBUTIONS = ("uniform", "normal")
#: The settings that identify a sweep: a resume must agree on all of them.
IDENTITY_KEYS = ("ssp_sha256", "parameter_set", "stop_time", "step", "vary", "sample", "samples",
                 "seed", "collision_distance")


class SweepError(ValueError):
    """Bad sweep settings (an unknown variable, a bad range, a resume of a different sweep)."""


# --------------------------------------------------------------------------- the points

def parse_vary(text: str) -> tuple[str, list]:
    """``"comp.var=start:stop:num"`` (evenly spaced, ends included) or ``"comp.var=v1,v2,..."``.

    Returns ``(name, values)``; numbers become ``int`` or ``float``, anything else (``true``)
    stays a string for the master to parse against the variable's type.
    """
    name, values = _split_assignment(text, "--vary")
    if ":" in values:
        try:
            start, stop, num = values.split(":")
            count = int(num)
            grid = np.linspace(float(start), float(stop), count)
        except ValueError:
            raise SweepError(f"--vary {text}: expected start:stop:num with numbers, got {values!r}") from None
        if count < 1:
            raise SweepError(f"--vary {text}: the number of values must be at least 1, got {count}")
        return name, [float(v) for v in grid]
    return name, [_number_or_text(v.strip()) for v in values.split(",") if v.strip()]


def parse_sample(text: str) -> tuple[str, dict]:
    """``"comp.var=uniform:a:b"`` or ``"comp.var=normal:mu:sigma"``: ``(name, distribution)``."""
    name, spec = _split_assignment(text, "--sample")
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in DISTRIBUTIONS:
        raise SweepError(f"--sample {text}: expected uniform:a:b or normal:mu:sigma, got {spec!r}")
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise SweepError(f"--sample {text}: the distribution's parameters must be numbers") from None
    return name, _distribution(name, {"distribution": parts[0], "a" if parts[0] == "uniform" else "mu": a,
                                      "b" if parts[0] == "uniform" else "sigma": b})


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or "." not in name or not values.strip():
        raise SweepError(f"{option} {text}: expected component.variable=..., e.g. follower2_supervisor.k1=1:4:4")
    return name, values.strip()


def _number_or_text(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _distribution(name: str, spec: Mapping) -> dict:
    """Check a distribution ``{"distribution": "uniform", "a": .., "b": ..}`` or ``normal`` (mu, sigma)."""
    kind = spec.get("distribution")
    keys = {"uniform": ("a", "b"), "normal": ("mu", "sigma")}.get(kind)
    if keys is None or any(k not in spec for k in keys):
        raise SweepError(f"sample {name}: expected {{'distribution': 'uniform', 'a', 'b'}} or "
                         f"{{'distribution': 'normal', 'mu', 'sigma'}}, got {dict(spec)}")
    first, second = (float(spec[k]) for k in keys)
    if not (math.isfinite(first) and math.isfinite(second)):
        raise SweepError(f"sample {name}: the distribution's parameters must be finite")
    if kind == "uniform" and not first < second:
        raise SweepError(f"sample {name}: uniform:a:b needs a < b, got a = {first}, b = {second}")
    if kind == "normal" and not second > 0:
        raise SweepError(f"sample {name}: normal:mu:sigma needs sigma > 0, got {second}")
    return {"distribution": kind, keys[0]: first, keys[1]: second}


def sweep_points(vary: Mapping[str, Sequence] | None = None, sample: Mapping[str, Mapping] | None = None,
                 samples: int | None = None, seed: int = 0) -> list[dict]:
    """The runs of a sweep, in order: the full grid of ``vary`` times ``samples`` draws of ``sample``.

    The draws come from ``numpy.random.default_rng(seed)``, ``samples`` values per sampled
    variable in the order ``sample`` names them, so the same arguments give the same points.
    """
    vary, sample = dict(vary or {}), dict(sample or {})
    both = set(vary) & set(sample)
    if both:
        raise SweepError(f"{', '.join(sorted(both))}: both varied and sampled")
    for name, values in vary.items():
        if len(values) == 0:
            raise SweepError(f"vary {name}: no values")
    grid = [dict(zip(vary, combination)) for combination in itertools.product(*vary.values())]
    if not sample:
        if samples is not None:
            raise SweepError("samples given but nothing to sample")
        return grid
    if samples is None or int(samples) < 1:
        raise SweepError(f"sampling needs a number of samples of at least 1, got {samples}")
    rng = np.random.default_rng(seed)
    draws = {}
    for name, spec in sample.items():
        spec = _distribution(name, spec)
        if spec["distribution"] == "uniform":
            draws[name] = rng.uniform(spec["a"], spec["b"], int(samples))
        else:
            draws[name] = rng.normal(spec["mu"], spec["sigma"], int(samples))
    drawn = [{name: float(values[i]) for name, values in draws.items()} for i in range(int(samples))]
    return [{**point, **draw} for point in grid for draw in drawn]


# --------------------------------------------------------------------------- the workers

class ArchiveOnWorker(WorkerPlugin):
    """A Dask worker plugin carrying an ``.ssp`` archive to every worker, present and future.

    ``setup`` writes the archive once into a temporary folder of the worker's machine, whose FMUs
    every run then shares (:class:`quadfmi.master.UnpackedArchive`, unpacked at first use);
    ``teardown`` (the worker closing) removes the folder. The plugin is named after the
    archive's digest and registered idempotently: a second sweep of the same archive on the
    same cluster reuses the copies the workers hold.

    Parameters
    ----------
    data : bytes
        The archive.
    file_name : str
        Its file name (kept, so that error messages name it).
    """

    def __init__(self, data: bytes, file_name: str):
        self.data = data
        self.file_name = file_name
        self.digest = hashlib.sha256(data).hexdigest()
        self.name = f"quadfmi-ssp-{self.digest[:16]}"
        self.folder = None
        self.idempotent = True

    def setup(self, worker=None) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="quadfmi-sweep-"))
        (self.folder / self.file_name).write_bytes(self.data)
        self.unpacked = UnpackedArchive(self.archive)   # its FMUs, unpacked once for every run

    def teardown(self, worker=None) -> None:
        if self.folder is not None:
            self.unpacked.close()
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None

    @property
    def archive(self) -> Path:
        return self.folder / self.file_name


def run_point(plugin_name: str, parameter_set: str | None, stop_time: float, step: float,
              start_values: dict, collision_distance: float) -> dict:
    """One run on a Dask worker, from the archive its :class:`ArchiveOnWorker` wrote.

    Returns ``{"status": "ok", "summary": RunSummary.result(), "wall_seconds", "worker"}``, or
    ``status = "error"`` with the ``message`` of whatever stopped the run.
    """
    from distributed import get_worker

    worker = get_worker()
    plugin = worker.plugins[plugin_name]
    archive = plugin.archive
    wall = _time.perf_counter()
    try:
        start, step, n_steps = communication_steps(archive, stop_time, step)
        summary = RunSummary(start_time=start, stop_time=start + n_steps * step,
                             collision_distance=collision_distance)
        # record nothing but the first and last rows of the plant positions: the summary sees every step
        simulate(archive, parameter_set=parameter_set, stop_time=stop_time, step=step,
                 start_values=start_values, outputs=["*_plant.x"],
                 output_interval=max(1, n_steps) * step, observers=[summary],
                 unpacked=plugin.unpacked)
        result = {"status": "ok", "summary": summary.result()}
    except Exception as exc:  # a failing run is a row of the sweep, not the sweep's end
        message = f"{type(exc).__name__}: {exc}".replace(str(archive), plugin.file_name)
        result = {"status": "error", "message": message}
    result.update(wall_seconds=_time.perf_counter() - wall, worker=f"{socket.gethostname()}:{os.getpid()}")
    return result


# --------------------------------------------------------------------------- the table

def _layout(ssd) -> dict:
    """Quads, pairs, supervised quads and followers of a system, in the order RunSummary uses."""
    names = [element.name for element in ssd.system.elements]
    quads = [n[: -len("_plant")] for n in names if n.endswith("_plant")]
    return {"pairs": [f"{a}-{b}" for a, b in itertools.combinations(quads, 2)],
            "supervised": [q for q in quads if f"{q}_supervisor" in names],
            "followers": [q for q in quads[1:] if f"{q}_reference" in names]}


def _columns(varied: list[str], layout: dict) -> list[str]:
    columns = ["run", *varied, "status", "message", "min_distance", "collided"]
    for pair in layout["pairs"]:
        columns += [f"{pair}.min_distance", f"{pair}.t_min", f"{pair}.collided"]
    for quad in layout["supervised"]:
        columns += [f"{quad}.activations", f"{quad}.active_time"]
    columns += [f"{quad}.formation_error_rms" for quad in layout["followers"]]
    return columns + ["wall_seconds", "worker"]


def _row(index: int, point: dict, outcome: dict) -> dict:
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
    return row


def _done_runs(path: Path, columns: list[str]) -> set[int]:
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


def _versions() -> dict:
    import dask
    import distributed
    import fmpy

    import quadfmi

    return {"quadfmi": quadfmi.__version__, "fmpy": fmpy.__version__, "dask": dask.__version__,
            "distributed": distributed.__version__, "numpy": np.__version__,
            "python": sys.version.split()[0]}


def _write_description(out: Path, description: dict) -> None:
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


# --------------------------------------------------------------------------- the sweep

def sweep(ssp, parameter_set: str | None = None, vary: Mapping[str, Sequence] | None = None,
          sample: Mapping[str, Mapping] | None = None, samples: int | None = None, seed: int = 0,
          stop_time: float | None = None, step: float | None = None, client=None,
          scheduler: str | None = None, workers: int | None = None, out_dir=None,
          collision_distance: float = COLLISION_DISTANCE, metric: str = "min_distance",
          figure: bool = True, progress: Callable[[int, int], None] | None = None):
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
        Output folder (default ``results/sweep-<ssp>-<set>``); a folder holding this sweep's
        ``sweep.csv`` is resumed.
    collision_distance : float
        A pair closer than this (m) is flagged ``collided``.
    metric : str
        The ``sweep.csv`` column the figure shows (e.g. ``"follower1-follower2.min_distance"``).
    figure : bool
        Write ``sweep.png``.
    progress : callable, optional
        Called as ``progress(done, total)`` before the first run and after each run that ends.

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
    archive = resolve_ssp(ssp)
    ssd = read_system(archive)
    vary = {name: list(values) for name, values in (vary or {}).items()}
    sample = {name: _distribution(name, spec) for name, spec in (sample or {}).items()}
    points = sweep_points(vary, sample, samples, seed)
    varied = [*vary, *sample]
    _check_variables(archive, ssd, varied)
    columns = _columns(varied, _layout(ssd))
    figures = [c for c in columns[len(varied) + 3:-2] if not c.endswith("collided")]
    if metric not in figures:
        raise SweepError(f"metric {metric!r} is not a figure of sweep.csv (choose from {', '.join(figures)})")
    start, step, n_steps = communication_steps(archive, stop_time, step)
    data = archive.read_bytes()
    plugin = ArchiveOnWorker(data, archive.name)
    set_name = parameter_set or "default"
    out = Path(out_dir) if out_dir is not None else Path("results") / f"sweep-{archive.stem}-{set_name}"
    description = {"ssp": archive.name, "ssp_sha256": plugin.digest, "parameter_set": parameter_set,
                   "stop_time": start + n_steps * step, "step": step, "vary": vary, "sample": sample,
                   "samples": samples if sample else None, "seed": seed if sample else None,
                   "collision_distance": collision_distance, "runs": len(points),
                   "collided": f"a pair's minimum distance below {collision_distance} m",
                   "versions": _versions()}
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / SWEEP_CSV
    _write_description(out, description)      # a folder of another sweep is refused here, untouched
    done = _done_runs(csv_path, columns)
    todo = [i for i in range(len(points)) if i not in done]
    if progress is not None:
        progress(len(points) - len(todo), len(points))
    if todo:
        _run_on_cluster(todo, points, csv_path, columns, plugin, parameter_set, description,
                        client=client, scheduler=scheduler, workers=workers,
                        progress=progress, total=len(points))
    table = read_sweep(out)
    if figure:
        from quadfmi import plots

        drawn = sweep_figure(table, vary=list(vary), sampled=bool(sample), metric=metric,
                             collision_distance=collision_distance,
                             system=archive.stem, parameter_set=parameter_set)
        staging = out / f".{SWEEP_FIGURE}.partial-{os.getpid()}"
        try:
            drawn.savefig(staging, dpi=120, format="png")
            os.replace(staging, out / SWEEP_FIGURE)
        finally:
            staging.unlink(missing_ok=True)
            plots.close(drawn)
    table.attrs["out_dir"] = str(out)
    return table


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
            with zipfile.ZipFile(archive) as zf, tempfile.TemporaryDirectory() as tmp:
                md = read_model_description(zf.extract(source, tmp), validate=False)
            known[source] = {v.name for v in md.modelVariables}
        if variable not in known[source]:
            raise SweepError(f"{archive}: {name}: component {component} ({source}) has no variable {variable!r}")


def _run_on_cluster(todo, points, csv_path, columns, plugin, parameter_set, description, *,
                    client, scheduler, workers, progress, total) -> None:
    """Submit the runs ``todo``; append each row to ``sweep.csv`` as its run ends."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    owned = []
    if client is None:
        if scheduler is not None:
            try:
                client = Client(scheduler)
            except (OSError, TimeoutError) as exc:
                raise SweepError(f"scheduler {scheduler}: cannot connect ({exc})") from exc
        else:
            # the workers' scratch space and temporary files in one folder of the sweep's, removed
            # with the cluster: a worker killed mid-run leaves nothing behind
            scratch = tempfile.mkdtemp(prefix="quadfmi-sweep-cluster-")
            owned.append(Path(scratch))
            with dask.config.set({"temporary-directory": scratch}):
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=":0", local_directory=scratch,
                                       env={"TMPDIR": scratch})
            owned.append(cluster)
            client = Client(cluster)
        owned.insert(0, client)
    futures = {}
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    try:
        client.register_plugin(plugin, name=plugin.name)
        for i in todo:
            future = client.submit(run_point, plugin.name, parameter_set, description["stop_time"],
                                   description["step"], points[i], description["collision_distance"],
                                   key=f"quadfmi-run-{plugin.digest[:12]}-{i}", pure=False)
            futures[future] = i
        done = total - len(todo)
        with open(csv_path, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            if new_file:
                writer.writeheader()
            for future in as_completed(futures):
                i = futures[future]
                try:
                    outcome = future.result()
                except Exception as exc:  # the worker died running it, more often than Dask allows
                    outcome = {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                               "wall_seconds": math.nan, "worker": ""}
                writer.writerow(_row(i, points[i], outcome))
                f.flush()
                done += 1
                if progress is not None:
                    progress(done, total)
    finally:
        for future in futures:
            future.cancel()
        with sigint_held():          # client, cluster, then the cluster's scratch folder
            for thing in owned:
                if isinstance(thing, Path):
                    shutil.rmtree(thing, ignore_errors=True)
                    continue
                try:
                    thing.close()
                except Exception:        # a cluster that will not close must not keep its folder
                    pass


# --------------------------------------------------------------------------- the figure

def sweep_figure(table, vary: list[str], sampled: bool, metric: str = "min_distance",
                 collision_distance: float = COLLISION_DISTANCE, system: str | None = None,
                 parameter_set: str | None = None):
    """The figure of a sweep's table: a line, a heatmap, or a histogram.

    Parameters
    ----------
    table : pandas.DataFrame
        The sweep's rows (:func:`sweep`'s result); failed runs are left out of the figure.
    vary : list of str
        The varied (grid) columns: one gives a line of ``metric`` against it, two a heatmap
        with the value in each cell; otherwise (sampled studies, larger grids) a histogram of
        ``metric`` over the runs.
    sampled : bool
        Whether the sweep drew samples (then the histogram, whatever ``vary``).
    metric : str
        The column shown.
    collision_distance : float
        Drawn as a line (the ``collided`` threshold); the histogram's title gives the collision
        rate: the share of runs whose ``metric`` is below it.
    system, parameter_set : str, optional
        Named in the title.
    """
    import matplotlib.pyplot as plt

    from quadfmi.plots import figure_title

    ok = table[table["status"] == "ok"]
    failed = len(table) - len(ok)
    unit = " (m)" if metric.endswith("distance") or metric.endswith("_rms") else ""
    label = f"{metric}{unit}"
    figure, ax = plt.subplots(figsize=(6.4, 4.8), layout="constrained")
    if not sampled and len(vary) == 1:
        ordered = ok.sort_values(vary[0])
        ax.plot(ordered[vary[0]], ordered[metric], "o-")
        ax.axhline(collision_distance, color="red", linestyle="--", label=f"collision ({collision_distance} m)")
        ax.set_xlabel(vary[0])
        ax.set_ylabel(label)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize="small")
        what = f"against {vary[0]}"
    elif not sampled and len(vary) == 2:
        shown = table[metric].where(table["status"] == "ok")
        grid = table.assign(shown=shown).pivot_table(index=vary[1], columns=vary[0], values="shown",
                                                     aggfunc="first", dropna=False)
        cells = grid.to_numpy(dtype=float)
        image = ax.imshow(cells, origin="lower", aspect="auto", cmap="viridis")
        middle = np.nanmean(cells) if np.isfinite(cells).any() else 0.0
        for (i, j), value in np.ndenumerate(cells):
            ax.text(j, i, f"{value:.2f}" if np.isfinite(value) else "failed", ha="center", va="center",
                    fontsize="small", color="black" if not np.isfinite(value) or value >= middle else "white")
        ax.set_xticks(range(grid.shape[1]), [f"{v:g}" for v in grid.columns])
        ax.set_yticks(range(grid.shape[0]), [f"{v:g}" for v in grid.index])
        ax.set_xlabel(vary[0])
        ax.set_ylabel(vary[1])
        figure.colorbar(image, ax=ax, label=label)
        what = f"over {vary[0].rpartition('.')[2]} x {vary[1].rpartition('.')[2]}"
    else:
        values = ok[metric].to_numpy(dtype=float)
        collided = int(np.count_nonzero(values < collision_distance))
        ax.hist(values, bins=max(10, min(50, len(values) // 4)), color="0.4")
        ax.axvline(collision_distance, color="red", linestyle="--", label=f"collision ({collision_distance} m)")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize="small")
        what = f"{len(values)} runs, {collided} collided ({100 * collided / max(1, len(values)):.1f}%)"
    if failed:
        what += f", {failed} failed"
    ax.set_title(f"{figure_title(metric, system, parameter_set)}\n{what}", fontsize="medium")
    return figure


# --------------------------------------------------------------------------- the command line

class ProgressBar:
    """``[#####.....] 12/50 runs, 1m03s left`` on one line of ``stream``."""

    def __init__(self, stream=sys.stderr, width: int = 30):
        self.stream, self.width = stream, width
        self.first = None

    def __call__(self, done: int, total: int) -> None:
        now = _time.perf_counter()
        if self.first is None:
            self.first = (now, done)
        elapsed, finished = now - self.first[0], done - self.first[1]
        left = _duration(0) if done >= total else "?" if finished == 0 else _duration(elapsed / finished * (total - done))
        filled = int(round(self.width * done / total)) if total else self.width
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total} runs, "
                          f"{left} left ")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    minutes, seconds = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"


def sweep_cli(args) -> int:
    """``quadfmi sweep``: parse the options, run :func:`sweep`, print where the files are."""
    try:
        vary = dict(parse_vary(text) for text in args.vary)
        sample = dict(parse_sample(text) for text in args.sample)
        table = sweep(args.ssp, parameter_set=args.parameter_set, vary=vary, sample=sample,
                      samples=args.samples, seed=args.seed, stop_time=args.stop_time, step=args.step,
                      scheduler=args.scheduler, workers=args.workers, out_dir=args.out,
                      collision_distance=args.collision_distance, metric=args.metric,
                      progress=ProgressBar())
    except (SweepError, SSPError) as exc:
        raise UserError(str(exc)) from exc
    failed = int((table["status"] != "ok").sum())
    collided = int(table["collided"].fillna(False).astype(bool).sum())
    out = Path(table.attrs["out_dir"])
    print(f"{len(table)} runs: {len(table) - failed} ok, {failed} failed, {collided} collided "
          f"(a pair closer than {args.collision_distance} m)")
    print(f"  results in {out / SWEEP_CSV}, {out / SWEEP_JSON}, {out / SWEEP_FIGURE}")
    return 1 if failed == len(table) else 0
