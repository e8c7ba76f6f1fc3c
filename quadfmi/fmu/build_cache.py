"""Build cache: content digests of an artefact's inputs, recorded beside the artefact.

``<out>/.stamps/<artefact>.sha256`` holds the SHA-256 over the input files (paths and contents)
and the build settings of ``<out>/<kind>/<artefact>`` as it was last built. The FMU and SSP
builders import these helpers; the orchestration (:func:`quadfmi.build.build`) imports the builders.
Every builder says what it built, one line on stderr per artefact with its time
(:func:`report_built`), and nothing for what was up to date.
"""

from __future__ import annotations

import hashlib
import sys
import time
from pathlib import Path
from typing import Iterable

from quadfmi.paths import PROJECT_DIR


def inputs_digest(inputs: Iterable[Path], settings: str = "") -> str:
    """SHA-256 over the given files (their paths, sorted, and contents) and a settings string.

    A file of the project counts by its path inside the project (:data:`quadfmi.paths.PROJECT_DIR`),
    any other by its absolute path: a copy of the checkout, or the unpacked sdist a wheel is
    built from, finds the artefacts of the same sources up to date.
    """
    digest = hashlib.sha256(settings.encode())
    for name, path in sorted((_path_in_project(path), path) for path in (Path(p).resolve() for p in inputs)):
        digest.update(name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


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
