"""Gain sets from an SSP system: the controller and plant components' ``.ssv`` parameter sets.

An SSP source folder (``ssp/arrowhead``) or ``.ssp`` archive holds ``SystemStructure.ssd``; each
component binds one ``.ssv`` per parameter set, whose ``ParameterSet`` is named after the set and
whose parameters carry the component's local names (``a1``, ``D1_11``, ``m``, ``Jxx``). fmpy's
``read_ssd`` opens archives only, so the SSD is parsed here with ElementTree (folder or archive
alike); the ``.ssv`` files are read with fmpy's ``read_ssv`` (schema-validated).
"""

from __future__ import annotations

import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmpy.ssp.ssd import read_ssv

_SSD_NS = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


class SspError(ValueError):
    """The SSP cannot be read or lacks what the analysis needs."""


@dataclass
class QuadParameters:
    """Parameters of one quad of an SSP system, for one parameter set."""

    quad: str
    parameter_set: str
    controller: dict[str, float] = field(default_factory=dict)
    plant: dict[str, float] = field(default_factory=dict)


class _Source:
    """Files of an SSP folder or archive, read by relative path."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if self.path.is_dir():
            self.zip = None
        elif self.path.is_file() and zipfile.is_zipfile(self.path):
            self.zip = zipfile.ZipFile(self.path)
        else:
            raise SspError(f"{self.path}: not an SSP folder or .ssp archive")

    def read_bytes(self, name: str) -> bytes:
        try:
            if self.zip is None:
                return (self.path / name).read_bytes()
            return self.zip.read(name)
        except (OSError, KeyError):
            raise SspError(f"{self.path}: missing {name}") from None

    def read_ssv(self, name: str):
        try:
            if self.zip is None:
                return read_ssv(str(self.path / name))
            return read_ssv(str(self.path), resource=name)
        except (OSError, KeyError):
            raise SspError(f"{self.path}: missing {name}") from None
        except Exception as exc:  # schema violations, XML errors
            raise SspError(f"{self.path}: {name}: {exc}") from None


def _components(src: _Source) -> list[tuple[str, list[str]]]:
    try:
        root = ET.fromstring(src.read_bytes("SystemStructure.ssd"))
    except ET.ParseError as exc:
        raise SspError(f"{src.path}: SystemStructure.ssd: {exc}") from None
    out = []
    for comp in root.iter(f"{_SSD_NS}Component"):
        bindings = [b.get("source") for b in comp.iter(f"{_SSD_NS}ParameterBinding") if b.get("source")]
        out.append((comp.get("name", ""), bindings))
    return out


def _values(parameter_set) -> dict[str, float]:
    out = {}
    for p in parameter_set.parameters:
        try:
            out[p.name] = float(p.value)
        except (TypeError, ValueError):
            pass  # non-real parameters are not gains
    return out


def parameter_set_names(ssp: str | Path) -> list[str]:
    """Names of the parameter sets bound to the SSP's controller components, in binding order."""
    src = _Source(Path(ssp))
    names: list[str] = []
    for name, bindings in _components(src):
        if name.endswith("_controller"):
            for b in bindings:
                ps = src.read_ssv(b)
                if ps.name not in names:
                    names.append(ps.name)
    return names


def read_quad_parameters(ssp: str | Path, parameter_set: str | None = None) -> list[QuadParameters]:
    """Controller and plant parameters of every quad of an SSP system.

    Parameters
    ----------
    ssp : path
        SSP source folder (with ``SystemStructure.ssd``) or ``.ssp`` archive.
    parameter_set : str, optional
        Parameter set name; default the first one bound to the first controller (the set that
        libcosim applies by default).

    Returns
    -------
    list of QuadParameters
        One per ``<quad>_controller`` component, in SSD order; ``plant`` holds the
        ``<quad>_plant`` component's parameters of the same set (empty when it has none).

    Raises
    ------
    SspError
        Unreadable SSP, no controller component, or no such parameter set (the message lists
        the available ones).
    """
    src = _Source(Path(ssp))
    comps = _components(src)
    controllers = [(n, b) for n, b in comps if n.endswith("_controller")]
    if not controllers:
        raise SspError(f"{ssp}: no component named *_controller")
    sets: dict[str, dict[str, Any]] = {}
    for name, bindings in comps:
        for b in bindings:
            ps = src.read_ssv(b)
            sets.setdefault(ps.name, {})[name] = _values(ps)
    available = [ps for ps in sets]
    if parameter_set is None:
        if not controllers[0][1]:
            raise SspError(f"{ssp}: {controllers[0][0]} has no parameter binding")
        parameter_set = src.read_ssv(controllers[0][1][0]).name
    if parameter_set not in sets:
        raise SspError(f"{ssp}: no parameter set {parameter_set!r} (available: {', '.join(available) or 'none'})")
    chosen = sets[parameter_set]
    out = []
    for name, _ in controllers:
        quad = name[: -len("_controller")]
        if name not in chosen:
            raise SspError(f"{ssp}: parameter set {parameter_set!r} has no values for {name}")
        out.append(QuadParameters(quad, parameter_set, chosen[name], chosen.get(f"{quad}_plant", {})))
    return out
