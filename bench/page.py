"""Write a benchmark's table into its docs page, between markers (shared by the bench scripts).

A page holds, for each table a script writes, a pair of markers::

    <!-- bench_engine:begin -->
    ...
    <!-- bench_engine:end -->

:func:`write_table` replaces what lies between them with the command that produced the table, the
date (UTC), the machine, the load average before and after the run, and the table itself, so that
a figure on the page is always the one the command last printed. A page without the markers is an
error (the script names the page and the markers it looked for), not a silent no-op.
"""

from __future__ import annotations

import os
import platform
import re
import shlex
import sys
import time
from pathlib import Path

PROJECT_DIR = Path(__file__).resolve().parent.parent
BENCHMARKS = PROJECT_DIR / "docs" / "benchmarks.md"


def load() -> tuple[float, float, float]:
    """The load average (1, 5, 15 min) now."""
    return os.getloadavg()


def machine() -> str:
    """A short name of this machine: its processor model and number of cores."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}"


def command_line(argv: list[str] | None = None) -> str:
    """The command that ran, as a reader would type it from a checkout (``--write-docs`` left out)."""
    argv = sys.argv if argv is None else argv
    script = Path(argv[0])
    try:
        script = script.resolve().relative_to(PROJECT_DIR)
    except ValueError:
        pass
    args = [a for a in argv[1:] if a != "--write-docs"]
    return "PYTHONPATH=. python " + " ".join(shlex.quote(a) for a in [str(script), *args])


def _load_text(values) -> str:
    """The 1-minute load average (what the page's tables quote)."""
    return f"{values[0]:.1f}"


def write_table(page: Path | str, name: str, markdown: str, *, load: tuple | None = None,
                command: str | None = None, when: float | None = None) -> Path:
    """Put ``markdown`` (the table, and any lines under it) between ``<!-- name:begin -->`` and
    ``<!-- name:end -->`` of ``page``, headed by the command, date, machine and load.

    ``load`` is the load average before the run (``load()`` taken at its start); the load after it
    is read here. ``command`` defaults to this process's command line."""
    page = Path(page)
    text = page.read_text()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.DOTALL)
    if not pattern.search(text):
        raise SystemExit(f"{page}: no {begin} ... {end} markers to write the table between")
    stamp = time.strftime("%Y-%m-%d", time.gmtime(when))
    after = _load_text(os.getloadavg())
    loads = (f"load average (1 min) {_load_text(load)} before, {after} after" if load
             else f"load average (1 min) {after} after")
    head = f"`{command or command_line()}`, {stamp}, {machine()}, {loads}:"
    block = f"{begin}\n{head}\n\n{markdown.strip()}\n{end}"
    page.write_text(pattern.sub(lambda _: block, text, count=1))
    return page


def markdown_table(header: list[str], rows: list[list], align: str | None = None) -> str:
    """A markdown table; ``align`` a string of ``l``/``r`` per column (numbers right by default)."""
    align = align or "l" + "r" * (len(header) - 1)
    rule = ["---:" if a == "r" else "---" for a in align]
    lines = [header, rule, *[[str(c) for c in row] for row in rows]]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


class PageTable:
    """A table a benchmark fills row by row: with ``enabled``, each :meth:`add` rewrites the page's
    ``name`` markers with the rows so far (a run stopped early leaves the sizes it finished),
    headed by the command, the date, the machine and the load before the first row and now."""

    def __init__(self, name: str, header: list[str], *, enabled: bool = True, page: Path = BENCHMARKS,
                 align: str | None = None):
        self.name, self.header, self.enabled, self.page = name, header, enabled, Path(page)
        self.align = align or "r" * len(header)
        self.load, self.rows = load(), []
        if enabled:                     # the markers checked before the run, not after it
            self._write()

    def add(self, *row) -> None:
        self.rows.append(list(row))
        if self.enabled:
            self._write()

    def _write(self) -> None:
        rows = self.rows or [["(running)", *[""] * (len(self.header) - 1)]]
        write_table(self.page, self.name, markdown_table(self.header, rows, self.align), load=self.load)
