"""Reading an SSP archive: its system (SSD), parameter sets and default experiment, read once.

fmpy's schema-validated ``read_ssd`` / ``read_ssv`` do the parsing; these readers add the
archive checks and the errors (:class:`SSPError`, naming the archive and its member file) that
the master (:mod:`quadfmi.master`), ``quadfmi run``, the sweep and the analysis share.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from fmpy.ssp.ssd import Component, read_ssd, read_ssv

from quadfmi.errors import SSPError

__all__ = ["DefaultExperiment", "choose_parameter_set", "communication_steps", "parameter_sets",
           "read_default_experiment", "read_parameter_set", "read_system"]

_SSD_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}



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


def parse_value(kind: str, text):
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
    return {key: parse_value(kind, value) for key, (kind, value, _) in sets.get(name, {}).items()}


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


def extract_entry(zf: zipfile.ZipFile, entry: str, folder: Path, archive: str) -> Path:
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
