"""Benchmark: a show, a formation changing shape in flight, generated and flown at full size.

Generates ``quadfmi formation --quads N --layout A --to B --path line`` into the build folder
(``<build>/shows/<name>``, not committed), flies it with ``quadfmi run`` in its ``example2`` set
(the supervisors on, the README's command: the run's defaults, no report) and its ``example1``
set (off), each in a process of its own, and prints per set the closest pair, the supervisors'
activations (intervals and quads), the close pairs no supervisor watches, the step loop's
real-time factor and the whole command's wall time; and CAPT's bound of the planned paths with
their closest approach. ``--figure FILE`` draws :func:`quadfmi.views.show_figure.show_closest_figure`
from both runs. ``--slots-cost`` flies the first ``--cost-time`` seconds of the show with 2 and
with 5 supervisor slots (``--watch``), the two one after the other, and prints their loops'
real-time factors side by side.

    nice -n 10 python bench/bench_show.py [--quads 1000] [--layout grid] [--to disc] [--spacing 2]
                                          [--figure docs/figures/show_closest.png] [--slots-cost]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from quadfmi import defaults
from quadfmi.paths import build_dir
from quadfmi.ssp.formations import PAPER_SUPERVISOR

D_STAR = PAPER_SUPERVISOR["d_star"]


def quadfmi(*arguments: str) -> float:
    """Run ``python -m quadfmi ARGUMENTS`` (its output to stderr); its wall time in s."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "quadfmi", *arguments], check=True, stdout=sys.stderr)
    return time.perf_counter() - start


def generate(quads: int, layout: str, to: str, spacing: float, watch: int, out: Path) -> Path:
    """The show's SSP source folder (rewritten)."""
    quadfmi("formation", "--quads", str(quads), "--layout", layout, "--to", to, "--spacing", str(spacing),
            "--watch", str(watch), "--path", "line", "--out", str(out))
    return out


def fly(source: Path, parameter_set: str, out: Path, *extra: str) -> dict:
    """``quadfmi run`` of one set: its summary, with the command's wall time."""
    wall = quadfmi("run", str(source), "--parameter-set", parameter_set, "--out", str(out), "--no-report",
                   "--force", *extra)
    summary = json.loads((out / "summary.json").read_text())
    summary["command_time"] = wall
    return summary


def describe(summary: dict) -> str:
    best = min(summary["pairs"], key=lambda p: p["min_distance"])
    intervals = [i for s in summary["supervisors"] for i in s["activations"]]
    active = sum(1 for s in summary["supervisors"] if s["activations"])
    return (f"{summary['parameter_set']}: closest {best['a']}-{best['b']} {best['min_distance']:.3f} m at "
            f"{best['t_min']:.3f} s; {len(intervals)} activations of {active} supervisors; "
            f"{len(summary['unwatched_close_pairs'])} close pairs unwatched; loop RTF "
            f"{summary['real_time_factor']:.3f}, command {summary['command_time']:.1f} s")


def planned(args) -> tuple[str, float]:
    """CAPT's bound and the planned paths' closest approach (the show as generated), and the bound."""
    from quadfmi.ssp.shows import LINE_PATH, capt_bound, closest_approach, show_formation

    show = show_formation(args.quads, args.layout, args.to, args.spacing, args.watch, path=LINE_PATH)
    first = np.array([q.offset for q in show.quads])
    goal = np.array([q.goal_offset for q in show.quads])
    closest = closest_approach(first, goal)
    np.fill_diagonal(closest, np.inf)
    need = max(int((closest[i, :i] < D_STAR).sum()) for i in range(len(first)))
    bound = capt_bound(first, goal)
    return (f"planned: CAPT bound {bound:.4f} m, closest approach {closest.min():.4f} m; at most {need} "
            f"earlier quads come within d* = {D_STAR:g} m of one quad's planned path"), bound


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quads", type=int, default=1000)
    parser.add_argument("--layout", default="grid")
    parser.add_argument("--to", default="disc")
    parser.add_argument("--spacing", type=float, default=2.0)
    parser.add_argument("--watch", type=int, default=2)
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--slots-cost", action="store_true")
    parser.add_argument("--cost-time", type=float, default=2.0)
    args = parser.parse_args(argv)
    shows = build_dir() / "shows"
    name = f"{args.layout}-to-{args.to}{args.quads}-{args.spacing:g}m"
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    source = generate(args.quads, args.layout, args.to, args.spacing, args.watch, shows / name)
    text, bound = planned(args)
    print(text)
    summaries = {s: fly(source, s, shows / f"{name}-{s}") for s in ("example2", "example1")}
    for summary in summaries.values():
        print(describe(summary))
    if args.figure:
        from quadfmi.master.results import read_results
        from quadfmi.views.show_figure import show_closest_figure

        runs = {label: read_results(next((shows / f"{name}-{s}").glob("results.*")))
                for label, s in (("supervised (example2)", "example2"), ("unsupervised (example1)", "example1"))}
        fig = show_closest_figure(runs, d_star=D_STAR, bound=bound, system=name,
                                  transition=(defaults.TRANSITION_START, defaults.TRANSITION_DURATION))
        fig.savefig(args.figure, dpi=100)
        print(f"figure: {args.figure}")
    if args.slots_cost:
        for watch in (2, 5):
            cost = generate(args.quads, args.layout, args.to, args.spacing, watch, shows / f"{name}-watch{watch}")
            summary = fly(cost, "example2", shows / f"{name}-watch{watch}-run", "--stop-time", str(args.cost_time),
                          "--no-figures")
            print(f"watch {watch}: loop RTF {summary['real_time_factor']:.3f} over {args.cost_time:g} s")
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
