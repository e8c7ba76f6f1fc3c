"""Benchmark: the arrowhead formation as one container FMU (fmucontainer) against the master.

For Examples 1 and 2 (parameter sets ``example1``, ``example2`` of ``build/ssp/arrowhead.ssp``)
this builds the container FMU in each of its scheduling modes (``quadfmi.container``), runs it
through ``fmpy.simulate_fmu`` and the project's master (``quadfmi.master.simulate``) in this one
process, and prints per mode: the largest difference of any plant position from the master's,
the followers' closest approach and when (Example 1: the collision; Example 2: the minimum
separation), and the wall time of each run with its ratio to the master's.

    python bench/bench_container.py [--stop-time 20] [--fmi 2] [--json FILE]

Modes: ``sequential`` (the FMUs stepped one after the other in the master's order, plants last:
Gauss-Seidel) and ``parallel`` (the container's default: every FMU stepped on the previous
step's values, Jacobi).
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadfmi.container import build_container  # noqa: E402
from quadfmi.build import build  # noqa: E402
from quadfmi.master import simulate  # noqa: E402

QUADS = ("leader", "follower1", "follower2")


def positions(rows) -> np.ndarray:
    """quads x 3 x steps: the plants' positions."""
    return np.array([[np.asarray(rows[f"{q}_plant.{c}"], dtype=float) for c in "xyz"] for q in QUADS])


def closest(rows, a: str = "follower1", b: str = "follower2") -> tuple[float, float]:
    p = positions(rows)
    d = np.linalg.norm(p[QUADS.index(a)] - p[QUADS.index(b)], axis=0)
    k = int(np.argmin(d))
    return float(d[k]), float(np.asarray(rows["time"])[k])


def run_container(fmu: Path, stop_time: float, step: float) -> tuple[np.ndarray, float]:
    """``fmpy.simulate_fmu`` of the container in a fresh process (seen once here: a second container
    instantiated in a process that had run the master and another container crashed in
    fmi2Instantiate); returns its rows and the wall time of the call, timed in that process."""
    out = fmu.with_suffix(".npy")
    subprocess.run([sys.executable, __file__, "--simulate", str(fmu), str(out), str(stop_time), str(step)],
                   check=True, capture_output=True)
    rows = np.load(out)
    return rows, float(json.loads(out.with_suffix(".json").read_text())["wall"])


def _simulate(fmu: str, out: str, stop_time: str, step: str) -> int:
    from fmpy import simulate_fmu

    outputs = [f"{q}_plant.{c}" for q in QUADS for c in "xyz"]
    t0 = time.perf_counter()
    rows = simulate_fmu(fmu, stop_time=float(stop_time), step_size=float(step), output_interval=float(step),
                        output=outputs)
    wall = time.perf_counter() - t0
    np.save(out, rows)
    Path(out).with_suffix(".json").write_text(json.dumps({"wall": wall}))
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--simulate"]:
        return _simulate(*argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)
    ssp = build()["arrowhead.ssp" if args.fmi == 2 else "fmi3/arrowhead.ssp"]
    step = 0.001
    print(f"load: {os.getloadavg()[0]:.1f} (1-min average), {args.stop_time:g} s at {step:g} s, FMI {args.fmi}")
    report = []
    with tempfile.TemporaryDirectory() as tmp:
        for parameter_set in ("example1", "example2"):
            t0 = time.perf_counter()
            master = simulate(ssp, parameter_set=parameter_set, stop_time=args.stop_time, step=step,
                              outputs=[f"{q}_plant.{c}" for q in QUADS for c in "xyz"])
            wall_master = time.perf_counter() - t0
            d_master, t_master = closest(master)
            print(f"{parameter_set}: master  closest {d_master:.4f} m at {t_master:.3f} s, {wall_master:.2f} s wall")
            for mode in ("sequential", "parallel"):
                fmu = build_container(ssp, Path(tmp) / f"{parameter_set}_{mode}.fmu", parameter_set=parameter_set,
                                      fmi_version=args.fmi, sequential=mode == "sequential")
                rows, wall = run_container(fmu, args.stop_time, step)
                diff = float(np.max(np.abs(positions(rows) - positions(master))))
                d, t = closest(rows)
                report.append(dict(parameter_set=parameter_set, mode=mode, max_position_difference=diff,
                                   closest=d, t_closest=t, master_closest=d_master, master_t_closest=t_master,
                                   wall=wall, master_wall=wall_master))
                print(f"  container {mode:10s} max |position - master| {diff:.3g} m, closest {d:.4f} m at "
                      f"{t:.3f} s, {wall:.2f} s wall ({wall / wall_master:.2f}x the master)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
