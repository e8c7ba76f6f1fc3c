"""Build ``QuadPlant.fmu`` from ``fmu_src/`` with CMake.

The plant model (``plant_model.cpp`` over ``quad_model.cpp``, eq. 1-5) and the shared FMI 2.0
layer are compiled out of source in ``<out>/cmake/QuadPlant`` (``<out>`` being the parent of the
FMU folder, ``build`` by default) by :func:`quadfmi.fmu.native_build.cmake_build`, then packed with
``modelDescription.xml`` and ``sources/``. The FMU is rebuilt only when a source, the FMI
headers or the build settings changed (see :mod:`quadfmi.fmu.build`).

Public functions:

``build_plant_fmu(fmu_dir, force=False, verbose=False, fmi_version=2, work_dir=None, platforms=None) -> Path``
    the FMU ``fmu_dir/QuadPlant.fmu`` (FMI 2.0 or 3.0, the same binary);
``build_plant_library(build_dir, sanitize=False, driver_source=None, verbose=False, platform="linux64") -> Path``
    only the shared library (and optionally the benchmark driver), e.g. for a sanitizer build;
``plant_sources() -> list[Path]``
    the files packed into ``sources/``.
"""

from __future__ import annotations

import os
import sys
import time
import zipfile
from pathlib import Path

from quadfmi.fmu.build_cache import inputs_digest, is_up_to_date, record_build, report_built
from quadfmi.fmu.native_build import (LAYER_FILES, MODEL_DESCRIPTIONS, PLATFORMS, SOURCE_DIR, SOURCES_REBUILD,
                                      add_to_zip, built_library, cmake_build, eigen_prefix, fmi_headers_dir,
                                      for_platforms, locked, native_constant, platform_build_dir,
                                      resolve_platforms)

FMU_NAME = "QuadPlant.fmu"
MODEL_IDENTIFIER = "QuadPlant"
SOURCE_FILES = LAYER_FILES + ("quad_model.hpp", "quad_model.cpp", "plant_model.cpp", "quad_variables.hpp")
SOURCES_README = """\
QuadPlant: sources of the FMU binary (FMI 2.0 and 3.0, Co-Simulation and Model Exchange: the
library exports both standards' entry points, fmi2_layer.cpp and fmi3_layer.cpp).

Rebuild for another platform with CMake >= 3.16, a C++17 compiler and Eigen 3.4:

    cmake -S sources -B build -DCMAKE_BUILD_TYPE=Release \\
          -DFMI2_INCLUDE_DIR=<folder with fmi2Functions.h and fmi3Functions.h> \\
          -DCMAKE_PREFIX_PATH=<Eigen3 prefix>
    cmake --build build
""" + SOURCES_REBUILD.format(model=MODEL_IDENTIFIER)


def plant_sources() -> list[Path]:
    """The source files packed into the FMU's ``sources/`` folder."""
    return [SOURCE_DIR / name for name in SOURCE_FILES]


def build_plant_library(build_dir: Path | str, sanitize: bool = False,
                        driver_source: Path | str | None = None, state_machine_test: bool = False,
                        verbose: bool = False, platform: str = "linux64") -> Path:
    """Configure and compile the plant with CMake in ``build_dir``; return the library's path
    (``.so``, or ``.dll`` for ``platform="win64"``).

    ``sanitize`` builds with AddressSanitizer + UndefinedBehaviorSanitizer (dynamic runtime,
    RelWithDebInfo); ``driver_source`` also builds that C++ file as the executable
    ``build_dir/quadplant_driver``; ``state_machine_test`` also builds
    ``build_dir/fmi2_state_machine_test_QuadPlant`` from ``fmu_src/test/``.
    """
    build_dir = cmake_build(build_dir, sanitize=sanitize, driver_source=driver_source,
                            state_machine_test=state_machine_test, verbose=verbose, platform=platform)
    return built_library(build_dir, MODEL_IDENTIFIER, platform)


def build_plant_fmu(fmu_dir: Path | str, force: bool = False, verbose: bool = False,
                    fmi_version: int = 2, work_dir: Path | str | None = None,
                    platforms=None) -> Path:
    """Build ``fmu_dir/QuadPlant.fmu`` when its inputs changed (or ``force``); return its path.

    Parameters
    ----------
    fmu_dir : path
        Output folder of the FMU.
    force, verbose : bool
        Rebuild even when the recorded input digests match; print the build commands and their
        output (a rebuilt FMU is one line on stderr either way, :func:`report_built`).
    fmi_version : {2, 3}
        The FMU's standard: ``modelDescription.xml`` or ``modelDescription3.xml`` with the same
        libraries (under ``binaries/linux64``, ``win64`` or ``x86_64-linux``, ``x86_64-windows``).
    work_dir : path, optional
        The folder of the CMake builds (``<work_dir>/cmake/QuadPlant``, ``QuadPlant-win64``);
        default the parent of ``fmu_dir``. FMUs of both versions built with the same ``work_dir``
        share one compile.
    platforms : str or sequence of str, optional
        The binaries the FMU carries (:func:`quadfmi.fmu.native_build.resolve_platforms`; default
        every platform whose compiler is installed).
    """
    if fmi_version not in MODEL_DESCRIPTIONS:
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    description = MODEL_DESCRIPTIONS[fmi_version]
    platforms = resolve_platforms(platforms, verbose=verbose)
    fmu_dir = Path(fmu_dir)
    fmu_dir.mkdir(parents=True, exist_ok=True)
    target = fmu_dir / FMU_NAME
    headers = fmi_headers_dir()
    prefix = eigen_prefix()
    inputs = plant_sources() + [SOURCE_DIR / description] + sorted(headers.glob("fmi[23]*.h"))
    settings = f"QuadPlant;fmi{fmi_version};{','.join(platforms)};eigen={prefix};python={sys.version_info[:2]}"
    digest = inputs_digest(inputs, settings)
    out_root = Path(work_dir).resolve() if work_dir is not None else fmu_dir.resolve().parent
    with locked(out_root / ".stamps" / "QuadPlant.lock"):
        if not force and is_up_to_date(target, digest):
            return target
        started = time.monotonic()
        libraries = for_platforms(platforms, lambda platform: build_plant_library(
            platform_build_dir(out_root / "cmake" / MODEL_IDENTIFIER, platform), verbose=verbose, platform=platform))
        tmp = target.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(tmp, "w") as zf:
            add_to_zip(zf, "modelDescription.xml", (SOURCE_DIR / description).read_bytes())
            for platform, lib in libraries.items():
                add_to_zip(zf, PLATFORMS[platform].binary(fmi_version, MODEL_IDENTIFIER), lib.read_bytes(),
                           executable=True)
            for src in plant_sources():
                add_to_zip(zf, f"sources/{src.name}", src.read_bytes())
            add_to_zip(zf, "sources/README.txt", SOURCES_README.encode())
            add_to_zip(zf, "documentation/index.html", _documentation().encode())
        os.replace(tmp, target)
        record_build(target, digest)
    report_built(target, started)
    return target


def _documentation() -> str:
    return ("<html><body><h1>QuadPlant</h1><p>Rigid-body quadrotor of Arogeti and Ailon, eq. (3)-(5), "
            "NED frame (z down), thrust Ub along -z_b. Co-Simulation integrates with classic RK4 over "
            "equal substeps no longer than the parameter max_substep that divide each communication step "
            f"(at most {native_constant('kMaxSubstepsPerStep')} substeps per step); "
            "Model Exchange exposes the derivatives. See docs/plant.md in the quadfmi repository for the variables.</p>"
            "</body></html>\n")
