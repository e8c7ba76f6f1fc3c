"""Hosting FMI 2.0 and 3.0 Co-Simulation FMUs with fmpy: the version differences, instances,
log, start values and connections of a system's components.
"""

from __future__ import annotations

import atexit
import copy
import ctypes
import io
import shutil
import tempfile
import weakref
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions
from fmpy.fmi3 import FMU3Slave
from fmpy.fmi1 import FMICallException

from quadfmi.errors import SimulationError, SSPError
from quadfmi.fmu.callbacks import fmi2_callbacks
from quadfmi.garbage import collection_paused
from quadfmi.master.ordering import feedthrough_outputs
from quadfmi.ssp.reader import extract_entry, parse_value, read_entry

STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
ERROR, FATAL = 3, 4


def status_label(status: int) -> str:
    """The name of an FMI status (the same numbers in FMI 2.0 and 3.0), or the number itself."""
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)


@dataclass(frozen=True)
class FmiCalls:
    """What differs between hosting an FMI 2.0 and an FMI 3.0 Co-Simulation FMU: every branch on
    the version is here."""

    version: int
    set_real: str
    get_real: str
    get_boolean: str
    do_step: str
    enter_initialization_function: str
    exit_initialization: str
    instantiate_function: str
    boolean: type            # the C type of a Boolean value
    setters: dict            # variable kind -> the fmpy setter of start values
    slave: type              # fmpy's FMU2Slave or FMU3Slave

    def array_args(self, vrs, n: int, values) -> tuple:
        """The arguments of a get/set call after the instance (FMI 3.0 adds nValues)."""
        return (vrs, n, values) if self.version == 2 else (vrs, n, values, n)

    def instantiate(self, fmu, log: "FmuLog", name: str) -> None:
        """Instantiate ``fmu`` with ``log`` taking its messages (FMI 3.0's callback has no name)."""
        if self.version == 2:
            fmu.instantiate(callbacks=log.callbacks)
        else:
            fmu.instantiate(logMessage=log.log_message(name))

    def setup_experiment(self, fmu, start: float, stop: float) -> str | None:
        """FMI 2.0's ``fmi2SetupExperiment``; returns the function called (None for FMI 3.0,
        whose times go to :meth:`enter_initialization`)."""
        if self.version != 2:
            return None
        fmu.setupExperiment(startTime=start, stopTime=stop)
        return "fmi2SetupExperiment"

    def enter_initialization(self, fmu, start: float, stop: float) -> None:
        if self.version == 2:
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=start, stopTime=stop)


FMI_CALLS = {
    "2.0": FmiCalls(version=2, set_real="fmi2SetReal", get_real="fmi2GetReal", get_boolean="fmi2GetBoolean",
                    do_step="fmi2DoStep", enter_initialization_function="fmi2EnterInitializationMode",
                    exit_initialization="fmi2ExitInitializationMode", instantiate_function="fmi2Instantiate",
                    boolean=ctypes.c_int, slave=FMU2Slave,
                    setters={"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                             "Boolean": "setBoolean"}),
    "3.0": FmiCalls(version=3, set_real="fmi3SetFloat64", get_real="fmi3GetFloat64", get_boolean="fmi3GetBoolean",
                    do_step="fmi3DoStep", enter_initialization_function="fmi3EnterInitializationMode",
                    exit_initialization="fmi3ExitInitializationMode",
                    instantiate_function="fmi3InstantiateCoSimulation", boolean=ctypes.c_bool, slave=FMU3Slave,
                    setters={"Real": "setFloat64", "Integer": "setInt32", "Enumeration": "setInt64",
                             "Boolean": "setBoolean"}),
}
#: FMI 3.0 variable types under the FMI 2.0 names the master uses
_KINDS = {"Float64": "Real", "Int32": "Integer"}


def kind(variable) -> str:
    """The variable's type in FMI 2.0 terms (``Real``, ``Integer``, ``Boolean``, ...)."""
    return _KINDS.get(variable.type, variable.type)


#: the FmuLog that receives the FMI 2.0 log messages (a weak reference), see _shared_callbacks
_ACTIVE_LOG: list = [None]
_CALLBACKS: list = []


def _forward(env, instance_name, status, category, message):
    log = _ACTIVE_LOG[0]() if _ACTIVE_LOG[0] is not None else None
    if log is not None:
        log._log(env, instance_name, status, category, message)


def _shared_callbacks() -> fmi2CallbackFunctions:
    """The FMI 2.0 callbacks of every run, created once for the process.

    fmpy's native logger proxy (``fmpy.logging.addLoggerProxy``, which formats the printf-style
    arguments) keeps one Python logger for the whole process, the last registered, and calls it
    for every FMI 2.0 FMU that logs, whoever instantiated it. A logger freed with its run left it
    dangling: the next FMU to log in the process crashed (seen: ``fmpy.simulate_fmu`` of a
    container FMU after a master run). So one logger is registered, lives as long as the process
    and hands each message to the run's :class:`FmuLog`.
    """
    if not _CALLBACKS:
        callbacks = fmi2_callbacks(_forward)
        try:
            from fmpy.logging import addLoggerProxy  # formats the printf-style arguments natively

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - the proxy ships with fmpy on every supported platform
            pass
        _CALLBACKS.append(callbacks)
    return _CALLBACKS[0]


class FmuLog:
    """FMU log messages, kept per instance name, for error reports (the latest FmuLog created
    receives the FMI 2.0 messages: :func:`_shared_callbacks`)."""

    def __init__(self):
        self.messages: dict[str, list[str]] = {}
        self.callbacks = _shared_callbacks()
        _ACTIVE_LOG[0] = weakref.ref(self)

    def _log(self, _env, instance_name, status, category, message):
        name = instance_name.decode(errors="replace") if instance_name else "?"
        self._record(name, status, message)

    def _record(self, name: str, status: int, message) -> None:
        text = message.decode(errors="replace") if message else ""
        self.messages.setdefault(name, []).append(f"[{status_label(status)}] {text}")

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


def vr_array(variables):
    """The value references of ``variables`` as a C array (for the FMI get and set calls)."""
    return (ctypes.c_uint * len(variables))(*(v.valueReference for v in variables))


#: The binaries folders of this platform, FMI 2.0 and 3.0 names (``linux64``, ``x86_64-linux``).
_PLATFORM_BINARIES = tuple(f"binaries/{name}/" for name in (fmpy.platform, fmpy.platform_tuple))


def _run_time_entry(entry: str) -> bool:
    """Whether a run loads the FMU's entry: all but ``sources/``, ``documentation/`` and the
    binaries of other platforms."""
    if entry.startswith(("sources/", "documentation/")):
        return False
    return not entry.startswith("binaries/") or entry.startswith(_PLATFORM_BINARIES)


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
        # and at the interpreter's exit if not closed before: a signal whose KeyboardInterrupt
        # lands on the very way into the caller's clean-up (before it holds the signals) skips it
        atexit.register(self.close)
        self._fmus: dict[str, tuple] = {}
        self._templates: dict[str, object] = {}
        self._shared: set[str] = set()      # the entries unpacked into the shared folder

    def fmu(self, zf: zipfile.ZipFile, source: str, component: str):
        """``(model description, unzipped folder)`` of the archive entry ``source`` (unpacked on
        first use) that ``component`` instantiates.

        The FMU is read from the archive into memory and only what a run of it loads is
        written out (:func:`_run_time_entry`: not its sources, documentation or other
        platforms' binaries, which are most of its bytes: 1.8 of 2.6 MB for the supervisor).
        """
        if source not in self._fmus:
            ssp = self.ssp
            data = io.BytesIO(read_entry(zf, source, str(ssp)))
            try:
                md = read_model_description(data, validate=False)
            except Exception as exc:
                raise SSPError(f"{ssp}: component {component}: {source} is not a valid FMU: {exc}") from exc
            if md.coSimulation is None:
                raise SSPError(f"{ssp}: component {component}: {source} has no Co-Simulation interface")
            with zipfile.ZipFile(data) as fz:
                entries = [entry for entry in fz.namelist() if _run_time_entry(entry)]
                unzipdir, entries = self._folder_for(entries)
                for entry in entries:
                    extract_entry(fz, entry, unzipdir, f"{ssp}: {source}")
            self._fmus[source] = (md, unzipdir)
        return self._fmus[source]

    def _folder_for(self, entries: list[str]) -> tuple[Path, list[str]]:
        """Where an FMU's run-time ``entries`` go, and which: an FMU of binaries alone that no
        FMU unpacked before holds shares :attr:`folder` (its ``binaries/<platform>/``, without
        its model description, read from memory), any other gets a folder of its own with all
        of them. Every directory costs its removal at :meth:`close`: milliseconds each on some
        file systems (3.6 ms on this project's ext4 test machine; 14 directories for 3 quads
        were 50 ms, a quarter of a 5 s run)."""
        binaries = [entry for entry in entries if entry.startswith("binaries/")]
        if binaries and set(entries) - set(binaries) <= {"modelDescription.xml"} and not self._shared & set(binaries):
            self._shared.update(binaries)
            return self.folder, binaries
        return self.folder / f"fmu{len(self._fmus)}", entries

    def slave(self, source: str, slave_class: type, name: str):
        """A new fmpy slave of the entry ``source`` named ``name``, not yet instantiated.

        fmpy loads the FMI functions of a slave one by one (about 50, through ``inspect``): the
        first slave of an entry does, the others are copies sharing its functions, each with its
        own reference to the loaded library (which their ``freeInstance`` releases).
        """
        template = self._templates.get(source)
        if template is None:
            md, unzipdir = self._fmus[source]
            template = slave_class(
                guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=name)
            self._templates[source] = template
        fmu = copy.copy(template)
        fmu.instanceName = name
        fmu.dll = ctypes.CDLL(template.dll._name)
        return fmu

    def close(self) -> None:
        """Remove the extracted FMUs (no run of them may be going on)."""
        for template in self._templates.values():
            template.freeLibrary()
        self._templates.clear()
        shutil.rmtree(self.folder, ignore_errors=True)
        self._fmus.clear()
        self._shared.clear()
        atexit.unregister(self.close)

    def __enter__(self) -> "UnpackedArchive":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LoadedSystem(UnpackedArchive):
    """An archive's FMUs extracted and instantiated once, for many runs one at a time.

    Passed to :func:`quadfmi.master.simulate` as ``unpacked=``: the first run instantiates the
    components and keeps them; each later run resets them (``fmi2Reset`` / ``fmi3Reset``: back to
    the state after instantiation, start values included) and initializes them again. A
    component that cannot be reset (a Fatal status, a failing reset) makes the next run
    instantiate them all anew. :meth:`close` frees them and removes the files.

    Parameters
    ----------
    ssp : path
        The ``.ssp`` archive.
    """

    def __init__(self, ssp: Path | str):
        super().__init__(ssp)
        self.instances: list = []
        self.log = None
        self.runs = 0

    def reset(self) -> bool:
        """Reset the kept instances for the next run; False (and nothing kept) when there are
        none or one cannot be reset."""
        if self.instances and all(inst.status < FATAL for inst in self.instances):
            for inst in self.instances:
                try:
                    inst.fmu.reset()
                except FMICallException as exc:
                    inst.note(exc)
                    break
                inst.status = 0
            else:
                self.log.messages.clear()
                return True
        self.release()
        return False

    def release(self) -> None:
        """Free the kept instances (their files stay)."""
        instances, self.instances = self.instances, []
        for inst in instances:
            inst.release()

    def close(self) -> None:
        """Free the instances and remove the extracted FMUs."""
        self.release()
        super().close()


@collection_paused()    # thousands of instances and their model descriptions, all kept
def instantiate(ssp: Path, ssd, unpacked: UnpackedArchive, log: FmuLog, instances: list[_Instance]) -> None:
    """Instantiate every component into ``instances`` (filled as it goes, so that the caller
    frees what was instantiated when a later component fails)."""
    # per FMU entry, what its model description says of every instance: the variables by name,
    # the feedthrough outputs and the Real and Boolean outputs (read only, shared by its instances)
    described: dict[str, tuple] = {}
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        for component in ssd.system.elements:
            source = component.source
            if source not in names:
                raise SSPError(f"{ssp}: component {component.name}: FMU {source!r} is not in the archive")
            md, _ = unpacked.fmu(zf, source, component.name)
            calls = FMI_CALLS.get(md.fmiVersion)
            if calls is None:
                raise SSPError(f"{ssp}: component {component.name}: {source} is an FMI {md.fmiVersion} "
                               "FMU; the master hosts FMI 2.0 and 3.0")
            try:
                fmu = unpacked.slave(source, calls.slave, component.name)
                calls.instantiate(fmu, log, component.name)
            except Exception as exc:
                raise SimulationError(f"component {component.name}: {calls.instantiate_function} failed: {exc}"
                                      f"{log.tail(component.name)}") from exc
            if source not in described:
                outputs = [v for v in md.modelVariables if v.causality == "output"]
                described[source] = ({v.name: v for v in md.modelVariables}, feedthrough_outputs(md),
                                     [v for v in outputs if kind(v) == "Real"], [v for v in outputs if kind(v) == "Boolean"])
            variables, feedthrough, real_outputs, bool_outputs = described[source]
            instances.append(_Instance(component.name, fmu, calls, variables, real_outputs=list(real_outputs),
                                       bool_outputs=list(bool_outputs), feedthrough=feedthrough))


def connection_edges(ssp: Path, ssd, by_name: dict) -> list[tuple[str, str, str, str]]:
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


def apply_start_values(ssp: Path, values: dict, by_name: dict) -> dict:
    """Set every ``"component.variable": (value, source)``; return the values as set, typed.

    Every value is checked first; then each component's values of one type are set by one call
    (a thousand quads' 94,000 values one call each took 0.3 s), in the order given; a call that
    fails is made again value by value, and the error names the first value refused."""
    applied, batches = {}, {}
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
            typed = parse_value(kind(variable), value)
        except ValueError as exc:
            raise SSPError(f"{ssp}: {source}: {key}: {exc}") from exc
        batch = batches.setdefault((component, kind(variable)), (inst, []))
        batch[1].append((variable.valueReference, typed, key, source))
        applied[key] = typed
    for (component, type_name), (inst, entries) in batches.items():
        setter = getattr(inst.fmu, inst.calls.setters[type_name])
        try:
            setter([vr for vr, *_ in entries], [typed for _, typed, *_ in entries])
        except Exception as together:
            for vr, typed, key, source in entries:
                try:
                    setter([vr], [typed])
                except Exception as exc:
                    inst.note(exc)
                    raise SSPError(f"{ssp}: {source}: setting {key} = {typed!r} failed: {exc}") from exc
            inst.note(together)
            raise SSPError(f"{ssp}: setting the {type_name} values of {component} failed: {together}") from together
    return applied
