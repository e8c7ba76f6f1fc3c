"""The ``ecos`` engine of the ``ecospy`` wheel: its Python API at full precision (the engine), and
its native ``ecos simulate`` command line, which writes six decimals (for the benchmarks and the
checks of the native host).

Both step fixed-step Jacobi and choose the parameter set by name; with no name ecos applies *no*
set (FMU defaults), unlike libcosim and the master, which apply the first one bound.
"""

from __future__ import annotations

import contextlib
import csv
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from quadfmi.engines.common import (ToolError, archive_outputs, ecos_executable, grid, native_env, recorded,
                                    result, system_of, times)
from quadfmi.ssp.reader import System, communication_steps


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


def run_ecos(ssp: Path | str | System, parameter_set: str | None = None, stop_time: float | None = None,
             step: float | None = None, output_interval: float | None = None,
             variables: Sequence[str] | None = None) -> np.ndarray:
    """Co-simulate ``ssp`` with ecos through ``ecospy``'s Python API (``EcosSimulation``).

    Parameters
    ----------
    ssp : path or quadfmi.ssp.reader.System
        ``.ssp`` archive (FMI 2.0 or 3.0), or as read.
    parameter_set : str, optional
        The set applied, by name (None: ecos applies none).
    stop_time, step, output_interval : float, optional
        The run (default: the archive's default experiment; every step recorded).
    variables : sequence of str, optional
        ``component.variable`` names recorded (default: every Real and Boolean output).

    Returns
    -------
    numpy.ndarray
        ``time`` then one column per variable, a row per recorded point, ``t_0`` included: the
        run is stepped one step at a time (``step(1)``, counted here in integers: ecos's own
        ``step_until`` accumulates float time and can stop one step short), the values read with
        ``get_real`` / ``get_bool`` after initialization and after the recorded steps.
    """
    from ecospy import EcosLib, EcosSimulation

    system = system_of(ssp)
    ssp = system.path
    points = grid(system, stop_time, step, output_interval)
    ks = recorded(points)
    kinds = {name: kind for name, kind, _ in archive_outputs(system)}
    variables = list(variables) if variables is not None else list(kinds)
    booleans = [kinds.get(key) == "Boolean" for key in variables]
    EcosLib.set_log_level("warn")
    with _ecos_scratch():
        try:
            sim = EcosSimulation(step_size=points.step, ssp_path=str(ssp))
        except Exception as exc:
            raise ToolError(f"ecos could not load {ssp}: {exc}") from exc
        try:
            if not sim.init(points.start, parameter_set):
                raise ToolError(f"ecos could not initialize {ssp} with parameter set {parameter_set!r}: "
                                f"{EcosLib.get_last_error()}")
            getters = [(sim.get_bool if b else sim.get_real, key.replace(".", "::", 1))
                       for key, b in zip(variables, booleans)]
            values = np.empty((len(ks), len(variables)))
            done = 0
            for row, k in enumerate(ks):
                for _ in range(k - done):
                    sim.step(1)
                done = k
                values[row] = [get(name) for get, name in getters]
            sim.terminate()
        finally:
            sim.free()
    return result(times(points, ks), {key: values[:, j].astype(bool) if b else values[:, j]
                                 for j, (key, b) in enumerate(zip(variables, booleans))})


def read_ecos_csv(path: Path | str, step: float, start: float = 0.0) -> np.ndarray:
    """Read an ``ecos simulate`` result (``iterations, time, component::variable[TYPE], ...``):
    ``time`` (rebuilt from the iteration count, ``start + k h``) and ``component.variable``
    columns for the Real and Boolean variables."""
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
    return result(start + iterations * step, columns)


def run_ecos_cli(ssp: Path | str, parameter_set: str | None = None, stop_time: float | None = None,
                 step: float | None = None, workdir: Path | str | None = None, preload: bool = True,
                 timeout: float = 600.0, stats: dict | None = None, read: bool = True,
                 extra: Sequence[str] = ()) -> np.ndarray | None:
    """Co-simulate ``ssp`` with the native ``ecos simulate`` command line in a subprocess.

    ``preload=True`` sets ``LD_PRELOAD`` to this Python's ``libpython`` (the pythonfmu FMUs need
    it in a native host). ``ecos`` writes ``<ssp stem>.csv`` into its working folder, six decimals
    per value. ``--stopTime`` is passed half a step past the last point because ecos accumulates
    its time in floats and stops one step short at ``stopTime = N h``. ``extra`` are more
    options (``--noCsv``, ``--noParallel``: then ``read`` must be False).

    ``stats`` (a dict) is given ``process_seconds``, the wall time of the ``ecos`` process alone;
    ``read=False`` returns None instead of the results. Raises :class:`ToolError` (with the exit
    status and the end of the output) if ecos fails.
    """
    ssp = Path(ssp).resolve()
    start, step, n = communication_steps(ssp, stop_time, step)
    own = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="quadfmi-ecos-") if own else workdir)
    try:
        command = [str(ecos_executable(workdir)), "simulate", "--path", str(ssp),
                   "--startTime", repr(start), "--stopTime", repr(start + (n + 0.5) * step),
                   "--stepSize", repr(step), "-l", "warn", *extra]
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
        if proc.returncode != 0 or (read and not result_file.exists()):
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-5:]
            raise ToolError(f"ecos simulate exited with status {proc.returncode}: " + " | ".join(tail))
        return read_ecos_csv(result_file, step, start) if read else None
    finally:
        if own:
            shutil.rmtree(workdir, ignore_errors=True)
