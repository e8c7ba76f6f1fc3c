"""Python's cyclic garbage collector held off while the package builds what it keeps.

Reading a large system and setting it up makes hundreds of thousands of objects that live as long
as the run and form no garbage cycles; the collector meanwhile runs a full collection each time
the heap grows by a quarter, every object scanned each time. For a 1000-quad formation that was
16 full collections, 4.3 s of a 16 s ``quadfmi run`` (measured with ``gc.callbacks``); what a
paused run leaves over is collected as usual once the collector runs again.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager

#: Set by the ``quadfmi`` program (:func:`quadfmi.cli.console_main`): the process ends with its
#: command, so a command may leave the collector paused to the end (:func:`paused_to_the_end`).
_PROCESS_ENDS_WITH_COMMAND = False


def process_ends_with_command() -> None:
    """Say that this process ends when its command does (the ``quadfmi`` program)."""
    global _PROCESS_ENDS_WITH_COMMAND
    _PROCESS_ENDS_WITH_COMMAND = True


def paused_to_the_end() -> None:
    """In a process that ends with its command, pause the collector for good: the collection
    that the end of a paused block would start next scans everything the command made once more,
    for nothing (0.5 s after a 1000-quad ``quadfmi run``); in any other process, nothing."""
    if _PROCESS_ENDS_WITH_COMMAND:
        gc.disable()


@contextmanager
def collection_paused():
    """No automatic collection inside the block; the collector's state as it was after it.

    Nested blocks keep it paused until the outermost ends; an explicit ``gc.collect()`` still
    collects.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
