"""Digests of every committed system's run: each parameter set's ``summary.json`` (its timings and
paths left out) and ``results.csv``, one line each, to compare two checkouts by ``diff``.

    python bench/summary_digests.py --stop-time 1 > digests.txt

A change that must leave every result alone (a refactoring) prints the same lines before and
after it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
from pathlib import Path

from quadfmi.paths import CHECKOUT_DIR
from quadfmi.run import run_formation

#: what differs from run to run, or from checkout to checkout, whatever the results
NOT_COMPARED = ("wall_time", "fmu_time", "setup_time", "real_time_factor", "out_dir", "ssp")


def digests(system: Path, parameter_set: str, stop_time: float, tmp: Path) -> tuple[str, str]:
    """The SHA-256 of the run's summary (as sorted JSON, :data:`NOT_COMPARED` left out) and of
    its ``results.csv``."""
    out = tmp / f"{system.name}-{parameter_set}"
    summary = run_formation(system, parameter_set=parameter_set, stop_time=stop_time, out_dir=out,
                            figures=False, report=False)
    kept = {key: value for key, value in summary.items() if key not in NOT_COMPARED}
    text = json.dumps(kept, sort_keys=True).encode()
    return hashlib.sha256(text).hexdigest(), hashlib.sha256((out / "results.csv").read_bytes()).hexdigest()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=1.0, help="stop time of each run in s (default: 1)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="quadfmi-digests-") as tmp:
        for system in sorted(p for p in (CHECKOUT_DIR / "ssp").iterdir() if p.is_dir()):
            for parameter_set in sorted(p.name for p in (system / "resources").iterdir()):
                summary, results = digests(system, parameter_set, args.stop_time, Path(tmp))
                print(f"{system.name:16s} {parameter_set:24s} summary {summary[:16]}  results {results[:16]}",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
