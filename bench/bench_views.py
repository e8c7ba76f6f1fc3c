"""Benchmark: the animation (``quadfmi animate``) and the interactive report (``report.html``).

For Example 2 (20 s at 1 ms, rows every 0.01 s) and a generated 48-quad grid (``--quads48-stop``
seconds), in one process, one after the other so the ratios hold on a shared machine:

* the co-simulation itself (``run_formation`` without figures, report or animation): the baseline;
* ``write_report``: its time and the size of ``report.html`` (plotly's JavaScript included);
* ``animate`` to MP4 at the defaults (20 fps, speed 1, 800 x 800), top view and 3-D view;
* for Example 2 also the README's GIF (10 fps, speed 2, 640 x 640) and its size.

    python bench/bench_views.py [--quads48-stop 5] [--formats csv npy]

Prints a markdown table: seconds, and seconds per frame or relative to the co-simulation.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from quadfmi.views.animate import animate, frame_times
from quadfmi.build import build
from quadfmi.views.report import write_report
from quadfmi.run import run_formation
from quadfmi.ssp.formations import generate_formation
from quadfmi.ssp.writer import write_formation_sources


def timed(function, *args, **kwargs):
    t0 = time.perf_counter()
    value = function(*args, **kwargs)
    return time.perf_counter() - t0, value


def measure(label: str, ssp, parameter_set, stop: float, fmt: str, root: Path, gif: bool) -> list[str]:
    folder = root / f"{label}-{fmt}"
    sim, _ = timed(run_formation, ssp, parameter_set=parameter_set, stop_time=stop, out_dir=folder,
                   results_format=fmt, figures=False, report=False)
    rows = [f"| {label} ({fmt}) | co-simulation, {stop:g} s | {sim:.1f} s | 1 |"]
    seconds, path = timed(write_report, folder)
    rows.append(f"| {label} ({fmt}) | report.html, {path.stat().st_size / 1e6:.1f} MB | {seconds:.1f} s "
                f"| {seconds / sim:.2f} |")
    frames = len(frame_times(0.0, stop, 20, 1.0))
    for view in ("top", "3d"):
        seconds, path = timed(animate, folder, out=root / f"{label}-{fmt}-{view}.mp4", view=view)
        rows.append(f"| {label} ({fmt}) | MP4 {view}, {frames} frames, {path.stat().st_size / 1e6:.1f} MB "
                    f"| {seconds:.1f} s ({1e3 * seconds / frames:.0f} ms/frame) | {seconds / sim:.2f} |")
    if gif:
        frames = len(frame_times(0.0, stop, 10, 2.0))
        seconds, path = timed(animate, folder, out=root / f"{label}.gif", fps=10, speed=2, dpi=80)
        rows.append(f"| {label} ({fmt}) | GIF 640 px, {frames} frames, {path.stat().st_size / 1e6:.2f} MB "
                    f"| {seconds:.1f} s | {seconds / sim:.2f} |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quads48-stop", type=float, default=5.0, help="stop time of the 48-quad run (s)")
    parser.add_argument("--formats", nargs="+", default=["csv"], choices=("csv", "npy"))
    args = parser.parse_args()
    artefacts = build()
    print(f"load {os.getloadavg()[0]:.1f}")
    print("| run | what | time | / co-simulation |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-views-") as tmp:
        root = Path(tmp)
        sources = write_formation_sources(generate_formation(48), root / "grid48")
        for fmt in args.formats:
            for row in measure("Example 2", artefacts["arrowhead.ssp"], "example2", 20.0, fmt, root, gif=True):
                print(row, flush=True)
            for row in measure("48 quads", sources, "example2", args.quads48_stop, fmt, root, gif=False):
                print(row, flush=True)
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
