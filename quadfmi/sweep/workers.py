"""The runs of a sweep on Dask: the archive on every worker, one run, the cluster."""

from __future__ import annotations

import csv
import hashlib
import math
import os
import shutil
import socket
import tempfile
import time as _time
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from quadfmi.interrupts import sigint_held
from quadfmi.master import UnpackedArchive, simulate
from quadfmi.master.summary import RunSummary
from quadfmi.ssp.reader import communication_steps
from quadfmi.sweep.points import SweepError
from quadfmi.sweep.table import _row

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
