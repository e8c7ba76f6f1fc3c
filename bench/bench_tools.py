"""Benchmark: the paper's Example 2 in the project's master, libcosim, ecos and fmpy's simulate_ssp.

All tools run the same archive (a private copy of ``build/ssp/arrowhead.ssp``, parameter set
``example2``) in this one run. Each measurement runs in a fresh Python process (one tool loaded
in it, so no tool inherits another's threads or Python thread states) that reports its own wall
and CPU time; the native ``ecos simulate`` is timed around its process. Default: 20 s at a 1 ms
step (20 000 steps, 12 FMU instances).

    python bench/bench_tools.py [--stop-time 20] [--step 0.001] [--repeat 1] [--skip-slow]

What each row records (the timing includes it):

* master -- ``quadfmi.master.simulate``: every output of every FMU at every step
  (Gauss-Seidel, batched value references, one Python loop iteration per step).
* libcosim, ecos, fmpy -- :func:`quadfmi.engines.run`, the nine plant positions every step:
  libcosim's buffered time-series observer (``simulate_until`` to each recorded point), ecos's
  ``step(1)`` and nine ``get_real`` per step, fmpy's own loop (every connector recorded).
* ecos (Python API, no recording) -- ``EcosSimulation`` stepped with one ``step(N)`` call; the
  positions are read once at the end (the engine's own speed).
* ecos simulate --noCsv [--noParallel] -- the native command line with libpython preloaded
  (process start, SSP unpacking and interpreter start-up included, nothing recorded).
Prints wall time, real-time factor (simulated s per wall s), CPU time (all threads) and the
ratios to the project's master; for the master also the share of its step-loop wall time spent
inside FMU calls. On a shared machine the CPU time is the steadier figure.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadfmi.build import build
from quadfmi.paths import PROJECT_DIR

from quadfmi import engines

engines.exit_unless_installed(__file__)

def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


# ------------------------------------------------------------- in-process timers (child process)

def time_master(ssp, stop, step):
    stats = {}
    engines.run_master(ssp, "example2", stop, step, stats=stats)
    return f"FMU calls {100 * stats['fmu_time'] / stats['wall_time']:.0f} % of the step loop"


def time_ecos_engine(ssp, stop, step):
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    sim = EcosSimulation(step_size=step, ssp_path=str(ssp))
    sim.init(0.0, "example2")
    sim.step(round(stop / step))
    positions = [sim.get_real(v.replace(".", "::")) for v in engines.plant_positions()]
    sim.terminate()
    sim.free()
    assert all(abs(p) < 1e3 for p in positions)
    return "final values only"


def time_engine(name, ssp, stop, step):
    engines.run(name, ssp, "example2", stop, step, variables=engines.plant_positions())
    return "9 positions per step"


IN_PROCESS = {**{name: functools.partial(time_engine, name) for name in engines.ENGINES},
              "master": time_master, "ecos_engine": time_ecos_engine}


def child(name: str, ssp: str, stop: float, step: float) -> None:
    """Run one in-process timer and print its JSON result (called in a fresh process)."""
    c0, t0 = _cpu(), time.perf_counter()
    note = IN_PROCESS[name](Path(ssp), stop, step)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    print(json.dumps({"wall": wall, "cpu": cpu, "note": note}))


def run_child(name: str, ssp: Path, stop: float, step: float):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(PROJECT_DIR), os.environ.get("PYTHONPATH")])))
    env.pop("LD_PRELOAD", None)
    proc = subprocess.run([sys.executable, __file__, "--child", name, str(ssp), repr(stop), repr(step)],
                          env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{name} failed ({proc.returncode}): {proc.stderr[-400:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    return result["wall"], result["cpu"], result["note"]


def run_ecos_cli(ssp: Path, stop: float, step: float, serial=False):
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    stats = {}
    engines.run_ecos_cli(ssp, "example2", stop, step, stats=stats, read=False,
                         extra=["--noCsv"] + (["--noParallel"] if serial else []))
    kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (kids1.ru_utime + kids1.ru_stime) - (kids0.ru_utime + kids0.ru_stime)
    return stats["process_seconds"], cpu, "native process, nothing recorded"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--skip-slow", action="store_true", help="leave out fmpy's simulate_ssp")
    parser.add_argument("--repeat", type=int, default=1, help="runs per tool, the fastest is kept")
    args = parser.parse_args(argv)

    # a private copy, so that every tool runs the same archive even if build/ is rebuilt meanwhile
    workdir = Path(tempfile.mkdtemp(prefix="quadfmi-bench-"))
    try:
        ssp = workdir / "arrowhead.ssp"
        shutil.copy2(build()["arrowhead.ssp"], ssp)
        stop, step = args.stop_time, args.step
        tools = [(f"{name} (quadfmi.engines)", functools.partial(run_child, name, ssp, stop, step))
                 for name in engines.ENGINES if not (args.skip_slow and name == "fmpy")]
        tools[1:1] = [("ecos (Python API, no recording)", lambda: run_child("ecos_engine", ssp, stop, step)),
                      ("ecos simulate --noCsv", lambda: run_ecos_cli(ssp, stop, step)),
                      ("ecos simulate --noCsv --noParallel", lambda: run_ecos_cli(ssp, stop, step, serial=True))]
        rows = []
        for name, timer in tools:
            wall, cpu, note = min(timer() for _ in range(max(1, args.repeat)))
            rows.append((name, wall, cpu, note))
            print(f"  {name}: {wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)

    master_wall, master_cpu = rows[0][1], rows[0][2]
    n = round(args.stop_time / args.step)
    print(f"\nExample 2, {args.stop_time:g} s at h = {args.step:g} s ({n} steps, 12 FMU instances), "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end\n")
    print("| tool | wall [s] | real-time factor | wall / master | CPU [s] | CPU / master | notes |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for name, wall, cpu, note in rows:
        print(f"| {name} | {wall:.2f} | {args.stop_time / wall:.1f} | {wall / master_wall:.2f} | "
              f"{cpu:.2f} | {cpu / master_cpu:.2f} | {note} |")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]))
    else:
        main()
