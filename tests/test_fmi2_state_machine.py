"""FMI 2.0 and FMI 3.0 state-machine tests of every FMU binary of the shared layers, under
AddressSanitizer (+ LeakSanitizer) and UndefinedBehaviorSanitizer.

``fmu_src/test/fmi2_state_machine_test.cpp`` and ``fmi3_state_machine_test.cpp``, one harness
(``state_machine_harness.hpp``) through each standard's functions plus what only that standard
has (FMI 3.0: the value counts, the independent variable, fmi3DoStep's outputs), are each
compiled once and linked with each model's fixture (``state_machine_fixture.cpp``: the plant in
both interface types, each controller and the radio as Co-Simulation, and ``GainController``, the
layer's law-independent test model of ``tests/gain_controller.py``). It calls every FMI 2.0 function in
every reachable state and with a null instance, checks the standard status against a table
written from the FMI 2.0 standard, then null / too-short arrays, unknown and mistyped value
references, bad steps, foreign, garbage and crafted FMU states and bad instantiation arguments.
It is linked against a sanitizer build of the model: any invalid access, undefined behaviour
or leaked allocation makes it fail.
"""

from __future__ import annotations

import os
import re
import subprocess

import pytest

from gain_controller import GAIN_CONTROLLER, write_gain_controller
from quadfmi.fmu.native_build import cmake_build
from quadfmi.laws.interfaces import CONTROLLERS
from quadfmi.paths import build_dir

BUILD = build_dir() / "cmake" / "Sanitize"

def min_checks(interface) -> int:
    """The least number of checks of a controller's test: the state matrix alone is (functions x
    states) per type; a controller with inputs has their checks too."""
    return 400 if interface.of("input") else 350


# per model: the plant's, the test controller's and every controller's of the table
MIN_CHECKS = {"QuadPlant": 700, "GainController": min_checks(GAIN_CONTROLLER),
              **{model: min_checks(interface) for model, interface in CONTROLLERS.items()},
              "Radio": 350}   # the state matrix: no step of the radio fails (its every input is a broadcast)


@pytest.fixture(scope="module")
def sanitizer_build(controller_fmus, build_root):
    """Every model under the sanitizers, the controllers compiled from the sources that the run's
    build generated them from (tracing the laws again is about 10 s of CPU)."""
    from quadfmi.fmu.radio import generate_radio_sources

    folders = [write_gain_controller(BUILD.parent / "codegen-tests" / "GainController")["modelDescription.xml"].parent]
    folders += [build_root / "codegen" / model for model in CONTROLLERS]
    radio = generate_radio_sources(BUILD.parent / "codegen-tests" / "Radio")
    return cmake_build(BUILD, controller_sources=folders, radio_sources=radio, sanitize=True, state_machine_test=True)


@pytest.mark.parametrize("model", sorted(MIN_CHECKS))
@pytest.mark.parametrize("version", [2, 3])
def test_state_machine_under_sanitizers(sanitizer_build, model, version):
    """fmi{version}_state_machine_test_<Model>: the FMI 2.0 or FMI 3.0 table of the model."""
    env = dict(os.environ,
               ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:strict_string_checks=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    env.pop("LD_PRELOAD", None)
    res = subprocess.run([str(sanitizer_build / f"fmi{version}_state_machine_test_{model}")], capture_output=True,
                         text=True, env=env, timeout=300)
    report = res.stdout + res.stderr
    assert res.returncode == 0, report[-4000:]
    assert not re.search(r"AddressSanitizer|LeakSanitizer|runtime error", report), report[-4000:]
    m = re.search(r"(\d+) passed, (\d+) failed", res.stdout)
    assert m and int(m.group(2)) == 0 and int(m.group(1)) > MIN_CHECKS[model], res.stdout
