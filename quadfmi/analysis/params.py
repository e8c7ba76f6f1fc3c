"""Gain sets from an SSP system: the controller and plant components' ``.ssv`` parameter sets.

An SSP source folder (``ssp/arrowhead``) or ``.ssp`` archive holds ``SystemStructure.ssd``; each
component binds one ``.ssv`` per parameter set, whose ``ParameterSet`` is named after the set and
whose parameters carry the component's local names (``a1``, ``D1_11``, ``m``, ``Jxx``). Both are
read with the SSP reader's functions (:func:`quadfmi.ssp.reader.read_system`,
:func:`quadfmi.ssp.reader.parameter_sets`: fmpy's schema-validated SSD and ``.ssv`` readers); a
source folder is zipped first (its SSD and ``.ssv`` files, no FMUs are needed to read them).
"""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from quadfmi.errors import SSPError
from quadfmi.ssp.reader import choose_parameter_set, parameter_sets, read_system


@dataclass
class QuadParameters:
    """Parameters of one quad of an SSP system, for one parameter set."""

    quad: str
    parameter_set: str
    controller: dict[str, float] = field(default_factory=dict)
    plant: dict[str, float] = field(default_factory=dict)


def read_sets(ssp: Path):
    """The SSD and its parameter sets (``{set: {"comp.var": (type, value, ssv)}}``)."""
    if not ssp.is_dir():
        return _read_archive(ssp, ssp)
    with tempfile.TemporaryDirectory(prefix="quadfmi-params-") as tmp:
        archive = Path(tmp) / f"{ssp.name}.ssp"
        with zipfile.ZipFile(archive, "w") as zf:
            for path in sorted(p for p in ssp.rglob("*") if p.is_file() and p.suffix in (".ssd", ".ssv")):
                zf.write(path, path.relative_to(ssp).as_posix())
        return _read_archive(archive, ssp)


def _read_archive(archive: Path, shown: Path):
    try:
        ssd = read_system(archive)
    except SSPError as exc:  # named after what the user gave (a folder, not its temporary zip)
        raise SSPError(str(exc).replace(str(archive), str(shown))) from None
    return ssd, parameter_sets(ssd)


def component_values(values: dict, component: str) -> dict[str, float]:
    """The Real parameters of one component (local names): the gains and model constants."""
    prefix = component + "."
    return {key[len(prefix):]: float(value) for key, (kind, value, _) in values.items()
            if key.startswith(prefix) and kind == "Real"}


def _controllers(ssd) -> list[str]:
    return [c.name for c in ssd.system.elements if c.name.endswith("_controller")]


def parameter_set_names(ssp: str | Path) -> list[str]:
    """Names of the parameter sets bound to the SSP's controller components, in binding order."""
    ssd, sets = read_sets(Path(ssp))
    controllers = tuple(f"{name}." for name in _controllers(ssd))
    return [name for name, values in sets.items() if any(k.startswith(controllers) for k in values)]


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
    SSPError
        Unreadable SSP, no controller component, or no such parameter set (the message lists
        the available ones).
    """
    ssd, sets = read_sets(Path(ssp))
    controllers = _controllers(ssd)
    if not controllers:
        raise SSPError(f"{ssp}: no component named *_controller")
    if parameter_set is None:
        bound = [name for name, values in sets.items() if any(k.startswith(f"{controllers[0]}.") for k in values)]
        if not bound:
            raise SSPError(f"{ssp}: {controllers[0]} has no parameter binding")
        parameter_set = bound[0]
    choose_parameter_set(ssp, sets, parameter_set)        # an unknown set: the run's own wording
    chosen = sets[parameter_set]
    out = []
    for name in controllers:
        quad = name[: -len("_controller")]
        controller = component_values(chosen, name)
        if not controller:
            raise SSPError(f"{ssp}: parameter set {parameter_set!r} has no values for {name}")
        out.append(QuadParameters(quad, parameter_set, controller, component_values(chosen, f"{quad}_plant")))
    return out
