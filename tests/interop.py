"""Run the project's ``.ssp`` archives in other FMI tools and get the results in the project's shape.

A harness of the tests (``tests/test_interop.py``) and the benchmarks (``bench/``), not of the
package: ``import interop`` with ``tests/`` on ``sys.path`` (pytest puts it there; the benchmarks do).

Every ``run_*`` function co-simulates an SSP archive in another tool and returns a structured
NumPy array like :func:`quadfmi.master.simulate`: a ``time`` column, then one
``component.variable`` column per recorded variable, and row ``k`` holds the outputs at the
communication point ``t_k = start + k h`` (``k = 0 .. N``; the row at ``t_0`` is missing where the
tool does not expose the values after initialization, see :func:`run_fmpy_ssp`).

The tools and their masters (see docs/interop.md):

* :func:`run_libcosim` -- libcosim through ``libcosimpy`` (``CosimExecution.from_ssp_file``),
  fixed-step Jacobi, time in integer nanoseconds. libcosim applies the *first* parameter set bound
  to each component; another set is applied here through libcosim's own initial-value API.
* :func:`run_ecos` -- the ``ecos`` engine of the ``ecospy`` wheel, its Python API
  (``EcosSimulation``), fixed-step Jacobi, parameter set chosen by name.
* :func:`run_ecos_cli` -- the native ``ecos simulate`` command line in a subprocess (with this
  Python's ``libpython`` preloaded for the pythonfmu FMUs); it writes six decimals.
* :func:`run_fmpy_ssp` -- fmpy's ``simulate_ssp``: Jacobi, all connected inputs start at 0.0,
  only an explicit ``ParameterSet`` object (dotted names) is applied.

Which tools load FMI 3.0 (the archives of ``build/fmi3/ssp``): the project's master and ecos
(both interfaces of its ``EcosSimulation`` and ``ecos simulate``) do; libcosim (FMI 1.0 / 2.0
only) and fmpy's ``simulate_ssp`` (FMI 2.0 binaries only) do not, and :func:`run_libcosim` /
:func:`run_fmpy_ssp` refuse such an archive with a :class:`ToolError` naming its FMI 3.0 FMUs.

All of them are fixed-step Jacobi masters: every FMU steps from ``t_k`` with inputs taken from the
outputs at ``t_k``. The project's master is Gauss-Seidel (reference -> controller -> supervisor
-> plant), so along the two feedthrough hops controller -> supervisor -> plant a Jacobi master
delivers the plant's commands two steps later: the difference is O(h) and vanishes as h -> 0.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from quadfmi.ssp.reader import communication_steps, parameter_sets, read_parameter_set, read_system

QUADS = ("leader", "follower1", "follower2")


class ToolError(RuntimeError):
    """Another tool failed to load or run an SSP archive."""


# ---------------------------------------------------------------------------------------- helpers

#: The other tools' Python packages, installed by the project's ``bench`` (and ``test``) extra.
TOOL_PACKAGES = ("libcosimpy", "ecospy")


def require_tools(script: str, packages: Sequence[str] = TOOL_PACKAGES) -> None:
    """Exit with one line naming the missing packages and the extra that installs them, before a
    benchmark ``script`` starts, unless every one of ``packages`` is importable."""
    import importlib.util

    missing = [name for name in packages if importlib.util.find_spec(name) is None]
    if missing:
        raise SystemExit(f"{Path(script).name}: needs {', '.join(missing)} (the other tools): "
                         "pip install -e '.[bench]'")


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

    The wheel installs ``ecospy/binaries/ecos`` (and a copy in ``<prefix>/Scripts``) without the
    executable bit, so it is copied and made executable rather than changed in place.
    """
    import ecospy

    source = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not source.exists():
        raise ToolError(f"ecospy has no native ecos binary at {source}")
    target = Path(workdir) / "ecos"
    shutil.copy2(source, target)
    target.chmod(target.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return target


def plant_positions(quads: Iterable[str] = QUADS) -> list[str]:
    """``<quad>_plant.x/y/z`` for the given quads."""
    return [f"{q}_plant.{a}" for q in quads for a in "xyz"]


def _result(times: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    def kind(values):
        return np.bool_ if np.asarray(values).dtype == np.bool_ else np.float64

    dtype = [("time", np.float64)] + [(name, kind(v)) for name, v in columns.items()]
    out = np.empty(len(times), dtype=dtype)
    out["time"] = times
    for name, values in columns.items():
        out[name] = values
    return out


# --------------------------------------------------------------------------------------- libcosim

def run_libcosim(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, variables: Sequence[str] | None = None,
                 scenario: Path | str | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` in libcosim (``CosimExecution.from_ssp_file``) and record ``variables``.

    libcosim reads the SSD's ``ParameterBinding``s itself but applies only the first set bound to
    each component (``example1`` in the arrowhead); for another ``parameter_set`` its values are
    set here through ``CosimExecution.real/boolean/integer_initial_value`` before the first step,
    which libcosim applies during initialization, after the SSD's own bindings.

    ``variables`` are ``component.variable`` names (default: every plant position), recorded with
    a buffered time-series observer while libcosim runs ``simulate_until`` on its own;
    ``scenario``, a scenario file, is played by libcosim's scenario manager, loaded at the start.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message, libcosimc

    ssp = Path(ssp)
    require_fmi2(ssp, "libcosim")
    start, step, n = communication_steps(ssp, stop_time, step)
    if start != 0.0:
        raise ValueError("run_libcosim supports start time 0 only")
    variables = list(variables or plant_positions())
    log_output_level(CosimLogLevel.WARNING)
    step_ns = round(step * 1e9)
    if abs(step_ns - step * 1e9) > 1e-3:
        raise ValueError(f"libcosim counts time in nanoseconds: step {step} is not a whole number of ns")
    execution = CosimExecution.from_ssp_file(str(ssp), step_ns)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    described = {}
    for name, slave in index.items():
        for v in execution.slave_variables(slave):
            described[f"{name}.{v.name.decode()}"] = (slave, v.reference, CosimVariableType(v.type))

    def lookup(key):
        if key not in described:
            raise ToolError(f"libcosim: {ssp.name} has no variable {key}")
        return described[key]

    first_set = next(iter(parameter_sets(read_system(ssp))), None)  # the set libcosim applies itself
    if parameter_set is not None and parameter_set != first_set:
        setters = {CosimVariableType.REAL: (execution.real_initial_value, float),
                   CosimVariableType.BOOLEAN: (execution.boolean_initial_value, bool),
                   CosimVariableType.INTEGER: (execution.integer_initial_value, int)}
        for key, value in read_parameter_set(ssp, parameter_set).items():
            slave, ref, kind = lookup(key)
            setter, cast = setters[kind]
            if not setter(slave, ref, cast(value)):
                raise ToolError(f"libcosim refused the initial value {key} = {value!r}")

    if scenario is not None:
        from libcosimpy.CosimManipulator import CosimManipulator

        manager = CosimManipulator.create_scenario_manager()
        if not (execution.add_manipulator(manager) and execution.load_scenario(manager, str(scenario))):
            raise ToolError(f"libcosim could not load the scenario {scenario}: {get_last_error_message()}")
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    execution.add_observer(observer)
    for key in variables:
        slave, ref, kind = lookup(key)
        if kind != CosimVariableType.REAL:
            raise ToolError(f"run_libcosim records Real variables only, not {key}")
        observer.start_time_series(slave, ref, kind)
    if not execution.simulate_until(n * step_ns):
        raise ToolError(f"libcosim failed: {get_last_error_message()}")
    get_samples = libcosimc().cosim_observer_slave_get_real_samples
    get_samples.restype = ctypes.c_int64
    get_samples.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t,
                            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    observer_ptr = ctypes.cast(observer._CosimObserver__ptr, ctypes.c_void_p)
    columns = {}
    for key in variables:
        slave, ref, _ = lookup(key)
        # libcosimpy's time_series_real_samples trims its result by counting zero step numbers,
        # which always drops one sample when step 0 is asked for: call libcosimc directly
        values = np.zeros(n + 1)
        steps = np.zeros(n + 1, dtype=np.int64)
        t_ns = np.zeros(n + 1, dtype=np.int64)
        got = get_samples(observer_ptr, slave, ref, 0, n + 1, values.ctypes.data, steps.ctypes.data,
                          t_ns.ctypes.data)
        if got != n + 1 or not np.array_equal(steps, np.arange(n + 1)):
            raise ToolError(f"libcosim recorded {got} samples of {key}, expected steps 0..{n}")
        columns[key] = values
    times = start + np.arange(n + 1) * step
    del observer, execution
    return _result(times, columns)


# -------------------------------------------------------------------------------------------- ecos

def run_ecos(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
             step: float | None = None, variables: Sequence[str] | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` with the ``ecos`` engine through ``ecospy``'s Python API.

    The parameter set is chosen by name (``EcosSimulation.init(parameter_set=...)``); with no
    name ecos applies *no* set (FMU defaults), unlike libcosim and the project's master, which
    apply the first one bound. The run is
    stepped one step at a time (``step(1)``, counted here in integers: ecos's own ``step_until``
    accumulates float time and can stop one step short) and ``variables`` are read with
    ``get_real("component::variable")`` after every step, at full precision.
    """
    from ecospy import EcosLib, EcosSimulation

    ssp = Path(ssp)
    start, step, n = communication_steps(ssp, stop_time, step)
    variables = list(variables or plant_positions())
    EcosLib.set_log_level("warn")
    with _ecos_scratch():
        try:
            sim = EcosSimulation(step_size=step, ssp_path=str(ssp))
        except Exception as exc:
            raise ToolError(f"ecos could not load {ssp}: {exc}") from exc
        try:
            if not sim.init(start, parameter_set):
                raise ToolError(f"ecos could not initialize {ssp} with parameter set {parameter_set!r}: "
                                f"{EcosLib.get_last_error()}")
            ids = [key.replace(".", "::", 1) for key in variables]
            get = sim.get_real
            values = np.empty((n + 1, len(ids)))
            values[0] = [get(i) for i in ids]
            for k in range(1, n + 1):
                sim.step(1)
                values[k] = [get(i) for i in ids]
            sim.terminate()
        finally:
            sim.free()
    times = start + np.arange(n + 1) * step
    return _result(times, {key: values[:, j] for j, key in enumerate(variables)})


@contextlib.contextmanager
def _ecos_scratch():
    """ecos unpacks the SSP and every FMU into ``ecos_*`` folders of the temporary folder and
    leaves them there: while it runs in this process, ``TMPDIR`` points at a private folder,
    removed afterwards."""
    folder = tempfile.mkdtemp(prefix="quadfmi-ecos-")
    previous = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = folder
    try:
        yield Path(folder)
    finally:
        if previous is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = previous
        shutil.rmtree(folder, ignore_errors=True)


def read_ecos_csv(path: Path | str, step: float, start: float = 0.0) -> np.ndarray:
    """Read an ``ecos simulate`` result (``iterations, time, component::variable[TYPE], ...``).

    Returns the project's shape: ``time`` (rebuilt from the iteration count, ``start + k h``) and
    ``component.variable`` columns for the Real and Boolean variables.
    """
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [c.strip() for c in rows[0]]
    body = [[c.strip() for c in r] for r in rows[1:] if r]
    iterations = np.array([int(r[header.index("iterations")]) for r in body])
    columns = {}
    for j, name in enumerate(header):
        if "::" not in name:
            continue
        base, _, kind = name.partition("[")
        key = base.replace("::", ".", 1)
        if kind.startswith("REAL"):
            columns[key] = np.array([float(r[j]) for r in body])
        elif kind.startswith("BOOL"):
            columns[key] = np.array([r[j].lower() in ("1", "true") for r in body])
    return _result(start + iterations * step, columns)


def run_ecos_cli(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, workdir: Path | str | None = None, preload: bool = True,
                 timeout: float = 600.0, stats: dict | None = None, read: bool = True) -> np.ndarray | None:
    """Co-simulate ``ssp`` with the native ``ecos simulate`` command line in a subprocess.

    ``preload=True`` sets ``LD_PRELOAD`` to this Python's ``libpython`` (the pythonfmu FMUs need
    it in a native host). ``ecos`` writes ``<ssp stem>.csv`` into its working folder, six decimals
    per value. ``--stopTime`` is passed half a step past the last point because ecos accumulates
    its time in floats and stops one step short at ``stopTime = N h``.

    ``stats`` (a dict) is given ``process_seconds``, the wall time of the ``ecos`` process alone
    (what a benchmark charges ecos with: reading its CSV here, in Python, takes minutes at 48
    quads); ``read=False`` returns None instead of the results.

    Raises :class:`ToolError` (with the exit status and the end of the output) if ecos fails.
    """
    ssp = Path(ssp).resolve()
    start, step, n = communication_steps(ssp, stop_time, step)
    own = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="quadfmi-ecos-") if own else workdir)
    try:
        command = [str(ecos_executable(workdir)), "simulate", "--path", str(ssp),
                   "--startTime", repr(start), "--stopTime", repr(start + (n + 0.5) * step),
                   "--stepSize", repr(step), "-l", "warn"]
        if parameter_set is not None:
            command += ["--parameterSet", parameter_set]
        scratch = workdir / "tmp"  # ecos unpacks into TMPDIR and leaves it there
        scratch.mkdir(exist_ok=True)
        started = time.perf_counter()
        proc = subprocess.run(command, cwd=workdir, env={**native_env(preload), "TMPDIR": str(scratch)},
                              capture_output=True, text=True, timeout=timeout)
        if stats is not None:
            stats["process_seconds"] = time.perf_counter() - started
        result_file = workdir / f"{ssp.stem}.csv"
        if proc.returncode != 0 or not result_file.exists():
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-5:]
            raise ToolError(f"ecos simulate exited with status {proc.returncode}: " + " | ".join(tail))
        return read_ecos_csv(result_file, step, start) if read else None
    finally:
        if own:
            shutil.rmtree(workdir, ignore_errors=True)


# ------------------------------------------------------------------------------------ fmpy's own

def run_fmpy_ssp(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` with fmpy's ``simulate_ssp`` and return rows ``k = 1 .. N``.

    fmpy ignores the SSD's parameter bindings; the chosen set (default: the first) is read with
    :func:`quadfmi.ssp.reader.read_parameter_set` and passed as fmpy ``ParameterSet`` with dotted
    names. fmpy labels the row recorded after the step from ``t`` with ``t`` and never records
    the values after initialization: rows are relabelled ``t + h`` here, and there is no row 0.
    fmpy accumulates its time in floats (``while time < stop_time``), so it may take one step
    more; that row is dropped.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    ssp = Path(ssp)
    require_fmi2(ssp, "fmpy's simulate_ssp")
    start, step, n = communication_steps(ssp, stop_time, step)
    values = read_parameter_set(ssp, parameter_set)
    fmpy_set = ParameterSet(name=parameter_set or "default", parameters=[
        Parameter(name=k, type=type(v).__name__, value=v) for k, v in values.items()])
    raw = simulate_ssp(str(ssp), start_time=start, stop_time=start + n * step, step_size=step,
                       parameter_set=fmpy_set)
    raw = raw[:n]
    out = raw.copy()
    out["time"] = start + np.arange(1, len(raw) + 1) * step
    return out


# ------------------------------------------------------------------------------------- comparison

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


def archive_fmus(ssp: Path | str) -> list[str]:
    """The FMU files packed in an SSP archive."""
    with zipfile.ZipFile(ssp) as zf:
        return sorted(n for n in zf.namelist() if n.endswith(".fmu"))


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


def run_master(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
               step: float | None = None, **kwargs) -> np.ndarray:
    """The project's master (:func:`quadfmi.master.simulate`), recording every step."""
    from quadfmi.master import simulate

    ssp = Path(ssp)
    _, h, _ = communication_steps(ssp, stop_time, step)
    kwargs.setdefault("output_interval", h)
    return simulate(ssp, parameter_set=parameter_set, stop_time=stop_time, step=h, **kwargs)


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
    step_ns = round(step * 1e9)
    n = round(stop_time / step)
    execution = CosimExecution.from_step_size(step_ns)
    slave = CosimLocalSlave(fmu_path=str(Path(fmu).resolve()), instance_name=Path(fmu).stem)
    index = execution.add_local_slave(slave)
    if index < 0:
        raise ToolError(f"libcosim could not load {fmu}: {get_last_error_message()}")
    described = {v.name.decode(): v for v in execution.slave_variables(index)}
    setters = {CosimVariableType.REAL.value: (execution.real_initial_value, float),
               CosimVariableType.BOOLEAN.value: (execution.boolean_initial_value, bool),
               CosimVariableType.INTEGER.value: (execution.integer_initial_value, int)}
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
    if not execution.step(n):
        raise ToolError(f"libcosim failed to run {fmu}: {get_last_error_message()}")
    values = observer.last_real_values(index, [described[name].reference for name in outputs])
    result = dict(zip(outputs, values))
    result["time"] = execution.status().current_time * 1e-9
    del observer, execution, slave
    return result
