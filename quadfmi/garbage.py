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
