"""Ctrl-C at random moments of ``quadfmi run``: every try must exit 130 and leave no partial folder.

    python bench/interrupt_run.py [--tries 20] [--stop-time 6] [--seed 1]

One uninterrupted run first measures how long the start-up (reading the SSP, instantiating),
the simulation and the writing take, from the progress bar on stderr. Then each try starts the
same run into a fresh output folder and sends SIGINT at a random moment of one phase: a tenth of
the tries in the start-up (uniform from 0.2 s, once the interpreter runs the program, to the
first progress), the others half in the simulation (at a uniform fraction of the steps, watched
on the progress bar), half in the writing (uniform over 90% of its measured length after the
bar showed 100%; the rest of the writing is left out because run-to-run noise would let the
signal miss the run). A try passes when the process exits 130 and the folder beside the
output holds nothing (no output folder, no staging folder) or, when the signal came after the
folder was put in place, the complete folder. A process killed by SIGINT itself (Popen's -2, the
shell's 130) counts as 130: that happens only before the interpreter installed its handler.
A try whose signal lands after the work finished (exit 0) must have left the complete folder; it
is counted apart and does not pass for an interruption. Exit status 0 when every try passed.
"""

from __future__ import annotations

import argparse
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

#: This checkout (the script runs its quadfmi, in-process and in the subprocesses, not an
#: installed one).
PROJECT_DIR = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(PROJECT_DIR))

from quadfmi.build import build  # noqa: E402

EXPECTED_FILES = {"results.csv", "summary.json", "top_view.png", "distances.png"}


def sigint_as_default() -> None:
    """In a child before exec: SIGINT delivered as Python's KeyboardInterrupt, whatever the parent ignores."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_command(archive: Path, out: Path, stop_time: float) -> list[str]:
    return [sys.executable, "-m", "quadfmi", "run", str(archive), "--parameter-set", "example2",
            "--stop-time", str(stop_time), "--out", str(out)]


class WatchedRun:
    """One ``quadfmi run`` subprocess whose stderr is read as it comes: ``progress`` is the last
    fraction the progress bar printed (0..1), ``simulated`` the moment it printed 100%."""

    def __init__(self, archive: Path, out: Path, stop_time: float):
        self.started = time.perf_counter()
        # SIGINT at its default in the child even when this process was started with it ignored
        # (a background job of a non-interactive shell): the child is to see Ctrl-C as a user does
        self.proc = subprocess.Popen(run_command(archive, out, stop_time), cwd=PROJECT_DIR,
                                     preexec_fn=sigint_as_default,
                                     stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
        self.progress, self.first_progress, self.simulated, self.stderr = 0.0, None, None, b""
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        while chunk := self.proc.stderr.read1(4096):
            self.stderr += chunk
            fractions = re.findall(rb"(\d+\.\d)%", self.stderr[-200:])
            if fractions:
                now = time.perf_counter() - self.started
                self.first_progress = self.first_progress or now
                self.progress = float(fractions[-1]) / 100
                if self.progress >= 1.0 and self.simulated is None:
                    self.simulated = now

    def wait_until(self, condition, timeout: float = 120.0) -> bool:
        """Poll ``condition()`` every millisecond until true (True) or the process ended (False)."""
        deadline = time.perf_counter() + timeout
        while not condition():
            if self.proc.poll() is not None or time.perf_counter() > deadline:
                return False
            time.sleep(0.001)
        return True

    def finish(self) -> tuple[int, str]:
        code = self.proc.wait(timeout=120)
        self.reader.join(timeout=10)
        tail = self.stderr.decode(errors="replace").replace("\r", "\n").strip().splitlines()[-1:] or [""]
        return code, tail[0][-120:]


def interrupted_run(archive: Path, folder: Path, stop_time: float, phase: str, when: float):
    """Run into ``folder/out`` and send SIGINT: in ``phase`` "start-up" ``when`` s after the start,
    in "simulation" when the progress bar passed the fraction ``when``, in "writing" ``when`` s
    after it showed 100%. Return (exit status, what is left in ``folder``, stderr's last line)."""
    folder.mkdir()
    run = WatchedRun(archive, folder / "out", stop_time)
    if phase == "start-up":
        run.wait_until(lambda: time.perf_counter() - run.started >= when)
    elif phase == "simulation":
        run.wait_until(lambda: run.progress >= when)
    elif run.wait_until(lambda: run.simulated is not None):
        mark = time.perf_counter()
        run.wait_until(lambda: time.perf_counter() - mark >= when)
    if run.proc.poll() is None:
        run.proc.send_signal(signal.SIGINT)
    code, tail = run.finish()
    return code, sorted(p.name for p in folder.iterdir()), tail


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--stop-time", type=float, default=6.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    archive = build(PROJECT_DIR / "build")["arrowhead.ssp"]
    rng = random.Random(args.seed)
    failures = finished = 0
    with tempfile.TemporaryDirectory(prefix="quadfmi-interrupt-") as tmp:
        workdir = Path(tmp)
        full = WatchedRun(archive, workdir / "full", args.stop_time)
        if full.finish()[0] != 0:
            raise SystemExit(f"the uninterrupted run failed: {full.stderr.decode(errors='replace')}")
        total = time.perf_counter() - full.started
        writing = total - full.simulated
        print(f"uninterrupted: progress from {full.first_progress:.2f} s, simulation ends at "
              f"{full.simulated:.2f} s, process at {total:.2f} s")
        # a tenth of the tries in the start-up (reading, instantiating), the rest half and half
        phases = ["start-up"] * max(1, args.tries // 10)
        phases += ["simulation", "writing"] * ((args.tries - len(phases)) // 2)
        phases += ["simulation"] * (args.tries - len(phases))
        for i, phase in enumerate(phases):
            when = {"start-up": lambda: rng.uniform(0.2, full.first_progress),
                    "simulation": lambda: rng.uniform(0.01, 0.99),
                    "writing": lambda: rng.uniform(0.0, 0.9 * writing)}[phase]()
            code, left, tail = interrupted_run(archive, workdir / f"try{i}", args.stop_time, phase, when)
            complete = left == ["out"] and EXPECTED_FILES <= {p.name for p in (workdir / f"try{i}" / "out").iterdir()}
            if code == 0 and complete:
                finished += 1
                verdict = "finished before the signal (complete folder)"
            elif code in (130, -signal.SIGINT) and (not left or complete):
                verdict = "ok" if not left else "ok (interrupted after the folder was complete)"
            else:
                failures += 1
                verdict = f"FAILED: left {sorted(str(p.relative_to(workdir)) for p in (workdir / f'try{i}').rglob('*'))}"
            at = f"{100 * when:4.1f}% of the steps" if phase == "simulation" else f"{when:.2f} s"
            print(f"try {i:2d}: SIGINT in {phase:10s} at {at:18s} exit {code:4d}  {verdict}  [{tail}]")
    interrupted = args.tries - finished
    print(f"{interrupted} interrupted tries, {failures} failed; {finished} finished before the signal")
    return 1 if failures or not interrupted else 0


if __name__ == "__main__":
    raise SystemExit(main())
