"""A fixed-step co-simulation master for flat SSP systems, on fmpy.

:class:`Simulation` holds a run of an ``.ssp`` archive and steps it as its caller asks (a step,
a number of steps, up to a time), reading outputs and changing inputs between steps;
:func:`simulate` runs it to the stop time and returns the outputs of every component as a
structured NumPy array (a ``time`` column, then one ``component.variable`` column per output),
as fmpy's ``simulate_fmu`` does.

Semantics (``docs/architecture.md``, "Co-simulation semantics")
---------------------------------------------------------------
* Time is counted in integer steps: ``t_k = start + k h``.
* Components are ordered from the connection graph. A connection orders its
  two components only when the source output has *direct feedthrough*, i.e. its
  model description declares (or, missing ``dependencies``, implies) that it
  depends on an input. Outputs that depend on no input (the plant's states) are
  read as they were at ``t_k``, before anyone stepped. Under the default coupling
  algorithm, Gauss-Seidel (:mod:`quadfmi.master.algorithm`), the controllers run
  first, sampled at ``t_k``, and the plant integrates ``[t_k, t_k + h)`` with the
  commands computed from its own state at ``t_k``: no extra step of delay.
  An algebraic loop, if any, is cut at the earliest component of the SSD order
  in it, whose inputs in the loop are then read as of ``t_k`` (with a warning).
  Under Jacobi every input is read as of ``t_k``.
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

import time as _time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from quadfmi.errors import SimulationError, SSPError
from quadfmi.interrupts import interrupts_held
from quadfmi.master.algorithm import Algorithm
from quadfmi.master.hosting import (FmuLog, LoadedSystem, UnpackedArchive, apply_start_values, connection_edges,
                                    instantiate, status_label)
from quadfmi.master.initialization import initialize
from quadfmi.master.manipulation import Manipulator
from quadfmi.master.ordering import order_components, signal_table
from quadfmi.master.plan import RunPlan, make_plan
from quadfmi.master.records import Steps, open_sink, recorded_columns, results_of, start_records
from quadfmi.master.observers import compiled_observer, having
from quadfmi.master.results import check_format
from quadfmi.master.scenario import Scenario, play
from quadfmi.master.steploop import LoopFailure, StepLoop

__all__ = ["Simulation", "simulate"]

#: size of the step loop's row buffer (bytes)
CHUNK_BYTES = 16 << 20


class Simulation:
    """A run of a flat SSP system, stepped as its caller asks (fmpy's ``FMU2Slave``, libcosim's
    ``execution``): a context manager that owns the FMUs from the set-up to :meth:`close`.

    ``with Simulation(archive, parameter_set="example2") as sim: sim.run_until(5.0);
    sim.set("follower2_controller.x", 0.1); sim.run_until(sim.stop_time)`` then ``sim.results``.
    Stepped in pieces of any size, a run is bitwise the run :func:`simulate` makes in one.

    Parameters
    ----------
    ssp : RunPlan, path or System
        The run's :class:`~quadfmi.master.plan.RunPlan` (:func:`~quadfmi.master.plan.make_plan`;
        then none of the run's options below may be given), or the ``.ssp`` archive (FMUs under
        ``resources/``) or the :class:`~quadfmi.ssp.reader.System` read from it, with the options
        a plan is built from here: ``parameter_set``, ``stop_time``, ``step``, ``start_values``,
        ``output_interval``, ``outputs``, ``threads`` and ``algorithm``.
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
        What watches the run (:mod:`quadfmi.master.observers`: ``start``, ``update`` every step,
        ``record`` the recorded rows, ``finish``, a ``compiled`` part the loop feeds in C), e.g.
        :class:`~quadfmi.master.results.Decimated` (a bounded copy of the recorded rows).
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
    plan : callable, optional
        Called once the FMUs are loaded, before the first step, with ``{"steps", "rows",
        "dtype", "results_file"}`` (the recorded rows and their structured dtype); it may raise
        to refuse the run (nothing is stepped nor written then).
    algorithm : {"gauss-seidel", "jacobi"} or Algorithm, optional
        The coupling algorithm (:mod:`quadfmi.master.algorithm`): Gauss-Seidel (the default)
        reads the outputs with direct feedthrough of components earlier in the step order fresh,
        Jacobi every input as of ``t_k``, as libcosim, ecos and fmpy's ``simulate_ssp`` do.
    threads : int, optional
        Threads stepping the components, each after those it reads fresh values from
        (:class:`quadfmi.master.steploop.StepLoop`; results bitwise those of one thread), at
        most one per component (more are capped, with a warning); default
        :data:`quadfmi.defaults.THREADS`.

    Raises
    ------
    SSPError
        Bad archive, missing FMU, bad connection, unknown parameter set or variable,
        bad step or stop time (nothing stays loaded).
    SimulationError
        An FMU call failed during the initialization.
    """

    def __init__(self, ssp, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, start_values: dict | None = None,
                 output_interval: float | None = None, outputs: Sequence[str] | None = None,
                 results_file: Path | str | None = None, observers: Sequence | None = (),
                 progress: Callable[[float], None] | None = None, stats: dict | None = None,
                 unpacked: UnpackedArchive | None = None,
                 plan: Callable[[dict], None] | None = None, threads: int | None = None,
                 algorithm: str | Algorithm | None = None):
        entered = _time.perf_counter()
        self.plan = run_plan = _plan_of(ssp, parameter_set=parameter_set, stop_time=stop_time, step=step,
                                        start_values=start_values, output_interval=output_interval,
                                        outputs=outputs, threads=threads, algorithm=algorithm)
        if run_plan.system is None:
            raise SSPError(f"{run_plan.ssp}: the plan is bound to no system (RunPlan.on)")
        self.algorithm, self.ssp, self._system = run_plan.algorithm, run_plan.ssp, run_plan.system
        self._observers = () if observers is None else observers
        self._steps = run_plan.steps
        if results_file is not None:
            check_format(results_file)
        self._results_file, self._progress, self._stats = results_file, progress, stats
        self._instances: list = []
        self._unpacked, self._own, self.sink, self.loop = unpacked, None, None, None
        self._k, self._chunk, self._wall, self._failed, self._closed = 0, 1, 0.0, False, False
        #: the variable actions so far: ``{"time", "variable", "action", "value"}`` each
        self.events: list[dict] = []
        try:
            self._set_up(_start_values(run_plan), run_plan.outputs, plan, run_plan.threads)
        except BaseException:
            self._failed = True           # no stats of a run that never started
            self.close()
            raise
        self._setup_time = _time.perf_counter() - entered

    def _set_up(self, values: dict, outputs, plan, threads) -> None:
        """Load, connect, order and initialize the components; open the sink and the step loop."""
        ssp, ssd, steps = self.ssp, self._system.ssd, self._steps
        if self._unpacked is None:
            self._unpacked = self._own = UnpackedArchive(ssp)
        elif self._unpacked.ssp.resolve() != ssp.resolve():
            raise SSPError(f"{ssp}: the unpacked archive given is {self._unpacked.ssp}")
        self._log = log = _components(ssp, ssd, self._unpacked, self._instances)
        instances = self._instances
        _setup_experiments(instances, steps, log)
        by_name = {inst.name: inst for inst in instances}
        edges = connection_edges(ssp, ssd, by_name)
        self._applied = applied = apply_start_values(ssp, values, by_name)
        self.order = order = order_components(instances, edges, applied, self.algorithm)
        table, self.columns = signal_table(instances, order, edges, self.algorithm)
        columns = self.columns
        recorded = recorded_columns(ssp, columns, outputs)
        self.sink = open_sink(ssp, instances, columns, recorded, steps, self._results_file, plan)
        self.sink.recorders = having(self._observers, "record")
        finite_at_start = initialize(instances, order, table, columns, steps.start, steps.stop, log)
        start_records(self._observers, self.sink, columns, recorded, table[len(columns):], steps.start)
        # the FMU calls are timed only for the stats, which a sweep's runs do without (with
        # clock_gettime 8 % of the CPU time of a 10 s run of Example 2, with the TSC 3-5 %)
        self.loop = StepLoop(order, table, finite_at_start, steps.start, steps.step, steps.every,
                             self.sink.dtype, columns, timing=self._stats is not None,
                             threads=threads)
        self._manipulator = Manipulator(ssp, order, self.loop, log)
        self._column = {name: i for i, name in enumerate(columns)}
        self._booleans = {f"{inst.name}.{v.name}" for inst in instances for v in inst.bool_outputs}
        fed, self._native = compiled_observer(self._observers)
        self._traced = having(self._observers, "update", but=fed)
        n = len(columns)
        self._trace = np.empty((max(1, min(4096, CHUNK_BYTES // (8 * n))), n)) if self._traced else None
        self._longest = min(len(self._trace) if self._trace is not None else steps.n_steps,
                            self._native.steps_per_chunk if self._native is not None else steps.n_steps)
        self._record_rows = max(1, CHUNK_BYTES // self.sink.dtype.itemsize)

    @property
    def time(self) -> float:
        """The current communication point ``t_k`` (s)."""
        return self._steps.start + self._k * self._steps.step

    @property
    def step_index(self) -> int:
        """The current ``k`` of ``t_k = start + k h``."""
        return self._k

    @property
    def n_steps(self) -> int:
        """The steps from the start to the stop time."""
        return self._steps.n_steps

    def first_step_at(self, offset: float) -> int | None:
        """The first ``k`` at or after ``offset`` s from the start (None: past the stop time)."""
        return self._steps.first_at(offset)

    @property
    def stop_time(self) -> float:
        """The run's stop time (s)."""
        return self._steps.stop

    @property
    def step_size(self) -> float:
        """The communication step ``h`` (s)."""
        return self._steps.step

    def step(self, n: int = 1) -> None:
        """Take ``n`` communication steps (not past the stop time)."""
        if isinstance(n, bool) or int(n) != n or n < 0:
            raise SSPError(f"{self.ssp}: step({n!r}): a whole number of steps >= 0")
        if self._k + n > self._steps.n_steps:
            raise SSPError(f"{self.ssp}: {n} steps from t = {self.time:.6g} s go past the stop time "
                           f"{self.stop_time:.6g} s")
        self._advance(self._k + int(n))

    def run_until(self, time: float | None = None) -> None:
        """Step up to the communication point ``time`` (default: the stop time), not before now."""
        k = self._steps.n_steps if time is None else self._steps.index(time)
        if k < self._k:
            raise SSPError(f"{self.ssp}: run_until({time}): the run is at t = {self.time:.6g} s already")
        self._advance(k)

    def get(self, name: str):
        """The value of ``component.variable`` now: an output as the last step left it, an input or
        parameter as its FMU holds it."""
        self._require_open()
        if name in self._column:
            value = float(self.loop.table[self.loop.n_columns + self._column[name]])
            return bool(value) if name in self._booleans else value
        return self._manipulator.get(name)

    def set(self, name: str, value) -> None:
        """Override the input or tunable parameter ``name`` with ``value`` from the next step on
        (a connected input every step, until :meth:`reset`; :mod:`quadfmi.master.manipulation`)."""
        self._act(name, "override", value)

    def bias(self, name: str, value: float) -> None:
        """Add ``value`` to the Real input or tunable parameter ``name`` from the next step on."""
        self._act(name, "bias", value)

    def reset(self, name: str) -> None:
        """Undo the override or bias of ``name`` from the next step on."""
        self._act(name, "reset")

    def check(self, name: str, action: str, value=None) -> None:
        """An :class:`SSPError` naming ``name`` unless ``action`` (override, bias, reset) with
        ``value`` can be applied to it (what a scenario checks before the first step)."""
        self._require_open()
        self._manipulator.check(name, action, value)

    def _act(self, name: str, action: str, value=None) -> None:
        self._require_open()
        typed = self._manipulator.apply(name, action, value)
        self.events.append({"time": self.time, "variable": name, "action": action, "value": typed})

    def _require_open(self) -> None:
        if self._closed:
            raise SSPError(f"{self.ssp}: the simulation is closed")

    def _advance(self, k_end: int) -> None:
        """Step the run in chunks up to step ``k_end``, feeding the sink and the observers.

        The first observer with a compiled part is fed by the loop itself; the others see every
        step through a trace of whole rows. The recorded rows are written by the loop straight
        into the sink's block, in the results' own layout. A chunk grows while it takes under the
        loop's ``chunk_seconds`` (from one call to the next).
        """
        self._require_open()
        if self._failed:
            raise SSPError(f"{self.ssp}: the run failed at t = {self.time:.6g} s and cannot go on")
        clock, steps, sink, native = _time.perf_counter, self._steps, self.sink, self._native
        every, trace, longest, record_rows = steps.every, self._trace, self._longest, self._record_rows
        wall0 = clock()
        k = self._k
        while k < k_end:
            chunk_end = min(k_end, k + self._chunk)
            records = sink.reserve(min(record_rows, (chunk_end - k) // every + 1))
            c0 = clock()
            try:
                written, rows = self.loop.run(k, chunk_end, records, trace, native)
                failure = None
            except LoopFailure as exc:
                written, rows, failure = exc.records, exc.trace, exc
            if rows:
                for update in self._traced:
                    update(steps.start + np.arange(k + 1, k + rows + 1) * steps.step, trace[:rows])
            if native is not None:
                native.after_chunk()
            sink.commit(written)
            if failure is not None:
                self._failed = True
                exc = _loop_failure(failure, self.order, self.columns, steps.start, steps.step, self._log)
                exc.partial = sink.partial() if hasattr(sink, "partial") else None
                raise exc
            if clock() - c0 < self.loop.chunk_seconds:
                self._chunk = min(2 * self._chunk, record_rows * every, longest)
            self._k = k = chunk_end
            if self._progress is not None:
                self._progress(k / steps.n_steps)
        self._wall += clock() - wall0

    @property
    def results(self):
        """The recorded rows (:func:`simulate`'s result): in memory, the rows so far; in a results
        file, once the simulation is closed."""
        if self._results_file is None:
            return self.sink.result[:self.sink.rows]
        if not self._closed:
            raise SSPError(f"{self.ssp}: the results file {self._results_file} is complete once the "
                           "simulation is closed")
        return results_of(self.sink, self._results_file)

    def close(self) -> None:
        """Close the sink, tell the observers, fill the stats and release (or keep,
        :class:`LoadedSystem`) the FMUs."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.sink is not None:
                self.sink.close()
            for finish in having(self._observers, "finish") if self.loop is not None else ():
                finish()
            if self._stats is not None and self.loop is not None and not self._failed:
                seconds = self.loop.fmu_seconds
                self._stats.update(wall_time=self._wall, fmu_time=float(seconds.sum()),
                                   steps=self._steps.n_steps, step=self._steps.step,
                                   order=[inst.name for inst in self.order], threads=self.loop.threads,
                                   setup_time=self._setup_time, applied=self._applied,
                                   algorithm=self.algorithm.name,
                                   events=list(self.events),
                                   fmu_times={inst.name: float(t) for inst, t in zip(self.order, seconds)})
        finally:
            with interrupts_held():     # a Ctrl-C now must not cut the clean-up short
                try:
                    if self._unpacked is not None:
                        _keep_or_release(self._unpacked, self._system.ssd, self._instances)
                finally:
                    if self._own is not None:
                        self._own.close()

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def simulate(ssp, parameter_set: str | None = None, stop_time: float | None = None,
             step: float | None = None, start_values: dict | None = None,
             output_interval: float | None = None, outputs: Sequence[str] | None = None,
             results_file: Path | str | None = None, observers: Sequence | None = (),
             progress: Callable[[float], None] | None = None,
             stats: dict | None = None, unpacked: UnpackedArchive | None = None,
             plan: Callable[[dict], None] | None = None,
             threads: int | None = None, algorithm: str | Algorithm | None = None,
             scenario: Scenario | Path | str | None = None):
    """Co-simulate a flat SSP system to its stop time (:class:`Simulation`, run in one go).

    Every parameter but ``scenario`` is the :class:`Simulation`'s of the same name (``ssp`` a
    :class:`~quadfmi.master.plan.RunPlan` too, which holds its scenario).

    Parameters
    ----------
    scenario : Scenario or path, optional
        Variable actions at times (:mod:`quadfmi.master.scenario`, libcosim's scenario files),
        each checked against the model descriptions before the first step; they are listed in
        ``stats["events"]`` as carried out.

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
    run_plan = _plan_of(ssp, parameter_set=parameter_set, stop_time=stop_time, step=step,
                        start_values=start_values, output_interval=output_interval, outputs=outputs,
                        threads=threads, algorithm=algorithm, scenario=scenario)
    with Simulation(run_plan, results_file=results_file, observers=observers, progress=progress, stats=stats,
                    unpacked=unpacked, plan=plan) as sim:
        if run_plan.scenario is None:
            sim.run_until()
        else:
            play(sim, run_plan.scenario)
    return sim.results


def _plan_of(ssp, **options) -> RunPlan:
    """``ssp`` if it is a plan (no option may be given beside it), else the plan of ``ssp`` with
    ``options`` (:func:`~quadfmi.master.plan.make_plan`)."""
    if not isinstance(ssp, RunPlan):
        return make_plan(ssp, **options)
    given = [name for name, value in options.items() if value is not None]
    if given:
        raise TypeError(f"{', '.join(given)}: given beside a RunPlan, which holds them already")
    return ssp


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
        instantiate(ssp, ssd, unpacked, unpacked.log, instances)
        return unpacked.log
    log = FmuLog()
    instantiate(ssp, ssd, unpacked, log, instances)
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


def _start_values(run_plan: RunPlan) -> dict:
    """``{"component.variable": (value, where it comes from)}``: the plan's parameter set (chosen
    and checked by :func:`~quadfmi.master.plan.make_plan`), then its start values."""
    sets = run_plan.system.parameter_sets
    values = {k: (v, src) for k, (_, v, src) in sets.get(run_plan.parameter_set, {}).items()}
    for key, value in run_plan.start_values:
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


