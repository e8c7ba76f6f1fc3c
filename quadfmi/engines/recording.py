"""An engine's run recorded as the master records one: results file, observers, decimated rows.

:func:`simulator` gives ``quadfmi run`` (:func:`quadfmi.run.run_formation`) a function with
:func:`quadfmi.master.simulate`'s keywords for any engine, so that the results file, the summary
and the figures come out of the same code whatever the engine. Another engine runs to the stop
time first, every step recorded in memory; then the observers (the summary) see every step, the
results file gets the rows at the output interval, and the figures their decimated copy.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np

from quadfmi.engines import require, runner
from quadfmi.engines.common import grid, recorded
from quadfmi.errors import UserError
from quadfmi.master.observers import having
from quadfmi.master.records import MemoryRecords, recorded_columns
from quadfmi.master.results import check_format, open_writer, results_dtype
from quadfmi.ssp.reader import read_parameter_set, read_ssp


def simulator(engine: str | None):
    """:func:`quadfmi.master.simulate` for the master (``None`` too), else :func:`record` in
    ``engine`` (checked: :func:`quadfmi.engines.require`)."""
    if engine in (None, "master"):
        from quadfmi.master import simulate

        return simulate
    require([engine], f"--engine {engine}")
    return functools.partial(record, engine)


def _refuse_master_options(engine: str, start_values, threads, algorithm, scenario) -> None:
    given = [name for name, value in (("--start-value", start_values), ("--threads", threads),
                                      ("--scenario", scenario)) if value]
    if algorithm not in (None, "jacobi"):
        given.append(f"--algorithm {algorithm} ({engine} steps Jacobi)")
    if given:
        raise UserError(f"--engine {engine}: {', '.join(given)}: the master's only")


def record(engine: str, ssp, parameter_set: str | None = None, stop_time: float | None = None,
           step: float | None = None, start_values: dict | None = None, output_interval: float | None = None,
           outputs=None, results_file: Path | str | None = None, observers=(), progress=None,
           stats: dict | None = None, plan=None, threads: int | None = None,
           algorithm: str | None = None, scenario=None) -> np.ndarray:
    """Run ``ssp`` in ``engine`` and record it as :func:`quadfmi.master.simulate` does.

    The parameters are :func:`~quadfmi.master.simulate`'s; ``start_values``, ``threads``,
    ``scenario`` and an ``algorithm`` other than Jacobi are the master's only (a
    :class:`~quadfmi.errors.UserError`). ``stats`` gets ``wall_time`` (the engine's whole run,
    its set-up included: ``fmu_time`` is the same and ``setup_time`` 0), ``threads`` 1,
    ``algorithm`` ``"jacobi"``, ``events`` ``[]``, ``applied`` (the set's values) and ``engine``.

    Returns
    -------
    numpy.ndarray
        The recorded rows (those written to ``results_file``).
    """
    _refuse_master_options(engine, start_values, threads, algorithm, scenario)
    system = ssp if hasattr(ssp, "ssd") else read_ssp(ssp)
    points = grid(system.path, stop_time, step, output_interval)
    started = time.perf_counter()
    every_step = runner(engine)(system.path, parameter_set, stop_time, step)
    wall = time.perf_counter() - started
    columns = list(every_step.dtype.names[1:])
    chosen = [columns[i] for i in recorded_columns(system.path, columns, outputs)]
    rows = every_step[recorded(points)]             # a row per step: keep every ``every``-th
    dtype = results_dtype(chosen, [c for c in chosen if every_step.dtype[c] == np.bool_])
    if plan is not None:
        plan({"steps": points.n_steps, "rows": len(rows), "dtype": dtype, "results_file": results_file})
    if results_file is not None:
        check_format(results_file)
    sink = open_writer(results_file, dtype) if results_file is not None else MemoryRecords(len(rows), dtype)
    sink.recorders = having(observers or (), "record")
    block = sink.reserve(len(rows))
    for name in dtype.names:
        block[name] = rows[name]
    sink.commit(len(rows))
    sink.close()
    values = np.column_stack([every_step[c].astype(np.float64) for c in columns])
    for begin in having(observers or (), "start"):
        begin(columns)
    for update in having(observers or (), "update"):
        update(np.ascontiguousarray(every_step["time"]), np.ascontiguousarray(values))
    for finish in having(observers or (), "finish"):
        finish()
    if progress is not None:
        progress(1.0)
    if stats is not None:
        stats.update(wall_time=wall, fmu_time=wall, setup_time=0.0, steps=points.n_steps, step=points.step,
                     threads=1, algorithm="jacobi", events=[], engine=engine,
                     applied=read_parameter_set(system, parameter_set))
    return np.array(block)
