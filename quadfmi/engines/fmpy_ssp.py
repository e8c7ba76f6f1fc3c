"""fmpy's own ``simulate_ssp``: Jacobi, every connected input 0.0 before the first step, only an
explicit ``ParameterSet`` (dotted names) applied, FMI 2.0 (and 1.0) binaries only."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from quadfmi.engines.common import archive_outputs, grid, recorded, require_fmi2, result, system_of, times
from quadfmi.ssp.reader import System, choose_parameter_set, set_values


def _fmpy_set(system: System, parameter_set: str | None):
    """The set ``parameter_set`` (chosen already) as fmpy's ``ParameterSet``."""
    from fmpy.ssp.ssd import Parameter, ParameterSet

    values = set_values(system, parameter_set)
    return ParameterSet(name=parameter_set or "default", parameters=[
        Parameter(name=k, type=type(v).__name__, value=v) for k, v in values.items()])


def initial_row(system: System, parameter_set: str | None, start: float, stop: float,
                variables: Sequence[str]) -> list:
    """The values ``simulate_ssp`` holds at ``t_0`` and never records: the components instantiated,
    given the parameter set and initialized by fmpy's own ``instantiate_fmu``, read with its
    ``get_value``, freed again (inputs at their start values, as in ``simulate_ssp`` before its
    first step)."""
    from fmpy import extract
    from fmpy.ssp.simulation import free_fmu, get_value, instantiate_fmu
    from fmpy.ssp.ssd import find_components, read_ssd

    import shutil

    ssd = read_ssd(str(system.path))
    folder = extract(str(system.path))
    components = {c.name: c for c in find_components(ssd.system)}
    try:
        for component in components.values():
            instantiate_fmu(component, folder, start, stop, _fmpy_set(system, parameter_set))
        row = [get_value(components[key.partition(".")[0]], key.partition(".")[2]) for key in variables]
        for component in components.values():
            free_fmu(component)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return row


def run_fmpy_ssp(ssp: Path | str | System, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, output_interval: float | None = None,
                 variables: Sequence[str] | None = None, t0: bool = True) -> np.ndarray:
    """Co-simulate ``ssp`` with fmpy's ``simulate_ssp`` and keep its outputs.

    Parameters
    ----------
    ssp : path or quadfmi.ssp.reader.System
        FMI 2.0 ``.ssp`` archive, or as read.
    parameter_set : str, optional
        The set applied (default: the first), passed to fmpy as a ``ParameterSet`` of dotted names
        (fmpy ignores the SSD's bindings).
    stop_time, step, output_interval : float, optional
        The run (default: the archive's default experiment; every step recorded).
    variables : sequence of str, optional
        ``component.variable`` names kept (default: every Real and Boolean output; fmpy records
        every connector, inputs too).
    t0 : bool
        Add the row at ``t_0`` from :func:`initial_row` (fmpy records none); False: rows
        ``t_1 .. t_N`` only.

    Returns
    -------
    numpy.ndarray
        fmpy labels the row recorded after the step from ``t`` with ``t``: rows are relabelled
        ``t + h`` here. fmpy accumulates its time in floats (``while time < stop_time``) and may
        take one step more; that row is dropped.
    """
    from fmpy.ssp.simulation import simulate_ssp

    system = system_of(ssp)
    ssp = system.path
    if parameter_set is None:
        parameter_set = choose_parameter_set(ssp, system.parameter_sets, None)
    require_fmi2(ssp, "fmpy's simulate_ssp")
    points = grid(system, stop_time, step, output_interval)
    ks = recorded(points)
    stop = points.start + points.n_steps * points.step
    variables = list(variables) if variables is not None else [name for name, _, _ in archive_outputs(system)]
    raw = simulate_ssp(str(ssp), start_time=points.start, stop_time=stop, step_size=points.step,
                       parameter_set=_fmpy_set(system, parameter_set))[:points.n_steps]
    kept = ks if t0 else ks[ks > 0]
    columns = {}
    for key in variables:
        values = np.empty(len(kept), dtype=raw.dtype[key])
        later = kept > 0
        values[later] = raw[key][kept[later] - 1]
        columns[key] = values
    if t0:
        for key, value in zip(variables, initial_row(system, parameter_set, points.start, stop, variables)):
            columns[key][0] = value
    return result(times(points, kept), columns)
