"""Benchmark: sweep throughput (runs per minute) with 1 and 2 Dask worker processes, in one run.

The same grid (``--runs`` values of follower 2's ``k1``, Example 2, ``--stop-time`` s at the
SSD's 1 ms step) is swept by :func:`quadfmi.sweep.sweep` on a ``LocalCluster`` of 1 worker
process and on one of 2, each started before its clock starts; ``--repeat`` alternates the two,
so that both see the same load of a shared machine. Each sweep writes into a fresh temporary
folder (nothing is resumed).

    PYTHONPATH=. python bench/bench_sweep.py [--runs 12] [--stop-time 5] [--repeat 2]

Prints each sweep's wall time and runs per minute, the ratio 2 workers / 1 worker per repeat and
over all (the issue's goal: at least 1.7 on 2 cores), the mean wall time of one run on its worker
(``wall_seconds``: it grows when two runs share cores with other load) and how busy the workers
were (the runs' wall time over workers x the sweep's: the rest is Dask's and the sweep's own).
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
from distributed import Client, LocalCluster

from quadfmi.build import build
from quadfmi.sweep import sweep


def runs_per_minute(client, ssp, values, stop_time) -> float:
    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-sweep-") as out:
        t0 = time.perf_counter()
        table = sweep(ssp, parameter_set="example2", vary={"follower2_supervisor.k1": values},
                      stop_time=stop_time, client=client, out_dir=out, figure=False)
        wall = time.perf_counter() - t0
    if not (table["status"] == "ok").all():
        raise SystemExit(f"a run failed: {table.loc[table['status'] != 'ok', 'message'].iloc[0]}")
    return 60.0 * len(values) / wall, wall, float(table["wall_seconds"].mean())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=12)
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)

    ssp = build()["arrowhead.ssp"]
    values = [float(v) for v in np.linspace(2.0, 4.0, args.runs)]
    print(f"sweep of {args.runs} runs of Example 2, {args.stop_time:g} s each at the SSD's step")
    print(f"{'repeat':>6} {'workers':>7} {'wall [s]':>9} {'runs/min':>9} {'x 1 worker':>10} "
          f"{'run [s]':>8} {'busy':>5}")
    totals = {1: 0.0, 2: 0.0}
    for repeat in range(args.repeat):
        rates = {}
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=":0") as cluster, Client(cluster) as client:
                client.wait_for_workers(workers)
                rate, wall, per_run = runs_per_minute(client, ssp, values, args.stop_time)
            rates[workers] = rate
            totals[workers] += wall
            ratio = f"{rate / rates[1]:10.2f}" if workers == 2 else f"{'':>10}"
            busy = per_run * len(values) / (workers * wall)
            print(f"{repeat + 1:>6} {workers:>7} {wall:9.2f} {rate:9.1f} {ratio} {per_run:8.2f} {busy:5.2f}")
    print(f"over all repeats: 2 workers / 1 worker = {totals[1] / totals[2]:.2f}x")


if __name__ == "__main__":
    main()
