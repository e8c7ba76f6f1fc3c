"""A fixed-step Gauss-Seidel co-simulation master for flat SSP systems, on fmpy.

:func:`simulate` runs an ``.ssp`` archive and returns the outputs of every
component as a structured NumPy array (a ``time`` column, then one
``component.variable`` column per output), as fmpy's ``simulate_fmu`` does.

Semantics (``docs/architecture.md``, "Co-simulation semantics")
---------------------------------------------------------------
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

import fnmatch
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from quadfmi.errors import SimulationError, SSPError
from quadfmi.interrupts import interrupts_held
from quadfmi.master.hosting import (FmuLog, LoadedSystem, UnpackedArchive, _Instance, _apply_start_values,
                                    _connections, _instantiate, status_label)
from quadfmi.master.initialization import initialize
from quadfmi.master.ordering import _order, _signal_table
from quadfmi.master.results import CsvResults, Decimated, check_format, load_npy, open_writer, results_dtype
from quadfmi.master.steploop import LoopFailure, StepLoop
from quadfmi.ssp.reader import System, choose_parameter_set, communication_steps, read_parameter_set, read_ssp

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
             decimated: Decimated | None = None, plan: Callable[[dict], None] | None = None,
             threads: int | None = None):
    """Co-simulate a flat SSP system with a fixed-step Gauss-Seidel master.

    Parameters
    ----------
    ssp : path or System
        ``.ssp`` archive (FMUs under ``resources/``), or the :class:`~quadfmi.ssp.reader.System`
        :func:`~quadfmi.ssp.reader.read_ssp` read from it (then it is not read again).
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
        default: extracted for this run into a temporary folder and removed afterwards. A
        :class:`~quadfmi.master.hosting.LoadedSystem` also keeps the instances between runs
        (reset and initialized again instead of instantiated).
    stats : dict, optional
        Filled with ``wall_time`` (the step loop), ``setup_time`` (from the call to the loop's
        start: reading, loading, instantiating, initializing), ``fmu_time`` (inside FMU calls,
        timed only when ``stats`` is given),
        ``steps``, ``step``, ``order``, ``threads`` and ``applied`` (``{"component.variable":
        value}`` as the run set them, typed: the parameter set, then the start values).
    decimated : quadfmi.master.results.Decimated, optional
        Given every recorded row as it is produced: keeps a bounded, evenly thinned copy (what
        the figures of a long run are drawn from).
    plan : callable, optional
        Called once the FMUs are loaded, before the first step, with ``{"steps", "rows",
        "dtype", "results_file"}`` (the recorded rows and their structured dtype); it may raise
        to refuse the run (nothing is stepped nor written then).
    threads : int, optional
        Threads stepping the components, each after those it reads fresh values from
        (:class:`quadfmi.master.steploop.StepLoop`; results bitwise those of one thread), at
        most one per component (more are capped, with a warning).
        Default 1: on the project's shared 2-core machine no thread count was measured faster
        (docs/benchmarks.md), and a default that follows the machine's load would make the speed
        of a run depend on the moment it starts.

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
    entered = _time.perf_counter()
    if threads is not None and (isinstance(threads, bool) or int(threads) != threads or threads < 1):
        raise SSPError(f"{ssp.path if isinstance(ssp, System) else ssp}: threads = {threads!r}: a whole number >= 1")
    system = ssp if isinstance(ssp, System) else read_ssp(ssp)
    ssp = system.path
    threads = _capped_threads(ssp, system.ssd, threads)
    observers = () if observers is None else observers
    steps = Steps(*communication_steps(system, stop_time, step), output_interval=output_interval, ssp=ssp)
    if results_file is not None:
        check_format(results_file)
    values = _start_values(system, parameter_set, start_values)

    own = None
    instances: list[_Instance] = []
    try:
        if unpacked is None:
            unpacked = own = UnpackedArchive(ssp)
        elif unpacked.ssp.resolve() != ssp.resolve():
            raise SSPError(f"{ssp}: the unpacked archive given is {unpacked.ssp}")
        log = _components(ssp, system.ssd, unpacked, instances)
        _setup_experiments(instances, steps, log)
        by_name = {inst.name: inst for inst in instances}
        edges = _connections(ssp, system.ssd, by_name)
        applied = _apply_start_values(ssp, values, by_name)
        order = _order(instances, edges, applied)
        table, columns = _signal_table(instances, order, edges)
        recorded = _recorded_columns(ssp, columns, outputs)
        sink = _open_sink(ssp, instances, columns, recorded, steps, results_file, plan)
        sink.decimated = decimated
        try:
            finite_at_start = initialize(instances, order, table, columns, steps.start, steps.stop, log)
            _start_records(observers, sink, columns, recorded, table[len(columns):], steps.start)
            # the FMU calls are timed only for the stats, which a sweep's runs do without (with
            # clock_gettime 8 % of the CPU time of a 10 s run of Example 2, with the TSC 3-5 %)
            loop = StepLoop(order, table, finite_at_start, steps.start, steps.step, steps.every, sink.dtype,
                            columns, timing=stats is not None, threads=threads)
            setup = _time.perf_counter() - entered
            wall = drive(loop, sink, observers, order, columns, steps, log, progress)
        finally:
            sink.close()
        if stats is not None:
            stats.update(wall_time=wall, fmu_time=float(loop.fmu_seconds.sum()), steps=steps.n_steps,
                         step=steps.step, order=[inst.name for inst in order], threads=loop.threads,
                         setup_time=setup, applied=applied,
                         fmu_times={inst.name: float(t) for inst, t in zip(order, loop.fmu_seconds)})
        return _results(sink, results_file)
    finally:
        with interrupts_held():     # a Ctrl-C now must not cut the clean-up short
            try:
                _keep_or_release(unpacked, system.ssd, instances)
            finally:
                if own is not None:
                    own.close()


def _capped_threads(ssp: Path, ssd, threads: int | None) -> int:
    """``threads`` (default 1), at most one per component: a thread beyond that would have no
    component to step and only spin at every step's barrier (a warning says so)."""
    if threads is None:
        return 1
    components = len(ssd.system.elements)
    if threads > components:
        warnings.warn(f"{ssp}: threads = {threads}: capped at {components}, the number of components")
        return components
    return int(threads)


def _components(ssp: Path, ssd, unpacked: UnpackedArchive, instances: list) -> FmuLog:
    """The components into ``instances``: a :class:`LoadedSystem`'s kept ones reset, or
    instantiated (filled as it goes, so that the caller frees what was instantiated when a later
    component fails); returns the log their messages go to."""
    if isinstance(unpacked, LoadedSystem):
        if unpacked.reset():
            instances.extend(unpacked.instances)
            unpacked.instances = []       # the run holds them now; kept again at its end
            return unpacked.log
        unpacked.log = FmuLog()
        _instantiate(ssp, ssd, unpacked, unpacked.log, instances)
        return unpacked.log
    log = FmuLog()
    _instantiate(ssp, ssd, unpacked, log, instances)
    return log


def _keep_or_release(unpacked, ssd, instances: list) -> None:
    """After a run: a :class:`LoadedSystem` keeps all the instances (reset by its next run),
    otherwise they are released."""
    if isinstance(unpacked, LoadedSystem) and len(instances) == len(ssd.system.elements):
        unpacked.instances = instances
        unpacked.runs += 1
        return
    for inst in instances:
        inst.release()


@dataclass(frozen=True)
class Steps:
    """The communication points of a run: ``t_k = start + k step``, ``k = 0 .. n_steps``, every
    ``every``-th recorded (``output_interval``, default every step, a whole multiple of the step)."""

    start: float
    step: float
    n_steps: int
    output_interval: float | None = None
    ssp: Path | None = None          # named in the error
    every: int = field(init=False)

    def __post_init__(self):
        interval = self.step if self.output_interval is None else float(self.output_interval)
        every = round(interval / self.step)
        if every < 1 or abs(every * self.step - interval) > 1e-9 * max(1.0, interval):
            raise SSPError(f"{self.ssp}: output interval {interval} is not a whole multiple of the step {self.step}")
        object.__setattr__(self, "every", every)    # frozen: set once, here

    @property
    def stop(self) -> float:
        return self.start + self.n_steps * self.step


def _start_values(system: System, parameter_set: str | None, start_values: dict | None) -> dict:
    """``{"component.variable": (value, where it comes from)}``: the parameter set, then ``start_values``."""
    sets = system.parameter_sets
    chosen = choose_parameter_set(system.path, sets, parameter_set)
    read_parameter_set(system, chosen)         # an SSPError for a value of a type no parameter has
    values = {k: (v, src) for k, (_, v, src) in sets.get(chosen, {}).items()}
    for key, value in (start_values or {}).items():
        values[key] = (value, "start value")
    return values


def _setup_experiments(instances, steps: Steps, log: FmuLog) -> None:
    """Give every FMI 2.0 instance the run's start and stop time (FMI 3.0 takes them on entering
    initialization mode)."""
    for inst in instances:
        try:
            inst.calls.setup_experiment(inst.fmu, steps.start, steps.stop)
        except Exception as exc:
            inst.note(exc)
            raise SimulationError(f"component {inst.name}: fmi2SetupExperiment failed: {exc}"
                                  f"{log.tail(inst.name)}") from exc


def _open_sink(ssp: Path, instances, columns: list[str], recorded: list[int], steps: Steps, results_file,
               plan: Callable[[dict], None] | None = None):
    """Where the recorded rows go: a results file, or memory (refused above MEMORY_RESULTS_LIMIT);
    ``plan`` is shown the run's size first and may refuse it."""
    boolean = {f"{inst.name}.{v.name}" for inst in instances for v in inst.bool_outputs}
    dtype = results_dtype([columns[i] for i in recorded], boolean)
    n_rows = steps.n_steps // steps.every + 1
    if plan is not None:
        plan({"steps": steps.n_steps, "rows": n_rows, "dtype": dtype, "results_file": results_file})
    if results_file is not None:
        return open_writer(results_file, dtype, background=True)   # written while the loop steps
    if n_rows * dtype.itemsize > MEMORY_RESULTS_LIMIT:
        raise SSPError(f"{ssp}: {n_rows} rows of {len(recorded)} columns would take "
                       f"{n_rows * dtype.itemsize / 2**30:.1f} GiB in memory: stream them to a "
                       "file (results_file, .npy), or record fewer (output_interval, outputs)")
    return _MemoryRecords(n_rows, dtype)


def _results(sink, results_file):
    """What :func:`simulate` returns: the rows in memory, the ``.npy`` file memory-mapped, or a
    handle on the ``.csv`` file."""
    if results_file is None:
        return sink.result
    if check_format(results_file) == ".npy":
        return load_npy(results_file)
    return CsvResults(results_file, sink.dtype, sink.rows)


def _start_records(observers, sink, columns: list[str], recorded: list[int], current: np.ndarray,
                   start: float) -> None:
    """The values at the start: the observers' first row, the first recorded row."""
    for observer in observers:
        observer.start(list(columns))
        observer.update(np.array([start]), current[None, :].copy())
    first = sink.reserve(1)
    first["time"] = start
    for name, column in zip(sink.dtype.names[1:], recorded):   # the dtype's fields are the recorded columns
        first[name] = current[column]
    sink.commit(1)


def drive(loop, sink, observers, order, columns: list[str], steps: Steps, log: FmuLog,
          progress: Callable[[float], None] | None = None) -> float:
    """Step the run in chunks through ``loop`` (a :class:`~quadfmi.master.steploop.StepLoop` or
    any object with its ``run``), feeding ``sink`` and ``observers``; return the wall time.

    The first observer with a compiled accumulator (a RunSummary) is accounted for by the loop
    itself; the others see every step through a trace of whole rows. The recorded rows are
    written by the loop straight into the sink's block, in the results' own layout. A chunk
    grows while it takes under ~20 ms.
    """
    clock = _time.perf_counter
    n, n_steps, every = len(columns), steps.n_steps, steps.every
    native = next((o for o in observers if getattr(o, "accumulator", None) is not None), None)
    traced = [o for o in observers if o is not native]
    trace = np.empty((max(1, min(4096, CHUNK_BYTES // (8 * n))), n)) if traced else None
    longest = min(len(trace) if trace is not None else n_steps,
                  native.accumulator.steps_per_drain if native is not None else n_steps)
    record_rows = max(1, CHUNK_BYTES // sink.dtype.itemsize)
    chunk = 1
    wall0 = clock()
    k = 0
    while k < n_steps:
        k_end = min(n_steps, k + chunk)
        records = sink.reserve(min(record_rows, (k_end - k) // every + 1))
        c0 = clock()
        try:
            written, rows = loop.run(k, k_end, records, trace, native.accumulator if native else None)
            failure = None
        except LoopFailure as exc:
            written, rows, failure = exc.records, exc.trace, exc
        if rows:
            for observer in traced:
                observer.update(steps.start + np.arange(k + 1, k + rows + 1) * steps.step, trace[:rows])
        if native is not None:
            native.accumulator.set_aside()
        sink.commit(written)
        if failure is not None:
            exc = _loop_failure(failure, order, columns, steps.start, steps.step, log)
            exc.partial = sink.partial() if hasattr(sink, "partial") else None
            raise exc
        if clock() - c0 < 0.02:
            chunk = min(2 * chunk, record_rows * every, longest)
        k = k_end
        if progress is not None:
            progress(k / n_steps)
    return clock() - wall0


def _loop_failure(failure: LoopFailure, order, columns, start: float, step: float, log) -> SimulationError:
    """The :class:`SimulationError` for a chunk that stopped early, naming the component."""
    if failure.function == "output check":
        column = columns[failure.column]
        component = column.partition(".")[0]
        return SimulationError(f"component {component}: output {column} is not finite at "
                               f"t = {start + (failure.step + 1) * step:.6g} s{log.tail(component)}")
    inst = order[failure.plan]
    inst.status = max(inst.status, failure.status)     # decides what its release may still call
    return SimulationError(f"component {inst.name}: {failure.function} returned {status_label(failure.status)} at "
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
