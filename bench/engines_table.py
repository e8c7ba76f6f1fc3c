"""Example 1's collision and Example 2's closest pair in every engine: the table of docs/interop.md.

Each engine (:data:`quadfmi.engines.ENGINES`; the master in both coupling algorithms) runs the
arrowhead archive at 1 ms to the stop time, recording the plant positions at every step. For
Example 1 (supervisors off) the row gives the first time the followers are closer than the
summary's collision distance (0.1 m) and their closest approach; for Example 2 (supervisors on)
the closest pair of the whole run and when.

    python bench/engines_table.py [--stop-time 20] [--step 0.001]
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

import numpy as np

from quadfmi import engines
from quadfmi.build import build
from quadfmi.formation.summary import COLLISION_DISTANCE


def distance(result: np.ndarray, a: str, b: str) -> np.ndarray:
    return np.linalg.norm(np.column_stack([result[f"{a}_plant.{x}"] - result[f"{b}_plant.{x}"] for x in "xyz"]),
                          axis=1)


def example1(result: np.ndarray) -> str:
    d = distance(result, "follower1", "follower2")
    close = np.flatnonzero(d < COLLISION_DISTANCE)
    first = f"{result['time'][close[0]]:.3f} s" if len(close) else "none"
    return f"{first} | {d.min():.4f} m at {result['time'][np.argmin(d)]:.3f} s"


def example2(result: np.ndarray) -> str:
    pairs = {(a, b): distance(result, a, b) for a, b in itertools.combinations(engines.common.QUADS, 2)}
    (a, b), d = min(pairs.items(), key=lambda item: item[1].min())
    return f"d({a}, {b}) {d.min():.4f} m at {result['time'][np.argmin(d)]:.3f} s"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    args = parser.parse_args(argv)
    engines.exit_unless_installed(__file__)
    ssp = build()["arrowhead.ssp"]
    runs = [("master, Gauss-Seidel", "master", {}), ("master, Jacobi", "master", {"algorithm": "jacobi"})]
    runs += [(name, name, {}) for name in engines.ENGINES if name != "master"]
    positions = engines.plant_positions()
    print(f"| engine | Example 1: followers closer than {COLLISION_DISTANCE:g} m from | Example 1: closest "
          "| Example 2: closest pair | wall [s] |")
    print("|---|---|---|---|---:|")
    for label, name, options in runs:
        started = time.perf_counter()
        cells = []
        for parameter_set, describe in (("example1", example1), ("example2", example2)):
            if options:
                result = engines.run_master(ssp, parameter_set, args.stop_time, args.step, variables=positions,
                                            **options)
            else:
                result = engines.run(name, ssp, parameter_set, args.stop_time, args.step, variables=positions)
            cells.append(describe(result))
        print(f"| {label} | {' | '.join(cells)} | {time.perf_counter() - started:.1f} |", flush=True)
    print(f"\n{args.stop_time:g} s at h = {args.step:g} s, load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
