"""Benchmark: the paper's Example 2 through the project's master and through fmpy's simulate_ssp.

Both run the same ``build/ssp/arrowhead.ssp`` in this one process, one after the other, so
the ratio is meaningful on a shared, noisy machine even when absolute times drift; the master
also runs the FMI 3.0 archive ``build/fmi3/ssp/arrowhead.ssp`` (same binaries, FMI 3.0 calls).

    python bench/bench_cosimulation.py [--stop-time 20] [--step 0.001] [--repeat 1]

Prints, per tool: wall time, real-time factor (simulated s per wall s), ratio to the master;
for the master also the share of wall time spent outside FMU calls (time in
``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` is measured around each batch of calls).
"""

from __future__ import annotations

import argparse
import time

from quadfmi.build import build
from quadfmi.master import simulate

from quadfmi.engines import run_fmpy_ssp  # noqa: E402


def run_master(ssp, stop_time, step):
    stats = {}
    t0 = time.perf_counter()
    simulate(ssp, parameter_set="example2", stop_time=stop_time, step=step, stats=stats)
    return time.perf_counter() - t0, stats


def run_fmpy(ssp, stop_time, step):
    t0 = time.perf_counter()
    run_fmpy_ssp(ssp, "example2", stop_time=stop_time, step=step)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--skip-fmpy", action="store_true", help="only the project's master")
    args = parser.parse_args(argv)

    artefacts = build()
    ssp = artefacts["arrowhead.ssp"]
    wall, stats = run_master(ssp, args.stop_time, args.step)
    outside = 1.0 - stats["fmu_time"] / stats["wall_time"]
    rows = [("quadfmi master", wall),
            ("master, FMI 3.0", run_master(artefacts["fmi3/arrowhead.ssp"], args.stop_time, args.step)[0])]
    if not args.skip_fmpy:
        rows.append(("fmpy simulate_ssp", run_fmpy(ssp, args.stop_time, args.step)))
    print(f"Example 2, {args.stop_time:g} s at h = {args.step:g} s ({stats['steps']} steps, 12 FMU instances)")
    print(f"{'tool':<20} {'wall [s]':>9} {'RTF':>7} {'x master':>9}")
    for name, seconds in rows:
        print(f"{name:<20} {seconds:9.2f} {args.stop_time / seconds:7.2f} {seconds / wall:9.2f}")
    print(f"master: share of step-loop wall time outside FMU calls: {100 * outside:.1f} %")


if __name__ == "__main__":
    main()
