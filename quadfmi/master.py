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
import math
import shutil
import tempfile
import time as _time
import warnings
import zipfile
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from lxml import etree

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy.fmi3 import FMU3Slave
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.ssp.ssd import Component, read_ssd, read_ssv

from quadfmi.errors import SimulationError, SSPError
from quadfmi.interrupts import sigint_held
from quadfmi.results import CsvResults, Decimated, check_format, open_writer, results_dtype
from quadfmi.steploop import LoopFailure, StepLoop

__all__ = ["SSPError", "SimulationError", "choose_parameter_set", "communication_steps", "parameter_sets", "read_default_experiment",
           "read_parameter_set", "read_system", "simulate"]

STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
ERROR, FATAL = 3, 4
_SSD_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


#: largest in-memory result (bytes); longer runs stream to a results file
MEMORY_RESULTS_LIMIT = 2 << 30
#: size of the step loop's row buffer (bytes)
CHUNK_BYTES = 16 << 20


@dataclass
class DefaultExperiment:
    """The SSD's ``DefaultExperiment`` (fmpy's reader ignores it)."""

    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None


def read_default_experiment(ssp: Path) -> DefaultExperiment:
    """Read start/stop time and the OSP ``FixedStepAlgorithm`` base step of an ``.ssp`` archive."""
    with zipfile.ZipFile(ssp) as zf, zf.open("SystemStructure.ssd") as f:
        root = etree.parse(f).getroot()
    experiment = DefaultExperiment()
    element = root.find("ssd:DefaultExperiment", _SSD_NS)
    if element is not None:
        experiment.start_time = float(element.get("startTime", 0.0))
        if element.get("stopTime") is not None:
            experiment.stop_time = float(element.get("stopTime"))
        algorithm = element.find(".//osp:FixedStepAlgorithm", _SSD_NS)
        if algorithm is not None:
            experiment.step = float(algorithm.get("baseStepSize"))
    return experiment


@dataclass(frozen=True)
class FmiCalls:
    """What differs between hosting an FMI 2.0 and an FMI 3.0 Co-Simulation FMU."""

    version: int
    set_real: str
    get_real: str
    get_boolean: str
    exit_initialization: str
    boolean: type            # the C type of a Boolean value
    setters: dict            # variable kind -> the fmpy setter of start values

    def array_args(self, vrs, n: int, values) -> tuple:
        """The arguments of a get/set call after the instance (FMI 3.0 adds nValues)."""
        return (vrs, n, values) if self.version == 2 else (vrs, n, values, n)


FMI_CALLS = {
    "2.0": FmiCalls(2, "fmi2SetReal", "fmi2GetReal", "fmi2GetBoolean", "fmi2ExitInitializationMode",
                    ctypes.c_int, {"Real": "setReal", "Integer": "setInteger",
                                   "Enumeration": "setInteger", "Boolean": "setBoolean"}),
    "3.0": FmiCalls(3, "fmi3SetFloat64", "fmi3GetFloat64", "fmi3GetBoolean", "fmi3ExitInitializationMode",
                    ctypes.c_bool, {"Real": "setFloat64", "Integer": "setInt32",
                                    "Enumeration": "setInt64", "Boolean": "setBoolean"}),
}
#: FMI 3.0 variable types under the FMI 2.0 names the master uses
_KINDS = {"Float64": "Real", "Int32": "Integer"}


def kind(variable) -> str:
    """The variable's type in FMI 2.0 terms (``Real``, ``Integer``, ``Boolean``, ...)."""
    return _KINDS.get(variable.type, variable.type)


def _parse_value(kind: str, text):
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        if isinstance(text, bool):
            return text
        if str(text).lower() in ("true", "1"):
            return True
        if str(text).lower() in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean: {text!r}")
    raise ValueError(f"unsupported parameter type {kind}")


def communication_steps(ssp: Path, stop_time: float | None = None,
                        step: float | None = None) -> tuple[float, float, int]:
    """``(start time, step, number of steps)`` of a run, defaults from the SSD's DefaultExperiment.

    Raises :class:`SSPError` for a missing, non-finite or non-positive step, a stop time that is
    missing, non-finite or not after the start, a step longer than the run, or a stop time that
    is not a whole number of steps after the start: a run has at least one step.
    """
    experiment = read_default_experiment(ssp)
    start = experiment.start_time
    stop_time = experiment.stop_time if stop_time is None else float(stop_time)
    step = experiment.step if step is None else float(step)
    if step is None or not math.isfinite(step) or step <= 0:
        raise SSPError(f"{ssp}: the communication step must be a positive number, got {step}")
    if stop_time is None or not math.isfinite(stop_time):
        raise SSPError(f"{ssp}: the stop time must be a finite number, got {stop_time}")
    if stop_time <= start:
        raise SSPError(f"{ssp}: stop time {stop_time:g} s is not after the start time {start:g} s")
    n_steps = round((stop_time - start) / step)
    if n_steps < 1:
        raise SSPError(f"{ssp}: the step {step:g} s is longer than the run from {start:g} s to {stop_time:g} s")
    if abs(n_steps * step - (stop_time - start)) > 1e-9 * max(1.0, abs(stop_time)):
        raise SSPError(f"{ssp}: stop time {stop_time:g} s is not a whole number of steps of {step:g} s")
    return start, step, n_steps


def parameter_sets(ssd) -> dict[str, dict[str, tuple[str, object, str]]]:
    """Parameter sets bound to the SSD's components.

    Returns
    -------
    dict
        set name -> {``component.variable``: (type, value, ssv file)}, sets in SSD order.
    """
    sets: dict[str, dict] = {}
    for component in ssd.system.elements:
        for binding in component.parameterBindings:
            for parameter_set in binding.parameterValues:
                values = sets.setdefault(parameter_set.name, {})
                for p in parameter_set.parameters:
                    values[f"{component.name}.{p.name}"] = (p.type, p.value, binding.source or "inline")
    return sets


def read_parameter_set(ssp: Path | str, name: str | None = None, ssd=None) -> dict[str, object]:
    """The values of one parameter set of an ``.ssp`` (default: the first), as ``{"comp.var": value}``.

    ``ssd`` is the archive's :func:`read_system`, when the caller has read it already.
    """
    ssd = read_system(Path(ssp)) if ssd is None else ssd
    sets = parameter_sets(ssd)
    name = choose_parameter_set(Path(ssp), sets, name)
    return {key: _parse_value(kind, value) for key, (kind, value, _) in sets.get(name, {}).items()}


def choose_parameter_set(ssp: Path, sets: dict, name: str | None) -> str | None:
    """The name of the set a run applies: ``name``, or the first of ``sets`` (None if there is none).

    ``sets`` is :func:`parameter_sets`'s result; an unknown ``name`` is an :class:`SSPError`
    listing the available ones.
    """
    if name is None:
        return next(iter(sets), None)
    if name not in sets:
        available = ", ".join(sets) or "none"
        raise SSPError(f"{ssp}: unknown parameter set {name!r} (available: {available})")
    return name


def read_system(ssp: Path):
    """The flat system of an ``.ssp`` archive, read and schema-validated by fmpy's ``read_ssd``.

    Raises :class:`SSPError` naming the archive and, for a schema or XML error, the member file.
    """
    if not ssp.exists():
        raise SSPError(f"{ssp}: no such file")
    if not zipfile.is_zipfile(ssp):
        raise SSPError(f"{ssp}: not an SSP archive (not a zip file)")
    with zipfile.ZipFile(ssp) as zf:
        if "SystemStructure.ssd" not in zf.namelist():
            raise SSPError(f"{ssp}: not an SSP archive (no SystemStructure.ssd)")
    try:
        ssd = read_ssd(str(ssp))
    except _DAMAGED_ENTRY as exc:
        raise SSPError(f"{ssp}: entry {_failing_member(ssp) or 'SystemStructure.ssd'} is damaged ({exc})") from None
    except Exception as exc:  # fmpy raises bare Exceptions for schema and parse errors
        raise SSPError(f"{ssp}: {_failing_member(ssp) or 'SystemStructure.ssd'}: {exc}") from exc
    for element in ssd.system.elements:
        if not isinstance(element, Component):
            raise SSPError(f"{ssp}: element {element.name!r} is not an FMU component "
                           "(only flat systems of FMU components are supported)")
    uses = Counter(element.name for element in ssd.system.elements)
    for name, count in uses.items():
        if count > 1:
            raise SSPError(f"{ssp}: SystemStructure.ssd: {count} components are named {name!r} "
                           "(component names must be unique)")
    return ssd


#: What zipfile and zlib raise for a damaged entry (bad CRC, bad deflate stream, cut short).
_DAMAGED_ENTRY = (zipfile.BadZipFile, zlib.error, EOFError)


def _extract_entry(zf: zipfile.ZipFile, entry: str, folder: Path, archive: str) -> Path:
    """Extract one entry of an open zip; a damaged entry is an :class:`SSPError` naming both."""
    try:
        return Path(zf.extract(entry, folder))
    except _DAMAGED_ENTRY as exc:
        raise SSPError(f"{archive}: entry {entry} is damaged ({exc})") from None


def _failing_member(ssp: Path) -> str | None:
    """The ``.ssv`` of the archive that fmpy cannot read, if any (its messages name none)."""
    with zipfile.ZipFile(ssp) as zf:
        members = [name for name in zf.namelist() if name.endswith(".ssv")]
    for member in members:
        try:
            read_ssv(str(ssp), resource=member)
        except Exception:
            return member
    return None


class FmuLog:
    """FMU log messages, kept per instance name, for error reports."""

    def __init__(self):
        self.messages: dict[str, list[str]] = {}
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy  # formats the printf-style arguments natively

            addLoggerProxy(ctypes.byref(self.callbacks))
        except Exception:  # pragma: no cover - the proxy ships with fmpy on every supported platform
            pass

    def _log(self, _env, instance_name, status, category, message):
        name = instance_name.decode(errors="replace") if instance_name else "?"
        self._record(name, status, message)

    def _record(self, name: str, status: int, message) -> None:
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        text = message.decode(errors="replace") if message else ""
        self.messages.setdefault(name, []).append(f"[{label}] {text}")

    def log_message(self, name: str):
        """An FMI 3.0 logMessage callback for the instance ``name`` (FMI 3.0 passes no name)."""
        return lambda _env, status, _category, message: self._record(name, status, message)

    def tail(self, name: str, n: int = 3) -> str:
        lines = self.messages.get(name, [])[-n:]
        return ("; FMU log: " + " | ".join(lines)) if lines else ""


@dataclass
class _Instance:
    name: str
    fmu: FMU2Slave | FMU3Slave
    calls: FmiCalls
    variables: dict
    real_outputs: list = field(default_factory=list)
    bool_outputs: list = field(default_factory=list)
    real_inputs: list = field(default_factory=list)
    feedthrough: set = field(default_factory=set)
    slot: int = 0  # index of its first output in the signal table
    sources: np.ndarray | None = None
    status: int = 0  # the worst status an FMI call returned: decides what may still be called

    def note(self, exc: BaseException) -> None:
        """Remember the status of a failed fmpy call (fmpy raises FMICallException with it)."""
        if isinstance(exc, FMICallException):
            self.status = max(self.status, exc.status)

    def release(self) -> None:
        """Terminate and free as the FMI 2.0 and 3.0 state machines allow: after an Error only
        FreeInstance, after a Fatal nothing at all (pythonfmu's FMUs crash on a call after
        their fmi2Fatal, e.g. the one they return when Ctrl-C lands inside their Python code)."""
        if self.status >= FATAL:
            return
        if self.status < ERROR:
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
        self.fmu.freeInstance()


def _vr_array(variables):
    return (ctypes.c_uint * len(variables))(*(v.valueReference for v in variables))


def _feedthrough_outputs(md) -> set[str]:
    """Names of outputs that depend on an input (missing ``dependencies`` counts as depending on all)."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    result = set()
    for unknown in md.outputs:
        deps = unknown.dependencies
        if deps is None or any(d.name in inputs for d in deps):
            result.add(unknown.variable.name)
    return result


def _order(instances: list[_Instance], edges: list[tuple[str, str, str]]) -> list[_Instance]:
    """Topological order over feedthrough edges.

    When every remaining component waits for another, the loop is cut at the earliest component
    (in SSD order) that lies on a cycle: it goes next, so its inputs from the remaining components
    are read as of the start of the step (:func:`_signal_table` reads an input fresh only from a
    component earlier in the order), with a warning. A component that merely waits downstream of
    a loop is never cut.
    """
    by_name = {inst.name: inst for inst in instances}
    pending = {(a, b) for a, var, b in edges if var in by_name[a].feedthrough and a != b}
    remaining = [inst.name for inst in instances]
    order = []
    while remaining:
        ready = [n for n in remaining if not any(b == n and a in remaining for a, b in pending)]
        if not ready:
            victim = next(n for n in remaining if _on_cycle(n, pending, set(remaining)))
            loop = sorted(a for a, b in pending if b == victim and a in remaining)
            warnings.warn(f"algebraic loop through {victim} (inputs from {', '.join(loop)}): "
                          f"those inputs are read as of the start of each step")
            pending -= {(a, victim) for a in loop}
            ready = [victim]
        order.append(ready[0])
        remaining.remove(ready[0])
    return [by_name[n] for n in order]


def _on_cycle(name: str, edges: set, among: set) -> bool:
    """True when ``name`` reaches itself along ``edges`` through components of ``among``."""
    successors: dict[str, list[str]] = {}
    for a, b in edges:
        if a in among and b in among:
            successors.setdefault(a, []).append(b)
    seen, stack = set(), list(successors.get(name, []))
    while stack:
        node = stack.pop()
        if node == name:
            return True
        if node not in seen:
            seen.add(node)
            stack.extend(successors.get(node, []))
    return False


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
        (:mod:`quadfmi.results`) and return it memory-mapped (``.npy``) or as a
        :class:`quadfmi.results.CsvResults` handle (``.csv``, columns read on demand); memory then
        stays bounded whatever the length of the run. Default: rows kept in memory.
    observers : sequence, optional
        Objects with ``start(columns)`` and ``update(time, values)``, given every step's values
        of every output (``values`` is rows x columns, all columns whatever ``outputs`` and
        ``output_interval`` record), e.g. :class:`quadfmi.summary.RunSummary`.
    progress : callable, optional
        Called with the completed fraction (0..1) after each chunk of steps.
    unpacked : UnpackedArchive, optional
        The archive's FMUs already extracted (for many runs of one archive, one at a time);
        default: extracted for this run into a temporary folder and removed afterwards.
    stats : dict, optional
        Filled with ``wall_time``, ``fmu_time`` (inside FMU calls), ``steps``, ``step`` and ``order``.
    decimated : quadfmi.results.Decimated, optional
        Given every recorded row as it is produced: keeps a bounded, evenly thinned copy (what
        the figures of a long run are drawn from).
    plan : callable, optional
        Called once the FMUs are loaded, before the first step, with ``{"steps", "rows",
        "dtype", "results_file"}`` (the recorded rows and their structured dtype); it may raise
        to refuse the run (nothing is stepped nor written then).

    Returns
    -------
    numpy.ndarray or quadfmi.results.CsvResults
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
        _apply_start_values(ssp, values, by_name)
        order = _order(instances, [(a, av, b) for a, av, b, _ in edges])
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
            return np.load(results_file, mmap_mode="r")
        return CsvResults(results_file, dtype, sink.rows)
    finally:
        with sigint_held():     # a Ctrl-C now must not cut the clean-up short
            try:
                for inst in instances:
                    inst.release()
            finally:
                if own is not None:
                    own.close()


class UnpackedArchive:
    """The FMUs of an ``.ssp`` archive extracted once, for many runs of it.

    :func:`simulate` unpacks the archive's FMUs into a temporary folder for each run and removes
    it afterwards; a caller that runs the same archive many times (a sweep's worker) passes one
    of these as ``unpacked=`` instead, and the FMUs are extracted on first use and kept until
    :meth:`close` (or the end of a ``with`` block).

    Parameters
    ----------
    ssp : path
        The ``.ssp`` archive.
    """

    def __init__(self, ssp: Path | str):
        self.ssp = Path(ssp)
        self.folder = Path(tempfile.mkdtemp(prefix="quadfmi-unpacked-"))
        self._fmus: dict[str, tuple] = {}

    def fmu(self, zf: zipfile.ZipFile, source: str, component: str):
        """``(model description, unzipped folder)`` of the archive entry ``source`` (extracted on
        first use) that ``component`` instantiates."""
        if source not in self._fmus:
            ssp = self.ssp
            fmu_file = _extract_entry(zf, source, self.folder / "fmus", str(ssp))
            try:
                md = read_model_description(str(fmu_file), validate=False)
            except Exception as exc:
                raise SSPError(f"{ssp}: component {component}: {source} is not a valid FMU: {exc}") from exc
            if md.coSimulation is None:
                raise SSPError(f"{ssp}: component {component}: {source} has no Co-Simulation interface")
            unzipdir = self.folder / "unzipped" / str(len(self._fmus))
            with zipfile.ZipFile(fmu_file) as fz:
                for entry in fz.namelist():
                    _extract_entry(fz, entry, unzipdir, f"{ssp}: {source}")
            self._fmus[source] = (md, unzipdir)
        return self._fmus[source]

    def close(self) -> None:
        """Remove the extracted FMUs (no run of them may be going on)."""
        shutil.rmtree(self.folder, ignore_errors=True)
        self._fmus.clear()

    def __enter__(self) -> "UnpackedArchive":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _instantiate(ssp: Path, ssd, unpacked: UnpackedArchive, log: FmuLog, instances: list[_Instance]) -> None:
    """Instantiate every component into ``instances`` (filled as it goes, so that the caller
    frees what was instantiated when a later component fails)."""
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        for component in ssd.system.elements:
            source = component.source
            if source not in names:
                raise SSPError(f"{ssp}: component {component.name}: FMU {source!r} is not in the archive")
            md, unzipdir = unpacked.fmu(zf, source, component.name)
            calls = FMI_CALLS.get(md.fmiVersion)
            if calls is None:
                raise SSPError(f"{ssp}: component {component.name}: {source} is an FMI {md.fmiVersion} "
                               "FMU; the master hosts FMI 2.0 and 3.0")
            instantiate = "fmi2Instantiate" if calls.version == 2 else "fmi3InstantiateCoSimulation"
            try:
                slave = FMU2Slave if calls.version == 2 else FMU3Slave
                fmu = slave(guid=md.guid, unzipDirectory=str(unzipdir),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=component.name)
                if calls.version == 2:
                    fmu.instantiate(callbacks=log.callbacks)
                else:
                    fmu.instantiate(logMessage=log.log_message(component.name))
            except Exception as exc:
                raise SimulationError(f"component {component.name}: {instantiate} failed: {exc}"
                                      f"{log.tail(component.name)}") from exc
            variables = {v.name: v for v in md.modelVariables}
            inst = _Instance(component.name, fmu, calls, variables, feedthrough=_feedthrough_outputs(md))
            inst.real_outputs = [v for v in md.modelVariables if v.causality == "output" and kind(v) == "Real"]
            inst.bool_outputs = [v for v in md.modelVariables if v.causality == "output" and kind(v) == "Boolean"]
            instances.append(inst)


def _connections(ssp: Path, ssd, by_name: dict) -> list[tuple[str, str, str, str]]:
    """The checked connections ``(start, start connector, end, end connector)``: both ends exist
    with the right causality and type, and no input is fed by two sources."""
    edges = []
    source_of: dict[tuple[str, str], str] = {}
    for c in ssd.system.connections:
        ends = ((c.startElement, c.startConnector, "output"), (c.endElement, c.endConnector, "input"))
        for element, connector, causality in ends:
            if element is None:
                raise SSPError(f"{ssp}: connection {c.startElement}.{c.startConnector} -> "
                               f"{c.endElement}.{c.endConnector}: connections to the system's own "
                               "connectors are not supported (flat systems only)")
            if element not in by_name:
                raise SSPError(f"{ssp}: connection names unknown component {element!r}")
            variable = by_name[element].variables.get(connector)
            if variable is None:
                raise SSPError(f"{ssp}: connection to {element}.{connector}: "
                               f"the FMU of {element} has no variable {connector!r}")
            if variable.causality != causality:
                raise SSPError(f"{ssp}: connection to {element}.{connector}: the variable is "
                               f"{variable.causality}, expected {causality}")
            if kind(variable) != "Real":
                raise SSPError(f"{ssp}: connection to {element}.{connector}: only Real connections "
                               f"are supported, the variable is {variable.type}")
        source = f"{c.startElement}.{c.startConnector}"
        earlier = source_of.setdefault((c.endElement, c.endConnector), source)
        if earlier is not source:
            raise SSPError(f"{ssp}: input {c.endElement}.{c.endConnector} is connected twice, "
                           f"from {earlier} and from {source}")
        edges.append((c.startElement, c.startConnector, c.endElement, c.endConnector))
    return edges


def _apply_start_values(ssp: Path, values: dict, by_name: dict) -> None:
    for key, (value, source) in values.items():
        component, _, variable_name = key.partition(".")
        inst = by_name.get(component)
        if inst is None:
            raise SSPError(f"{ssp}: {source}: parameter {key!r} names unknown component {component!r}")
        variable = inst.variables.get(variable_name)
        if variable is None:
            raise SSPError(f"{ssp}: {source}: component {component} has no variable {variable_name!r}")
        if variable.causality not in ("parameter", "input") and variable.initial not in ("exact", "approx"):
            raise SSPError(f"{ssp}: {source}: {key} ({variable.causality}) cannot be given a start value")
        try:
            typed = _parse_value(kind(variable), value)
        except ValueError as exc:
            raise SSPError(f"{ssp}: {source}: {key}: {exc}") from exc
        try:
            getattr(inst.fmu, inst.calls.setters[kind(variable)])([variable.valueReference], [typed])
        except Exception as exc:
            inst.note(exc)
            raise SSPError(f"{ssp}: {source}: setting {key} = {typed!r} failed: {exc}") from exc


def _signal_table(instances, order, edges):
    """Lay out every output in one float table; return it (two halves) and the column names.

    ``table[:n]`` holds the values at the start of the step, ``table[n:]`` the current ones.
    """
    columns, slot_of = [], {}
    for inst in instances:
        inst.slot = len(columns)
        for v in inst.real_outputs + inst.bool_outputs:
            slot_of[(inst.name, v.name)] = len(columns)
            columns.append(f"{inst.name}.{v.name}")
    n = len(columns)
    position = {inst.name: i for i, inst in enumerate(order)}
    feedthrough = {inst.name: inst.feedthrough for inst in instances}
    inputs: dict[str, list] = {}
    for a, av, b, bv in edges:
        fresh = av in feedthrough[a] and position[a] < position[b]
        inputs.setdefault(b, []).append((bv, slot_of[(a, av)] + (n if fresh else 0)))
    for inst in instances:
        # in value-reference order: FMUs may have a fast path for their declared input order
        own = sorted(inputs.get(inst.name, []), key=lambda item: inst.variables[item[0]].valueReference)
        inst.real_inputs = [inst.variables[name] for name, _ in own]
        inst.sources = np.array([src for _, src in own], dtype=np.intp)
    return np.zeros(2 * n), columns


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
