"""A command's progress on a terminal: a one-line bar, and the sizes it speaks of.

Used by ``quadfmi run`` (:func:`quadfmi.run.run_formation`'s ``progress``) and ``quadfmi animate``;
importable from anywhere (the base layer).
"""

from __future__ import annotations

import sys
import time


def size_text(n: float) -> str:
    """``n`` bytes in three digits and a unit of 1000s (``"184 MB"``)."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000


class ProgressBar:
    """A one-line progress bar on a terminal ``stream`` (default: the ``sys.stderr`` of the moment
    it is created), redrawn at most every :attr:`INTERVAL` s; on any stream, one line with the
    run's size and, from the first chunks, its estimated duration when that is long."""

    INTERVAL = 0.25           # s between redraws
    ANNOUNCE = 30.0           # s: a run estimated longer is announced in one line

    def __init__(self, stream=None, width=40, clock=time.monotonic):
        self.stream, self.width, self.clock = stream if stream is not None else sys.stderr, width, clock
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.steps = self.size = None
        self.started = self.drawn = None
        self.estimated = False

    def plan(self, steps: int, size: int) -> None:
        """The run about to start: its steps and results size (bytes)."""
        self.steps, self.size = steps, size

    def __call__(self, fraction: float) -> None:
        now = self.clock()
        if self.started is None:        # the first step's report: the rate is timed from here,
            self.started = (now, fraction)      # not from the set-up before it
        seconds_per_run = self._seconds_per_run(now, fraction)
        if not self.estimated and (now - self.started[0] >= 0.5 or fraction >= 1.0):    # the first chunks
            self.estimated = True
            if seconds_per_run is not None and seconds_per_run > self.ANNOUNCE and fraction < 1.0:
                self._write(f"quadfmi run: {self.steps or 0} steps, results about {size_text(self.size or 0)}, "
                            f"estimated {seconds_per_run:.0f} s\n")
        if not self.terminal or (fraction < 1.0 and self.drawn is not None and now - self.drawn < self.INTERVAL):
            return
        self.drawn = now
        filled = int(round(self.width * fraction))
        left = (f", {seconds_per_run * (1 - fraction):.0f} s left"
                if seconds_per_run is not None and fraction < 1 else "")
        self._write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%{left}   "
                    + ("\n" if fraction >= 1.0 else ""))

    def _seconds_per_run(self, now: float, fraction: float) -> float | None:
        """The whole run's duration at the rate stepped since the first report (None before any
        progress was made since)."""
        first_time, first_fraction = self.started
        if fraction <= first_fraction:
            return None
        return (now - first_time) / (fraction - first_fraction)

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()
