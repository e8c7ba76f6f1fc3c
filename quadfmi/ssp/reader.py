"""Reading an SSP archive: its system (SSD), parameter sets and default experiment, read once.

The SSD and its ``.ssv`` files are parsed and schema-validated by :func:`quadfmi.ssp.ssd.read_ssd`;
these readers add the archive checks and the errors (:class:`SSPError`, naming the archive and
its member file) that the master (:mod:`quadfmi.master`), ``quadfmi run``, the sweep and the
analysis share.
"""

from __future__ import annotations

import io
import math
import zipfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from quadfmi.errors import SSPError
from quadfmi.garbage import collection_paused
from quadfmi.ssp.ssd import DAMAGED_ENTRY, NAMESPACES, SSD_NAME, read_ssd

__all__ = ["DefaultExperiment", "System", "choose_parameter_set", "communication_steps", "parameter_sets",
           "output_count", "read_default_experiment", "read_parameter_set", "read_ssp", "read_system", "set_values"]

@dataclass
class DefaultExperiment:
    """The SSD's ``DefaultExperiment`` (fmpy's reader ignores it)."""

    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None


def read_default_experiment(ssp: Path) -> DefaultExperiment:
    """Read start/stop time and the OSP ``FixedStepAlgorithm`` base step of an ``.ssp`` archive."""
    with zipfile.ZipFile(ssp) as zf, zf.open(SSD_NAME) as f:
        return _experiment(ssp, etree.parse(f).getroot())


def _experiment(ssp: Path, root) -> DefaultExperiment:
    """The ``DefaultExperiment`` of the SSD whose root element is ``root``."""
    experiment = DefaultExperiment()
    element = root.find("ssd:DefaultExperiment", NAMESPACES)
    if element is not None:
        experiment.start_time = _number(ssp, element, "startTime", 0.0)
        experiment.stop_time = _number(ssp, element, "stopTime", None)
        algorithm = element.find(".//osp:FixedStepAlgorithm", NAMESPACES)
        if algorithm is not None:
            experiment.step = _number(ssp, algorithm, "baseStepSize", None)
    return experiment


def _number(ssp: Path, element, attribute: str, default):
    """The number an attribute of the SSD holds (``default`` when it is absent); SSPError naming
    the archive, the SSD, the element and the attribute when it is not a number."""
    text = element.get(attribute)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        tag = etree.QName(element).localname
        raise SSPError(f"{ssp}: SystemStructure.ssd: {tag} {attribute}={text!r} is not a number") from None


@dataclass(frozen=True)
class System:
    """An ``.ssp`` archive read once (:func:`read_ssp`): what the master, ``quadfmi run``, the
    sweep and the analysis read from it, handed on instead of the archive's path."""

    path: Path
    ssd: object                      # quadfmi.ssp.ssd.SystemStructureDescription (``ssd.system.elements``, ...)
    experiment: DefaultExperiment
    parameter_sets: dict             # :func:`parameter_sets` of ``ssd``


def read_ssp(ssp: Path | str) -> System:
    """Read and check an ``.ssp`` archive: its system (:func:`read_system`), default experiment
    and parameter sets."""
    path = Path(ssp)
    with collection_paused():           # a large system's tree is kept whole: nothing to collect
        ssd = read_system(path)
        return System(path, ssd, _experiment(path, ssd.root), parameter_sets(ssd))


#: The range of an FMI Integer (and Enumeration): a 32-bit signed int.
INT32_RANGE = (-2 ** 31, 2 ** 31 - 1)
#: The parameter types :func:`parse_value` reads.
PARAMETER_TYPES = ("Real", "Integer", "Enumeration", "Boolean")


def parse_value(kind: str, text):
    """The value ``text`` (a string, or a number or bool already) as the FMI type ``kind``.

    Booleans read ``true``/``false``/``1``/``0`` in any case; Integers must fit
    :data:`INT32_RANGE`. ValueError naming what is wrong otherwise.
    """
    if kind == "Real":
        return float(text)
    if kind in ("Integer", "Enumeration"):
        value = int(text)
        if not INT32_RANGE[0] <= value <= INT32_RANGE[1]:
            raise ValueError(f"{value} is out of the range of an FMI {kind} (32 bits: "
                             f"{INT32_RANGE[0]} .. {INT32_RANGE[1]})")
        return value
    if kind == "Boolean":
        if isinstance(text, bool):
            return text
        if str(text).strip().lower() in ("true", "1"):
            return True
        if str(text).strip().lower() in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean (true or false, any case): {text!r}")
    raise ValueError(f"a {kind} value, but parameters here are {', '.join(PARAMETER_TYPES)}")


#: The most communication steps a run can take: its times ``start + k h`` are computed from the
#: integer step count ``k``, exact in a double up to 2**53 (the compiled loop's counter is 64-bit).
#: ``quadfmi run`` refuses far fewer by default (:data:`quadfmi.run.MAX_STEPS`, ``--force``).
MAX_COUNTED_STEPS = 2 ** 53


def communication_steps(ssp: Path | System, stop_time: float | None = None,
                        step: float | None = None) -> tuple[float, float, int]:
    """``(start time, step, number of steps)`` of a run, defaults from the SSD's DefaultExperiment
    (of the archive ``ssp``, or of the :class:`System` read from it).

    Raises :class:`SSPError` for a missing, non-finite or non-positive step, a stop time that is
    missing, non-finite or not after the start, a step longer than the run, more steps than
    :data:`MAX_COUNTED_STEPS`, or a stop time that is not a whole number of steps after the
    start: a run has at least one step.
    """
    if isinstance(ssp, System):
        ssp, experiment = ssp.path, ssp.experiment
    else:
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
    ratio = (stop_time - start) / step
    if not ratio <= MAX_COUNTED_STEPS:
        raise SSPError(f"{ssp}: {ratio:.3g} communication steps of {step:g} s from {start:g} s to {stop_time:g} s: "
                       f"more than 2**53, the most a run counts exactly (a larger step or a shorter run)")
    n_steps = round(ratio)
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


def read_parameter_set(ssp: Path | str | System, name: str | None = None) -> dict[str, object]:
    """The values of one parameter set of an ``.ssp`` (default: the first), as ``{"comp.var": value}``.

    ``ssp`` is the archive, or the :class:`System` read from it (then it is not read again).
    """
    system = ssp if isinstance(ssp, System) else read_ssp(ssp)
    return set_values(system, choose_parameter_set(system.path, system.parameter_sets, name))


def set_values(system: System, name: str | None) -> dict[str, object]:
    """The values of the parameter set ``name`` (already chosen: :func:`choose_parameter_set`;
    None: no set, no values) of ``system``, typed; an :class:`SSPError` naming the ``.ssv`` file
    for a value of a type no parameter has."""
    values = {}
    for key, (kind, value, source) in system.parameter_sets.get(name, {}).items():
        try:
            values[key] = parse_value(kind, value)
        except ValueError as exc:
            raise SSPError(f"{system.path}: {source}: parameter {key}: {kind} value {value!r}: {exc}") from None
    return values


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
    """The flat system of an ``.ssp`` archive, read and schema-validated (:func:`quadfmi.ssp.ssd.read_ssd`).

    Raises :class:`SSPError` naming the archive and, for a schema or XML error, the member file.
    """
    if not ssp.exists():
        raise SSPError(f"{ssp}: no such file")
    if not zipfile.is_zipfile(ssp):
        raise SSPError(f"{ssp}: not an SSP archive (not a zip file)")
    with zipfile.ZipFile(ssp) as zf:
        if SSD_NAME not in zf.NameToInfo:
            raise SSPError(f"{ssp}: not an SSP archive (no {SSD_NAME})")
        ssd = read_ssd(ssp, zf)
    uses = Counter(element.name for element in ssd.system.elements)
    for name, count in uses.items():
        if count > 1:
            raise SSPError(f"{ssp}: {SSD_NAME}: {count} components are named {name!r} "
                           "(component names must be unique)")
    return ssd


def extract_entry(zf: zipfile.ZipFile, entry: str, folder: Path, archive: str) -> Path:
    """Extract one entry of an open zip; a damaged entry is an :class:`SSPError` naming both."""
    try:
        return Path(zf.extract(entry, folder))
    except DAMAGED_ENTRY as exc:
        raise SSPError(f"{archive}: entry {entry} is damaged ({exc})") from None


def read_entry(zf: zipfile.ZipFile, entry: str, archive: str) -> bytes:
    """The bytes of one entry of an open zip; a damaged entry is an :class:`SSPError` naming both."""
    try:
        return zf.read(entry)
    except DAMAGED_ENTRY as exc:
        raise SSPError(f"{archive}: entry {entry} is damaged ({exc})") from None


def output_count(system: System) -> int:
    """The outputs of all the components of ``system``: the columns of a row that records every
    output, counted in each FMU's ``modelDescription.xml`` (variables of causality ``output``, FMI
    2.0 or 3.0), each FMU of the archive read once."""
    per_fmu: dict[str, int] = {}
    archive = str(system.path)
    with zipfile.ZipFile(system.path) as zf:
        for element in system.ssd.system.elements:
            source = element.source
            if source in per_fmu:
                continue
            if source not in zf.NameToInfo:
                raise SSPError(f"{archive}: component {element.name}: FMU {source!r} is not in the archive")
            try:
                with zipfile.ZipFile(io.BytesIO(read_entry(zf, source, archive))) as fmu:
                    description = etree.fromstring(fmu.read("modelDescription.xml"))
            except (zipfile.BadZipFile, KeyError, etree.XMLSyntaxError) as exc:
                raise SSPError(f"{archive}: component {element.name}: FMU {source!r} has no readable "
                               f"modelDescription.xml ({exc})") from None
            per_fmu[source] = sum(1 for variable in description.iter() if variable.get("causality") == "output")
    return sum(per_fmu[element.source] for element in system.ssd.system.elements)
