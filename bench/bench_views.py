"""Benchmark: the animation (``quadfmi animate``) and the interactive report (``report.html``).

For Example 2 (20 s at 1 ms, rows every 0.01 s) and generated grids of ``--quads`` quads
(``--quads-stop`` seconds), in one process, one after the other so the ratios hold on a shared
machine:

* the co-simulation itself (``run_formation`` without figures, report or animation): the baseline;
* ``write_report``: its time and the size of ``report.html`` (plotly's JavaScript included);
* with ``--browser``, ``report.html`` opened in Debian's chromium (Playwright, software WebGL):
  the time until its four plots are drawn, beside that of a page of plotly's JavaScript and four
  empty plots (what any report costs), the console errors, and whether a screenshot of the paths
  is blank;
* ``animate`` to MP4 at the defaults (20 fps, speed 1, 800 x 800), top view and 3-D view;
* for Example 2 also the README's GIF (10 fps, speed 2, 640 x 640) and its size.

    python bench/bench_views.py [--quads 48 1000] [--quads-stop 5] [--formats csv npy] [--browser]
                                [--no-example2]

Prints a markdown table: seconds, and seconds per frame or relative to the co-simulation.
"""

from __future__ import annotations

import argparse
import contextlib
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


def measure(label: str, ssp, parameter_set, stop: float, fmt: str, root: Path, gif: bool, browser) -> list[str]:
    folder = root / f"{label}-{fmt}"
    sim, _ = timed(run_formation, ssp, parameter_set=parameter_set, stop_time=stop, out_dir=folder,
                   results_format=fmt, figures=False, report=False)
    rows = [f"| {label} ({fmt}) | co-simulation, {stop:g} s | {sim:.1f} s | 1 |"]
    seconds, path = timed(write_report, folder)
    rows.append(f"| {label} ({fmt}) | report.html, {path.stat().st_size / 1e6:.1f} MB | {seconds:.1f} s "
                f"| {seconds / sim:.2f} |")
    if browser is not None:
        drawn, errors, blank = browser.load(path)
        rows.append(f"| {label} ({fmt}) | report in chromium, drawn (empty page {browser.empty:.1f} s) | {drawn:.1f} s "
                    f"| {drawn / sim:.2f} | {len(errors)} console errors{', blank' if blank else ''}")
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


class Chromium:
    """Debian's chromium through Playwright: :meth:`load` opens a page and times its drawing."""

    ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"]

    def __init__(self, playwright, root: Path):
        import shutil

        from plotly.offline import get_plotlyjs

        self.browser = playwright.chromium.launch(executable_path=shutil.which("chromium"), args=self.ARGS)
        empty = root / "empty.html"
        divs = "".join(f'<div id="{n}"></div><script>Plotly.newPlot("{n}", [], {{}})</script>' for n in PLOTS)
        empty.write_text(f"<html><head><script>{get_plotlyjs()}</script></head><body>{divs}</body></html>")
        self.empty = self.load(empty)[0]

    def load(self, path: Path) -> tuple[float, list[str], bool]:
        """Seconds from opening ``path`` until its plots are drawn, the console errors, and
        whether the first plot's screenshot is blank."""
        import io

        import numpy as np
        from PIL import Image

        page = self.browser.new_page(viewport={"width": 1200, "height": 900})
        page.set_default_timeout(600_000)
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        t0 = time.perf_counter()
        page.goto(path.resolve().as_uri())
        page.wait_for_function(f"document.querySelectorAll('.js-plotly-plot').length == {len(PLOTS)}")
        seconds = time.perf_counter() - t0
        picture = np.asarray(Image.open(io.BytesIO(page.locator(f"#{PLOTS[0]}").screenshot())).convert("RGB"))
        page.close()
        return seconds, errors, bool((picture.min(axis=2) < 200).mean() < 0.01)


#: The plots of report.html, by the ids of their divs.
PLOTS = ("paths", "distances", "activations", "error")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quads", type=int, nargs="+", default=[48], help="quads of the generated grids")
    parser.add_argument("--quads-stop", type=float, default=5.0, help="stop time of the grids' runs (s)")
    parser.add_argument("--formats", nargs="+", default=["csv"], choices=("csv", "npy"))
    parser.add_argument("--browser", action="store_true", help="also open each report in chromium")
    parser.add_argument("--no-example2", action="store_true", help="only the generated grids")
    args = parser.parse_args()
    artefacts = build()
    print(f"load {os.getloadavg()[0]:.1f}")
    print("| run | what | time | / co-simulation |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-views-") as tmp, contextlib.ExitStack() as stack:
        root = Path(tmp)
        browser = None
        if args.browser:
            from playwright.sync_api import sync_playwright

            browser = Chromium(stack.enter_context(sync_playwright()), root)
        runs = [] if args.no_example2 else [("Example 2", artefacts["arrowhead.ssp"], 20.0, True)]
        runs += [(f"{n} quads", write_formation_sources(generate_formation(n), root / f"grid{n}"), args.quads_stop,
                  False) for n in args.quads]
        for fmt in args.formats:
            for label, ssp, stop, gif in runs:
                for row in measure(label, ssp, "example2", stop, fmt, root, gif, browser):
                    print(row, flush=True)
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
