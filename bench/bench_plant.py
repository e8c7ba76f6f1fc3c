#!/usr/bin/env python3
"""Benchmark of QuadPlant.fmu (a script, not a test).

    python bench/bench_plant.py [--steps N] [--repeats R] [--no-callgrind] [--json FILE]

1. through fmpy: one 1 ms ``doStep`` (one RK4 substep at the default ``max_substep``) as a ratio
   to an empty call on the same FMU in the same run (``fmi2GetReal`` of zero variables through
   the same fmpy call path), best of R interleaved blocks of N calls each;
2. without fmpy: a small C++ driver (``bench/bench_plant_driver.cpp``) dlopens the same binary
   and times N ``fmi2DoStep`` calls directly;
3. if valgrind is installed: callgrind's instruction count per ``fmi2DoStep`` (the difference
   between driver runs of two lengths, so start-up cost cancels).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from quadfmi.paths import build_dir  # noqa: E402
from quadfmi.fmu.plant import build_plant_fmu, build_plant_library  # noqa: E402


def best_of(fn, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def bench_fmpy(fmu_path: Path, steps: int, repeats: int) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

    md = read_model_description(str(fmu_path))
    unzipdir = extract(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="QuadPlant", instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["Ub"], vr["Mx"], vr["My"], vr["Mz"]], [9.81, 1e-4, -1e-4, 1e-5])
    h = 1e-3
    state = {"k": 0}
    no_vr = (fmi2ValueReference * 1)()
    no_val = (fmi2Real * 1)()
    component = fmu.component

    def do_steps(n):
        k0 = state["k"]
        for k in range(k0, k0 + n):
            fmu.doStep(k * h, h)
        state["k"] = k0 + n

    def empty_calls(n):
        for _ in range(n):
            fmu.fmi2GetReal(component, no_vr, 0, no_val)

    def empty_wrapped(n):  # the same per-call work as fmu.doStep: one Python method + one _call
        for _ in range(n):
            fmu.getReal([])

    do_steps(1000)  # warm up
    # interleaved blocks, best of each: load changes on a shared machine hit both alike
    t_step = t_empty = t_empty_wrapped = float("inf")
    for _ in range(repeats):
        t_step = min(t_step, best_of(do_steps, steps, 1))
        t_empty = min(t_empty, best_of(empty_calls, steps, 1))
        t_empty_wrapped = min(t_empty_wrapped, best_of(empty_wrapped, steps, 1))
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    return {"us_per_doStep": t_step * 1e6, "us_per_empty_call": t_empty * 1e6,
            "us_per_empty_getReal_wrapper": t_empty_wrapped * 1e6, "ratio_doStep_to_empty": t_step / t_empty}


def build_driver(build_dir: Path) -> tuple[Path, Path]:
    lib = build_plant_library(build_dir, driver_source=ROOT / "bench" / "bench_plant_driver.cpp")
    return lib, build_dir / "quadplant_driver"


def bench_driver(driver: Path, lib: Path, guid: str, steps: int, repeats: int) -> dict:
    out = subprocess.run([str(driver), str(lib), guid, str(steps), str(repeats)], capture_output=True,
                         text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def callgrind_instructions(driver: Path, lib: Path, guid: str) -> float | None:
    if shutil.which("valgrind") is None:
        return None
    counts = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1000, 3000):
            cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.{n}",
                   str(driver), str(lib), guid, str(n), "1"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            m = re.search(r"Collected\s*:\s*(\d+)", res.stderr)
            if res.returncode != 0 or not m:
                return None
            counts[n] = int(m.group(1))
    # each driver loop also makes n empty fmi2GetReal calls (a few dozen instructions): included
    return (counts[3000] - counts[1000]) / 2000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-callgrind", action="store_true")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args(argv)

    fmu = build_plant_fmu(build_dir() / "fmus")
    from fmpy import read_model_description

    guid = read_model_description(str(fmu)).guid
    py = bench_fmpy(fmu, args.steps, args.repeats)
    lib, driver = build_driver(build_dir() / "cmake" / "QuadPlantBench")
    native = bench_driver(driver, lib, guid, max(args.steps, 100000), args.repeats)
    instr = None if args.no_callgrind else callgrind_instructions(driver, lib, guid)
    result = {"fmpy": py, "native": native, "callgrind_instructions_per_doStep": instr}

    print("QuadPlant, one 1 ms doStep (1 RK4 substep at max_substep = 1 ms)")
    print(f"  through fmpy:  doStep {py['us_per_doStep']:.2f} us, empty call {py['us_per_empty_call']:.2f} us"
          f" -> ratio {py['ratio_doStep_to_empty']:.2f}")
    print(f"                 (fmpy getReal([]) wrapper, for comparison: {py['us_per_empty_getReal_wrapper']:.2f} us)")
    print(f"  native driver: doStep {native['ns_per_doStep']:.0f} ns, empty call {native['ns_per_empty_call']:.1f} ns")
    if instr is not None:
        print(f"  callgrind:     {instr:.0f} instructions per doStep")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
