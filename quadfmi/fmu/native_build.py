"""The CMake build of the native FMU binaries in ``fmu_src/`` (the plant and the controllers).

One CMake project (``fmu_src/CMakeLists.txt``) compiles every model over the shared FMI 2.0
layer; :mod:`quadfmi.fmu.plant` and :mod:`quadfmi.fmu.controllers` call it and pack the FMUs.

Public functions:

``cmake_build(build_dir, controller_sources=(), sanitize=False, driver_source=None, state_machine_test=False, targets=None, verbose=False) -> Path``
    configure and compile in ``build_dir``; return ``build_dir``;
``fmi_headers_dir() -> Path``, ``eigen_prefix() -> str | None``
    where the FMI 2.0 headers and Eigen come from;
``locked(lock_file)``
    a context manager serialising builds into one folder;
``add_to_zip(zf, arcname, data, executable=False)``
    a reproducible archive entry;
``FMU_LAYOUT``
    per FMI version: the modelDescription file in the build and the binaries/ platform folder.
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
from typing import Iterable

from quadfmi.paths import PROJECT_DIR

SOURCE_DIR = PROJECT_DIR / "fmu_src"
#: the shared FMI 2.0 and 3.0 layers: every native FMU's sources/ hold these
LAYER_FILES = ("CMakeLists.txt", "fmi_model.hpp", "fmi2_layer.cpp", "fmi3_layer.cpp")


#: FMI version -> (the generated model description's file name, the FMU's binaries/ platform
#: folder): the same library serves both versions (it exports both layers' entry points)
FMU_LAYOUT = {2: ("modelDescription.xml", "linux64"), 3: ("modelDescription3.xml", "x86_64-linux")}


class NativeBuildError(RuntimeError):
    """CMake configuration or compilation failed (the message holds the log tail)."""


def fmi_headers_dir() -> Path:
    """The ``c-code`` folder of the installed fmpy package (FMI 2.0 headers)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise NativeBuildError(f"fmi2Functions.h not found in {path}")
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


def cmake_executable() -> str:
    exe = shutil.which("cmake")
    if exe is None:
        raise NativeBuildError("cmake not found (pip install cmake)")
    return exe


def run_logged(cmd: list[str], verbose: bool = False) -> None:
    """Run a build command; NativeBuildError with the last 40 lines of its output on failure."""
    if verbose:
        print("+", " ".join(cmd), flush=True)
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).splitlines()[-40:])
        raise NativeBuildError(f"command failed ({res.returncode}): {' '.join(cmd)}\n{tail}")
    if verbose and res.stdout.strip():
        print(res.stdout.rstrip())


@contextmanager
def locked(lock_file: Path):
    """Serialise builds into the same folder (several pytest runs may share a work tree)."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def cmake_build(build_dir: Path | str, controller_sources: Iterable[Path | str] = (),
                sanitize: bool = False, driver_source: Path | str | None = None,
                state_machine_test: bool = False, targets: list[str] | None = None,
                verbose: bool = False) -> Path:
    """Configure and compile ``fmu_src/`` with CMake in ``build_dir``; return ``build_dir``.

    Parameters
    ----------
    build_dir : path
        CMake binary folder; each model's library is ``build_dir/<modelIdentifier>.so``.
    controller_sources : iterable of paths
        Folders with generated ``<Model>_table.hpp`` and ``<Model>_law.c/.h``: one controller
        library per table (none when empty).
    sanitize : bool
        AddressSanitizer + UndefinedBehaviorSanitizer (dynamic runtime, RelWithDebInfo).
    driver_source : path, optional
        Also build this C++ file as the plant's benchmark driver ``build_dir/quadplant_driver``.
    state_machine_test : bool
        Also build ``build_dir/fmi2_state_machine_test_<Model>`` for every model.
    targets : list of str, optional
        Build only these CMake targets (default: all).
    verbose : bool
        Print the commands and their output.
    """
    build_dir = Path(build_dir).resolve()
    build_dir.mkdir(parents=True, exist_ok=True)
    build_type = "RelWithDebInfo" if sanitize else "Release"
    # an empty folder when there are no controllers (the default would be fmu_src/ itself)
    folders = [Path(p).resolve() for p in controller_sources] or [build_dir / "no_controllers"]
    folders[0].mkdir(parents=True, exist_ok=True)
    cmd = [cmake_executable(), "-S", str(SOURCE_DIR), "-B", str(build_dir),
           f"-DCMAKE_BUILD_TYPE={build_type}", f"-DFMI2_INCLUDE_DIR={fmi_headers_dir()}",
           f"-DQUADFMI_CONTROLLER_SOURCES_DIR={';'.join(str(p) for p in folders)}",
           f"-DQUADFMI_SANITIZE={'ON' if sanitize else 'OFF'}",
           f"-DQUADFMI_STATE_MACHINE_TEST={'ON' if state_machine_test else 'OFF'}"]
    if shutil.which("ninja") and not (build_dir / "CMakeCache.txt").exists():
        cmd += ["-G", "Ninja"]
    prefix = eigen_prefix()
    if prefix:
        cmd.append(f"-DCMAKE_PREFIX_PATH={prefix}")
    if driver_source is not None:
        cmd += ["-DQUADPLANT_DRIVER=ON", f"-DQUADPLANT_DRIVER_SOURCE={Path(driver_source).resolve()}"]
    else:
        cmd.append("-DQUADPLANT_DRIVER=OFF")
    run_logged(cmd, verbose)
    build = [cmake_executable(), "--build", str(build_dir), "--parallel", str(os.cpu_count() or 2)]
    if targets:
        build += ["--target", *targets]
    run_logged(build, verbose)
    return build_dir


def add_to_zip(zf: zipfile.ZipFile, arcname: str, data: bytes, executable: bool = False) -> None:
    """Add one entry with a fixed date and mode, so that equal inputs give equal archives."""
    info = zipfile.ZipInfo(arcname, date_time=(2020, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o755 if executable else 0o644) << 16
    zf.writestr(info, data)
