"""One SSP archive in every engine, one interface: the master, libcosim, ecos and fmpy's
``simulate_ssp``.

:func:`run` takes the same archive, parameter set, stop time, step and output interval for every
engine and returns the same structured NumPy array: ``time``, then one ``component.variable``
column per recorded output (every Real and Boolean output by default), a row per recorded
communication point ``t_k = start + k h``, ``t_0`` and ``t_N`` included. :data:`ENGINES` names
them; :func:`missing` says which cannot run here and which extra installs them.

What each engine does (docs/interop.md):

``master``
    :func:`quadfmi.master.simulate` (Gauss-Seidel by default, ``algorithm="jacobi"`` as the rest).
``libcosim``
    :func:`~quadfmi.engines.libcosim.run_libcosim`: Jacobi; Booleans at ``t_0`` are their start
    values (libcosim initializes inside its first step and exposes nothing before it).
``ecos``
    :func:`~quadfmi.engines.ecos.run_ecos`: Jacobi, the Python API at full precision; with no
    parameter set ecos applies none, so :func:`run` passes the first set by name.
``fmpy``
    :func:`~quadfmi.engines.fmpy_ssp.run_fmpy_ssp`: Jacobi with every connected input 0.0 for the
    first step; ``simulate_ssp`` records no row at ``t_0``: that row is read from the FMUs as
    fmpy's own ``instantiate_fmu`` leaves them, initialized, before any step.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Sequence

import numpy as np

from quadfmi.engines.common import (ToolError, archive_fmi_versions, ecos_executable, native_env,  # noqa: F401
                                    plant_positions, position_gap)
from quadfmi.engines.ecos import read_ecos_csv, run_ecos, run_ecos_cli  # noqa: F401 (the engines' own calls)
from quadfmi.engines.fmpy_ssp import run_fmpy_ssp  # noqa: F401
from quadfmi.engines.libcosim import run_fmu_libcosim, run_libcosim  # noqa: F401
from quadfmi.errors import UserError
from quadfmi.ssp.reader import choose_parameter_set, read_ssp

__all__ = ["ENGINES", "EXTRA", "ToolError", "archive_fmi_versions", "ecos_executable", "exit_unless_installed",
           "missing", "native_env", "plant_positions", "position_gap", "read_ecos_csv", "require", "run",
           "run_ecos", "run_ecos_cli", "run_fmpy_ssp", "run_fmu_libcosim", "run_libcosim", "run_master", "runner"]

#: The engines, in the order they are listed, and the Python package each needs.
ENGINES = {"master": "fmpy", "libcosim": "libcosimpy", "ecos": "ecospy", "fmpy": "fmpy"}
#: The extra of the project that installs the packages of the other engines.
EXTRA = "engines"


def _importable(package: str) -> bool:
    try:
        importlib.import_module(package)
    except ImportError:
        return False
    return True


def missing(engines: Sequence[str]) -> list[str]:
    """Those of ``engines`` whose package cannot be imported."""
    return [name for name in engines if not _importable(ENGINES[name])]


def require(engines: Sequence[str], who: str = "engine") -> None:
    """One :class:`~quadfmi.errors.UserError` line for an unknown engine, or one listing every
    engine of ``engines`` whose package is missing and the extra that installs them."""
    unknown = [name for name in engines if name not in ENGINES]
    if unknown:
        raise UserError(f"{who}: unknown engine {unknown[0]!r} (engines: {', '.join(ENGINES)})")
    absent = missing(engines)
    if absent:
        packages = ", ".join(sorted({ENGINES[name] for name in absent}))
        plural = len(absent) > 1
        raise UserError(f"{who}: {', '.join(absent)} need{'' if plural else 's'} {packages}, not installed: "
                        f"pip install 'quadfmi[{EXTRA}]'")


def exit_unless_installed(script: str, engines: Sequence[str] | None = None) -> None:
    """For a script (a benchmark): exit with :func:`require`'s one line, naming ``script``, unless
    every one of ``engines`` (default: all) can run."""
    try:
        require(list(ENGINES) if engines is None else engines, Path(script).name)
    except UserError as exc:
        raise SystemExit(str(exc)) from None


def run_master(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
               step: float | None = None, output_interval: float | None = None,
               variables: Sequence[str] | None = None, **kwargs) -> np.ndarray:
    """The project's master (:func:`quadfmi.master.simulate`; ``kwargs`` are its own, e.g.
    ``algorithm``), recording every step unless ``output_interval`` says otherwise."""
    from quadfmi.master import simulate

    return simulate(ssp, parameter_set=parameter_set, stop_time=stop_time, step=step,
                    output_interval=output_interval, outputs=variables, **kwargs)


def runner(engine: str):
    """The function that runs ``engine`` (checked: :func:`require`)."""
    require([engine])
    return {"master": run_master, "libcosim": run_libcosim, "ecos": run_ecos, "fmpy": run_fmpy_ssp}[engine]


def run(engine: str, ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
        step: float | None = None, output_interval: float | None = None,
        variables: Sequence[str] | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` in ``engine`` and return its results.

    Parameters
    ----------
    engine : {"master", "libcosim", "ecos", "fmpy"}
        The engine (:data:`ENGINES`).
    ssp : path
        ``.ssp`` archive (libcosim and fmpy: FMI 2.0 only).
    parameter_set : str, optional
        The set applied (default: the first, in every engine).
    stop_time, step : float, optional
        Default: the archive's default experiment.
    output_interval : float, optional
        A whole number of steps (default: every step).
    variables : sequence of str, optional
        ``component.variable`` names (default: every Real and Boolean output).

    Returns
    -------
    numpy.ndarray
        ``time`` then a column per variable (Booleans as ``bool``), ``t_0`` included.

    Raises
    ------
    quadfmi.errors.UserError
        Unknown engine or its package missing, unknown parameter set.
    ToolError
        The engine failed to load or run the archive.
    """
    run_engine = runner(engine)
    system = read_ssp(ssp)
    chosen = choose_parameter_set(system.path, system.parameter_sets, parameter_set)
    return run_engine(system, chosen, stop_time, step, output_interval, variables)
