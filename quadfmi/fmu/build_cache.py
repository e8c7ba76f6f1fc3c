"""Build cache: content digests of an artefact's inputs, recorded beside the artefact.

``<out>/.stamps/<artefact>.sha256`` holds the SHA-256 over the input files (paths and contents)
and the build settings of ``<out>/<kind>/<artefact>`` as it was last built. The FMU and SSP
builders import these helpers; the orchestration (:func:`quadfmi.build.build`) imports the builders.
:class:`FileDigests` keeps the digest of each file of many (a source folder of a thousand quads
holds 8000 ``.ssv`` files) by its size and modification time, so that only what changed is read again.
Every builder says what it built, one line on stderr per artefact with its time
(:func:`report_built`), and nothing for what was up to date.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Iterable

from quadfmi.paths import PROJECT_DIR


def inputs_digest(inputs: Iterable[Path], settings: str = "", known: "FileDigests | None" = None) -> str:
    """SHA-256 over the given files (their paths, sorted, and contents) and a settings string.

    A file of the project counts by its path inside the project (:data:`quadfmi.paths.PROJECT_DIR`),
    any other by its absolute path: a copy of the checkout, or the unpacked sdist a wheel is
    built from, finds the artefacts of the same sources up to date. With ``known``, each file
    counts by the digest of its contents that ``known`` holds (:meth:`FileDigests.of`) instead of
    its contents: another digest of the same files, read only where they changed.
    """
    digest = hashlib.sha256(settings.encode())
    for name, path in sorted((_path_in_project(path), path) for path in _resolved(inputs)):
        digest.update(name.encode())
        digest.update(path.read_bytes() if known is None else known.of(path))
    return digest.hexdigest()


class FileDigests:
    """The SHA-256 of files' contents, kept in the JSON file ``path`` by each file's path, inode,
    size and modification time (ns): a file is read again only when one of them changed, or
    when it was modified less than :attr:`RACY_SECONDS` before its digest was taken (a change
    within the same tick of the clock would keep its time). :meth:`save` writes back the
    digests of the files asked for (those of files no longer asked for are dropped)."""

    #: A digest taken this soon after the file's modification is taken again the next time.
    RACY_SECONDS = 2.0

    def __init__(self, path: Path | str):
        self.path = Path(path)
        try:
            entries = json.loads(self.path.read_text())
        except (OSError, ValueError):       # none yet, or unreadable: every file is read
            entries = {}
        self._entries = entries if isinstance(entries, dict) else {}
        self._asked: dict = {}

    def of(self, path: Path) -> bytes:
        """The SHA-256 of the contents of the file ``path`` (an absolute path)."""
        stat = os.stat(path)
        version = [stat.st_ino, stat.st_size, stat.st_mtime_ns]
        entry = self._entries.get(str(path))
        if not (isinstance(entry, list) and len(entry) == 5 and entry[:3] == version
                and entry[3] - stat.st_mtime_ns >= self.RACY_SECONDS * 1e9):
            entry = [*version, time.time_ns(), hashlib.sha256(path.read_bytes()).hexdigest()]
        self._asked[str(path)] = entry
        return bytes.fromhex(entry[4])

    def save(self) -> None:
        """Write the digests asked for (beside the file, then renamed onto it), unless they are
        those it holds."""
        if self._asked != self._entries:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            staging = self.path.with_name(f".{self.path.name}.{os.getpid()}")
            staging.write_text(json.dumps(self._asked))
            os.replace(staging, self.path)
            self._entries = dict(self._asked)


def _resolved(files: Iterable[Path]) -> list[Path]:
    """The absolute paths of ``files``, symbolic links resolved: each folder once (8000 files of
    one folder took a second resolved one by one), then each file that is a link."""
    folders: dict[Path, Path] = {}
    paths = []
    for file in map(Path, files):
        folder = folders.get(file.parent)
        if folder is None:
            folder = folders[file.parent] = file.parent.resolve()
        path = folder / file.name
        paths.append(path.resolve() if path.is_symlink() else path)
    return paths


def _path_in_project(path: Path) -> str:
    return path.relative_to(PROJECT_DIR).as_posix() if path.is_relative_to(PROJECT_DIR) else str(path)


def stamp_path(target: Path) -> Path:
    """Where the digest of ``target`` (``<out>/<kind>/<artefact>``) is recorded."""
    target = Path(target)
    return target.parent.parent / ".stamps" / (target.name + ".sha256")


def is_up_to_date(target: Path, digest: str) -> bool:
    """True when ``target`` exists and was built from inputs with this digest."""
    stamp = stamp_path(target)
    return Path(target).exists() and stamp.exists() and stamp.read_text() == digest


def record_build(target: Path, digest: str) -> None:
    """Remember that ``target`` now corresponds to inputs with this digest."""
    stamp = stamp_path(target)
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(digest)


def report_built(target: Path | str, started: float, shared_with: Iterable[str] = ()) -> None:
    """Say on stderr, in one line, that ``target`` was just built, with the seconds since
    ``started`` (a :func:`time.monotonic` reading); ``shared_with`` names the artefacts built in
    the same compile."""
    shared = sorted(set(shared_with) - {Path(target).name})
    also = f" (one compile with {', '.join(shared)})" if shared else ""
    print(f"built {target} in {time.monotonic() - started:.1f} s{also}", file=sys.stderr, flush=True)
