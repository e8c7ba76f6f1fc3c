"""The signals that end a command (SIGINT, SIGTERM, SIGHUP), and stretches of clean-up they must
not cut in half.

:class:`Interrupted` turns each of them into a :class:`KeyboardInterrupt` in the main thread, so
that every ``finally`` and ``except BaseException`` of the library (the staged results folder,
the unpacked FMUs, a sweep's cluster and its scratch folder) runs for a ``kill`` or a closed
terminal exactly as it does for Ctrl-C; the command line then exits with ``128 + signal``.
:func:`interrupts_held` defers them over a block.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Iterator

#: The signals that end a command as Ctrl-C does.
INTERRUPTS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _at_default(signum: int) -> bool:
    """Whether ``signum`` is at the disposition Python starts with (not ignored, not taken over)."""
    handler = signal.getsignal(signum)
    return handler is (signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)


class Interrupted:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`KeyboardInterrupt` (main thread).

    Only signals at their default disposition are taken over (one that the caller ignores, such
    as SIGHUP under ``nohup``, stays ignored). ``signum`` is the first signal received, or None:
    a signal that lands inside an FMU's embedded Python (pythonfmu) comes back as that FMU's
    ``fmi2Fatal``, a :class:`~quadfmi.errors.SimulationError`, and must still end the command as
    interrupted.
    """

    def __init__(self):
        self.signum = None
        self.previous = {}

    def __enter__(self) -> "Interrupted":
        if threading.current_thread() is threading.main_thread():
            for signum in INTERRUPTS:
                if _at_default(signum):
                    self.previous[signum] = signal.signal(signum, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        raise KeyboardInterrupt

    @property
    def exit_status(self) -> int:
        """``128 + signal`` (130 for Ctrl-C, also when no signal was seen: a KeyboardInterrupt)."""
        return 128 + (self.signum or signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum or signal.SIGINT).name

    def __exit__(self, *exc) -> None:
        for signum, previous in self.previous.items():
            signal.signal(signum, previous)
        self.previous = {}


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Defer SIGINT, SIGTERM and SIGHUP over a block (main thread only; elsewhere a no-op).

    A signal that arrives during the block, or that arrived just before it and whose Python
    handler has not run yet, is remembered and handed, when the block ends, to the handler that
    was installed before (KeyboardInterrupt by default for SIGINT, :class:`Interrupted`'s) or,
    when that was the default action, delivered again (the process then ends by it).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed: list = []
    previous = {signum: signal.signal(signum, lambda signum, frame: pressed.append((signum, frame)))
                for signum in INTERRUPTS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if pressed:
            signum, frame = pressed[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), signum)
