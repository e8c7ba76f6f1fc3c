"""libcosim through ``libcosimpy``: an SSP archive (``CosimExecution.from_ssp_file``) or one FMU.

libcosim steps fixed-step Jacobi, its time in integer nanoseconds. It applies the *first*
parameter set bound to each component itself; another set is applied through its initial-value
API. Its time-series observer records Reals only (steps ``0 .. N``, at full precision); the
Booleans are read from a last-value observer (``last_boolean_values``) at every recorded point
but ``t_0``, where libcosim exposes no value (it initializes inside its first step): there a
Boolean holds its model description's ``start`` (the supervisors' ``active``: false).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from quadfmi.engines.common import (ToolError, archive_outputs, grid, recorded, require_fmi2, result, system_of,
                                    times)
from quadfmi.ssp.reader import System, set_values


def _nanoseconds(step: float) -> int:
    step_ns = round(step * 1e9)
    if abs(step_ns - step * 1e9) > 1e-3:
        raise ToolError(f"libcosim counts time in nanoseconds: step {step} is not a whole number of ns")
    return step_ns


def _setters(execution):
    from libcosimpy.CosimEnums import CosimVariableType as T

    return {T.REAL.value: (execution.real_initial_value, float),
            T.BOOLEAN.value: (execution.boolean_initial_value, bool),
            T.INTEGER.value: (execution.integer_initial_value, int)}


def _load(system: System, step: float, parameter_set: str | None, scenario):
    """The execution, its variables ``{component.variable: (slave, reference, type)}`` and the
    scenario manager it holds (None without a scenario)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.WARNING)
    ssp = system.path
    execution = CosimExecution.from_ssp_file(str(ssp), _nanoseconds(step))
    described = {f"{info.name.decode()}.{v.name.decode()}": (info.index, v.reference, v.type)
                 for info in execution.slave_infos() for v in execution.slave_variables(info.index)}
    first_set = next(iter(system.parameter_sets), None)  # the set libcosim applies itself
    if parameter_set is not None and parameter_set != first_set:
        setters = _setters(execution)
        for key, value in set_values(system, parameter_set).items():
            if key not in described:
                raise ToolError(f"libcosim: {ssp.name} has no variable {key}")
            slave, ref, kind = described[key]
            setter, cast = setters[kind]
            if not setter(slave, ref, cast(value)):
                raise ToolError(f"libcosim refused the initial value {key} = {value!r}")
    manager = None
    if scenario is not None:
        from libcosimpy.CosimManipulator import CosimManipulator

        manager = CosimManipulator.create_scenario_manager()
        if not (execution.add_manipulator(manager) and execution.load_scenario(manager, str(scenario))):
            raise ToolError(f"libcosim could not load the scenario {scenario}: {get_last_error_message()}")
    return execution, described, manager


def run_libcosim(ssp: Path | str | System, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, output_interval: float | None = None,
                 variables: Sequence[str] | None = None, scenario: Path | str | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` in libcosim and record its outputs.

    Parameters
    ----------
    ssp : path or quadfmi.ssp.reader.System
        FMI 2.0 ``.ssp`` archive (an FMI 3.0 FMU in it is a :class:`ToolError`), or as read.
    parameter_set : str, optional
        The set applied (default: the first, which libcosim applies itself).
    stop_time, step, output_interval : float, optional
        The run (default: the archive's default experiment; every step recorded).
    variables : sequence of str, optional
        ``component.variable`` names recorded (default: every Real and Boolean output).
    scenario : path, optional
        A scenario file, played by libcosim's own scenario manager.

    Returns
    -------
    numpy.ndarray
        ``time`` then one column per variable, a row per recorded point, ``t_0`` included.
    """
    from libcosimpy.CosimEnums import CosimVariableType as T
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    system = system_of(ssp)
    ssp = system.path
    require_fmi2(ssp, "libcosim")
    points = grid(system, stop_time, step, output_interval)
    ks = recorded(points)
    if points.start != 0.0:
        raise ToolError("libcosim runs here from start time 0 only")
    execution, described, manager = _load(system, points.step, parameter_set, scenario)
    outputs = {name: (kind, start) for name, kind, start in archive_outputs(system)}
    variables = list(variables) if variables is not None else list(outputs)
    for key in variables:
        if key not in described or described[key][2] not in (T.REAL.value, T.BOOLEAN.value):
            raise ToolError(f"libcosim: {ssp.name} has no Real or Boolean variable {key}")
    booleans = [key for key in variables if described[key][2] == T.BOOLEAN.value]
    reals = [key for key in variables if key not in booleans]
    series = CosimObserver.create_time_series(buffer_size=points.n_steps + 1)
    last = CosimObserver.create_last_value()
    execution.add_observer(series)
    execution.add_observer(last)
    for key in reals:
        series.start_time_series(described[key][0], described[key][1], T.REAL)
    columns = {key: np.empty(len(ks), dtype=bool) for key in booleans}
    for key in booleans:     # at t_0 libcosim exposes no value (it initializes in its first step)
        columns[key][0] = (outputs.get(key, (None, None))[1] or "false").lower() in ("true", "1")
    step_ns = _nanoseconds(points.step)
    stops = ks[1:] if booleans else ks[-1:]          # without Booleans: one call to the stop time
    for row, k in enumerate(stops, start=1):
        if k and not execution.simulate_until(int(k) * step_ns):
            raise ToolError(f"libcosim failed: {get_last_error_message()}")
        for key in booleans:
            slave, ref, _ = described[key]
            columns[key][row] = last.last_boolean_values(slave, [ref])[0]
    for key in reals:
        columns[key] = _real_samples(series, *described[key][:2], points.n_steps)[ks]
    del series, last, manager, execution
    return result(times(points, ks), {key: columns[key] for key in variables})


def _real_samples(observer, slave: int, ref: int, n: int) -> np.ndarray:
    """Steps ``0 .. n`` of a Real in a time-series observer. (libcosimpy's
    ``time_series_real_samples`` trims its result by counting zero step numbers, which always
    drops one sample when step 0 is asked for: libcosimc is called directly.)"""
    import ctypes

    from libcosimpy._internal import libcosimc

    get_samples = libcosimc().cosim_observer_slave_get_real_samples
    get_samples.restype = ctypes.c_int64
    get_samples.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t,
                            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    pointer = ctypes.cast(observer._CosimObserver__ptr, ctypes.c_void_p)
    values, steps, t_ns = np.zeros(n + 1), np.zeros(n + 1, dtype=np.int64), np.zeros(n + 1, dtype=np.int64)
    got = get_samples(pointer, slave, ref, 0, n + 1, values.ctypes.data, steps.ctypes.data, t_ns.ctypes.data)
    if got != n + 1 or not np.array_equal(steps, np.arange(n + 1)):
        raise ToolError(f"libcosim recorded {got} samples of a variable, expected steps 0..{n}")
    return values


def run_fmu_libcosim(fmu: Path | str, stop_time: float, step: float,
                     start_values: dict[str, object] | None = None,
                     outputs: Sequence[str] | None = None) -> dict[str, float]:
    """One FMU on its own in libcosim (``CosimLocalSlave`` in an execution made
    ``from_step_size``): start values (parameters or inputs) through libcosim's initial-value API,
    run to ``stop_time``, return the last values of ``outputs`` (default: every Real output)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(_nanoseconds(step))
    slave = CosimLocalSlave(fmu_path=str(Path(fmu).resolve()), instance_name=Path(fmu).stem)
    index = execution.add_local_slave(slave)
    if index < 0:
        raise ToolError(f"libcosim could not load {fmu}: {get_last_error_message()}")
    described = {v.name.decode(): v for v in execution.slave_variables(index)}
    setters = _setters(execution)
    for name, value in (start_values or {}).items():
        v = described[name]
        setter, cast = setters[v.type]
        if not setter(index, v.reference, cast(value)):
            raise ToolError(f"libcosim refused the initial value {name} = {value!r}")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    if outputs is None:
        outputs = [name for name, v in described.items() if v.causality == CosimVariableCausality.OUTPUT.value
                   and v.type == CosimVariableType.REAL.value]
    if not execution.step(round(stop_time / step)):
        raise ToolError(f"libcosim failed to run {fmu}: {get_last_error_message()}")
    values = observer.last_real_values(index, [described[name].reference for name in outputs])
    out = dict(zip(outputs, values))
    out["time"] = execution.status().current_time * 1e-9
    del observer, execution, slave
    return out
