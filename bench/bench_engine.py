#!/usr/bin/env python3
"""Benchmark of the engine against another checkout of the project, side by side (a script, not a test).

    python bench/bench_engine.py [--baseline DIR] [--repeat 2] [--stop-time 20] [--quads 48]
                                 [--quads-stop-time 2] [--sweep-runs 6] [--sweep-stop-time 10]
                                 [--only example2 quads1 quads2 sweep radio1 radio2 instructions]
                                 [--radio-quads 48 ...] [--radio-stop-time 2]
                                 [--radio-recording defaults] [--write-docs]

Each measurement runs in a fresh Python process, once for this checkout and once for
``--baseline`` (another checkout, e.g. ``git worktree add /tmp/base main``, its FMUs built with
its own ``quadfmi build``), alternating, ``--repeat`` times, so that both see the same load of a
shared machine; each process imports the checkout it is given (``PYTHONPATH``) and its own
``build/`` FMUs. The measurements:

* ``example2``: :func:`quadfmi.master.simulate` of ``build/ssp/arrowhead.ssp``, Example 2,
  ``--stop-time`` s, the best of three: real-time factors of the step loop
  (``stats["wall_time"]``) and of the whole call;
* ``quads``: ``quadfmi run`` (:func:`quadfmi.run.run_formation`, no figures, no report) of a
  ``--quads`` grid formation packed from that checkout's FMUs, Example 2, ``--quads-stop-time``
  s: the step loop's real-time factor and the set-up (the whole call less the step loop, less
  what follows it: the summary's ``setup_time`` where the checkout reports it), on 1 thread and,
  for a checkout with threads, on 2;
* ``radio1``, ``radio2`` (not in the default ``--only``): ``quadfmi run`` (no figures, no report)
  of grid formations of each of ``--radio-quads`` with the radio (``quadfmi formation --radio``;
  set ``example2-20ms``), ``--radio-stop-time`` s, recording as ``--radio-recording``
  (``defaults``: ``quadfmi run``'s, what the views need as ``.npy`` above
  ``quadfmi.run.WIDE_RECORDING`` outputs; ``csv`` or ``npy``: every output), on 1 and on 2 threads: the step loop's
  real-time factor, and a digest of the results files, so that the run says whether the threads
  gave bitwise one thread's results; the two alternate, so their ratio holds on a shared machine,
  and after them ``ceiling``, what a second core gives at that moment: a busy loop in Python
  timed alone and as two processes at once, 2 x alone / together (2.0 on two free cores)
  (``--write-docs`` writes them into the page's ``bench_threads`` markers, a row per size);
* ``instructions`` (if valgrind is installed; not in the default ``--only``): callgrind's
  machine instructions per Example 2 step inside the step loop's per-component steps (the
  FMI calls and the loop's work around them; ``--toggle-collect=step_plan``), the difference
  between runs of 3 s and 1 s (so set-up cancels): a count that the machine's load does not
  change;
* ``sweep``: :func:`quadfmi.sweep.sweep` of ``--sweep-runs`` runs of Example 2
  (``--sweep-stop-time`` s, varying follower 2's ``k1``) on a ``LocalCluster`` of one worker:
  runs per minute per worker (wall clock), and per minute of the worker process's CPU time
  (its every thread: the runs and Dask's own), which other load on a shared machine
  disturbs far less than the wall clock.

Prints one line per measurement, tree and repeat, then the medians and the ratio this / baseline,
with the load (``os.getloadavg``) before each measurement.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def measure_example2(stop_time: float) -> dict:
    from quadfmi.build import build
    from quadfmi.master import simulate

    ssp = build()["arrowhead.ssp"]
    simulate(ssp, parameter_set="example2", stop_time=0.1)           # warm: the step loop built
    loop = whole = float("inf")
    for _ in range(3):                                                 # the best of three
        stats: dict = {}
        t0 = time.perf_counter()
        simulate(ssp, parameter_set="example2", stop_time=stop_time, stats=stats)
        whole = min(whole, time.perf_counter() - t0)
        loop = min(loop, stats["wall_time"])
    return {"loop_rtf": stop_time / loop, "whole_rtf": stop_time / whole}


_EXAMPLE2 = ("import sys; from quadfmi.build import build; from quadfmi.master import simulate; "
             "from quadfmi.paths import PROJECT_DIR; "
             "simulate(build(PROJECT_DIR / 'build')['arrowhead.ssp'], parameter_set='example2', "
             "stop_time=float(sys.argv[1]))")


def measure_instructions(collect: str = "step_plan") -> dict:
    import re
    import shutil

    if shutil.which("valgrind") is None:
        raise SystemExit("instructions: valgrind is not installed")
    counts = {}
    for stop_time in (1.0, 3.0):
        out = subprocess.run(["valgrind", "--tool=callgrind", f"--toggle-collect={collect}",
                              "--callgrind-out-file=/dev/null", sys.executable, "-c", _EXAMPLE2, str(stop_time)],
                             capture_output=True, text=True)
        found = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
        if out.returncode != 0 or found is None:
            raise SystemExit(f"instructions: the callgrind run failed:\n{out.stderr[-2000:]}")
        counts[stop_time] = int(found.group(1))
    return {"instructions_per_step": (counts[3.0] - counts[1.0]) / 2000.0}


def _formation_archive(n_quads: int, folder: Path, radio: bool = False) -> Path:
    from quadfmi.build import build
    from quadfmi.ssp.formations import generate_formation, with_radio
    from quadfmi.ssp.writer import pack_ssp, write_formation_sources

    fmus = build()["QuadPlant.fmu"].parent
    formation = generate_formation(n_quads, layout="grid")
    formation = with_radio(formation) if radio else formation
    source = write_formation_sources(formation, folder / formation.name)
    return pack_ssp(source, fmus, folder / f"{formation.name}.ssp")


def measure_quads(n_quads: int, stop_time: float, threads: int | None) -> dict:
    import inspect

    from quadfmi.run import run_formation

    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-engine-") as tmp:
        ssp = _formation_archive(n_quads, Path(tmp))
        extra = {} if threads is None else {"threads": threads}
        if "report" in inspect.signature(run_formation).parameters:
            extra["report"] = False
        t0 = time.perf_counter()
        summary = run_formation(ssp, parameter_set="example2", stop_time=stop_time, figures=False,
                                out_dir=Path(tmp) / "out", **extra)
        whole = time.perf_counter() - t0
    return {"loop_rtf": stop_time / summary["wall_time"], "whole_s": whole,
            "setup_s": summary.get("setup_time", whole - summary["wall_time"]),
            "threads": summary.get("threads", 1)}


#: the radio link of the ``radio`` measurements (docs/radio.md)
RADIO_SET = "example2-20ms"


def measure_radio(n_quads: int, stop_time: float, threads: int, recording: str = "defaults") -> dict:
    import hashlib

    from quadfmi.run import run_formation

    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-engine-") as tmp:
        ssp = _formation_archive(n_quads, Path(tmp), radio=True)
        out = Path(tmp) / "out"
        every_output = {} if recording == "defaults" else {"outputs": ["*"], "results_format": recording}
        summary = run_formation(ssp, parameter_set=RADIO_SET, stop_time=stop_time, figures=False, report=False,
                                out_dir=out, threads=threads, **every_output)
        digest = hashlib.sha256()
        for path in sorted(out.glob("results*")):
            digest.update(path.name.encode() + path.read_bytes())
    return {"loop_rtf": stop_time / summary["wall_time"], "threads": summary["threads"],
            "digest": digest.hexdigest()[:16]}


def _busy(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t0


def measure_ceiling(n: int = 5_000_000) -> dict:
    import multiprocessing

    alone = _busy(n)
    with multiprocessing.Pool(2) as pool:
        pool.map(_busy, [1000, 1000])                    # both workers started
        t0 = time.perf_counter()
        pool.map(_busy, [n, n], chunksize=1)
        together = time.perf_counter() - t0
    return {"ceiling": 2.0 * alone / together}


def radio_table(results: dict, args) -> list:
    """The ``radio1``/``radio2`` rows, one per size: each thread count's loop RTF per repeat, the
    ratio of their medians (2 threads / 1) and whether every run's results were the same bytes."""
    rows = []
    for quads in args.radio_quads:
        one, two = results.get((f"radio1@{quads}", "this"), []), results.get((f"radio2@{quads}", "this"), [])
        if not one or not two:
            continue
        ratio = statistics.median(r["loop_rtf"] for r in two) / statistics.median(r["loop_rtf"] for r in one)
        bitwise = len({r["digest"] for r in one + two}) == 1
        print(f"  radio {quads} quads: 2 threads / 1 thread {ratio:.2f}x, bitwise {bitwise}")
        rtfs = [", ".join(f"{r['loop_rtf']:.3g}" for r in runs) for runs in (one, two)]
        ceiling = statistics.median(r["ceiling"] for r in results.get((f"ceiling@{quads}", "this"), [{"ceiling": 0.0}]))
        print(f"  radio {quads} quads: two busy processes {ceiling:.2f}x")
        rows.append([f"{quads} quads, {args.radio_stop_time:g} s, {args.radio_recording}", *rtfs, f"{ratio:.2f}", f"{ceiling:.2f}",
                     "yes" if bitwise else "**no**"])
    return rows


def measure_sweep(runs: int, stop_time: float) -> dict:
    import numpy as np
    from distributed import Client, LocalCluster

    from quadfmi.build import build
    from quadfmi.sweep import sweep

    ssp = build()["arrowhead.ssp"]
    values = [float(v) for v in np.linspace(2.0, 4.0, runs)]
    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-engine-") as scratch:
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                          local_directory=scratch) as cluster, Client(cluster) as client:
            sweep(ssp, parameter_set="example2", vary={"follower2_supervisor.k1": values[:1]},
                  stop_time=0.1, client=client, out_dir=Path(scratch) / "warm", figure=False)
            cpu = _worker_cpu(client)
            t0 = time.perf_counter()
            table = sweep(ssp, parameter_set="example2", vary={"follower2_supervisor.k1": values},
                          stop_time=stop_time, client=client, out_dir=Path(scratch) / "out", figure=False)
            wall = time.perf_counter() - t0
            cpu = _worker_cpu(client) - cpu
    if not (table["status"] == "ok").all():
        raise SystemExit(f"a run failed: {table.loc[table['status'] != 'ok', 'message'].iloc[0]}")
    return {"runs_per_min_per_worker": 60.0 * runs / wall, "runs_per_worker_cpu_min": 60.0 * runs / cpu}


def _worker_cpu(client) -> float:
    """The CPU seconds the cluster's one worker process has used so far (all its threads)."""
    [seconds] = client.run(time.process_time).values()
    return seconds


def run_in(tree: Path, what: str, args) -> dict:
    """One measurement in a fresh process importing ``tree``'s quadfmi."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    load = os.getloadavg()[0]
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--measure", what,
                          *sys.argv[1:]], env=env, cwd=tree, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{tree}: {what} failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["load"] = load
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout to compare with")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--quads", type=int, default=48)
    ap.add_argument("--quads-stop-time", type=float, default=2.0)
    ap.add_argument("--sweep-runs", type=int, default=6)
    ap.add_argument("--sweep-stop-time", type=float, default=10.0)
    ap.add_argument("--radio-quads", type=int, nargs="+", default=[48])
    ap.add_argument("--radio-stop-time", type=float, default=2.0)
    ap.add_argument("--radio-recording", choices=("defaults", "csv", "npy"), default="defaults",
                    help="the radio runs' recording: quadfmi run's defaults, or every output as csv or npy")
    ap.add_argument("--only", nargs="+", default=["example2", "quads1", "quads2", "sweep"])
    ap.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--write-docs", action="store_true",
                    help="write the medians into docs/benchmarks.md (between its bench_engine markers)")
    args = ap.parse_args(argv)
    if args.measure is not None:
        what = args.measure
        if what == "example2":
            result = measure_example2(args.stop_time)
        elif what == "instructions":
            result = measure_instructions()
        elif what.startswith("ceiling"):
            result = measure_ceiling()
        elif what.startswith("radio"):                   # radio<threads>@<quads>
            threads, quads = what[5:].split("@")
            result = measure_radio(int(quads), args.radio_stop_time, int(threads), args.radio_recording)
        elif what.startswith("quads"):
            result = measure_quads(args.quads, args.quads_stop_time, None if what == "quads" else int(what[5:]))
        else:
            result = measure_sweep(args.sweep_runs, args.sweep_stop_time)
        print(json.dumps(result))
        return 0
    trees = [("this", HERE)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    results: dict = {}
    load_before = os.getloadavg()
    radio = [what for what in args.only if what.startswith("radio")]
    runs = [f"{what}@{quads}" for quads in args.radio_quads for what in radio + ["ceiling"] * bool(radio)]
    runs += [what for what in args.only if not what.startswith("radio")]
    for _ in range(args.repeat):
        for what in runs:
            for label, tree in trees:
                if label == "baseline" and "@" in what:      # 1 thread against 2, here
                    continue
                # the baseline may have no threads: its quads run once, on its one thread
                if label == "baseline" and what.startswith("quads"):
                    if what != "quads1":
                        continue
                    what_here = "quads"
                else:
                    what_here = what
                r = run_in(tree, what_here, args)
                results.setdefault((what, label), []).append(r)
                print(f"{what:9s} {label:9s} " + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                                         for k, v in r.items()), flush=True)
    print("medians (this / baseline):")
    rows = []
    for what in (w for w in args.only if not w.startswith("radio")):
        mine = results.get((what, "this"), [])
        base = results.get((what, "baseline"), [])
        for key in (k for k in (mine[0] if mine else {}) if k not in ("load", "threads", "digest")):
            m = statistics.median(r[key] for r in mine)
            line = f"  {what:9s} {key:24s} this {m:9.3g}"
            row = [f"`{what}`", f"`{key}`", f"{m:.3g}"]
            if base and key in base[0]:
                b = statistics.median(r[key] for r in base)
                line += f"  baseline {b:9.3g}  ratio {m / b:6.2f}"
                row += [f"{b:.3g}", f"{m / b:.2f}"]
            elif base:
                row += ["", ""]
            rows.append(row)
            print(line)
    threads_rows = radio_table(results, args)
    if args.write_docs:
        from page import BENCHMARKS, markdown_table, write_table

        header = ["measurement", "median of", "this"] + (["baseline", "ratio"] if args.baseline else [])
        if rows:
            write_table(BENCHMARKS, "bench_engine", markdown_table(header, rows, "ll" + "r" * (len(header) - 2)),
                        load=load_before)
        if threads_rows:
            write_table(BENCHMARKS, "bench_threads",
                        markdown_table([f"`quadfmi run`, `{RADIO_SET}`", "loop RTF, 1 thread", "2 threads", "ratio",
                                        "2 busy processes", "bitwise"], threads_rows, "lrrrrl"), load=load_before)
        print(f"written into {BENCHMARKS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
