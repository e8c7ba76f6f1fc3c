#!/usr/bin/env python3
"""Benchmark of the step-by-step API against :func:`quadfmi.master.simulate`, side by side (a script,
not a test).

    python bench/bench_api.py [--stop-time 20] [--repeat 5] [--calls 20000]

In one process, on ``build/ssp/arrowhead.ssp`` (Example 2, every output recorded every 10 ms, as
``quadfmi run`` records them):

* ``run_until``: :class:`quadfmi.master.Simulation` run to ``--stop-time`` with one ``run_until``,
  against :func:`~quadfmi.master.simulate` of the same run, alternating (each first in turn),
  ``--repeat`` times each:
  the step loop's wall time (``stats["wall_time"]``) and the whole call's, their medians and the
  ratio simulate / run_until (the API's speed as a fraction of simulate's; the goal is >= 0.95);
* ``step(1)``: ``--calls`` calls of ``sim.step(1)``: the wall time per call, and what a call
  costs over a step inside a ``run_until`` (the same steps, the loop's wall time per step).

Prints each run, then the medians and ratios, with the load (``os.getloadavg``) before each.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from quadfmi.build import build
from quadfmi.master import Simulation, simulate

RUN = dict(parameter_set="example2", output_interval=0.01)


def time_simulate(ssp, stop_time: float) -> tuple[float, float]:
    """The loop's and the whole call's wall time of :func:`simulate`."""
    stats: dict = {}
    t0 = time.perf_counter()
    simulate(ssp, stop_time=stop_time, stats=stats, **RUN)
    return stats["wall_time"], time.perf_counter() - t0


def time_run_until(ssp, stop_time: float) -> tuple[float, float]:
    """The same through :class:`Simulation` and one ``run_until``."""
    stats: dict = {}
    t0 = time.perf_counter()
    with Simulation(ssp, stop_time=stop_time, stats=stats, **RUN) as sim:
        sim.run_until(stop_time)
        sim.results
    return stats["wall_time"], time.perf_counter() - t0


def time_single_steps(ssp, calls: int) -> float:
    """Wall time of ``calls`` calls of ``step(1)`` (the set-up not counted)."""
    with Simulation(ssp, stop_time=calls * 0.001, **RUN) as sim:
        t0 = time.perf_counter()
        for _ in range(calls):
            sim.step(1)
        return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args(argv)
    ssp = build()["arrowhead.ssp"]
    simulate(ssp, stop_time=0.1, **RUN)                      # warm: the step loop built and loaded
    runs = {"simulate": [], "run_until": []}
    pair = (("simulate", time_simulate), ("run_until", time_run_until))
    for i in range(args.repeat):
        for name, measure in pair if i % 2 == 0 else pair[::-1]:    # each goes first as often
            load = os.getloadavg()[0]
            loop, whole = measure(ssp, args.stop_time)
            runs[name].append((loop, whole))
            print(f"{name:9s} #{i}: loop {loop:.4f} s, whole {whole:.3f} s (load {load:.2f})")
    median = {name: [statistics.median(r[j] for r in values) for j in (0, 1)] for name, values in runs.items()}
    print(f"medians over {args.repeat} ({args.stop_time:g} s of Example 2 at 1 ms):")
    for j, what in enumerate(("loop", "whole")):
        s, r = median["simulate"][j], median["run_until"][j]
        print(f"  {what:5s}: simulate {s:.4f} s, run_until {r:.4f} s, speed simulate / run_until = {s / r:.3f}")
    load = os.getloadavg()[0]
    single = time_single_steps(ssp, args.calls)
    per_step_in_loop = median["run_until"][0] / round(args.stop_time / 0.001)
    per_call = single / args.calls
    print(f"step(1) x {args.calls}: {single:.3f} s, {per_call * 1e6:.1f} us per call; a step inside "
          f"run_until {per_step_in_loop * 1e6:.1f} us: {(per_call - per_step_in_loop) * 1e6:.1f} us "
          f"per call over it (load {load:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
