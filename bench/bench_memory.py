"""Benchmark: peak memory of a long run that records every output at every step into a ``.npy`` file.

Issue 10's goal: Example 2 for 1000 s at its 1 ms step (10^6 steps, 12 FMU instances), every
output of every FMU recorded at every step and streamed to a ``.npy`` file
(``simulate(results_file=...)``, :mod:`quadfmi.master.results`), stays under 300 MB resident.

Each run is a fresh Python process (``python -c``) that calls :func:`quadfmi.master.simulate`;
its peak resident set size is the kernel's ``ru_maxrss`` of that child (``os.wait4``, so no
other child counts). The baseline, in the same run, is the same call for ``--baseline-time`` s:
bounded memory means the long run's peak is the short one's, not proportional to its length.

    PYTHONPATH=. python bench/bench_memory.py [--stop-time 1000] [--baseline-time 10] [--limit-mb 300]

Prints, per run: simulated time, steps, wall time, peak RSS, the file's size and columns; then the
ratio of the two peaks and whether the long run stayed under ``--limit-mb``. Exit 1 if it did not.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadfmi.fmu.build import build
from quadfmi.paths import PROJECT_DIR

CHILD = """
import json, sys
import numpy as np
from quadfmi.master import simulate
ssp, stop_time, results_file = sys.argv[1], float(sys.argv[2]), sys.argv[3]
stats = {}
simulate(ssp, parameter_set="example2", stop_time=stop_time, results_file=results_file, stats=stats)
header = np.load(results_file, mmap_mode="r")
print(json.dumps({"steps": stats["steps"], "rows": len(header), "columns": len(header.dtype.names) - 1}))
"""


def measure_run(ssp: Path, stop_time: float, results_file: Path) -> dict:
    """Run Example 2 for ``stop_time`` s in a child process; its peak RSS, wall time and file size.

    Parameters
    ----------
    ssp : path
        The ``arrowhead.ssp`` archive.
    stop_time : float
        Simulated time in s (at the SSD's 1 ms step).
    results_file : path
        The ``.npy`` file the child streams every output into (removed afterwards).

    Returns
    -------
    dict
        ``steps``, ``rows``, ``columns`` (from the child), ``wall`` [s], ``peak_rss_mb`` and
        ``file_mb`` [10^6 bytes].
    """
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(PROJECT_DIR),
                                                                      os.environ.get("PYTHONPATH")])))
    t0 = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(ssp), repr(stop_time), str(results_file)],
                             stdout=subprocess.PIPE, env=env, text=True)
    out = child.stdout.read()
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if child.returncode != 0:
        raise SystemExit(f"bench_memory: the {stop_time:g} s run exited {child.returncode}")
    result = json.loads(out)
    result.update(wall=wall, peak_rss_mb=usage.ru_maxrss * 1024 / 1e6,  # ru_maxrss is in KiB on Linux
                  file_mb=results_file.stat().st_size / 1e6)
    results_file.unlink()
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=1000.0)
    parser.add_argument("--baseline-time", type=float, default=10.0)
    parser.add_argument("--limit-mb", type=float, default=300.0)
    args = parser.parse_args(argv)

    ssp = build(PROJECT_DIR / "build")["arrowhead.ssp"]
    with tempfile.TemporaryDirectory(prefix="bench_memory_", dir=PROJECT_DIR / "build") as tmp:
        runs = [(stop_time, measure_run(ssp, stop_time, Path(tmp) / f"results_{stop_time:g}.npy"))
                for stop_time in (args.baseline_time, args.stop_time)]
    print("Example 2 at h = 1 ms, every output recorded at every step into a .npy file, one process per run")
    print(f"{'simulated [s]':>13} {'steps':>8} {'columns':>7} {'wall [s]':>9} {'peak RSS [MB]':>13} {'file [MB]':>10}")
    for stop_time, run in runs:
        print(f"{stop_time:13g} {run['steps']:8d} {run['columns']:7d} {run['wall']:9.1f} "
              f"{run['peak_rss_mb']:13.1f} {run['file_mb']:10.1f}")
    (_, baseline), (_, long_run) = runs
    print(f"peak RSS {args.stop_time:g} s / {args.baseline_time:g} s: {long_run['peak_rss_mb'] / baseline['peak_rss_mb']:.3f}")
    within = long_run["peak_rss_mb"] < args.limit_mb
    print(f"{args.stop_time:g} s run under {args.limit_mb:g} MB resident: {'yes' if within else 'NO'}")
    return 0 if within else 1


if __name__ == "__main__":
    sys.exit(main())
