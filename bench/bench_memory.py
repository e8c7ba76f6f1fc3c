"""Benchmark: peak memory of long runs, through the API and through ``quadfmi run``.

Issue 10's goal, through the API: Example 2 for 1000 s at its 1 ms step (10^6 steps, 12 FMU
instances), every output of every FMU recorded at every step and streamed to a ``.npy`` file
(``simulate(results_file=...)``, :mod:`quadfmi.master.results`), stays under 300 MB resident.

Issue 17's goal, through the command line: ``quadfmi run`` of Example 2 for 10^6 steps
(``--stop-time 1000``) with its default options (results.csv every 10 ms, the figures, the
report), and the same with ``--results-format npy``, each under 300 MB resident (the figures are
drawn from a decimated copy kept while stepping, nothing is read back whole).

Each run is a fresh process: ``python -c`` calling :func:`quadfmi.master.simulate` (``api``), or
``/usr/bin/time -v quadfmi run ...`` (``csv``, ``npy``: the peak is the one ``time`` reports, its
"Maximum resident set size"). The baseline, in the same run, is the same run for
``--baseline-time`` s: bounded memory means the long run's peak is the short one's, not
proportional to its length.

    PYTHONPATH=. python bench/bench_memory.py [--stop-time 1000] [--baseline-time 10] [--limit-mb 300]
                                              [--paths api csv npy]

Prints, per path and run: simulated time, wall time, peak RSS, the results file's size; then per
path the ratio of the two peaks and whether the long run stayed under ``--limit-mb``. Exit 1 if
one did not.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadfmi.build import build
from quadfmi.paths import PROJECT_DIR, build_dir

CHILD = """
import json, sys
import numpy as np
from quadfmi.master import simulate
ssp, stop_time, results_file = sys.argv[1], float(sys.argv[2]), sys.argv[3]
stats = {}
simulate(ssp, parameter_set="example2", stop_time=stop_time, results_file=results_file, stats=stats)
print(json.dumps({"steps": stats["steps"]}))
"""


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(PROJECT_DIR), os.environ.get("PYTHONPATH")])))


def measure_api(ssp: Path, stop_time: float, folder: Path) -> dict:
    """``simulate`` of Example 2 for ``stop_time`` s in a child process, every output at every step
    into ``folder/results.npy``; its peak RSS (the kernel's ``ru_maxrss`` of that child), wall
    time and file size."""
    results_file = folder / "results.npy"
    t0 = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(ssp), repr(stop_time), str(results_file)],
                             stdout=subprocess.PIPE, env=_env(), text=True)
    child.stdout.read()
    _, status, usage = os.wait4(child.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_memory: the {stop_time:g} s API run failed")
    return {"wall": time.perf_counter() - t0, "peak_rss_mb": usage.ru_maxrss * 1024 / 1e6,
            "file_mb": results_file.stat().st_size / 1e6}


def measure_command(ssp: Path, stop_time: float, folder: Path, results_format: str) -> dict:
    """``/usr/bin/time -v quadfmi run`` of Example 2 for ``stop_time`` s with the default options
    but ``--results-format``; its peak RSS (as ``time`` reports it), wall time and file size."""
    out = folder / "out"
    t0 = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-v", sys.executable, "-m", "quadfmi", "run", str(ssp),
                           "--parameter-set", "example2", "--stop-time", repr(stop_time),
                           "--results-format", results_format, "--out", str(out)],
                          capture_output=True, text=True, env=_env(), cwd=folder)
    if proc.returncode != 0:
        raise SystemExit(f"bench_memory: the {stop_time:g} s {results_format} run failed: {proc.stderr[-500:]}")
    peak_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr).group(1))
    summary = json.loads((out / "summary.json").read_text())
    return {"wall": time.perf_counter() - t0, "peak_rss_mb": peak_kb * 1024 / 1e6,
            "file_mb": (out / summary["results"]).stat().st_size / 1e6}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=1000.0)
    parser.add_argument("--baseline-time", type=float, default=10.0)
    parser.add_argument("--limit-mb", type=float, default=300.0)
    parser.add_argument("--paths", nargs="+", choices=("api", "csv", "npy"), default=["api", "csv", "npy"])
    args = parser.parse_args(argv)

    ssp = build()["arrowhead.ssp"]
    labels = {"api": "simulate(), every output every step, .npy",
              "csv": "quadfmi run (defaults: results.csv every 10 ms, figures, report)",
              "npy": "quadfmi run --results-format npy"}
    print(f"Example 2 at h = 1 ms, one process per run ({os.getloadavg()[0]:.1f} load)")
    print(f"{'path':>5} {'simulated [s]':>13} {'wall [s]':>9} {'peak RSS [MB]':>13} {'file [MB]':>10}")
    failed = False
    for path in args.paths:
        runs = []
        for stop_time in (args.baseline_time, args.stop_time):
            with tempfile.TemporaryDirectory(prefix="bench_memory_", dir=build_dir()) as tmp:
                run = (measure_api(ssp, stop_time, Path(tmp)) if path == "api"
                       else measure_command(ssp, stop_time, Path(tmp), path))
            runs.append(run)
            print(f"{path:>5} {stop_time:13g} {run['wall']:9.1f} {run['peak_rss_mb']:13.1f} {run['file_mb']:10.1f}")
        within = runs[1]["peak_rss_mb"] < args.limit_mb
        failed |= not within
        print(f"{path:>5}: {labels[path]}: peak RSS {args.stop_time:g} s / {args.baseline_time:g} s "
              f"{runs[1]['peak_rss_mb'] / runs[0]['peak_rss_mb']:.3f}, "
              f"under {args.limit_mb:g} MB: {'yes' if within else 'NO'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
