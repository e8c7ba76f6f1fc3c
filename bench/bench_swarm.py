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

With ``--command``, ``quadfmi run ARCHIVE --parameter-set example2 --stop-time T`` runs too, in a
process of its own, with its defaults (above ``quadfmi.run.WIDE_RECORDING`` outputs what the views
need in ``.npy``) and with every output as CSV (``--outputs '*' --results-format csv``, the
defaults below that size): the step loop's real-time factor it reports (the run summary and the
recording included) against the master's loop above (no summary, the positions recorded), the
whole command (figures and report included) against its own step loop's wall time, and the process's
peak resident memory. ``--summary-cost`` prints the compiled run summary's CPU time a step, every
pair against the cell grid, on each formation's slots (:data:`quadfmi.formation.summary.ALL_PAIRS_QUADS`).

    python bench/bench_swarm.py [--sizes 3 6 12 24 48] [--stop-time 5] [--step 0.001] [--repeat 1]
                                [--skip-tools] [--command] [--summary-cost]

Prints per size and tool the wall time of the whole run (loading included), its real-time factor
(simulated s per wall s), and the tool's time relative to the master's; for the master also its
step loop's real-time factor, the loop's own share over the FMUs' calls, and its set-up (the
call to the loop's start: reading, unpacking, loading, instantiating, initializing).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quadfmi.build import build
from quadfmi.master import simulate
from quadfmi.ssp.formations import generate_formation
from quadfmi.ssp.writer import pack_ssp, write_formation_sources

from quadfmi import engines  # noqa: E402

engines.exit_unless_installed(__file__)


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
    parser.add_argument("--command", action="store_true", help="also quadfmi run, its defaults and every output")
    parser.add_argument("--summary-cost", action="store_true", help="the run summary's cost a step")
    args = parser.parse_args(argv)
    if args.summary_cost:
        summary_costs(args.sizes)

    table = docs_table(args.write_docs)
    fmu_dir = build()["QuadPlant.fmu"].parent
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
                for name, run in _tools(ssp, quads, args, Path(tmp)).items():
                    if name not in COMMANDS:            # a process of its own each time anyway
                        run(10 * h, {})
            best: dict = {}
            for r in range(args.repeat):
                # a copy of its own each time: no tool finds the archive read before (the master
                # keeps the system it read last)
                copy = shutil.copy(ssp, Path(tmp) / f"{formation.name}-{r}.ssp")
                for name, run in _tools(Path(copy), quads, args, Path(tmp)).items():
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
            for name, (seconds, run) in best.items():
                if name in COMMANDS:
                    print(f"{n:5d} {4 * n:5d} {name:<16} {seconds:9.2f} {T / seconds:8.2f} {seconds / master:9.2f}"
                          f" {T / run['wall_time']:9.2f} {'':>8} {run['setup_time']:7.3f}   loop / master loop"
                          f" {stats['wall_time'] / run['wall_time']:.2f}, whole / its loop"
                          f" {seconds / run['wall_time']:.2f}, peak RSS {run['rss_mb']:.0f} MB", flush=True)
                elif name != "quadfmi master":
                    print(f"{n:5d} {4 * n:5d} {name:<16} {seconds:9.2f} {T / seconds:8.2f} {seconds / master:9.2f}",
                          flush=True)
    print(f"load {os.getloadavg()[0]:.2f} at the end")


#: ``quadfmi run`` as timed by ``--command``: its defaults, and every output as CSV
COMMANDS = {"run (defaults)": [], "run (every, csv)": ["--outputs", "*", "--results-format", "csv"]}


def command_run(ssp: Path, step: float, options: list[str], out: Path, stop_time: float, stats: dict) -> None:
    """``quadfmi run`` of ``ssp`` in a process of its own, into ``stats``: its wall time to exit
    (``process_seconds``), the step loop's wall time and set-up it reports (``wall_time``,
    ``setup_time``), its peak resident memory (``rss_mb``, the kernel's ``ru_maxrss``)."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "quadfmi", "run", str(ssp), "--parameter-set", "example2",
                              "--stop-time", repr(stop_time), "--step", repr(step), "--out", str(out), *options],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=out.parent)
    error = child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_swarm: quadfmi run {ssp.name} failed: {error[-500:].decode()}")
    summary = json.loads((out / "summary.json").read_text())
    stats.update(process_seconds=wall, wall_time=summary["wall_time"], setup_time=summary["setup_time"],
                 rss_mb=usage.ru_maxrss * 1024 / 1e6)


def summary_costs(sizes, rows: int = 200) -> None:
    """The compiled run summary's CPU time a step on each size's grid formation (its slots, 2 m
    apart, jittered by 1 cm a row): every pair, and the cell grid (3 m reach, 1 m skin)."""
    from quadfmi.master.accumulator import SummaryAccumulator
    from quadfmi.formation.summary import PAIR_REACH, PAIR_SKIN
    from quadfmi.ssp.formations import slot_offsets

    print(f"run summary, CPU a step: every pair / cell grid ({PAIR_REACH:g} m reach, {PAIR_SKIN:g} m skin)")
    for n in sizes:
        slots = np.column_stack([np.array(slot_offsets(n, "grid", 2.0)), np.full(n, -5.0)])
        table = slots.reshape(1, -1) + np.random.default_rng(0).normal(scale=0.01, size=(rows, 3 * n))
        cost = []
        for reach, skin in ((0.0, 0.0), (PAIR_REACH, PAIR_SKIN)):
            acc = SummaryAccumulator(np.arange(3 * n).reshape(n, 3), [], [], [], 0.0, reach=reach, skin=skin)
            repeats = max(1, 20000 // n)
            c0 = time.process_time()
            for _ in range(repeats):
                acc.update(np.arange(rows) * 1e-3, table)
            cost.append((time.process_time() - c0) / (repeats * rows))
        print(f"{n:5d} quads: {cost[0] * 1e6:8.2f} us / {cost[1] * 1e6:8.2f} us", flush=True)


def _tools(ssp: Path, quads: list[str], args, tmp: Path) -> dict:
    """The tools as ``run(stop_time, stats)``, the master first (``quadfmi run``'s results in ``tmp``)."""
    h, positions = args.step, engines.plant_positions(quads)
    tools = {"quadfmi master": lambda T, stats: simulate(ssp, parameter_set="example2", stop_time=T, step=h,
                                                         outputs=["*_plant.x", "*_plant.y", "*_plant.z"],
                                                         stats=stats)}
    if args.command:
        for name, options in COMMANDS.items():
            tools[name] = functools.partial(command_run, ssp, h, options, tmp / "out")
    if not args.skip_tools:
        tools["libcosim"] = lambda T, stats: engines.run("libcosim", ssp, "example2", T, h, variables=positions)
        tools["ecos simulate"] = lambda T, stats: engines.run_ecos_cli(ssp, "example2", T, h, preload=args.preload,
                                                                       stats=stats, read=False)
    return tools

if __name__ == "__main__":
    main()
