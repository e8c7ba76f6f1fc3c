"""Benchmark: formations of 3 to 48 quads in the project's master, in ecos and in libcosim.

For each size a grid formation is generated (:func:`quadfmi.ssp.formations.generate_formation`),
packed with the built FMUs, and the same ``.ssp`` runs its ``example2`` set in:

* the project's master (:func:`quadfmi.master.simulate`), recording the plant positions; the
  master's step loop (``stats["wall_time"]``) is also set against the time spent inside the
  FMUs' own calls (``stats["fmu_time"]``, measured around every fmi2SetReal/DoStep/GetReal from
  the compiled loop): that sum is the limit of the architecture, the rest is the master's own;
* libcosim (``libcosimpy``, ``simulate_until`` with a time-series observer of the positions);
* the native ``ecos simulate`` command line (``--noParallel`` off; it writes every output).

All in one run, one after the other, so the ratios hold on a shared, noisy machine. Each tool
runs the same archive, set, horizon and step and keeps the same plant positions (``ecos
simulate`` has no choice of outputs: it writes every output to its CSV; it is charged with its
process's wall time, writing that CSV included, not the harness's reading of it in Python).
Before anything is timed, every tool runs the smallest archive once for ten steps: the
first call of a tool in the process (libcosimpy's import and its native library, the master's
compiled loop and schemas, ecos's start) is not charged to the first size. ``--repeat N`` takes
each tool's best of ``N`` runs per size, the tools alternating, each run on a copy of the
archive of its own (the master keeps the system it read last).

    python bench/bench_swarm.py [--sizes 3 6 12 24 48] [--stop-time 5] [--step 0.001] [--repeat 1]

Prints per size and tool the wall time of the whole run (loading included), its real-time factor
(simulated s per wall s), and the tool's time relative to the master's; for the master also its
step loop's real-time factor, the loop's own share over the FMUs' calls, and its set-up (the
call to the loop's start: reading, unpacking, loading, instantiating, initializing).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from quadfmi.build import build
from quadfmi.master import simulate
from quadfmi.paths import PROJECT_DIR
from quadfmi.ssp.formations import generate_formation
from quadfmi.ssp.writer import pack_ssp, write_formation_sources

sys.path.insert(0, str(PROJECT_DIR / "tests"))   # the other tools' harness: tests/interop.py
from interop import plant_positions, run_ecos_cli, run_libcosim  # noqa: E402


def timed(function, *args, **kwargs):
    t0 = time.perf_counter()
    function(*args, **kwargs)
    return time.perf_counter() - t0


def docs_table(write: bool):
    """With ``--write-docs``, the table of docs/benchmarks.md's ``bench_swarm`` markers
    (bench/page.py), rewritten as each size ends; without it, one that writes nothing."""
    from page import PageTable

    return PageTable("bench_swarm", ["quads", "FMUs", "master wall (s)", "master loop RTF", "master set-up (s)",
                                     "libcosim (s)", "x master", "ecos simulate (s)", "x master"], enabled=write)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 6, 12, 24, 48])
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--write-docs", action="store_true",
                        help="write the table into docs/benchmarks.md (between its bench_swarm markers)")
    parser.add_argument("--skip-tools", action="store_true", help="only the project's master")
    parser.add_argument("--repeat", type=int, default=1, help="each tool's best of N runs per size")
    parser.add_argument("--preload", action="store_true",
                        help="LD_PRELOAD libpython for ecos (needed with pythonfmu controllers only)")
    args = parser.parse_args(argv)

    table = docs_table(args.write_docs)
    fmu_dir = build(PROJECT_DIR / "build")["QuadPlant.fmu"].parent
    T, h = args.stop_time, args.step
    print(f"example2 of generated grid formations, {T:g} s at h = {h:g} s ({round(T / h)} steps)")
    print(f"{'quads':>5} {'FMUs':>5} {'tool':<16} {'wall [s]':>9} {'RTF':>8} {'x master':>9}"
          f" {'loop RTF':>9} {'own/FMU':>8} {'set-up':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for i, n in enumerate(args.sizes):
            formation = generate_formation(n, layout="grid")
            source = write_formation_sources(formation, Path(tmp) / formation.name)
            ssp = pack_ssp(source, fmu_dir, Path(tmp) / f"{formation.name}.ssp")
            quads = [q.name for q in formation.quads]
            if i == 0:                              # each tool's first call in the process, untimed
                for run in _tools(ssp, quads, args).values():
                    run(10 * h, {})
            best: dict = {}
            for r in range(args.repeat):
                # a copy of its own each time: no tool finds the archive read before (the master
                # keeps the system it read last)
                copy = shutil.copy(ssp, Path(tmp) / f"{formation.name}-{r}.ssp")
                for name, run in _tools(Path(copy), quads, args).items():
                    stats: dict = {}
                    seconds = timed(run, T, stats)
                    seconds = stats.get("process_seconds", seconds)     # ecos: its process alone
                    if seconds < best.get(name, (float("inf"),))[0]:
                        best[name] = (seconds, stats)
            master, stats = best["quadfmi master"]
            table.add(n, 4 * n, f"{master:.2f}", f"{T / stats['wall_time']:.3g}", f"{stats['setup_time']:.3f}",
                      *(v for name in ("libcosim", "ecos simulate") for v in
                        ((f"{best[name][0]:.3g}", f"{best[name][0] / master:.1f}") if name in best else ("-", "-"))))
            own = (stats["wall_time"] - stats["fmu_time"]) / stats["fmu_time"]
            print(f"{n:5d} {4 * n:5d} {'quadfmi master':<16} {master:9.2f} {T / master:8.2f} {1.0:9.2f}"
                  f" {T / stats['wall_time']:9.2f} {100 * own:7.1f}% {stats['setup_time']:7.3f}", flush=True)
            for name, (seconds, _) in best.items():
                if name != "quadfmi master":
                    print(f"{n:5d} {4 * n:5d} {name:<16} {seconds:9.2f} {T / seconds:8.2f} {seconds / master:9.2f}",
                          flush=True)


def _tools(ssp: Path, quads: list[str], args) -> dict:
    """The tools as ``run(stop_time, stats)``, the master first."""
    h, positions = args.step, plant_positions(quads)
    tools = {"quadfmi master": lambda T, stats: simulate(ssp, parameter_set="example2", stop_time=T, step=h,
                                                         outputs=["*_plant.x", "*_plant.y", "*_plant.z"],
                                                         stats=stats)}
    if not args.skip_tools:
        tools["libcosim"] = lambda T, stats: run_libcosim(ssp, "example2", T, h, variables=positions)
        tools["ecos simulate"] = lambda T, stats: run_ecos_cli(ssp, "example2", T, h, preload=args.preload,
                                                               stats=stats, read=False)
    return tools

if __name__ == "__main__":
    main()
