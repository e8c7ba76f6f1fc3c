"""``quadfmi sweep``: the command line over :func:`quadfmi.sweep.sweep`."""

from __future__ import annotations

import sys
import time as _time
from pathlib import Path

from quadfmi.errors import SSPError, UserError
from quadfmi.sweep.points import SweepError, parse_sample, parse_vary
from quadfmi.sweep.runner import sweep
from quadfmi.sweep.table import SWEEP_CSV, SWEEP_FIGURE, SWEEP_JSON

class ProgressBar:
    """``[#####.....] 12/50 runs, 1m03s left`` on one line of ``stream`` (default: the
    ``sys.stderr`` of the moment it is created, not of the import)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream, self.width = stream if stream is not None else sys.stderr, width
        self.first = None

    def __call__(self, done: int, total: int) -> None:
        now = _time.perf_counter()
        if self.first is None:
            self.first = (now, done)
        elapsed, finished = now - self.first[0], done - self.first[1]
        left = _duration(0) if done >= total else "?" if finished == 0 else _duration(elapsed / finished * (total - done))
        filled = int(round(self.width * done / total)) if total else self.width
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total} runs, "
                          f"{left} left ")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    minutes, seconds = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"


def sweep_cli(args) -> int:
    """``quadfmi sweep``: parse the options, run :func:`sweep`, print where the files are."""
    try:
        vary = dict(parse_vary(text) for text in args.vary)
        sample = dict(parse_sample(text) for text in args.sample)
        table = sweep(args.ssp, parameter_set=args.parameter_set, vary=vary, sample=sample,
                      samples=args.samples, seed=args.seed, stop_time=args.stop_time, step=args.step,
                      scheduler=args.scheduler, workers=args.workers, out_dir=args.out,
                      collision_distance=args.collision_distance, metric=args.metric,
                      progress=ProgressBar(), threads=args.threads)
    except (SweepError, SSPError) as exc:
        raise UserError(str(exc)) from exc
    failed = int((table["status"] != "ok").sum())
    collided = int(table["collided"].fillna(False).astype(bool).sum())
    out = Path(table.attrs["out_dir"])
    print(f"{len(table)} runs: {len(table) - failed} ok, {failed} failed, {collided} collided "
          f"(a pair closer than {args.collision_distance} m)")
    print(f"  results in {out / SWEEP_CSV}, {out / SWEEP_JSON}, {out / SWEEP_FIGURE}")
    return 1 if failed == len(table) else 0
