"""Where a run's recorded rows go: its communication points, the columns chosen, the sink (memory
or a results file) and what the run returns (:mod:`quadfmi.master.simulation`)."""

from __future__ import annotations

import fnmatch
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from quadfmi.errors import SSPError
from quadfmi.master.observers import having
from quadfmi.master.results import CsvResults, check_format, load_npy, open_writer, results_dtype

#: largest in-memory result (bytes); longer runs stream to a results file
MEMORY_RESULTS_LIMIT = 2 << 30


@dataclass(frozen=True)
class Steps:
    """The communication points of a run: ``t_k = start + k step``, ``k = 0 .. n_steps``, every
    ``every``-th recorded (``output_interval``, default every step, a whole multiple of the step)."""

    start: float
    step: float
    n_steps: int
    output_interval: float | None = None
    ssp: Path | None = None          # named in the error
    every: int = field(init=False)

    def __post_init__(self):
        interval = self.step if self.output_interval is None else float(self.output_interval)
        every = round(interval / self.step)
        if every < 1 or abs(every * self.step - interval) > 1e-9 * max(1.0, interval):
            raise SSPError(f"{self.ssp}: output interval {interval} is not a whole multiple of the step {self.step}")
        object.__setattr__(self, "every", every)    # frozen: set once, here

    @property
    def stop(self) -> float:
        return self.start + self.n_steps * self.step

    def first_at(self, offset: float) -> int | None:
        """The first ``k`` with ``t_k - start >= offset`` (to 1e-9 of a step), None past the stop."""
        k = max(0, math.ceil(float(offset) / self.step - 1e-9))
        return k if k <= self.n_steps else None

    def index(self, time: float) -> int:
        """The ``k`` of ``t_k = time``; an :class:`SSPError` unless it is a communication point of the run."""
        k = round((float(time) - self.start) / self.step)
        if not 0 <= k <= self.n_steps or abs(self.start + k * self.step - time) > 1e-9 * max(1.0, abs(time)):
            raise SSPError(f"{self.ssp}: t = {time} s is not a communication point of the run "
                           f"({self.start} to {self.stop} s every {self.step} s)")
        return k



def open_sink(ssp: Path, instances, columns: list[str], recorded: list[int], steps: Steps, results_file,
               plan: Callable[[dict], None] | None = None):
    """Where the recorded rows go: a results file, or memory (refused above MEMORY_RESULTS_LIMIT);
    ``plan`` is shown the run's size first and may refuse it."""
    boolean = {f"{inst.name}.{v.name}" for inst in instances for v in inst.bool_outputs}
    dtype = results_dtype([columns[i] for i in recorded], boolean)
    n_rows = steps.n_steps // steps.every + 1
    if plan is not None:
        plan({"steps": steps.n_steps, "rows": n_rows, "dtype": dtype, "results_file": results_file})
    if results_file is not None:
        return open_writer(results_file, dtype, background=True)   # written while the loop steps
    if n_rows * dtype.itemsize > MEMORY_RESULTS_LIMIT:
        raise SSPError(f"{ssp}: {n_rows} rows of {len(recorded)} columns would take "
                       f"{n_rows * dtype.itemsize / 2**30:.1f} GiB in memory: stream them to a "
                       "file (results_file, .npy), or record fewer (output_interval, outputs)")
    return MemoryRecords(n_rows, dtype)


def results_of(sink, results_file):
    """What :func:`simulate` returns: the rows in memory, the ``.npy`` file memory-mapped, or a
    handle on the ``.csv`` file."""
    if results_file is None:
        return sink.result
    if check_format(results_file) == ".npy":
        return load_npy(results_file)
    return CsvResults(results_file, sink.dtype, sink.rows)


def start_records(observers, sink, columns: list[str], recorded: list[int], current: np.ndarray,
                   start: float) -> None:
    """The values at the start: the observers' first row, the first recorded row."""
    for begin in having(observers, "start"):
        begin(list(columns))
    for update in having(observers, "update"):
        update(np.array([start]), current[None, :].copy())
    first = sink.reserve(1)
    first["time"] = start
    for name, column in zip(sink.dtype.names[1:], recorded):   # the dtype's fields are the recorded columns
        first[name] = current[column]
    sink.commit(1)



def recorded_columns(ssp: Path, columns: list[str], patterns: Sequence[str] | None) -> list[int]:
    """Indices of the columns matching any of ``patterns`` (all when None), in table order."""
    if patterns is None:
        return list(range(len(columns)))
    if isinstance(patterns, str):
        patterns = [patterns]
    chosen = set()
    for pattern in patterns:
        matching = re.compile(fnmatch.translate(pattern)).match      # fnmatchcase's, compiled once
        matches = [i for i, name in enumerate(columns) if matching(name)]
        if not matches:
            raise SSPError(f"{ssp}: output pattern {pattern!r} matches no output "
                           f"(outputs are named component.variable, e.g. {columns[0]!r})")
        chosen.update(matches)
    return sorted(chosen)


class MemoryRecords:
    """The in-memory sink: recorded rows in one preallocated structured array, filled in place."""

    def __init__(self, n_rows: int, dtype: np.dtype):
        self.dtype = dtype
        self.result = np.empty(n_rows, dtype=dtype)
        self.rows = 0
        self.recorders = ()

    def reserve(self, rows: int) -> np.ndarray:
        return self.result[self.rows:self.rows + rows]

    def commit(self, rows: int) -> None:
        for record in self.recorders:
            record(self.result[self.rows:self.rows + rows])
        self.rows += rows

    def partial(self) -> np.ndarray:
        return self.result[:self.rows].copy()

    def close(self) -> None:
        pass
