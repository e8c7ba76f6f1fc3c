"""Benchmark: formations of 3 to 48 quads in the project's master, in ecos and in libcosim.

For each size a grid formation is generated (:func:`quadfmi.ssp.formations.generate_formation`),
packed with the built FMUs, and the same ``.ssp`` runs its ``example2`` set in:

* the project's master (:func:`quadfmi.master.simulate`), recording the plant positions; the
  master's step loop (``stats["wall_time"]``) is also set against the time spent inside the
  FMUs' own calls (``stats["fmu_time"]``, measured around every fmi2SetReal/DoStep/GetReal from
  the compiled loop): that sum is the limit of the architecture, the rest is the master's own;
* libcosim (``libcosimpy``, ``simulate_until`` with a time-series observer of the positions);
* the native ``ecos simulate`` command line (``--noParallel`` off; it writes every output).

All in one run, one after the other, so the ratios hold on a shared, noisy machine.

    python bench/bench_swarm.py [--sizes 3 6 12 24 48] [--stop-time 5] [--step 0.001]

Prints per size and tool the wall time of the whole run (loading included), its real-time factor
(simulated s per wall s), and the tool's time relative to the master's.
"""

from __future__ import annotations

import argparse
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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 6, 12, 24, 48])
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--skip-tools", action="store_true", help="only the project's master")
    parser.add_argument("--preload", action="store_true",
                        help="LD_PRELOAD libpython for ecos (needed with pythonfmu controllers only)")
    args = parser.parse_args(argv)

    fmu_dir = build(PROJECT_DIR / "build")["QuadPlant.fmu"].parent
    T, h = args.stop_time, args.step
    print(f"example2 of generated grid formations, {T:g} s at h = {h:g} s ({round(T / h)} steps)")
    print(f"{'quads':>5} {'FMUs':>5} {'tool':<16} {'wall [s]':>9} {'RTF':>8} {'x master':>9}"
          f" {'loop RTF':>9} {'own/FMU':>8}")
    with tempfile.TemporaryDirectory(prefix="quadfmi-swarm-") as tmp:
        for n in args.sizes:
            formation = generate_formation(n, layout="grid")
            source = write_formation_sources(formation, Path(tmp) / formation.name)
            ssp = pack_ssp(source, fmu_dir, Path(tmp) / f"{formation.name}.ssp")
            positions = plant_positions(q.name for q in formation.quads)
            stats: dict = {}
            master = timed(simulate, ssp, parameter_set="example2", stop_time=T, step=h,
                           outputs=["*_plant.x", "*_plant.y", "*_plant.z"], stats=stats)
            own = (stats["wall_time"] - stats["fmu_time"]) / stats["fmu_time"]
            print(f"{n:5d} {4 * n:5d} {'quadfmi master':<16} {master:9.2f} {T / master:8.2f} {1.0:9.2f}"
                  f" {T / stats['wall_time']:9.2f} {100 * own:7.1f}%")
            if args.skip_tools:
                continue
            for name, run in (("libcosim", lambda: run_libcosim(ssp, "example2", T, h, variables=positions)),
                              ("ecos simulate", lambda: run_ecos_cli(ssp, "example2", T, h, preload=args.preload))):
                seconds = timed(run)
                print(f"{n:5d} {4 * n:5d} {name:<16} {seconds:9.2f} {T / seconds:8.2f} {seconds / master:9.2f}")


if __name__ == "__main__":
    main()
