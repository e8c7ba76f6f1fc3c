"""The runs of a sweep on Dask: the archive on every worker, one run, the cluster."""

from __future__ import annotations

import atexit
import csv
import hashlib
import logging
import math
import os
import shutil
import signal
import socket
import tempfile
import threading
import time as _time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from quadfmi.formation.summary import RunSummary
from quadfmi.interrupts import interrupts_held
from quadfmi.master import LoadedSystem, simulate
from quadfmi.master.plan import RunPlan
from quadfmi.ssp.reader import System, read_ssp
from quadfmi.sweep.points import SweepError
from quadfmi.sweep.table import table_row

class ArchiveOnWorker(WorkerPlugin):
    """A Dask worker plugin carrying an ``.ssp`` archive to every worker, present and future.

    ``setup`` writes the archive once into a temporary folder of the worker's machine, whose FMUs
    every run then shares (:class:`quadfmi.master.LoadedSystem`: unpacked and instantiated by
    the first run, reset by each further one);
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
        # its FMUs unpacked and instantiated once, reset for every further run
        self.unpacked = LoadedSystem(self.archive)
        self._lock = threading.Lock()
        self._system = None

    @contextmanager
    def loaded(self):
        """The worker's :class:`~quadfmi.master.LoadedSystem` while no other run holds it, else
        None (that run unpacks its own)."""
        if not self._lock.acquire(blocking=False):
            yield None
            return
        try:
            yield self.unpacked
        finally:
            self._lock.release()

    def teardown(self, worker=None) -> None:
        if self.folder is not None:
            self.unpacked.close()
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None

    @property
    def archive(self) -> Path:
        return self.folder / self.file_name

    @property
    def system(self) -> System:
        """The archive read once, by the first run on this worker (its errors are that run's)."""
        if self._system is None:
            self._system = read_ssp(self.archive)
        return self._system


def run_point(plugin_name: str, plan: RunPlan, collision_distance: float) -> dict:
    """One run on a Dask worker: ``plan`` (the point's, its start values the point's values; sent
    without its system) bound to the archive its :class:`ArchiveOnWorker` wrote.

    Returns ``{"status": "ok", "summary": RunSummary.result(), "wall_seconds", "worker",
    "warnings"}`` (the run's warnings, for the client to show), or ``status = "error"`` with the
    ``message`` of whatever stopped the run.
    """
    from distributed import get_worker

    worker = get_worker()
    plugin = worker.plugins[plugin_name]
    archive = plugin.archive
    wall = _time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:      # handed to the client, one line each
        warnings.simplefilter("always")
        result = _run(archive, plugin, plan, collision_distance)
    result.update(wall_seconds=_time.perf_counter() - wall, worker=f"{socket.gethostname()}:{os.getpid()}",
                  warnings=sorted({str(w.message) for w in caught}))
    return result


def _run(archive, plugin, plan: RunPlan, collision_distance) -> dict:
    """The run of :func:`run_point`: ``{"status": "ok", "summary"}`` or ``{"status": "error", "message"}``."""
    try:
        plan = plan.on(plugin.system)
        summary = RunSummary(start_time=plan.start, stop_time=plan.stop, collision_distance=collision_distance)
        # the loaded system serves one run at a time (a worker of several threads runs the others
        # from their own copies)
        with plugin.loaded() as loaded:
            rows = simulate(plan, observers=[summary], unpacked=loaded)
        result = {"status": "ok", "summary": {**summary.result(), "final_error": final_slot_errors(rows)}}
    except Exception as exc:  # a failing run is a row of the sweep, not the sweep's end
        message = f"{type(exc).__name__}: {exc}".replace(str(archive), plugin.file_name)
        result = {"status": "error", "message": message}
    return result


def final_slot_errors(rows) -> list[dict]:
    """Per quad with a reference (the leader included), its distance to its slot in the last row."""
    last = rows[-1]
    quads = [n[: -len("_plant.x")] for n in rows.dtype.names if n.endswith("_plant.x")]
    return [{"quad": q, "error": float(np.sqrt(sum((last[f"{q}_plant.{a}"] - last[f"{q}_reference.{a}_ref"]) ** 2
                                                   for a in "xyz")))}
            for q in quads if f"{q}_reference.x_ref" in rows.dtype.names]


class _InterruptedSyncFilter(logging.Filter):
    """Drops the one ERROR record of distributed's ``sync`` that an interruption can cause: its
    ``cancel`` callback, scheduled when the waiting thread takes a KeyboardInterrupt, reads its
    future before that exists (``NameError: cannot access free variable 'future'``), and tornado
    logs the traceback (about 1 in 12 Ctrl-C's of a sweep at a terminal). The interruption itself
    is handled: the cluster is closed and the finished rows kept."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        return not (isinstance(error, NameError) and "'future'" in str(error))


_INTERRUPTED_SYNC = _InterruptedSyncFilter()


def _local_cluster(workers: int | None) -> list:
    """A ``LocalCluster`` of ``workers`` processes (default: one per core) and its client:
    ``[client, cluster, scratch folder]``, the order to close them in.

    The workers' scratch space and temporary files are in one folder of the sweep's, removed
    after the cluster: a worker killed mid-run leaves nothing behind. The workers are started
    with SIGINT and SIGHUP blocked (the thread that starts them, and so every worker it starts
    or restarts, keeps them blocked): Ctrl-C at a terminal, which signals the whole process
    group, or the terminal closing, reaches the sweep's own process only, which closes the
    cluster; no worker dies of it mid-run with a traceback. A signal while the cluster starts is
    held until it is up (then closed whole). The workers' log shows errors only (not the
    warnings of runs cancelled by an interruption).
    """
    from multiprocessing import resource_tracker

    import dask
    from distributed import Client, LocalCluster

    # multiprocessing starts its resource tracker at the first spawn and then unblocks SIGINT and
    # SIGTERM in the spawning thread (it blocks them around that spawn): started now, before the
    # mask, it leaves the mask alone
    resource_tracker.ensure_running()
    logging.getLogger("tornado.application").addFilter(_INTERRUPTED_SYNC)   # once: a filter is added only once
    owned: list = []
    # closed at the interpreter's exit if not before: a signal whose KeyboardInterrupt lands on
    # the very way into the caller's clean-up (before it holds the signals) skips it
    atexit.register(_close, owned)
    try:
        with interrupts_held():        # a signal meanwhile lands once the cluster is up, to close it
            scratch = Path(tempfile.mkdtemp(prefix="quadfmi-sweep-cluster-"))
            owned.append(scratch)
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGHUP})
            try:
                with dask.config.set({"temporary-directory": str(scratch)}):
                    owned.insert(0, LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                                 processes=True, dashboard_address=":0",
                                                 local_directory=str(scratch), env={"TMPDIR": str(scratch)},
                                                 silence_logs=logging.ERROR))
                owned.insert(0, Client(owned[0]))
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    except BaseException:
        _close(owned)
        raise
    return owned


def _close(owned: list) -> None:
    """Close clients and clusters, then remove folders, in that order, whatever fails; ``owned``
    is emptied (a second call does nothing)."""
    with interrupts_held():
        while owned:
            thing = owned.pop(0)
            if isinstance(thing, Path):
                shutil.rmtree(thing, ignore_errors=True)
                continue
            try:
                thing.close()
            except Exception:        # a cluster that will not close must not keep its folder
                pass


def run_on_cluster(todo, points, csv_path, columns, plugin, plan, collision_distance, *,
                    client, scheduler, workers, progress, total) -> None:
    """Submit the runs ``todo``, each ``plan`` with its point's values as start values; append each
    row to ``sweep.csv`` as its run ends; then show each distinct warning of the runs once (a
    warning, one line, with the number of runs)."""
    from distributed import Client, as_completed

    owned = []
    if client is None and scheduler is not None:
        try:
            client = Client(scheduler)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"scheduler {scheduler}: cannot connect ({exc})") from exc
        owned = [client]
    elif client is None:
        owned = _local_cluster(workers)
        client = owned[0]
    futures, warned = {}, {}
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    try:
        client.register_plugin(plugin, name=plugin.name)
        for i in todo:
            future = client.submit(run_point, plugin.name, plan.replace(start_values=points[i]),
                                   collision_distance, key=f"quadfmi-run-{plugin.digest[:12]}-{i}", pure=False)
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
                for message in outcome.pop("warnings", ()):
                    warned[message] = warned.get(message, 0) + 1
                writer.writerow(table_row(i, points[i], outcome))
                f.flush()
                done += 1
                if progress is not None:
                    progress(done, total)
    finally:
        for future in futures:
            future.cancel()
        _close(owned)
    for message, runs in warned.items():
        warnings.warn(f"{message} ({runs} of {len(todo)} runs)", stacklevel=2)
