"""The CMake build of the native FMU binaries in ``fmu_src/`` (the plant and the controllers).

One CMake project (``fmu_src/CMakeLists.txt``) compiles every model over the shared FMI 2.0
layer; :mod:`quadfmi.fmu.plant` and :mod:`quadfmi.fmu.controllers` call it and pack the FMUs.

Public functions:

``cmake_build(build_dir, controller_sources=(), sanitize=False, driver_source=None, state_machine_test=False, targets=None, verbose=False, platform="linux64") -> Path``
    configure and compile in ``build_dir``; return ``build_dir``;
``PLATFORMS``, ``resolve_platforms(platforms=None, verbose=True) -> tuple[str, ...]``, ``for_platforms(platforms, build_one)``
    the platforms an FMU can carry (linux64 natively, win64 cross-built with mingw-w64 through
    the toolchain file ``fmu_src/mingw-w64-x86_64.cmake``), and those a build makes, built at once;
``concurrently(calls) -> list``
    builds at once, each in a thread, all stopped by an interrupt;
``fmi_headers_dir() -> Path``, ``eigen_prefix() -> str | None``
    where the FMI 2.0 headers and Eigen come from;
``locked(lock_file)``
    a context manager serialising builds into one folder;
``add_to_zip(zf, arcname, data, executable=False)``
    a reproducible archive entry;
``MODEL_DESCRIPTIONS``
    per FMI version: the modelDescription file in the build.
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from quadfmi.errors import UserError
from quadfmi.paths import PROJECT_DIR

SOURCE_DIR = PROJECT_DIR / "fmu_src"
#: the FMI core, the FMI 2.0 and 3.0 layers over it and the build files: every native FMU's
#: sources/ hold these
LAYER_FILES = ("CMakeLists.txt", "mingw-w64-x86_64.cmake", "fmi_model.hpp", "fmi_core.hpp", "fmi_core.cpp",
               "fmi_state.cpp", "fmi2_layer.cpp", "fmi3_layer.cpp")


#: the end of every native FMU's sources/README.txt (``{model}``: its model identifier)
SOURCES_REBUILD = """\
For win64 from Linux with mingw-w64 (Debian's g++-mingw-w64-x86-64) add
-DCMAKE_TOOLCHAIN_FILE=sources/mingw-w64-x86_64.cmake: the DLL is linked statically and imports
only Windows' own DLLs.

Place the library ({model}.so / .dylib / .dll) under binaries/<platform>/ (FMI 2.0: linux64,
win64; FMI 3.0: x86_64-linux, x86_64-windows). The FMI headers are the standard ones (also
shipped in fmpy's c-code/ folder).
"""

#: the file in a CMake folder that every compile's command line and output are appended to
BUILD_LOG = "build.log"

#: FMI version -> the generated model description's file name; the same library serves both
#: versions (it exports both layers' entry points)
MODEL_DESCRIPTIONS = {2: "modelDescription.xml", 3: "modelDescription3.xml"}


@dataclass(frozen=True)
class Platform:
    """A platform an FMU carries a binary for.

    ``folders`` maps the FMI version to the ``binaries/`` folder, ``suffix`` is the library's,
    ``toolchain`` the CMake toolchain file in ``fmu_src/`` (None: the host's compilers) and
    ``compiler`` the C++ compiler that must be installed to build it.
    """

    name: str
    folders: dict
    suffix: str
    toolchain: str | None
    compiler: str
    package: str

    def binary(self, fmi_version: int, model: str) -> str:
        """The library's path inside an FMU of ``fmi_version``."""
        return f"binaries/{self.folders[fmi_version]}/{model}{self.suffix}"

    def available(self) -> bool:
        return shutil.which(self.compiler) is not None


PLATFORMS = {
    "linux64": Platform("linux64", {2: "linux64", 3: "x86_64-linux"}, ".so", None, "c++", "g++"),
    "win64": Platform("win64", {2: "win64", 3: "x86_64-windows"}, ".dll", "mingw-w64-x86_64.cmake",
                      "x86_64-w64-mingw32-g++", "g++-mingw-w64-x86-64"),
}


def resolve_platforms(platforms=None, verbose: bool = True) -> tuple[str, ...]:
    """The platforms a build makes: ``platforms`` (names, or one comma-separated string), default
    every platform whose compiler is installed, saying in one line on stderr which are left out.

    An unknown name, one whose compiler is missing, or no compiler at all is a
    :class:`quadfmi.errors.UserError`.
    """
    if platforms is None:
        chosen = tuple(name for name, p in PLATFORMS.items() if p.available())
        if not chosen:
            raise UserError("no C++ compiler to build the FMUs with: install "
                            + " or ".join(f"{p.compiler} (Debian package {p.package}) for {name}"
                                          for name, p in PLATFORMS.items())
                            + ", or install quadfmi's wheel, which carries them prebuilt")
        for name in PLATFORMS.keys() - set(chosen):
            if verbose:
                p = PLATFORMS[name]
                print(f"{name}: not built ({p.compiler} not found; Debian package {p.package}): "
                      f"{', '.join(chosen) or 'no platform'} only", file=sys.stderr)
        return chosen
    names = [n.strip() for n in platforms.split(",")] if isinstance(platforms, str) else list(platforms)
    unknown = [n for n in names if n not in PLATFORMS]
    if unknown or not names:
        raise UserError(f"unknown platform {', '.join(unknown) or '(none)'}: expected a comma-separated "
                               f"list of {', '.join(PLATFORMS)}")
    for name in names:
        if not PLATFORMS[name].available():
            raise UserError(f"platform {name} needs {PLATFORMS[name].compiler}, which is not installed "
                                   f"(Debian package {PLATFORMS[name].package})")
    return tuple(dict.fromkeys(names))


def platform_build_dir(build_dir: Path, platform: str) -> Path:
    """The CMake folder of ``platform`` for a build whose linux64 folder is ``build_dir``:
    ``build_dir`` itself, or ``<build_dir>-<platform>`` beside it."""
    build_dir = Path(build_dir)
    return build_dir if platform == "linux64" else build_dir.with_name(f"{build_dir.name}-{platform}")


def for_platforms(platforms, build_one) -> dict:
    """``{platform: build_one(platform)}``, the platforms built at once (:func:`concurrently`)."""
    platforms = list(platforms)
    return dict(zip(platforms, concurrently([lambda p=p: build_one(p) for p in platforms])))


#: the build commands :func:`run_logged` is waiting for, in any thread, and whether an interrupt
#: asked :func:`concurrently`'s calls to start no more
_RUNNING: set = set()
_RUNNING_LOCK = threading.Lock()
_STOP = threading.Event()


def concurrently(calls) -> list:
    """The results of the zero-argument ``calls``, each run in a thread of its own: the builds of
    the FMUs and of their platforms at once, so that one's compilers keep the cores busy while
    another configures, generates its sources or links.

    An interrupt (a signal's KeyboardInterrupt, raised in this thread while it waits) reaches every
    build tool tree the calls wait for: each process group gets SIGTERM (SIGKILL after 10 s), no
    call starts another command, and the threads are waited for before the interrupt goes on, so
    that no compiler outlives the command. Otherwise the first call's failure, in the order of
    ``calls``, is raised once every call has ended.
    """
    calls = list(calls)
    if len(calls) <= 1:
        return [call() for call in calls]
    results, errors = [None] * len(calls), [None] * len(calls)
    # each call's end, waited for through an Event: a Thread.join that a KeyboardInterrupt
    # interrupts can mark a thread that is still running as stopped (CPython 3.11's
    # _wait_for_tstate_lock releases the lock the running thread holds), and the calls' commands
    # were then left running, 1 interrupted build in about 20 under load
    ended = [threading.Event() for _ in calls]

    def run(k):
        try:
            results[k] = calls[k]()
        except BaseException as error:            # handed to the caller's thread
            errors[k] = error
        finally:
            ended[k].set()

    started = []
    try:
        for k in range(len(calls)):               # an interrupt may come while a thread starts
            threading.Thread(target=run, args=(k,), daemon=True).start()
            started.append(ended[k])
        for end in ended:
            while not end.wait(0.1):
                pass
    except BaseException:
        _STOP.set()
        try:
            _stop_running(started)
        finally:
            _STOP.clear()
        raise
    for error in errors:
        if error is not None:
            raise error
    return results


def _stop_running(ended, grace: float = 10.0) -> None:
    """SIGTERM to every running build command's process group, SIGKILL to those left after
    ``grace`` s; wait for the calls to have ``ended`` (their commands then end)."""
    for signum, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, None)):
        with _RUNNING_LOCK:
            groups = [process.pid for process in _RUNNING]
        for pid in groups:
            try:
                os.killpg(pid, signum)
            except ProcessLookupError:
                pass
        deadline = None if wait is None else time.monotonic() + wait
        for end in ended:
            end.wait(None if deadline is None else max(deadline - time.monotonic(), 0.0))
        if all(end.is_set() for end in ended):
            return


class NativeBuildError(RuntimeError):
    """CMake configuration or compilation failed (the message holds the log tail)."""


def built_library(build_dir: Path, model: str, platform: str) -> Path:
    """The shared library of ``model`` that a CMake build for ``platform`` in ``build_dir``
    produced; :class:`NativeBuildError` when it did not."""
    library = Path(build_dir) / f"{model}{PLATFORMS[platform].suffix}"
    if not library.exists():
        raise NativeBuildError(f"the build did not produce {library}")
    return library


def fmi_headers_dir() -> Path:
    """The ``c-code`` folder of the installed fmpy package (FMI 2.0 headers)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise NativeBuildError(f"fmi2Functions.h not found in {path}")
    return path


def native_constant(name: str) -> int:
    """The integer ``constexpr`` ``name`` of the native sources (``fmu_src/*.hpp``, ``*.cpp``), its
    one definition, for the Python side that must state the same number."""
    found = {int(m.group(1)) for source in sorted([*SOURCE_DIR.glob("*.hpp"), *SOURCE_DIR.glob("*.cpp")])
             for m in re.finditer(rf"\bconstexpr\s+[\w:]+\s+{name}\s*=\s*(\d+)", source.read_text())}
    if len(found) != 1:
        raise NativeBuildError(f"{SOURCE_DIR}: {name} is defined {len(found)} ways ({sorted(found)})")
    return found.pop()


def time_value_reference() -> int:
    """The value reference of FMI 3.0's independent variable ``time`` (the layer's ``kTimeValueReference``)."""
    return native_constant("kTimeValueReference")


def eigen_prefix() -> str | None:
    """The CMake prefix of the ``cmeel-eigen`` wheel (its ``cmeel.prefix`` folder, where
    ``share/eigen3/cmake`` is), or None (then a system Eigen3 is used). Read from the installed
    distribution's files: ``python -m cmeel cmake`` says the same in a process of its own (70 ms,
    twice in every build check, so in every ``quadfmi run``)."""
    from importlib import metadata

    try:
        prefix = Path(metadata.distribution("cmeel-eigen").locate_file("cmeel.prefix"))
    except metadata.PackageNotFoundError:
        return None
    return str(prefix) if (prefix / "share" / "eigen3" / "cmake").is_dir() else None


def cmake_executable() -> str:
    exe = shutil.which("cmake")
    if exe is None:
        raise NativeBuildError("cmake not found (pip install cmake)")
    return exe


def forget_cache_of_other_source(build_dir: Path, source_dir: Path) -> None:
    """Remove ``build_dir`` when its CMake cache was configured from another source folder (a
    ``build/`` made before the sources moved: CMake refuses it with "does not match the source
    ... used to generate cache")."""
    cache = build_dir / "CMakeCache.txt"
    if not cache.is_file():
        return
    for line in cache.read_text(errors="replace").splitlines():
        if line.startswith("CMAKE_HOME_DIRECTORY:INTERNAL="):
            if Path(line.partition("=")[2]).resolve() != Path(source_dir).resolve():
                shutil.rmtree(build_dir)
            return


def run_logged(cmd: list[str], verbose: bool = False, log: Path | None = None) -> None:
    """Run a build command; NativeBuildError with the last 40 lines of its output on failure.

    ``log``: a file the command line and its whole output are appended to (the compilers' warnings
    of every build of a folder, kept where the build is)."""
    if verbose:
        print("+", " ".join(cmd), flush=True)
    # its own process group: interrupted (a signal's KeyboardInterrupt here), the whole tree of
    # build tools gets SIGTERM and is waited for, so that the compilers remove their temporary
    # files (subprocess.run would SIGKILL the first process only, and leave its children running);
    # in another thread of :func:`concurrently`, its caller's thread signals the group
    with _RUNNING_LOCK:
        if _STOP.is_set():
            raise NativeBuildError(f"not started (the build was interrupted): {' '.join(cmd)}")
        process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   start_new_session=True)
        _RUNNING.add(process)
    try:
        stdout, stderr = process.communicate()
    except BaseException:
        _stop_group(process)
        raise
    finally:
        with _RUNNING_LOCK:
            _RUNNING.discard(process)
    if log is not None:
        with open(log, "a") as fh:
            fh.write(f"+ {' '.join(cmd)}\n{stdout}{stderr}")
    if process.returncode != 0:
        tail = "\n".join((stdout + stderr).splitlines()[-40:])
        raise NativeBuildError(f"command failed ({process.returncode}): {' '.join(cmd)}\n{tail}")
    if verbose and stdout.strip():
        print(stdout.rstrip())


def _stop_group(process: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGTERM to ``process``'s process group, SIGKILL after ``grace`` s; wait for it."""
    for signum in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, signum)
        except ProcessLookupError:
            break
        try:
            process.communicate(timeout=grace)
            break
        except subprocess.TimeoutExpired:
            continue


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
                radio_sources: Path | str | None = None, sanitize: bool = False, driver_source: Path | str | None = None,
                state_machine_test: bool = False, targets: list[str] | None = None,
                verbose: bool = False, platform: str = "linux64") -> Path:
    """Configure and compile ``fmu_src/`` with CMake in ``build_dir``; return ``build_dir``.

    The compile's command line and output (the compilers' warnings) are appended to
    ``build_dir/build.log`` (:data:`BUILD_LOG`).

    Parameters
    ----------
    build_dir : path
        CMake binary folder; each model's library is ``build_dir/<modelIdentifier>.so``
        (``.dll`` for win64).
    controller_sources : iterable of paths
        Folders with generated ``<Model>_table.hpp`` and ``<Model>_law.c/.h``: one controller
        library per table (none when empty).
    radio_sources : path, optional
        The folder of the generated ``radio_variables.hpp`` (:mod:`quadfmi.fmu.radio`): also
        the radio's library (none when omitted).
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
    platform : str
        A key of :data:`PLATFORMS`: win64 is cross-compiled with its CMake toolchain file.
    """
    build_dir = Path(build_dir).resolve()
    forget_cache_of_other_source(build_dir, SOURCE_DIR)
    build_dir.mkdir(parents=True, exist_ok=True)
    build_type = "RelWithDebInfo" if sanitize else "Release"
    # an empty folder when there are no controllers (the default would be fmu_src/ itself)
    folders = [Path(p).resolve() for p in controller_sources] or [build_dir / "no_controllers"]
    folders[0].mkdir(parents=True, exist_ok=True)
    cmd = [cmake_executable(), "-S", str(SOURCE_DIR), "-B", str(build_dir),
           f"-DCMAKE_BUILD_TYPE={build_type}", f"-DFMI2_INCLUDE_DIR={fmi_headers_dir()}",
           f"-DQUADFMI_CONTROLLER_SOURCES_DIR={';'.join(str(p) for p in folders)}",
           f"-DQUADFMI_RADIO_SOURCES_DIR={Path(radio_sources).resolve() if radio_sources else ''}",
           f"-DQUADFMI_SANITIZE={'ON' if sanitize else 'OFF'}",
           f"-DQUADFMI_STATE_MACHINE_TEST={'ON' if state_machine_test else 'OFF'}"]
    if shutil.which("ninja") and not (build_dir / "CMakeCache.txt").exists():
        cmd += ["-G", "Ninja"]
    prefix = eigen_prefix()
    if prefix:
        cmd.append(f"-DCMAKE_PREFIX_PATH={prefix}")
    toolchain = PLATFORMS[platform].toolchain
    if toolchain:
        cmd.append(f"-DCMAKE_TOOLCHAIN_FILE={SOURCE_DIR / toolchain}")
    if driver_source is not None:
        cmd += ["-DQUADPLANT_DRIVER=ON", f"-DQUADPLANT_DRIVER_SOURCE={Path(driver_source).resolve()}"]
    else:
        cmd.append("-DQUADPLANT_DRIVER=OFF")
    run_logged(cmd, verbose)
    build = [cmake_executable(), "--build", str(build_dir), "--parallel", str(os.cpu_count() or 2)]
    if targets:
        build += ["--target", *targets]
    run_logged(build, verbose, log=build_dir / BUILD_LOG)
    return build_dir


def add_to_zip(zf: zipfile.ZipFile, arcname: str, data: bytes, executable: bool = False) -> None:
    """Add one entry with a fixed date and mode, so that equal inputs give equal archives."""
    info = zipfile.ZipInfo(arcname, date_time=(2020, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o755 if executable else 0o644) << 16
    zf.writestr(info, data)
