"""What a process keeps of a file it reads several times, by the file's version: its inode, size
and modification time (ns). A file written anew (quadfmi stages and renames every results file,
so a new inode) or changed in place (a new size or time) is read again.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")


def read_once_per_version(kept: dict, path: Path | str, read: Callable[[Path | str], T]) -> T:
    """``read(path)``, kept in ``kept`` by the file's real path with its version, and read again
    only when that version changed. What it returns is shared by every caller: not to be
    changed. OSError when the file cannot be stat'ed."""
    real = os.path.realpath(path)
    stat = os.stat(real)
    version = (stat.st_ino, stat.st_size, stat.st_mtime_ns)
    known = kept.get(real)
    if known is None or known[0] != version:
        known = kept[real] = (version, read(path))
    return known[1]
