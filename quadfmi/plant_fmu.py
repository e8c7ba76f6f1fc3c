"""Build ``QuadPlant.fmu`` from ``fmu_src/`` with CMake.

The C++ sources are compiled out of source in ``<out>/cmake/QuadPlant`` (``<out>`` being the
parent of the FMU folder, ``build`` by default), against the FMI 2.0 headers of the installed
fmpy package and Eigen 3.4 from the ``cmeel-eigen`` wheel (or a system Eigen3), then packed with
``modelDescription.xml`` and ``sources/``. The FMU is rebuilt only when a source, the FMI headers
or the build settings changed (see :mod:`quadfmi.build`).

Public functions:

``build_plant_fmu(fmu_dir, force=False, verbose=False) -> Path``
    the FMU ``fmu_dir/QuadPlant.fmu``;
``build_plant_library(build_dir, sanitize=False, driver_source=None, verbose=False) -> Path``
    only the shared library (and optionally the benchmark driver), e.g. for a sanitizer build;
``plant_sources() -> list[Path]``
    the files packed into ``sources/``.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
import zipfile
from contextlib import contextmanager
from pathlib import Path

from quadfmi.build_cache import PROJECT_DIR, inputs_digest, is_up_to_date, record_build

FMU_NAME = "QuadPlant.fmu"
MODEL_IDENTIFIER = "QuadPlant"
SOURCE_DIR = PROJECT_DIR / "fmu_src"
SOURCE_FILES = ("CMakeLists.txt", "quad_model.hpp", "quad_model.cpp", "fmi2_quadplant.cpp",
                "quad_variables.hpp")
SOURCES_README = """\
QuadPlant: sources of the FMU binary (FMI 2.0, Co-Simulation and Model Exchange).

Rebuild for another platform with CMake >= 3.16, a C++17 compiler and Eigen 3.4:

    cmake -S sources -B build -DCMAKE_BUILD_TYPE=Release \\
          -DFMI2_INCLUDE_DIR=<folder with fmi2Functions.h> -DCMAKE_PREFIX_PATH=<Eigen3 prefix>
    cmake --build build

and place the library (QuadPlant.so / .dylib / .dll) under binaries/<platform>/.
The FMI 2.0 headers are the standard ones (also shipped in fmpy's c-code/ folder).
"""


class PlantBuildError(RuntimeError):
    """CMake configuration or compilation of the plant failed (the message holds the log tail)."""


def plant_sources() -> list[Path]:
    """The source files packed into the FMU's ``sources/`` folder."""
    return [SOURCE_DIR / name for name in SOURCE_FILES]


def fmi_headers_dir() -> Path:
    """The ``c-code`` folder of the installed fmpy package (FMI 2.0 headers)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise PlantBuildError(f"fmi2Functions.h not found in {path}")
    return path


def eigen_prefix() -> str | None:
    """The CMake prefix of the ``cmeel-eigen`` wheel, or None (then a system Eigen3 is used)."""
    try:
        out = subprocess.run([sys.executable, "-m", "cmeel", "cmake"], capture_output=True,
                             text=True, check=True).stdout.strip().splitlines()
    except (OSError, subprocess.CalledProcessError):
        return None
    prefix = out[-1].strip() if out else ""
    return prefix if prefix and Path(prefix).is_dir() else None


def _cmake() -> str:
    exe = shutil.which("cmake")
    if exe is None:
        raise PlantBuildError("cmake not found (pip install cmake)")
    return exe


def _run(cmd: list[str], verbose: bool) -> None:
    if verbose:
        print("+", " ".join(cmd), flush=True)
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).splitlines()[-40:])
        raise PlantBuildError(f"command failed ({res.returncode}): {' '.join(cmd)}\n{tail}")
    if verbose and res.stdout.strip():
        print(res.stdout.rstrip())


@contextmanager
def _locked(lock_file: Path):
    """Serialise builds into the same folder (several pytest runs may share a work tree)."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build_plant_library(build_dir: Path | str, sanitize: bool = False,
                        driver_source: Path | str | None = None, state_machine_test: bool = False,
                        verbose: bool = False) -> Path:
    """Configure and compile the plant with CMake in ``build_dir``; return the ``.so`` path.

    ``sanitize`` builds with AddressSanitizer + UndefinedBehaviorSanitizer (dynamic runtime,
    RelWithDebInfo); ``driver_source`` also builds that C++ file as the executable
    ``build_dir/quadplant_driver``; ``state_machine_test`` also builds
    ``build_dir/fmi2_state_machine_test`` from ``fmu_src/test/``.
    """
    build_dir = Path(build_dir).resolve()
    build_dir.mkdir(parents=True, exist_ok=True)
    build_type = "RelWithDebInfo" if sanitize else "Release"
    cmd = [_cmake(), "-S", str(SOURCE_DIR), "-B", str(build_dir), f"-DCMAKE_BUILD_TYPE={build_type}",
           f"-DFMI2_INCLUDE_DIR={fmi_headers_dir()}",
           f"-DQUADPLANT_SANITIZE={'ON' if sanitize else 'OFF'}",
           f"-DQUADPLANT_STATE_MACHINE_TEST={'ON' if state_machine_test else 'OFF'}"]
    if shutil.which("ninja") and not (build_dir / "CMakeCache.txt").exists():
        cmd += ["-G", "Ninja"]
    prefix = eigen_prefix()
    if prefix:
        cmd.append(f"-DCMAKE_PREFIX_PATH={prefix}")
    if driver_source is not None:
        cmd += ["-DQUADPLANT_DRIVER=ON", f"-DQUADPLANT_DRIVER_SOURCE={Path(driver_source).resolve()}"]
    else:
        cmd.append("-DQUADPLANT_DRIVER=OFF")
    _run(cmd, verbose)
    _run([_cmake(), "--build", str(build_dir), "--parallel", str(os.cpu_count() or 2)], verbose)
    lib = build_dir / f"{MODEL_IDENTIFIER}.so"
    if not lib.exists():
        raise PlantBuildError(f"the build did not produce {lib}")
    return lib


def _add(zf: zipfile.ZipFile, arcname: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(arcname, date_time=(2020, 1, 1, 0, 0, 0))  # reproducible archive
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o755 if executable else 0o644) << 16
    zf.writestr(info, data)


def build_plant_fmu(fmu_dir: Path | str, force: bool = False, verbose: bool = False) -> Path:
    """Build ``fmu_dir/QuadPlant.fmu`` when its inputs changed (or ``force``); return its path."""
    fmu_dir = Path(fmu_dir)
    fmu_dir.mkdir(parents=True, exist_ok=True)
    target = fmu_dir / FMU_NAME
    headers = fmi_headers_dir()
    prefix = eigen_prefix()
    inputs = plant_sources() + [SOURCE_DIR / "modelDescription.xml"] + sorted(headers.glob("fmi2*.h"))
    settings = f"QuadPlant;linux64;eigen={prefix};python={sys.version_info[:2]}"
    digest = inputs_digest(inputs, settings)
    out_root = fmu_dir.resolve().parent
    with _locked(out_root / ".stamps" / "QuadPlant.lock"):
        if not force and is_up_to_date(target, digest):
            if verbose:
                print(f"{FMU_NAME}: up to date")
            return target
        if verbose:
            print(f"{FMU_NAME}: building")
        lib = build_plant_library(out_root / "cmake" / MODEL_IDENTIFIER, verbose=verbose)
        tmp = target.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(tmp, "w") as zf:
            _add(zf, "modelDescription.xml", (SOURCE_DIR / "modelDescription.xml").read_bytes())
            _add(zf, f"binaries/linux64/{MODEL_IDENTIFIER}.so", lib.read_bytes(), executable=True)
            for src in plant_sources():
                _add(zf, f"sources/{src.name}", src.read_bytes())
            _add(zf, "sources/README.txt", SOURCES_README.encode())
            _add(zf, "documentation/index.html", _documentation().encode())
        os.replace(tmp, target)
        record_build(target, digest)
    return target


def _documentation() -> str:
    return ("<html><body><h1>QuadPlant</h1><p>Rigid-body quadrotor of Arogeti and Ailon, eq. (3)-(5), "
            "NED frame (z down), thrust Ub along -z_b. Co-Simulation integrates with classic RK4 over "
            "equal substeps no longer than the parameter max_substep that divide each communication step; "
            "Model Exchange exposes the derivatives. See the quadfmi README for the variables.</p>"
            "</body></html>\n")
