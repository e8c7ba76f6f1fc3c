"""Ctrl-C held back over short stretches of clean-up that must not be cut in half."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Defer SIGINT over a block (main thread only; elsewhere a no-op).

    A Ctrl-C that arrives during the block, or that arrived just before it and whose Python
    handler has not run yet, is remembered and handed to the handler that was installed before
    (KeyboardInterrupt by default) when the block ends.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pressed and callable(previous):
            previous(signal.SIGINT, pressed[0])
