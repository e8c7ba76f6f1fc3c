"""A signal at random moments of ``quadfmi run`` or ``quadfmi sweep``: every try must exit 128 +
the signal and leave nothing behind.

    python bench/interrupt_run.py [--command run|sweep] [--signal INT|TERM|HUP] [--tries 20]
                                  [--stop-time T] [--seed 1]

One uninterrupted command first measures how long its start-up (reading the SSP, instantiating;
for a sweep also parsing the points), its work (the steps; the runs on the cluster) and its
writing (results and figures; the sweep's figure) take, from the progress bar on stderr. Then
each try starts the same command into a fresh folder, with a temporary folder of its own
(``TMPDIR``), and sends the signal to its process at a random moment of one phase: a tenth of the
tries in the start-up (uniform from 0.2 s, once the interpreter runs the program, to the first
progress), the others half in the work (``run``: at a uniform fraction of the steps, watched on
the progress bar; ``sweep``: a uniform fraction of a run's measured time after the bar counted a
uniform number of finished runs), half in the writing (uniform over 90% (run) or 50% (sweep) of
its measured length after the bar showed 100%; the rest is left out because run-to-run noise
would let the signal miss the command).

A try passes when the process exits 128 + the signal (a process killed by the signal itself,
Popen's negative status, counts: that happens only before the interpreter installed its
handler), its temporary folder is empty (no unpacked FMUs, no cluster scratch, no staged
archive) and its stderr holds no traceback, no ``distributed`` log line and, besides the progress
bar and one-line warnings, one line: ``quadfmi: interrupted`` or ``quadfmi: terminated (SIGTERM)``. What it may leave in
its folder: ``run``: nothing (no output folder, no staging folder) or, when the signal came after
the folder was put in place, the complete folder; ``sweep``: its ``sweep.json`` and the rows of
the runs that finished (every one whole, at least those the bar counted), no partial file. A try
whose signal lands after the command finished (exit 0) must have left the complete output; it is
counted apart and does not pass for an interruption. Exit status 0 when every try passed.
"""

from __future__ import annotations

import argparse
import csv
import os
import pty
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

#: What each command writes into its output folder when it completes.
EXPECTED_FILES = {"run": {"results.csv", "summary.json", "top_view.png", "distances.png"},
                  "sweep": {"sweep.json", "sweep.csv", "sweep.png"}}
#: The sweep's runs (a grid of follower 2's k1).
SWEEP_RUNS = 6
#: The share of the measured writing time the "writing" tries sample (the rest is left out: run-to-
#: run noise would let the signal miss the command; a sweep's closing of its cluster varies most).
WRITING_SHARE = {"run": 0.9, "sweep": 0.5}
#: Default stop time of each command's runs (s).
STOP_TIME = {"run": 6.0, "sweep": 1.0}
#: The progress bars: ``[###...]  42.0%`` (run) and ``[###...] 3/6 runs`` (sweep).
PROGRESS = {"run": rb"(\d+\.\d)%", "sweep": rb"(\d+)/(\d+) runs"}
#: The lines an interrupted command may print on stderr.
LAST_WORDS = {signal.SIGINT: "quadfmi: interrupted", signal.SIGTERM: "quadfmi: terminated (SIGTERM)",
              signal.SIGHUP: "quadfmi: terminated (SIGHUP)"}


def signals_at_default() -> None:
    """In a child before exec: the signals at their defaults (SIGINT: Python's KeyboardInterrupt),
    whatever the parent ignores (a background job of a non-interactive shell ignores SIGINT):
    the child is to see them as a user's command does."""
    for signum in LAST_WORDS:
        signal.signal(signum, signal.SIG_DFL)


def command_line(command: str, archive: Path, out: Path, stop_time: float) -> list[str]:
    argv = [sys.executable, "-m", "quadfmi", command, str(archive), "--parameter-set", "example2",
            "--stop-time", str(stop_time), "--out", str(out)]
    if command == "sweep":
        argv += ["--vary", f"follower2_supervisor.k1=1:4:{SWEEP_RUNS}", "--workers", "2"]
    return argv


class WatchedCommand:
    """One ``quadfmi run`` or ``sweep`` subprocess whose stderr is read as it comes: ``progress``
    is the last fraction its progress bar printed (0..1), ``done`` the sweep's finished runs,
    ``simulated`` the moment the bar printed 100%."""

    def __init__(self, command: str, archive: Path, folder: Path, stop_time: float):
        self.command, self.folder = command, folder
        (folder / "tmp").mkdir(parents=True)
        self.started = time.perf_counter()
        # stderr on a terminal of its own: quadfmi run draws its progress bar on terminals only
        self._terminal, child_end = pty.openpty()
        self.proc = subprocess.Popen(command_line(command, archive, folder / "out", stop_time), cwd=PROJECT_DIR,
                                     preexec_fn=signals_at_default, env={**os.environ, "TMPDIR": str(folder / "tmp")},
                                     stderr=child_end, stdout=subprocess.DEVNULL)
        os.close(child_end)
        self.progress, self.done, self.first_progress, self.simulated, self.stderr = 0.0, 0, None, None, b""
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self._terminal, 4096)
            except OSError:          # EIO: the child's end closed
                chunk = b""
            if not chunk:
                os.close(self._terminal)
                return
            self.stderr += chunk
            found = re.findall(PROGRESS[self.command], self.stderr[-200:])
            if found:
                now = time.perf_counter() - self.started
                self.first_progress = self.first_progress or now
                if self.command == "run":
                    self.progress = float(found[-1]) / 100
                else:
                    self.done, total = map(int, found[-1])
                    self.progress = self.done / total
                if self.progress >= 1.0 and self.simulated is None:
                    self.simulated = now

    def wait_until(self, condition, timeout: float = 180.0) -> bool:
        """Poll ``condition()`` every millisecond until true (True) or the process ended (False)."""
        deadline = time.perf_counter() + timeout
        while not condition():
            if self.proc.poll() is not None or time.perf_counter() > deadline:
                return False
            time.sleep(0.001)
        return True

    def finish(self) -> int:
        code = self.proc.wait(timeout=180)
        self.reader.join(timeout=10)
        return code

    def lines(self) -> list[str]:
        """stderr's lines but the progress bar's and the command's one-line warnings."""
        text = self.stderr.decode(errors="replace").replace("\r", "\n")
        return [line for line in text.splitlines() if line.strip() and not line.startswith("[")
                and not line.startswith(f"quadfmi {self.command}: warning: ")]


def _sweep_rows_whole(out: Path, done: int) -> bool:
    """Every row of ``sweep.csv`` whole (as many fields as the header), at least ``done`` of them."""
    if not (out / "sweep.csv").exists():
        return done == 0
    text = (out / "sweep.csv").read_text()
    rows = list(csv.reader(text.splitlines()))
    return text.endswith("\n") and all(len(r) == len(rows[0]) for r in rows) and len(rows) - 1 >= done


def judge(run: WatchedCommand, code: int, signum: int) -> tuple[str, bool | None]:
    """``(verdict, passed)``; ``passed`` None for a command that finished before the signal."""
    out, expected = run.folder / "out", EXPECTED_FILES[run.command]
    left = sorted(p.name for p in run.folder.iterdir() if p.name != "tmp")
    files = {p.name for p in out.iterdir()} if out.is_dir() else set()
    complete = left == ["out"] and expected <= files
    scratch = sorted(p.name for p in (run.folder / "tmp").iterdir())
    lines = run.lines()
    if scratch:
        return f"FAILED: left in its temporary folder {scratch}", False
    if code == 0:
        return ("finished before the signal (complete output)", None) if complete else \
            (f"FAILED: exit 0 with an incomplete output {sorted(files)}", False)
    if code not in (128 + signum, -signum):
        return f"FAILED: exit {code}, stderr ending {lines[-4:]}", False
    if lines not in ([], [LAST_WORDS[signum]]):
        return f"FAILED: stderr {lines[:4]}{' ...' if len(lines) > 4 else ''}", False
    if run.command == "run" and left and not complete:
        return f"FAILED: left {sorted(str(p.relative_to(run.folder)) for p in run.folder.rglob('*'))}", False
    if run.command == "sweep" and (left not in ([], ["out"]) or not files <= expected
                                   or ("sweep.png" in files and not complete)
                                   or not _sweep_rows_whole(out, run.done)):
        return f"FAILED: left {sorted(files)} (rows whole and kept: {_sweep_rows_whole(out, run.done)})", False
    return ("ok" if not files or run.command == "sweep" else "ok (signal after the folder was complete)"), True


def interrupted_command(command: str, archive: Path, folder: Path, stop_time: float, signum: int,
                        phase: str, when: float, per_run: float):
    """Run into ``folder/out`` and send ``signum``: in "start-up" ``when`` s after the start; in
    "work" (run) when the progress bar passed the fraction ``when``, (sweep) ``when % 1`` times
    ``per_run`` s after the bar counted ``int(when)`` finished runs; in "writing" ``when`` s after
    the bar showed 100%. Return (exit status, verdict, passed)."""
    run = WatchedCommand(command, archive, folder, stop_time)
    if phase == "start-up":
        run.wait_until(lambda: time.perf_counter() - run.started >= when)
    elif phase == "work" and command == "run":
        run.wait_until(lambda: run.progress >= when)
    elif phase == "work" and run.wait_until(lambda: run.first_progress is not None and run.done >= int(when)):
        mark = time.perf_counter()
        run.wait_until(lambda: time.perf_counter() - mark >= when % 1.0 * per_run)
    elif phase == "writing" and run.wait_until(lambda: run.simulated is not None):
        mark = time.perf_counter()
        run.wait_until(lambda: time.perf_counter() - mark >= when)
    if run.proc.poll() is None:
        run.proc.send_signal(signum)
    code = run.finish()
    return (code, *judge(run, code, signum))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--command", choices=("run", "sweep"), default="run")
    parser.add_argument("--signal", choices=("INT", "TERM", "HUP"), default="INT")
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--stop-time", type=float, default=None, help="default: 6 s (run), 1 s (sweep)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    signum = signal.Signals[f"SIG{args.signal}"]
    stop_time = args.stop_time if args.stop_time is not None else STOP_TIME[args.command]
    archive = build()["arrowhead.ssp"]
    rng = random.Random(args.seed)
    failures = finished = 0
    with tempfile.TemporaryDirectory(prefix="quadfmi-interrupt-") as tmp:
        workdir = Path(tmp)
        full = WatchedCommand(args.command, archive, workdir / "full", stop_time)
        if full.finish() != 0 or full.simulated is None:
            raise SystemExit(f"the uninterrupted command failed: {full.stderr.decode(errors='replace')}")
        total = time.perf_counter() - full.started
        writing = total - full.simulated
        print(f"uninterrupted {args.command}: progress from {full.first_progress:.2f} s, work ends at "
              f"{full.simulated:.2f} s, process at {total:.2f} s")
        # a tenth of the tries in the start-up (reading, instantiating), the rest half and half
        phases = ["start-up"] * max(1, args.tries // 10)
        phases += ["work", "writing"] * ((args.tries - len(phases)) // 2)
        phases += ["work"] * (args.tries - len(phases))
        runs = SWEEP_RUNS if args.command == "sweep" else 1
        per_run = (full.simulated - full.first_progress) / runs
        for i, phase in enumerate(phases):
            when = {"start-up": lambda: rng.uniform(0.2, full.first_progress),
                    "work": lambda: rng.uniform(0.01, 0.99) if args.command == "run" else rng.uniform(0.0, runs - 0.5),
                    "writing": lambda: rng.uniform(0.0, WRITING_SHARE[args.command] * writing)}[phase]()
            code, verdict, passed = interrupted_command(args.command, archive, workdir / f"try{i}", stop_time,
                                                        signum, phase, when, per_run)
            finished += passed is None
            failures += passed is False
            at = {"run": f"{100 * when:4.1f}% of the steps", "sweep": f"run {when:.2f}"}[args.command] \
                if phase == "work" else f"{when:.2f} s"
            print(f"try {i:2d}: SIG{args.signal} in {phase:8s} at {at:18s} exit {code:4d}  {verdict}")
    interrupted = args.tries - finished
    print(f"{interrupted} interrupted tries, {failures} failed; {finished} finished before the signal")
    return 1 if failures or not interrupted else 0


if __name__ == "__main__":
    raise SystemExit(main())
