"""Build ``Radio.fmu``: the link that carries each watched neighbour's broadcast to a supervisor.

The model is written by hand in C++ (``fmu_src/radio_model.cpp``, docs/radio.md says why) over
a variable table generated here from the supervisor's neighbour inputs
(:mod:`quadfmi.laws.interfaces`: per slot the plant's position, velocity and acceleration, the
jerk, and the nominal ``a_d`` with its rates), so that the radio carries exactly what a
supervisor reads of a neighbour. The table becomes ``radio_variables.hpp`` and both model
descriptions (:mod:`quadfmi.fmu.codegen`'s writers, with no direct feedthrough declared) in
``<out>/codegen/Radio/``; CMake compiles ``<out>/cmake/Radio`` (``-win64`` beside it).

Public names:

``RADIO``
    the radio's :class:`~quadfmi.laws.interfaces.Interface` (variables; no law, no rules);
``SIGNALS``
    the names carried per slot, in the supervisor's order;
``build_radio_fmu(fmu_dir, force=False, verbose=False, fmi_version=2, work_dir=None, platforms=None) -> Path``
    the FMU ``fmu_dir/Radio.fmu``, rebuilt only when its inputs changed.
"""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

from quadfmi.fmu.build_cache import inputs_digest, is_up_to_date, record_build, report_built
from quadfmi.fmu.codegen import CAUSALITY, c_string, write_generated, guid, model_description, model_description_fmi3
from quadfmi.fmu.native_build import (LAYER_FILES, MODEL_DESCRIPTIONS, PLATFORMS, SOURCE_DIR, SOURCES_REBUILD,
                                      add_to_zip, built_library, cmake_build, fmi_headers_dir, for_platforms,
                                      locked, platform_build_dir, resolve_platforms)
from quadfmi.laws.interfaces import (JERK, K, NEIGHBOUR, NOMINAL, Interface, boolean_output,
                                     integer_parameter, real_input, real_output, real_parameter)

MODEL_IDENTIFIER = "Radio"
FMU_NAME = f"{MODEL_IDENTIFIER}.fmu"
SOURCE_FILES = LAYER_FILES + ("radio_model.cpp",)
GENERATED = "radio_variables.hpp"
#: what the radio carries of each neighbour slot: what the supervisor reads of it
SIGNALS = tuple((name, unit) for name, unit in NEIGHBOUR + JERK + NOMINAL)

#: (variable, the C++ constant of its index among the parameters)
_PARAMETERS = (
    (integer_parameter("latency", 1, "delay of a packet, whole communication steps (1 .. 500)"), "kLatency"),
    (integer_parameter("period", 1, "a packet is broadcast every `period` steps (>= 1)"), "kPeriod"),
    (real_parameter("p_good_bad", 0.0, "1", "Gilbert-Elliott channel: probability per packet of going "
                    "from the good to the bad state"), "kGoodToBad"),
    (real_parameter("p_bad_good", 1.0, "1", "Gilbert-Elliott channel: probability per packet of going "
                    "from the bad to the good state"), "kBadToGood"),
    (real_parameter("loss_good", 0.0, "1", "loss probability of a packet in the good state"), "kLossGood"),
    (real_parameter("loss_bad", 1.0, "1", "loss probability of a packet in the bad state"), "kLossBad"),
    (real_parameter("noise_position", 0.0, "m", "standard deviation of the noise on a received position"),
     "kNoisePosition"),
    (real_parameter("noise_velocity", 0.0, "m/s", "standard deviation of the noise on a received velocity"),
     "kNoiseVelocity"),
    (real_parameter("range", 1.0e6, "m", "no packet arrives from a sender farther than this (> 0)"), "kRange"),
    (integer_parameter("seed", 0, "seed of the losses and the noise"), "kSeed"),
    (integer_parameter("receiver", 0, "index of the receiving quad (its draws differ from the others')"),
     "kReceiver"),
)
_OWN = tuple(real_input(name, "m", f"the receiver's {name} position (for the range)") for name in "xyz")
_INPUTS = tuple(real_input(f"n{k}_{name}", unit, f"slot {k}: broadcast {name}")
                for k in range(1, K + 1) for name, unit in SIGNALS)
_HELD = tuple(real_output(f"n{k}_{name}_held", unit, f"slot {k}: the received copy of {name}")
              for k in range(1, K + 1) for name, unit in SIGNALS)
_AGE = tuple(real_output(f"n{k}_age", "s", f"slot {k}: time since the held copy was broadcast")
             for k in range(1, K + 1))
_ARRIVED = tuple(boolean_output(f"n{k}_arrived", f"slot {k}: a packet arrived in the last step")
                 for k in range(1, K + 1))
#: the variables in value-reference order, block by block (radio_model.cpp relies on it)
_BLOCKS = (("kVrParameters", tuple(v for v, _ in _PARAMETERS)), ("kVrOwn", _OWN), ("kVrInputs", _INPUTS),
           ("kVrHeld", _HELD), ("kVrAge", _AGE), ("kVrArrived", _ARRIVED))

RADIO = Interface(
    MODEL_IDENTIFIER,
    f"Radio link of one receiver from {K} neighbour slots: latency, packet period, Gilbert-Elliott "
    "losses, Gaussian noise on position and velocity, range",
    tuple(v for _, block in _BLOCKS for v in block), (), None, None, role="radio")

SOURCES_README = """\
Radio: sources of the FMU binary (FMI 2.0 and 3.0 Co-Simulation: the library exports both
standards' entry points). radio_variables.hpp is generated by quadfmi/fmu/radio.py.

    cmake -S sources -B build -DCMAKE_BUILD_TYPE=Release -DQUADFMI_RADIO_SOURCES_DIR=sources \\
          -DFMI2_INCLUDE_DIR=<folder with fmi2Functions.h and fmi3Functions.h>
    cmake --build build --target Radio
""" + SOURCES_REBUILD.format(model=MODEL_IDENTIFIER)


def variables_header() -> str:
    """``radio_variables.hpp``: the variable table, its blocks and the parameters' places."""
    names = [name for name, _ in SIGNALS]
    L = ["// generated by quadfmi.fmu.radio from quadfmi/laws/interfaces.py: a build output, do not edit",
         "#pragma once", "", '#include "fmi_model.hpp"', "", "namespace radio {", "",
         f"constexpr const char* kGuid = {c_string(guid(RADIO))};",
         f"constexpr int kSlots = {K};", f"constexpr int kSignals = {len(SIGNALS)};",
         f"constexpr int kSignalX = {names.index('x')};", f"constexpr int kSignalVx = {names.index('vx')};",
         f"constexpr int kNumParameters = {len(_PARAMETERS)};",
         f"constexpr int kNumVariables = {len(RADIO.variables)};"]
    first = 0
    for constant, block in _BLOCKS:
        L.append(f"constexpr unsigned {constant} = {first};")
        first += len(block)
    L += [f"constexpr int {constant} = {k};" for k, (_, constant) in enumerate(_PARAMETERS)]
    starts = ", ".join(repr(float(v.start)) for v, _ in _PARAMETERS)
    L += [f"constexpr double kParameterStarts[kNumParameters] = {{{starts}}};", "",
          "constexpr quadfmi::VariableInfo kVariables[kNumVariables] = {"]
    L += [f"    {{{c_string(v.name)}, quadfmi::VarType::{v.type}, quadfmi::Causality::{CAUSALITY[v.causality]}}},"
          for v in RADIO.variables]
    L += ["};", "", "}  // namespace radio", ""]
    return "\n".join(L)


def generate_radio_sources(out_dir: Path | str) -> Path:
    """Write ``radio_variables.hpp`` and both model descriptions into ``out_dir``; return it."""
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_generated(out_dir / GENERATED, variables_header())
    write_generated(out_dir / MODEL_DESCRIPTIONS[2], model_description(RADIO, feedthrough=False))
    write_generated(out_dir / MODEL_DESCRIPTIONS[3], model_description_fmi3(RADIO, feedthrough=False))
    return out_dir


def _inputs() -> list[Path]:
    from quadfmi.fmu import codegen, model_description
    from quadfmi.laws import interfaces

    return ([SOURCE_DIR / name for name in SOURCE_FILES] + [Path(__file__).resolve(), Path(codegen.__file__).resolve(),
            Path(model_description.__file__).resolve(), Path(interfaces.__file__).resolve()]
            + sorted(fmi_headers_dir().glob("fmi[23]*.h")))


def build_radio_fmu(fmu_dir: Path | str, force: bool = False, verbose: bool = False, fmi_version: int = 2,
                    work_dir: Path | str | None = None, platforms=None) -> Path:
    """Build ``fmu_dir/Radio.fmu`` when its inputs changed (or ``force``); return its path.

    Parameters
    ----------
    fmu_dir, force, verbose, fmi_version, platforms
        As for :func:`quadfmi.fmu.plant.build_plant_fmu`: the FMU's folder, rebuild regardless,
        say what is built, FMI 2.0 or 3.0 (one library), the binaries it carries.
    work_dir : path, optional
        The folder of the generated sources (``codegen/Radio``) and the CMake builds
        (``cmake/Radio``); default the parent of ``fmu_dir``.
    """
    if fmi_version not in MODEL_DESCRIPTIONS:
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    platforms = resolve_platforms(platforms, verbose=verbose)
    fmu_dir = Path(fmu_dir)
    fmu_dir.mkdir(parents=True, exist_ok=True)
    target = fmu_dir / FMU_NAME
    out_root = Path(work_dir).resolve() if work_dir is not None else fmu_dir.resolve().parent
    digest = inputs_digest(_inputs(), f"{MODEL_IDENTIFIER};fmi{fmi_version};{','.join(platforms)}")
    with locked(out_root / ".stamps" / f"{MODEL_IDENTIFIER}.lock"):
        if not force and is_up_to_date(target, digest):
            return target
        started = time.monotonic()
        generated = generate_radio_sources(out_root / "codegen" / MODEL_IDENTIFIER)

        def build_one(platform: str) -> Path:
            build = cmake_build(platform_build_dir(out_root / "cmake" / MODEL_IDENTIFIER, platform),
                                radio_sources=generated, targets=[MODEL_IDENTIFIER], verbose=verbose,
                                platform=platform)
            return built_library(build, MODEL_IDENTIFIER, platform)

        libraries = for_platforms(platforms, build_one)
        _pack(generated, libraries, target, fmi_version)
        record_build(target, digest)
    report_built(target, started)
    return target


def _pack(generated: Path, libraries: dict[str, Path], target: Path, fmi_version: int) -> None:
    """Write the FMU beside ``target`` and rename it over it (never half-written)."""
    tmp = target.with_name(f".{target.stem}.{os.getpid()}.partial.fmu")
    try:
        with zipfile.ZipFile(tmp, "w") as zf:
            add_to_zip(zf, "modelDescription.xml", (generated / MODEL_DESCRIPTIONS[fmi_version]).read_bytes())
            for platform, library in libraries.items():
                add_to_zip(zf, PLATFORMS[platform].binary(fmi_version, MODEL_IDENTIFIER), library.read_bytes(),
                           executable=True)
            for name in SOURCE_FILES:
                add_to_zip(zf, f"sources/{name}", (SOURCE_DIR / name).read_bytes())
            add_to_zip(zf, f"sources/{GENERATED}", (generated / GENERATED).read_bytes())
            add_to_zip(zf, "sources/README.txt", SOURCES_README.encode())
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)

