"""What the engines share: the results' shape, the archive's outputs, the FMI version check, the
native host's environment and the comparison of two results by communication point."""

from __future__ import annotations

import os
import shutil
import stat
import sys
import sysconfig
import zipfile
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from quadfmi.errors import SimulationError
from quadfmi.master.records import Steps
from quadfmi.ssp.reader import System, communication_steps, read_ssp

QUADS = ("leader", "follower1", "follower2")


class ToolError(SimulationError):
    """Another tool failed to load or run an SSP archive."""


def system_of(ssp: Path | str | System) -> System:
    """The :class:`~quadfmi.ssp.reader.System` of an archive, read here, or as it was read."""
    return ssp if isinstance(ssp, System) else read_ssp(ssp)


def grid(system: System, stop_time: float | None, step: float | None,
         output_interval: float | None = None) -> Steps:
    """The communication points of a run of ``system`` (its default experiment where ``None``), as
    the master counts them (:class:`quadfmi.master.records.Steps`: every ``every``-th recorded)."""
    return Steps(*communication_steps(system, stop_time, step), output_interval=output_interval, ssp=system.path)


def recorded(steps: Steps) -> np.ndarray:
    """The step indices ``k`` recorded, as the master records them: ``0, every, 2 every, ...``."""
    return np.arange(0, steps.n_steps + 1, steps.every)


def times(steps: Steps, ks: np.ndarray) -> np.ndarray:
    """``t_k = start + k h``."""
    return steps.start + ks * steps.step


def plant_positions(quads: Iterable[str] = QUADS) -> list[str]:
    """``<quad>_plant.x/y/z`` for the given quads."""
    return [f"{q}_plant.{a}" for q in quads for a in "xyz"]


def archive_outputs(system: System) -> list[tuple[str, str, str | None]]:
    """Every Real and Boolean output of the archive's components, ``(component.variable, type,
    start)`` (``type`` ``"Real"`` or ``"Boolean"``, ``start`` the model description's text or None),
    in SSD order, each component's Reals before its Booleans (the master's column order)."""
    from fmpy import read_model_description

    outputs = []
    with zipfile.ZipFile(system.path) as zf:
        for element in system.ssd.system.elements:
            with zf.open(element.source) as fmu:
                md = read_model_description(fmu, validate=False)
            variables = [v for v in md.modelVariables if v.causality == "output"]
            for kind in ("Real", "Boolean"):
                outputs += [(f"{element.name}.{v.name}", kind, v.start) for v in variables
                            if (v.type == "Float64" and kind == "Real") or v.type == kind]
    return outputs


def result(times: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    """A structured array: ``time``, then the ``columns`` (Booleans kept Boolean, the rest float)."""
    def kind(values):
        return np.bool_ if np.asarray(values).dtype == np.bool_ else np.float64

    out = np.empty(len(times), dtype=[("time", np.float64)] + [(name, kind(v)) for name, v in columns.items()])
    out["time"] = times
    for name, values in columns.items():
        out[name] = values
    return out


def archive_fmi_versions(ssp: Path | str) -> dict[str, str]:
    """The ``fmiVersion`` of each FMU packed in an SSP archive, by its path in the archive."""
    from fmpy import read_model_description

    versions = {}
    with zipfile.ZipFile(ssp) as zf:
        for name in sorted(n for n in zf.namelist() if n.endswith(".fmu")):
            with zf.open(name) as fmu:
                versions[name] = read_model_description(fmu, validate=False).fmiVersion
    return versions


def require_fmi2(ssp: Path | str, tool: str) -> None:
    """:class:`ToolError` when ``ssp`` holds an FMU of another standard than FMI 1.0 / 2.0,
    which ``tool`` cannot load."""
    newer = [name for name, version in archive_fmi_versions(ssp).items() if not version.startswith(("1.", "2."))]
    if newer:
        raise ToolError(f"{ssp}: {tool} loads FMI 1.0 and 2.0 FMUs only; {', '.join(newer)} "
                        f"{'is' if len(newer) == 1 else 'are'} FMI 3.0 (use the FMI 2.0 archive)")


def position_gap(ours: np.ndarray, theirs: np.ndarray, step: float,
                 columns: Sequence[str] | None = None, after: float = 0.0) -> float:
    """Largest absolute difference of ``columns`` (default: plant positions) between two results,
    over the communication points both hold (matched by step index) with ``t > after``."""
    columns = list(columns or plant_positions())
    k_ours = np.rint(ours["time"] / step).astype(np.int64)
    k_theirs = np.rint(theirs["time"] / step).astype(np.int64)
    common, i, j = np.intersect1d(k_ours, k_theirs, return_indices=True)
    keep = common * step > after
    if not keep.any():
        raise ValueError("the two results share no communication point")
    i, j = i[keep], j[keep]
    return max(float(np.max(np.abs(ours[c][i] - theirs[c][j]))) for c in columns)


def libpython() -> Path:
    """This Python's shared library (``libpython3.X.so.1.0``), which a native host must preload."""
    libdir = Path(sysconfig.get_config_var("LIBDIR"))
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and ".so" in name and (libdir / name).exists():
            return libdir / name
    raise ToolError(f"this Python ({sys.executable}) has no shared libpython in {libdir}: "
                    "a native FMI host cannot run the pythonfmu FMUs with it")


def native_env(preload: bool = True) -> dict[str, str]:
    """Environment for a native FMI host: ``LD_PRELOAD`` of :func:`libpython` (or none at all)."""
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    if preload:
        env["LD_PRELOAD"] = str(libpython())
    return env


def ecos_executable(workdir: Path | str) -> Path:
    """A runnable copy of the ``ecos`` command line of the ``ecospy`` wheel in ``workdir``.

    The wheel installs ``ecospy/binaries/ecos`` without the executable bit, so it is copied and
    made executable rather than changed in place.
    """
    import ecospy

    source = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not source.exists():
        raise ToolError(f"ecospy has no native ecos binary at {source}")
    target = Path(workdir) / "ecos"
    shutil.copy2(source, target)
    target.chmod(target.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return target
