"""FMI cross-check files of a formation's FMUs, and their replay on every platform an FMU carries.

:func:`record` co-simulates a system with the master (linux64) and writes, for each component of
one quad, a folder in the layout of the FMI cross-check (``docs/interop.md``)::

    <out>/<Model>/<Model>.fmu        the FMU as the archive holds it
                  <Model>_in.csv     time, then every input as the master set it at each step
                  <Model>_ref.csv    time, then every output as the master read it
                  <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol
                  <Model>_par.csv    the parameter set's start values of that component (one row)

The inputs of step ``k`` are what the master set before ``doStep(t_k)``: an output read fresh in
the step (a feedthrough source stepped earlier, Gauss-Seidel) is its value at ``t_{k+1}``, any
other its value at ``t_k``. The first row, at the start time, holds the inputs of the
initialization, and a second row at the same time those of the first step (a time given twice
is a discontinuity in the cross-check's CSV files).

:func:`replay` steps an FMU's binary for one platform with those inputs by the project's own C
driver (``fmu_src/test/crosscheck_driver.c``, built with the platform's compiler: gcc for
linux64, mingw-w64 for win64 and run under wine) and returns its outputs, to be compared with
``_ref.csv`` (:func:`compare`).
"""

from __future__ import annotations

import contextlib
import csv
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from quadfmi.errors import SSPError
from quadfmi.fmu.build_cache import inputs_digest, is_up_to_date, record_build
from quadfmi.fmu.native_build import SOURCE_DIR, fmi_headers_dir, run_logged
from quadfmi.master import simulate
from quadfmi.master.ordering import feedthrough_outputs
from quadfmi.ssp.reader import read_parameter_set, read_system

DRIVER_SOURCE = SOURCE_DIR / "test" / "crosscheck_driver.c"
#: platform -> (C compiler, executable name, FMI 2.0 binaries folder, FMI 3.0 one, library suffix)
DRIVER_PLATFORMS = {
    "linux64": ("cc", "crosscheck_driver", "linux64", "x86_64-linux", ".so"),
    "win64": ("x86_64-w64-mingw32-gcc", "crosscheck_driver.exe", "win64", "x86_64-windows", ".dll"),
}
_TYPE_CODES = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Boolean": "b"}


def build_driver(platform: str, work_dir: Path | str) -> Path:
    """Compile the cross-check driver for ``platform`` into ``work_dir`` (when its source changed)."""
    compiler, name, *_ = DRIVER_PLATFORMS[platform]
    if shutil.which(compiler) is None:
        raise FileNotFoundError(f"the {platform} cross-check driver needs {compiler}, which is not installed")
    target = Path(work_dir) / "drivers" / platform / name
    headers = fmi_headers_dir()
    digest = inputs_digest([DRIVER_SOURCE, *sorted(headers.glob("fmi[23]*.h"))], f"{platform};{compiler}")
    if not is_up_to_date(target, digest):
        target.parent.mkdir(parents=True, exist_ok=True)
        libs = ["-static"] if platform == "win64" else ["-ldl", "-lm"]
        run_logged([compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-D__USE_MINGW_ANSI_STDIO=1",
                    f"-I{headers}", "-o", str(target), str(DRIVER_SOURCE), *libs])
        record_build(target, digest)
    return target


def _column_source(rows: np.ndarray, column: str, fresh: bool) -> np.ndarray:
    """A source output as its consumer saw it in each step: ``rows[k+1]`` when read fresh."""
    values = rows[column].astype(float)
    return values[1:] if fresh else values[:-1]


def record(ssp: Path | str, out_dir: Path | str, quad: str, parameter_set: str | None = None,
           stop_time: float | None = None) -> dict[str, Path]:
    """Co-simulate ``ssp`` and write the cross-check folder of each of ``quad``'s components.

    Parameters
    ----------
    ssp : path
        The ``.ssp`` archive (FMI 2.0 or 3.0 FMUs).
    out_dir : path
        The folders ``<out_dir>/<Model>/`` are written (see the module docstring).
    quad : str
        The quad whose components (``<quad>_*``) are recorded, e.g. ``follower2``.
    parameter_set, stop_time : optional
        As for :func:`quadfmi.master.simulate`.

    Returns
    -------
    dict
        Model identifier -> its folder.
    """
    ssp, out_dir = Path(ssp), Path(out_dir)
    ssd = read_system(ssp)
    components = [c for c in ssd.system.elements if c.name.startswith(f"{quad}_")]
    if not components:
        raise SSPError(f"{ssp}: no component of a quad named {quad!r}")
    stats: dict = {}
    rows = simulate(ssp, parameter_set=parameter_set, stop_time=stop_time, stats=stats)
    order = {name: i for i, name in enumerate(stats["order"])}
    values = read_parameter_set(ssp, parameter_set)
    with zipfile.ZipFile(ssp) as zf:
        fmus = {c.source: zf.read(c.source) for c in ssd.system.elements}
    with tempfile.TemporaryDirectory() as tmp:
        descriptions = {}
        for source, data in fmus.items():
            (Path(tmp) / Path(source).name).write_bytes(data)
            descriptions[source] = read_model_description(str(Path(tmp) / Path(source).name))
    feedthrough = {c.name: feedthrough_outputs(descriptions[c.source]) for c in ssd.system.elements}
    start, step, stop = float(rows["time"][0]), float(rows["time"][1] - rows["time"][0]), float(rows["time"][-1])
    folders = {}
    for component in components:
        md = descriptions[component.source]
        model = md.coSimulation.modelIdentifier
        folder = out_dir / model
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{model}.fmu").write_bytes(fmus[component.source])
        sources = {(c.endConnector): (c.startElement, c.startConnector) for c in ssd.system.connections
                   if c.endElement == component.name}
        inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.name in sources]
        columns = []
        for name in inputs:
            a, av = sources[name]
            fresh = av in feedthrough[a] and order[a] < order[component.name]
            seen = _column_source(rows, f"{a}.{av}", fresh)
            columns.append(np.concatenate(([rows[f"{a}.{av}"][0]], seen)))
        times = np.concatenate(([start], rows["time"][:-1]))
        _write_csv(folder / f"{model}_in.csv", ["time", *inputs], np.column_stack([times, *columns]))
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        _write_csv(folder / f"{model}_ref.csv", ["time", *outputs],
                   np.column_stack([rows["time"], *(rows[f"{component.name}.{o}"].astype(float) for o in outputs)]))
        (folder / f"{model}_ref.opt").write_text(
            f"StartTime, {start!r}\nStopTime, {stop!r}\nStepSize, {step!r}\nRelTol, 0\n")
        own = {k.partition(".")[2]: v for k, v in values.items() if k.partition(".")[0] == component.name}
        _write_csv(folder / f"{model}_par.csv", list(own), np.array([[float(v) for v in own.values()]]))
        folders[model] = folder
    return folders


def record_fmu(fmu: Path | str, out_dir: Path | str, stop_time: float, step: float) -> Path:
    """The cross-check folder of an FMU without inputs (a container): ``_ref.csv`` from
    ``fmpy.simulate_fmu`` on linux64 at its start values, every output every step."""
    from fmpy import simulate_fmu

    fmu = Path(fmu)
    md = read_model_description(str(fmu))
    model = md.coSimulation.modelIdentifier
    folder = Path(out_dir) / model
    folder.mkdir(parents=True, exist_ok=True)
    (folder / fmu.name).write_bytes(fmu.read_bytes())
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    rows = simulate_fmu(str(fmu), stop_time=stop_time, step_size=step, output_interval=step, output=outputs)
    _write_csv(folder / f"{model}_ref.csv", ["time", *outputs],
               np.column_stack([rows["time"], *(rows[o].astype(float) for o in outputs)]))
    (folder / f"{model}_ref.opt").write_text(
        f"StartTime, {float(rows['time'][0])!r}\nStopTime, {float(stop_time)!r}\nStepSize, {float(step)!r}\nRelTol, 0\n")
    return folder


def _write_csv(path: Path, header: list[str], data: np.ndarray) -> None:
    with open(path, "w", newline="") as fh:
        fh.write(",".join(header) + "\n")
        for row in np.atleast_2d(data):
            fh.write(",".join(repr(float(x)) for x in row) + "\n")


def read_csv(path: Path | str) -> tuple[list[str], np.ndarray]:
    """The header and the rows (floats) of a cross-check CSV file."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = [h.strip().strip('"') for h in next(reader)]
        data = np.array([[float(x) for x in row] for row in reader if row], dtype=float)
    return header, data.reshape(-1, len(header))


def _options(folder: Path, model: str) -> dict[str, float]:
    text = (folder / f"{model}_ref.opt").read_text()
    return {k.strip(): float(v) for k, v in (line.split(",") for line in text.splitlines() if line.strip())}


def _wine_path(path: Path) -> str:
    """The path of a local file as a Windows program under wine sees it (drive Z: is /)."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


def _write_plan(path: Path, md, folder: Path, model: str, inputs: list[str], outputs: list[str]) -> None:
    variables = {v.name: v for v in md.modelVariables}
    opt = _options(folder, model)
    lines = [f"experiment {opt['StartTime']!r} {opt['StopTime']!r} {opt['StepSize']!r}"]
    par = folder / f"{model}_par.csv"
    if par.exists():
        names, data = read_csv(par)
        for name, value in zip(names, data[0] if len(data) else []):
            if name not in variables:
                raise SSPError(f"{par}: {model} has no variable {name!r}")
            v = variables[name]
            lines.append(f"parameter {_TYPE_CODES[v.type]} {v.valueReference} {float(value)!r}")
    for name in inputs:
        if name not in variables or variables[name].causality != "input":
            raise SSPError(f"{folder / f'{model}_in.csv'}: {model} has no input {name!r}")
        lines.append(f"input r {variables[name].valueReference}")
    for name in outputs:
        lines.append(f"output {_TYPE_CODES[variables[name].type]} {variables[name].valueReference} {name}")
    path.write_text("\n".join(lines) + "\n")


def _command(platform: str, driver: Path, version: int, token: str, files: list[Path],
             wine_prefix) -> tuple[list[str], dict]:
    """The driver's command line and environment: the paths as the platform's program sees them,
    the resources as a ``file:`` URI (FMI 2.0) or a folder ending in a separator (FMI 3.0)."""
    library, resources, *rest = files
    if platform == "win64":
        paths = [_wine_path(f) for f in files]
        folder = paths[1] + "\\"
        location = "file:///" + folder.replace("\\", "/") if version == 2 else folder
        env = {"WINEDEBUG": "-all", **({"WINEPREFIX": str(wine_prefix)} if wine_prefix else {})}
        return [shutil.which("wine64") or "wine", str(driver), paths[0], str(version), token, location,
                *paths[2:]], env
    location = resources.resolve().as_uri() + "/" if version == 2 else f"{resources.resolve()}/"
    return [str(driver), str(library), str(version), token, location, *map(str, rest)], {}


@contextlib.contextmanager
def _wine_server_folder(env: dict, own: bool):
    """With ``own``: wine keeps its server's folder (``wine-XXXXXX/server-*/lock``, which outlives
    the server) in a temporary folder of this replay's (``env["TMPDIR"]``), the server is stopped
    after the replay and the folder removed; without, ``env`` is left as it is."""
    if not own:
        yield
        return
    folder = tempfile.mkdtemp(prefix="quadfmi-wine-")
    env["TMPDIR"] = folder
    try:
        yield
    finally:
        try:
            subprocess.run([shutil.which("wineserver") or "wineserver", "-k"], env=env, capture_output=True,
                           timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            pass                # no wineserver to stop: nothing of it to wait for
        shutil.rmtree(folder, ignore_errors=True)


def replay(folder: Path | str, platform: str, work_dir: Path | str, wine_prefix: Path | str | None = None,
           env: dict | None = None, timeout: float = 600.0) -> Path:
    """Step the ``platform`` binary of the FMU in a cross-check ``folder`` with its recorded inputs.

    Parameters
    ----------
    folder : path
        A folder written by :func:`record` (or one of the same layout).
    platform : {"linux64", "win64"}
        The binary to step; win64 runs under ``wine`` with ``WINEDEBUG=-all``.
    work_dir : path
        Where the driver is built and the FMU unpacked (``<work_dir>/drivers``, a temporary folder).
    wine_prefix : path, optional
        The ``WINEPREFIX`` for win64 (created by the first run, about 5 s); default wine's own.
    env : dict, optional
        More environment variables for the driver. Wine keeps its server's folder in ``TMPDIR``:
        without one here, win64 runs with a ``TMPDIR`` of its own, removed afterwards (its
        wine server stopped), so nothing is left in the caller's.

    Returns
    -------
    Path
        ``<folder>/<Model>_out_<platform>.csv``: the driver's outputs, the columns of ``_ref.csv``.
    """
    folder, work_dir = Path(folder), Path(work_dir)
    fmu = next(folder.glob("*.fmu"), None)
    if fmu is None:
        raise FileNotFoundError(f"{folder}: no FMU")
    md = read_model_description(str(fmu))
    model = md.coSimulation.modelIdentifier
    version = int(md.fmiVersion[0])
    _, _, fmi2_dir, fmi3_dir, suffix = DRIVER_PLATFORMS[platform]
    member = f"binaries/{fmi2_dir if version == 2 else fmi3_dir}/{model}{suffix}"
    driver = build_driver(platform, work_dir)
    in_csv = folder / f"{model}_in.csv"
    inputs = read_csv(in_csv)[0][1:] if in_csv.exists() else []
    outputs = read_csv(folder / f"{model}_ref.csv")[0][1:]
    out_csv = folder / f"{model}_out_{platform}.csv"
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        unpacked = Path(tmp) / "fmu"
        with zipfile.ZipFile(fmu) as zf:
            if member not in zf.namelist():
                raise FileNotFoundError(f"{fmu}: no {platform} binary ({member})")
            zf.extractall(unpacked)
        (unpacked / "resources").mkdir(exist_ok=True)
        plan = Path(tmp) / "plan.txt"
        _write_plan(plan, md, folder, model, inputs, outputs)
        if not in_csv.exists():
            in_csv = Path(tmp) / "no_inputs.csv"
            in_csv.write_text("time\n")
        token = md.guid if version == 2 else md.instantiationToken
        files = [unpacked / member, unpacked / "resources", plan, in_csv, out_csv]
        cmd, extra = _command(platform, driver, version, token, files, wine_prefix)
        given = env or {}
        env = {**os.environ, **extra, **given}
        with _wine_server_folder(env, platform == "win64" and "TMPDIR" not in given):
            res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
        if res.returncode != 0:
            tail = "\n".join(res.stderr.strip().splitlines()[-5:])
            raise RuntimeError(f"{model} ({platform}): the cross-check driver failed ({res.returncode}): {tail}")
    return out_csv


def compare(a: Path | str, b: Path | str) -> dict[str, float]:
    """Largest absolute difference per column of two cross-check CSV files (0.0: bitwise equal).

    The files must have the same header and the same number of rows.
    """
    header_a, data_a = read_csv(a)
    header_b, data_b = read_csv(b)
    if header_a != header_b or data_a.shape != data_b.shape:
        raise ValueError(f"{a} and {b} differ in their columns or rows "
                         f"({len(header_a)}x{len(data_a)} against {len(header_b)}x{len(data_b)})")
    # equal values differ by 0, infinities too (a supervisor that watches no one reports +inf)
    with np.errstate(invalid="ignore"):
        diff = np.where(data_a == data_b, 0.0, np.abs(data_a - data_b))
    return {name: float(np.max(diff[:, j])) for j, name in enumerate(header_a)}
