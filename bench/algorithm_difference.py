#!/usr/bin/env python3
"""How far the coupling algorithms are apart, and the master in Jacobi from libcosim (a script, not a test).

    python bench/algorithm_difference.py [--stop-time 20] [--steps 0.001 0.0005]

For Example 1 and Example 2 (``build/ssp/arrowhead.ssp``), at each step h: the largest difference
of any plant position between the master in Gauss-Seidel and in Jacobi over the run, the closest
approach of the followers (the examples' pair) and its time under each algorithm (:class:`quadfmi.formation.summary.RunSummary`), and, when
``libcosimpy`` is installed, the largest position difference between the master in Jacobi and
libcosim (``quadfmi.engines``) at the same h. Prints one line per set and step.
"""

from __future__ import annotations

import argparse

import numpy as np

from quadfmi.build import build
from quadfmi.master import simulate
from quadfmi.formation.summary import RunSummary

from quadfmi import engines  # noqa: E402


def followers_closest(summary: RunSummary) -> tuple[float, float]:
    """The followers' closest approach (the pair of the paper's examples) and its time."""
    pair = next(p for p in summary.result()["pairs"] if {p["a"], p["b"]} == {"follower1", "follower2"})
    return pair["min_distance"], pair["t_min"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--steps", type=float, nargs="+", default=[0.001, 0.0005])
    args = ap.parse_args(argv)
    ssp = build()["arrowhead.ssp"]
    positions = engines.plant_positions()
    for parameter_set in ("example1", "example2"):
        for h in args.steps:
            runs, summaries = {}, {}
            for algorithm in ("gauss-seidel", "jacobi"):
                summaries[algorithm] = RunSummary(0.0, args.stop_time)
                runs[algorithm] = simulate(ssp, parameter_set=parameter_set, stop_time=args.stop_time, step=h,
                                           algorithm=algorithm, outputs=positions,
                                           observers=[summaries[algorithm]])
            gap = max(float(np.max(np.abs(runs["gauss-seidel"][c] - runs["jacobi"][c]))) for c in positions)
            line = f"{parameter_set} h = {h:g} s: max |GS - Jacobi| {gap:.3e} m"
            for algorithm, summary in summaries.items():
                d, t = followers_closest(summary)
                line += f"; {algorithm}: followers closest {d:.4f} m at {t:.3f} s"
            try:
                theirs = engines.run_libcosim(ssp, parameter_set, args.stop_time, h, variables=positions)
            except ImportError:
                theirs = None
            if theirs is not None:
                lc = max(float(np.max(np.abs(runs["jacobi"][c] - theirs[c]))) for c in positions)
                line += f"; max |Jacobi - libcosim| {lc:.1e} m"
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
