"""A fixed-step Gauss-Seidel co-simulation master for flat SSP systems, on fmpy.

:func:`simulate` runs an ``.ssp`` archive and returns the outputs of every
component as a structured NumPy array (a ``time`` column, then one
``component.variable`` column per output), as fmpy's ``simulate_fmu`` does.

Semantics (``design.md``, "Co-simulation semantics")
------------------------------------------------------
* Time is counted in integer steps: ``t_k = start + k h``.
* Components are ordered from the connection graph. A connection orders its
  two components only when the source output has *direct feedthrough*, i.e. its
  model description declares (or, missing ``dependencies``, implies) that it
  depends on an input. Outputs that depend on no input (the plant's states) are
  read as they were at ``t_k``, before anyone stepped. So the controllers run
  first, sampled at ``t_k``, and the plant integrates ``[t_k, t_k + h)`` with the
  commands computed from its own state at ``t_k``: no extra step of delay.
  An algebraic loop, if any, is cut at the earliest component of the SSD order
  in it, whose inputs in the loop are then read as of ``t_k`` (with a warning).
* Value references are batched: one ``fmi2SetReal`` and one ``fmi2GetReal`` (plus
  one ``fmi2GetBoolean`` where a component has Boolean outputs) per FMU per step,
  straight into preallocated buffers through fmpy's ctypes function handles.
* FMI 2.0 and FMI 3.0 FMUs (fmpy's ``FMU2Slave`` / ``FMU3Slave``, mixed freely) are hosted
  with the same semantics: FMI 3.0's ``fmi3SetFloat64`` / ``fmi3DoStep`` / ``fmi3GetFloat64`` /
  ``fmi3GetBoolean`` take the place of the FMI 2.0 calls (:class:`FmiCalls`), ``Float64`` and
  ``Int32`` variables that of ``Real`` and ``Integer``; a ``fmi3DoStep`` that sets
  ``terminateSimulation`` stops the run as a discard does.
* An FMU that returns ``fmi2Discard`` or worse, or an output that becomes
  non-finite (NaN, or infinite after being finite at the start), stops the run with :class:`SimulationError` naming the component,
  the variable or FMI function, the time and the FMU's last log messages.
"""

from __future__ import annotations

import ctypes
import fnmatch
import time as _time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from quadfmi.errors import SimulationError, SSPError
from quadfmi.interrupts import interrupts_held
from quadfmi.master.hosting import (STATUS_LABELS, FmuLog, UnpackedArchive, _Instance, _apply_start_values,
                                    _connections, _instantiate, _vr_array)
from quadfmi.master.ordering import _order, _signal_table
from quadfmi.master.results import CsvResults, Decimated, check_format, load_npy, open_writer, results_dtype
from quadfmi.master.steploop import LoopFailure, StepLoop
from quadfmi.ssp.reader import choose_parameter_set, communication_steps, parameter_sets, read_system

__all__ = ["simulate"]

#: largest in-memory result (bytes); longer runs stream to a results file
MEMORY_RESULTS_LIMIT = 2 << 30
#: size of the step loop's row buffer (bytes)
CHUNK_BYTES = 16 << 20


def simulate(ssp, parameter_set: str | None = None, stop_time: float | None = None,
             step: float | None = None, start_values: dict | None = None,
             output_interval: float | None = None, outputs: Sequence[str] | None = None,
             results_file: Path | str | None = None, observers: Sequence | None = (),
             progress: Callable[[float], None] | None = None,
             stats: dict | None = None, unpacked: UnpackedArchive | None = None,
             decimated: Decimated | None = None, plan: Callable[[dict], None] | None = None):
    """Co-simulate a flat SSP system with a fixed-step Gauss-Seidel master.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive (FMUs under ``resources/``).
    parameter_set : str, optional
        Name of the parameter set to apply (default: the first bound in the SSD).
    stop_time, step : float, optional
        Stop time and communication step in s (default: the SSD's ``DefaultExperiment``
        and its OSP ``FixedStepAlgorithm`` annotation). ``stop_time - start`` must be a
        whole number of steps.
    start_values : dict, optional
        Extra start values ``{"component.variable": value}`` applied after the parameter set.
    output_interval : float, optional
        Recording interval, a whole multiple of ``step`` (default: every step).
    outputs : sequence of str, optional
        Glob patterns (``fnmatch``) choosing the recorded ``component.variable`` columns, e.g.
        ``["*_plant.x", "*_plant.y"]`` (default: every output). Each must match a column.
    results_file : path, optional
        Stream the recorded rows to this ``.csv`` or ``.npy`` file as they are produced
        (:mod:`quadfmi.master.results`) and return it memory-mapped (``.npy``) or as a
        :class:`quadfmi.master.results.CsvResults` handle (``.csv``, columns read on demand);
        memory then stays bounded whatever the length of the run. Default: rows kept in memory.
    observers : sequence, optional
        Objects with ``start(columns)`` and ``update(time, values)``, given every step's values
        of every output (``values`` is rows x columns, all columns whatever ``outputs`` and
        ``output_interval`` record), e.g. :class:`quadfmi.master.summary.RunSummary`.
    progress : callable, optional
        Called with the completed fraction (0..1) after each chunk of steps.
    unpacked : UnpackedArchive, optional
        The archive's FMUs already extracted (for many runs of one archive, one at a time);
        default: extracted for this run into a temporary folder and removed afterwards.
    stats : dict, optional
        Filled with ``wall_time``, ``fmu_time`` (inside FMU calls), ``steps``, ``step`` and ``order``.
    decimated : quadfmi.master.results.Decimated, optional
        Given every recorded row as it is produced: keeps a bounded, evenly thinned copy (what
        the figures of a long run are drawn from).
    plan : callable, optional
        Called once the FMUs are loaded, before the first step, with ``{"steps", "rows",
        "dtype", "results_file"}`` (the recorded rows and their structured dtype); it may raise
        to refuse the run (nothing is stepped nor written then).

    Returns
    -------
    numpy.ndarray or quadfmi.master.results.CsvResults
        Structured array: ``time`` then ``component.variable`` for every recorded output
        (memory-mapped when ``results_file`` is a ``.npy`` file); a handle for a ``.csv`` file.

    Raises
    ------
    SSPError
        Bad archive, missing FMU, bad connection, unknown parameter set or variable,
        bad step or stop time.
    SimulationError
        An FMU call failed or an output became non-finite during the run.
    """
    ssp = Path(ssp)
    observers = () if observers is None else observers
    ssd = read_system(ssp)
    start, step, n_steps = communication_steps(ssp, stop_time, step)
    stop_time = start + n_steps * step
    output_interval = step if output_interval is None else float(output_interval)
    every = round(output_interval / step)
    if every < 1 or abs(every * step - output_interval) > 1e-9 * max(1.0, output_interval):
        raise SSPError(f"{ssp}: output interval {output_interval} is not a whole multiple of the step {step}")

    if results_file is not None:
        check_format(results_file)
    sets = parameter_sets(ssd)
    chosen = choose_parameter_set(ssp, sets, parameter_set)
    values = {k: (v, src) for k, (_, v, src) in sets.get(chosen, {}).items()}
    for key, value in (start_values or {}).items():
        values[key] = (value, "start value")

    log = FmuLog()
    own = None
    instances: list[_Instance] = []
    try:
        if unpacked is None:
            unpacked = own = UnpackedArchive(ssp)
        elif unpacked.ssp.resolve() != ssp.resolve():
            raise SSPError(f"{ssp}: the unpacked archive given is {unpacked.ssp}")
        _instantiate(ssp, ssd, unpacked, log, instances)
        for inst in instances:
            if inst.calls.version != 2:
                continue  # FMI 3.0: the times go to fmi3EnterInitializationMode
            try:
                inst.fmu.setupExperiment(startTime=start, stopTime=stop_time)
            except Exception as exc:
                inst.note(exc)
                raise SimulationError(f"component {inst.name}: fmi2SetupExperiment failed: {exc}"
                                      f"{log.tail(inst.name)}") from exc
        by_name = {inst.name: inst for inst in instances}
        edges = _connections(ssp, ssd, by_name)
        applied = _apply_start_values(ssp, values, by_name)
        order = _order(instances, edges, applied)
        table, columns = _signal_table(instances, order, edges)
        recorded = _recorded_columns(ssp, columns, outputs)
        boolean = {f"{inst.name}.{v.name}" for inst in instances for v in inst.bool_outputs}
        dtype = results_dtype([columns[i] for i in recorded], boolean)
        n_rows = n_steps // every + 1
        if plan is not None:
            plan({"steps": n_steps, "rows": n_rows, "dtype": dtype, "results_file": results_file})
        if results_file is None:
            if n_rows * dtype.itemsize > MEMORY_RESULTS_LIMIT:
                raise SSPError(f"{ssp}: {n_rows} rows of {len(recorded)} columns would take "
                               f"{n_rows * dtype.itemsize / 2**30:.1f} GiB in memory: stream them to a "
                               "file (results_file, .npy), or record fewer (output_interval, outputs)")
            sink = _MemoryRecords(n_rows, dtype)
        else:
            sink = open_writer(results_file, dtype)
        sink.decimated = decimated
        try:
            _run(instances, order, table, columns, start, stop_time, step, n_steps, every, log,
                 progress, stats, recorded, sink, observers)
        finally:
            sink.close()
        if results_file is None:
            return sink.result
        if check_format(results_file) == ".npy":
            return load_npy(results_file)
        return CsvResults(results_file, dtype, sink.rows)
    finally:
        with interrupts_held():     # a Ctrl-C now must not cut the clean-up short
            try:
                for inst in instances:
                    inst.release()
            finally:
                if own is not None:
                    own.close()


def _run(instances, order, table, columns, start, stop_time, step, n_steps, every, log, progress,
         stats, recorded, sink, observers):
    n = len(columns)
    current = table[n:]
    clock = _time.perf_counter

    def fail(status, inst, function, t):
        """Raise for a failed FMI call; when the FMU was handed a non-finite input, the error names
        the component whose output it was (the receiver refusing it is only the messenger)."""
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        inst.status = max(inst.status, status)
        received = table[inst.sources] if len(inst.sources) else np.zeros(0)
        bad = np.flatnonzero(~np.isfinite(received))
        if bad.size:
            source = columns[int(inst.sources[bad[0]]) % n]
            component = source.partition(".")[0]
            raise SimulationError(f"component {component}: output {source} is not finite "
                                  f"({received[bad[0]]}) at t = {t:.6g} s; it fed {inst.name}."
                                  f"{inst.real_inputs[bad[0]].name}, whose {function} returned {label}"
                                  f"{log.tail(component)}")
        raise SimulationError(f"component {inst.name}: {function} returned {label} at t = {t:.6g} s"
                              f"{log.tail(inst.name)}")

    def call(inst, function, t, *args):
        if (status := inst.fmu._functions[function](inst.fmu.component, *args)) > 1:
            fail(status, inst, function, t)

    def get_outputs(inst, t):
        """Real outputs straight into the current half of the table, Booleans as 0.0 / 1.0."""
        n_real, n_bool = len(inst.real_outputs), len(inst.bool_outputs)
        if n_real:
            call(inst, inst.calls.get_real, t, *inst.calls.array_args(
                _vr_array(inst.real_outputs), n_real,
                current[inst.slot:].ctypes.data_as(ctypes.POINTER(ctypes.c_double))))
        if n_bool:
            values = (inst.calls.boolean * n_bool)()
            call(inst, inst.calls.get_boolean, t,
                 *inst.calls.array_args(_vr_array(inst.bool_outputs), n_bool, values))
            current[inst.slot + n_real:inst.slot + n_real + n_bool] = list(values)

    # a column's component's place in the step order: of the outputs that went bad in one step,
    # the earliest component's is the origin (all inputs were finite when that step began)
    rank = np.empty(n, dtype=np.intp)
    for position, inst in enumerate(order):
        rank[inst.slot:inst.slot + len(inst.real_outputs) + len(inst.bool_outputs)] = position

    def not_finite(bad_columns, t):
        bad_columns = np.asarray(bad_columns)
        column = columns[int(bad_columns[np.argmin(rank[bad_columns])])]
        component = column.partition(".")[0]
        raise SimulationError(f"component {component}: output {column} is not finite at t = {t:.6g} s"
                              f"{log.tail(component)}")

    # Initialization: every FMU enters initialization mode, outputs that depend on no input are
    # read, then in step order each FMU gets its inputs, leaves initialization mode and reports.
    for inst in instances:
        try:
            if inst.calls.version == 2:
                inst.fmu.enterInitializationMode()
            else:
                inst.fmu.enterInitializationMode(startTime=start, stopTime=stop_time)
        except Exception as exc:
            inst.note(exc)
            raise SimulationError(f"component {inst.name}: fmi{inst.calls.version}EnterInitializationMode "
                                  f"failed{log.tail(inst.name)}") from exc
    for inst in order:
        get_outputs(inst, start)
    table[:n] = current
    for inst in order:
        if inst.real_inputs:
            values = table.take(inst.sources)
            call(inst, inst.calls.set_real, start, *inst.calls.array_args(
                _vr_array(inst.real_inputs), len(inst.real_inputs),
                values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))))
        call(inst, inst.calls.exit_initialization, start)
        get_outputs(inst, start)
    if np.isnan(current).any():
        not_finite(np.flatnonzero(np.isnan(current)), start)
    # an output may declare "none" by +inf from the start (a supervisor's distance when it
    # watches none); any other infinity, and any NaN, stops the run
    finite_at_start = np.isfinite(current)

    for observer in observers:
        observer.start(list(columns))
        observer.update(np.array([start]), current[None, :].copy())
    first = sink.reserve(1)
    first["time"] = start
    for name, column in zip(sink.dtype.names[1:], recorded):   # the dtype's fields are the recorded columns
        first[name] = current[column]
    sink.commit(1)

    loop = StepLoop(order, table, finite_at_start, start, step, every, sink.dtype, columns)
    # the first observer with a compiled accumulator (a RunSummary) is accounted for by the loop
    # itself; the others see every step through a trace of whole rows. The recorded rows are
    # written by the loop straight into the sink's block, in the results' own layout
    native = next((o for o in observers if getattr(o, "accumulator", None) is not None), None)
    traced = [o for o in observers if o is not native]
    trace = np.empty((max(1, min(4096, CHUNK_BYTES // (8 * n))), n)) if traced else None
    longest = min(len(trace) if trace is not None else n_steps,
                  native.accumulator.steps_per_drain if native is not None else n_steps)
    record_rows = max(1, CHUNK_BYTES // sink.dtype.itemsize)
    steps = 1                        # per chunk: grown while a chunk takes under ~20 ms
    wall0 = clock()
    k = 0
    while k < n_steps:
        k_end = min(n_steps, k + steps)
        records = sink.reserve(min(record_rows, (k_end - k) // every + 1))
        c0 = clock()
        try:
            written, rows = loop.run(k, k_end, records, trace, native.accumulator if native else None)
            failure = None
        except LoopFailure as exc:
            written, rows, failure = exc.records, exc.trace, exc
        if rows:
            for observer in traced:
                observer.update(start + np.arange(k + 1, k + rows + 1) * step, trace[:rows])
        if native is not None:
            native.accumulator.set_aside()
        sink.commit(written)
        if failure is not None:
            exc = _loop_failure(failure, order, columns, start, step, log)
            exc.partial = sink.partial() if hasattr(sink, "partial") else None
            raise exc
        if clock() - c0 < 0.02:
            steps = min(2 * steps, record_rows * every, longest)
        k = k_end
        if progress is not None:
            progress(k / n_steps)
    wall = clock() - wall0
    if stats is not None:
        stats.update(wall_time=wall, fmu_time=float(loop.fmu_seconds.sum()), steps=n_steps, step=step,
                     order=[inst.name for inst in order],
                     fmu_times={inst.name: float(t) for inst, t in zip(order, loop.fmu_seconds)})


def _loop_failure(failure: LoopFailure, order, columns, start, step, log) -> SimulationError:
    """The :class:`SimulationError` for a chunk that stopped early, naming the component."""
    if failure.function == "output check":
        column = columns[failure.column]
        component = column.partition(".")[0]
        return SimulationError(f"component {component}: output {column} is not finite at "
                               f"t = {start + (failure.step + 1) * step:.6g} s{log.tail(component)}")
    inst = order[failure.plan]
    inst.status = max(inst.status, failure.status)     # decides what its release may still call
    label = STATUS_LABELS[failure.status] if 0 <= failure.status < len(STATUS_LABELS) else str(failure.status)
    return SimulationError(f"component {inst.name}: {failure.function} returned {label} at "
                           f"t = {start + failure.step * step:.6g} s{log.tail(inst.name)}")


def _recorded_columns(ssp: Path, columns: list[str], patterns: Sequence[str] | None) -> list[int]:
    """Indices of the columns matching any of ``patterns`` (all when None), in table order."""
    if patterns is None:
        return list(range(len(columns)))
    if isinstance(patterns, str):
        patterns = [patterns]
    chosen = set()
    for pattern in patterns:
        matches = [i for i, name in enumerate(columns) if fnmatch.fnmatchcase(name, pattern)]
        if not matches:
            raise SSPError(f"{ssp}: output pattern {pattern!r} matches no output "
                           f"(outputs are named component.variable, e.g. {columns[0]!r})")
        chosen.update(matches)
    return sorted(chosen)


class _MemoryRecords:
    """The in-memory sink: recorded rows in one preallocated structured array, filled in place."""

    def __init__(self, n_rows: int, dtype: np.dtype):
        self.dtype = dtype
        self.result = np.empty(n_rows, dtype=dtype)
        self.rows = 0
        self.decimated = None

    def reserve(self, rows: int) -> np.ndarray:
        return self.result[self.rows:self.rows + rows]

    def commit(self, rows: int) -> None:
        if self.decimated is not None:
            self.decimated.add(self.result[self.rows:self.rows + rows])
        self.rows += rows

    def partial(self) -> np.ndarray:
        return self.result[:self.rows].copy()

    def close(self) -> None:
        pass
