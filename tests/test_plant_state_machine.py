"""FMI 2.0 state-machine test of QuadPlant under AddressSanitizer (+ LeakSanitizer) and
UndefinedBehaviorSanitizer.

``fmu_src/test/fmi2_state_machine_test.cpp`` calls every FMI 2.0 function in every reachable
state of both interface types and with a null instance, checks the standard status against a
table written from the FMI 2.0 standard, then null / too-short arrays, unknown value references,
foreign and garbage FMU states and bad instantiation arguments. It is linked against a
sanitizer build of the plant's sources: any invalid access, undefined behaviour or leaked
allocation makes it fail.
"""

from __future__ import annotations

import os
import re
import subprocess

from quadfmi.build import PROJECT_DIR
from quadfmi.plant_fmu import build_plant_library

BUILD = PROJECT_DIR / "build" / "cmake" / "QuadPlantSanitize"


def test_fmi2_state_machine_under_sanitizers():
    build_plant_library(BUILD, sanitize=True, state_machine_test=True)
    env = dict(os.environ,
               ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:strict_string_checks=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    env.pop("LD_PRELOAD", None)
    res = subprocess.run([str(BUILD / "fmi2_state_machine_test")], capture_output=True, text=True,
                         env=env, timeout=300)
    report = res.stdout + res.stderr
    assert res.returncode == 0, report[-4000:]
    assert not re.search(r"AddressSanitizer|LeakSanitizer|runtime error", report), report[-4000:]
    m = re.search(r"(\d+) passed, (\d+) failed", res.stdout)
    assert m and int(m.group(2)) == 0 and int(m.group(1)) > 700, res.stdout
