"""Benchmark: the paper's Example 2 in the project's master, libcosim, ecos and fmpy's simulate_ssp.

All tools run the same ``build/ssp/arrowhead.ssp`` (parameter set ``example2``) one after the
other in this one run, so the ratios are meaningful on a shared, noisy machine even when absolute
times drift. Default: 20 s at a 1 ms step (20 000 steps, 12 FMU instances).

    python bench/bench_tools.py [--stop-time 20] [--step 0.001] [--repeat 1] [--skip-slow]

What each row records (the timing includes it):

* quadfmi master -- ``quadfmi.master.simulate``: every output of every FMU at every step
  (Gauss-Seidel, batched value references, one Python loop iteration per step).
* libcosim -- ``CosimExecution.from_ssp_file`` + ``simulate_until`` (Jacobi, libcosim's worker
  threads); a buffered time-series observer records the nine plant positions every step.
  ``example2`` is applied through libcosim's initial-value API (libcosim applies only the first
  set bound in the SSD).
* ecos (Python API) -- ``EcosSimulation`` stepped with one ``step(N)`` call; the positions are
  read once at the end (nothing recorded per step: the engine's own speed).
* ecos (Python API, recording) -- ``step(1)`` and nine ``get_real`` per step from Python.
* ecos simulate --noCsv -- the native command line in a subprocess with libpython preloaded
  (process start, SSP unpacking and interpreter start-up included, nothing recorded).
* fmpy simulate_ssp -- fmpy's own Jacobi loop, one ``getReal``/``setReal`` per variable, every
  connector recorded.

Prints wall time, real-time factor (simulated s per wall s), CPU time (this process and its
children, all threads) and the ratios to the project's master; for the master also the share of
its step-loop wall time spent inside FMU calls. On a shared machine the CPU time is the steadier
figure: the multithreaded engines lose most when other processes compete for the two cores.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadfmi import interop
from quadfmi.build import PROJECT_DIR, build


# Prototype of a fix (not in the FMUs): pythonfmu's wrapper enters Python with PyGILState_Ensure
# and leaves with PyGILState_Release. On an OS thread that has no Python thread state (libcosim's
# worker threads, a native host's threads) Ensure creates one, with an mmap'ed frame stack, and
# Release destroys it again: per FMI call. One extra, never released Ensure per thread keeps the
# thread state alive. Preloaded before libpython it interposes on pythonfmu's calls.
PIN_SOURCE = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
typedef int PyGILState_STATE;
static __thread int pinned = 0;
PyGILState_STATE PyGILState_Ensure(void) {
    static PyGILState_STATE (*real)(void) = 0;
    if (!real) real = (PyGILState_STATE (*)(void))dlsym(RTLD_NEXT, "PyGILState_Ensure");
    PyGILState_STATE state = real();
    if (!pinned) { pinned = 1; (void)real(); }
    return state;
}
"""


def pin_library(workdir: Path) -> Path | None:
    """Compile the thread-state pinning prototype; None when there is no C compiler."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    source, library = workdir / "pin_pythread.c", workdir / "libpin_pythread.so"
    source.write_text(PIN_SOURCE)
    proc = subprocess.run([compiler, "-O2", "-shared", "-fPIC", "-o", str(library), str(source), "-ldl"],
                          capture_output=True, text=True)
    return library if proc.returncode == 0 else None


def time_in_subprocess(code: str, env: dict) -> tuple[float, float]:
    """Run ``code`` (which prints "wall cpu") in a fresh Python with ``env``."""
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          cwd=PROJECT_DIR)
    if proc.returncode != 0:
        raise RuntimeError(f"subprocess failed ({proc.returncode}): {proc.stderr[-400:]}")
    wall, cpu = proc.stdout.split()[-2:]
    return float(wall), float(cpu)


def time_master(ssp, stop, step):
    stats = {}
    t0 = time.perf_counter()
    interop.run_master(ssp, "example2", stop, step, stats=stats)
    wall = time.perf_counter() - t0
    return wall, f"FMU calls {100 * stats['fmu_time'] / stats['wall_time']:.0f} % of the step loop"


def time_libcosim(ssp, stop, step):
    t0 = time.perf_counter()
    interop.run_libcosim(ssp, "example2", stop, step)
    return time.perf_counter() - t0, "9 positions per step"


def time_ecos_engine(ssp, stop, step):
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    n = round(stop / step)
    t0 = time.perf_counter()
    sim = EcosSimulation(step_size=step, ssp_path=str(ssp))
    sim.init(0.0, "example2")
    sim.step(n)
    positions = [sim.get_real(v.replace(".", "::")) for v in interop.plant_positions()]
    sim.terminate()
    sim.free()
    wall = time.perf_counter() - t0
    assert all(abs(p) < 1e3 for p in positions)
    return wall, "final values only"


def time_ecos_recording(ssp, stop, step):
    t0 = time.perf_counter()
    interop.run_ecos(ssp, "example2", stop, step)
    return time.perf_counter() - t0, "9 positions per step"


def time_ecos_cli(ssp, stop, step, serial=False):
    n = round(stop / step)
    with tempfile.TemporaryDirectory(prefix="quadfmi-ecos-") as tmp:
        exe = interop.ecos_executable(tmp)
        command = [str(exe), "simulate", "--noCsv", "--path", str(Path(ssp).resolve()),
                   "--stopTime", repr((n + 0.5) * step), "--stepSize", repr(step),
                   "--parameterSet", "example2", "-l", "warn"] + (["--noParallel"] if serial else [])
        t0 = time.perf_counter()
        proc = subprocess.run(command, cwd=tmp, env=interop.native_env(preload=True),
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"ecos simulate failed ({proc.returncode}): {proc.stderr[-400:]}")
    return wall, "native process, nothing recorded"


def time_libcosim_pinned(ssp, stop, step, pin=None):
    code = ("import resource, time\nfrom quadfmi import interop\n"
            "c = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])\n"
            f"c0, t0 = c(), time.perf_counter()\ninterop.run_libcosim({str(ssp)!r}, 'example2', {stop!r}, {step!r})\n"
            "print(time.perf_counter() - t0, c() - c0)\n")
    env = dict(os.environ, LD_PRELOAD=str(pin), PYTHONPATH=str(PROJECT_DIR))
    wall, cpu = time_in_subprocess(code, env)
    return wall, "9 positions per step; thread-state pinning preloaded", cpu


def time_ecos_cli_pinned(ssp, stop, step, pin=None):
    n = round(stop / step)
    with tempfile.TemporaryDirectory(prefix="quadfmi-ecos-") as tmp:
        exe = interop.ecos_executable(tmp)
        command = [str(exe), "simulate", "--noCsv", "--path", str(Path(ssp).resolve()),
                   "--stopTime", repr((n + 0.5) * step), "--stepSize", repr(step),
                   "--parameterSet", "example2", "-l", "warn"]
        env = dict(os.environ, LD_PRELOAD=f"{pin}:{interop.libpython()}")
        t0 = time.perf_counter()
        proc = subprocess.run(command, cwd=tmp, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"ecos simulate failed ({proc.returncode}): {proc.stderr[-400:]}")
    return wall, "native process; thread-state pinning preloaded before libpython"


def time_fmpy(ssp, stop, step):
    t0 = time.perf_counter()
    interop.run_fmpy_ssp(ssp, "example2", stop, step)
    return time.perf_counter() - t0, "every connector per step"


TOOLS = [
    ("quadfmi master", time_master, False),
    ("libcosim", time_libcosim, False),
    ("ecos (Python API)", time_ecos_engine, False),
    ("ecos (API, recording)", time_ecos_recording, False),
    ("ecos simulate --noCsv", time_ecos_cli, False),
    ("ecos simulate --noCsv --noParallel", lambda *a: time_ecos_cli(*a, serial=True), False),
    ("fmpy simulate_ssp", time_fmpy, True),
]
PINNED = [
    ("libcosim, thread state pinned", time_libcosim_pinned),
    ("ecos simulate --noCsv, thread state pinned", time_ecos_cli_pinned),
]


def measure(timer, ssp, stop, step):
    """Wall time (as the timer reports it) and CPU time of this process and its children."""
    import resource

    def cpu():
        own = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    c0 = cpu()
    wall, note, *own_cpu = timer(ssp, stop, step)
    return wall, (own_cpu[0] if own_cpu else cpu() - c0), note


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--skip-slow", action="store_true", help="leave out fmpy's simulate_ssp")
    parser.add_argument("--repeat", type=int, default=1, help="runs per tool, the fastest is kept")
    parser.add_argument("--no-pin", action="store_true",
                        help="leave out the rows with the thread-state pinning prototype")
    args = parser.parse_args(argv)

    # a private copy, so that every tool runs the same archive even if build/ is rebuilt meanwhile
    workdir = Path(tempfile.mkdtemp(prefix="quadfmi-bench-"))
    ssp = workdir / "arrowhead.ssp"
    shutil.copy2(build(PROJECT_DIR / "build")["arrowhead.ssp"], ssp)
    rows = []
    for name, timer, slow in TOOLS:
        if slow and args.skip_slow:
            continue
        runs = [measure(timer, ssp, args.stop_time, args.step) for _ in range(max(1, args.repeat))]
        wall, cpu, note = min(runs)
        rows.append((name, wall, cpu, note))
        print(f"  {name}: {wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
    pin = None if args.no_pin else pin_library(workdir)
    for name, timer in PINNED if pin is not None else []:
        runs = [measure(lambda *a: timer(*a, pin=pin), ssp, args.stop_time, args.step)
                for _ in range(max(1, args.repeat))]
        wall, cpu, note = min(runs)
        rows.append((name, wall, cpu, note))
        print(f"  {name}: {wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
    master_wall, master_cpu = rows[0][1], rows[0][2]
    n = round(args.stop_time / args.step)
    print(f"\nExample 2, {args.stop_time:g} s at h = {args.step:g} s ({n} steps, 12 FMU instances), "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end\n")
    print("| tool | wall [s] | real-time factor | wall / master | CPU [s] | CPU / master | notes |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for name, wall, cpu, note in rows:
        print(f"| {name} | {wall:.2f} | {args.stop_time / wall:.1f} | {wall / master_wall:.2f} | "
              f"{cpu:.2f} | {cpu / master_cpu:.2f} | {note} |")
    shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
