"""The observers of a run: the one interface through which the master feeds what watches it.

An observer is any object with some of these methods; the master calls those it has, in this
order (:class:`quadfmi.master.Simulation`, and ``quadfmi run --engine`` for another engine):

* ``start(columns)``: once, before the first row, with the signal table's column names
  (``component.variable``, every output of every component);
* ``update(time, values)``: every step's rows, the start's included (``time`` one per row,
  ``values`` rows x columns: every column, whatever the run records);
* ``record(rows)``: the recorded rows as they are written (the results' structured dtype, every
  ``output_interval``, the columns ``outputs`` chooses), e.g.
  :class:`quadfmi.master.results.Decimated`;
* ``finish()``: once, when the run is closed (at its stop time, or before it).

An observer whose attribute ``compiled`` holds a :class:`CompiledObserver` once its ``start``
has returned is fed the steps by the compiled step loop itself, in C, with no Python call a step
(the start's row still through ``update``). The loop feeds one: the first such observer; the
others get ``update`` from a trace of whole rows, as observers without one do.
:class:`quadfmi.master.accumulator.SummaryAccumulator` is such an observer, configured with
column indices by whoever knows what the columns mean.
"""

from __future__ import annotations

import ctypes
from typing import Callable, Sequence


class Observer(ctypes.Structure):
    """What the step loop calls after each step (``Observer`` of ``native/observer.h``)."""

    _fields_ = [("row", ctypes.c_void_p), ("state", ctypes.c_void_p)]


class CompiledObserver:
    """A C function the step loop calls with every step's row and its time (``native/observer.h``).

    Parameters
    ----------
    function : ctypes function
        ``int row(void *state, const double *row, double t)`` of a loaded library; it returns
        < 0 to stop the loop.
    state : ctypes.c_void_p
        Its first argument (kept alive by the caller).
    steps_per_chunk : int
        The most steps the loop may take between two calls of :meth:`after_chunk` (the room in
        the observer's buffers).
    after_chunk : callable, optional
        Called after each chunk of steps (to empty those buffers).
    """

    def __init__(self, function, state: ctypes.c_void_p, steps_per_chunk: int,
                 after_chunk: Callable[[], None] | None = None):
        self._observer = Observer(row=ctypes.cast(function, ctypes.c_void_p).value, state=state)
        self.pointer = ctypes.cast(ctypes.byref(self._observer), ctypes.c_void_p)
        self.steps_per_chunk = steps_per_chunk
        self.after_chunk = after_chunk or (lambda: None)


def compiled_observer(observers: Sequence) -> tuple[object | None, CompiledObserver | None]:
    """The first observer with a compiled part, and that part (``(None, None)``: none)."""
    for observer in observers:
        compiled = getattr(observer, "compiled", None)
        if compiled is not None:
            return observer, compiled
    return None, None


def having(observers: Sequence, method: str, but=None) -> list[Callable]:
    """The bound ``method`` of every observer that has it (``but`` left out)."""
    return [getattr(o, method) for o in observers if o is not but and hasattr(o, method)]
