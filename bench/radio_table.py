"""The radio table of docs/radio.md: the closest pair of the arrowhead and the crossing heard over
each link of :data:`quadfmi.ssp.formations.RADIO_LINKS`, beside the directly wired system, for
the paper's rule (``example2``) and the barrier filter (``cbf``), run by the master.

Run from the repository (after ``python -m quadfmi build``)::

    PYTHONPATH=. python bench/radio_table.py [--build build] [--stop-time 20]

Prints a Markdown table: one row per system and method, one column per link; then the arrowhead's
largest departure from the direct run over 5 s through a loss-free radio of L = 1, 2, 4, 8 steps.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from quadfmi.master import simulate
from quadfmi.formation.summary import summarize
from quadfmi.ssp.formations import RADIO_LINKS

SYSTEMS = ("arrowhead", "crossing")
METHODS = ("example2", "cbf")


def closest(archive: Path, parameter_set: str, stop_time: float) -> str:
    """The closest pair's distance and time of one run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the direct systems' algebraic-loop notice
        summary = summarize(simulate(archive, parameter_set=parameter_set, stop_time=stop_time))
    pair = min(summary["pairs"], key=lambda p: p["min_distance"])
    return f"{pair['min_distance']:.3f} ({pair['t_min']:.2f} s)"


def departure(build: Path, method: str, latency: int, stop_time: float = 5.0) -> float:
    """The largest distance (m) between a quad of the arrowhead and itself in the direct run when
    its neighbours are heard through a loss-free radio of ``latency`` steps."""
    quads = ("leader", "follower1", "follower2")
    outputs = [f"{q}_plant.{a}" for q in quads for a in "xyz"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = simulate(build / "ssp" / "arrowhead.ssp", parameter_set=method, stop_time=stop_time, outputs=outputs)
        heard = simulate(build / "ssp" / "arrowhead-radio.ssp", parameter_set=f"{method}-ideal", stop_time=stop_time,
                         outputs=outputs, start_values={f"{q}_radio.latency": latency for q in quads[1:]})
    return max(float(np.max(np.abs(direct[c] - heard[c]))) for c in outputs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=Path, default=Path("build"))
    parser.add_argument("--stop-time", type=float, default=20.0)
    args = parser.parse_args()
    print("| system | set | direct | " + " | ".join(link.name for link in RADIO_LINKS) + " |")
    print("|---|---|---|" + "---|" * len(RADIO_LINKS))
    for system in SYSTEMS:
        for method in METHODS:
            cells = [closest(args.build / "ssp" / f"{system}.ssp", method, args.stop_time)]
            cells += [closest(args.build / "ssp" / f"{system}-radio.ssp", f"{method}-{link.name}", args.stop_time)
                      for link in RADIO_LINKS]
            print(f"| {system} | {method} | " + " | ".join(cells) + " |", flush=True)
    latencies = (1, 2, 4, 8)
    print("\n| arrowhead, 5 s | " + " | ".join(f"L = {L}" for L in latencies) + " |")
    print("|---|" + "---|" * len(latencies))
    for method in METHODS:
        print(f"| {method} | " + " | ".join(f"{1e3 * departure(args.build, method, L):.2f} mm" for L in latencies)
              + " |", flush=True)


if __name__ == "__main__":
    main()
