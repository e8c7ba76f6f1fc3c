"""The supervision table of docs/supervision.md: minimum distance per pair and formation error,
without supervision (example1), with the paper's rule (example2) and with the barrier filter
(cbf), on the arrowhead, the six-quad system and the crossing scenario, run by the master.

Run from the repository (after ``python -m quadfmi build``)::

    PYTHONPATH=. python bench/supervision_table.py [--build build] [--stop-time 20]

Prints a Markdown table (one row per system and set) and, per run, the closest pair and the
supervisor activations.  The co-simulations are long (pythonfmu controllers: minutes in all),
which is why this is a script and not a test.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from quadfmi.master import simulate
from quadfmi.formation.summary import summarize

SYSTEMS = ("arrowhead", "sixquad", "crossing")
SETS = ("example1", "example2", "cbf")


def run(archive: Path, parameter_set: str, stop_time: float) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the reciprocal wiring's algebraic-loop notice
        result = simulate(archive, parameter_set=parameter_set, stop_time=stop_time)
    return summarize(result)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=Path, default=Path("build"))
    parser.add_argument("--stop-time", type=float, default=20.0)
    args = parser.parse_args()
    print("| system | set | min distance per pair (m) | closest pair (m) | formation error RMS, t >= T/2 (m) |")
    print("|---|---|---|---|---|")
    for system in SYSTEMS:
        for parameter_set in SETS:
            summary = run(args.build / "ssp" / f"{system}.ssp", parameter_set, args.stop_time)
            pairs = summary["pairs"]
            closest = min(pairs, key=lambda p: p["min_distance"])
            per_pair = ", ".join(f"{p['a']}-{p['b']} {p['min_distance']:.3f}" for p in pairs)
            rms = ", ".join(f"{e['quad']} {e['rms']:.3f}" for e in summary["formation_error_rms"])
            print(f"| {system} | {parameter_set} | {per_pair} | {closest['min_distance']:.3f} "
                  f"({closest['a']}-{closest['b']}, t = {closest['t_min']:.2f} s) | {rms} |", flush=True)


if __name__ == "__main__":
    main()
