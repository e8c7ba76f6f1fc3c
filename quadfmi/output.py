"""Result files and folders that are either complete or absent.

A results folder is staged beside its target (``.<name>.partial-*``, same file system) and renamed
onto it when every file is written: an interrupted or failed run leaves no partial folder, and a
rerun replaces the whole folder (no stale figures). SIGINT, SIGTERM and SIGHUP are held back during
the swap itself, so a signal lands before it (nothing changed) or after it (the new folder
complete). Files and folders get the usual modes (0644 / 0755 under a 022 umask), as ``open``
gives them.

The checks (:func:`check_output_folder`, :func:`check_output_file`) run before any work starts,
so a path that cannot be written fails at once, not after the simulation or the analysis.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from quadfmi.errors import UserError
from quadfmi.interrupts import interrupts_held

#: The file that marks a folder as a complete results folder (written last).
RESULTS_MARKER = "summary.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_parent_writable(path: Path, what: str) -> None:
    """``path``'s nearest existing ancestor must be a folder that a file can be created in (tried
    for real: permission bits do not tell for root, nor for read-only or special file systems)."""
    ancestor = _nearest_existing(path.absolute().parent)
    if not ancestor.is_dir():
        raise UserError(f"{what} {path}: {ancestor} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=ancestor):
            pass
    except OSError as exc:
        raise UserError(f"{what} {path}: cannot write into {ancestor} ({exc.strerror})") from None


def check_writable_folder(path: Path | str, what: str = "output folder") -> Path:
    """Check that ``path`` is a writable folder or can be created as one; raise :class:`UserError` if not."""
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise UserError(f"{what} {path}: exists and is not a folder")
        _check_parent_writable(path / "probe", what)
    else:
        _check_parent_writable(path, what)
    return path


def check_output_folder(path: Path | str, marker: str = RESULTS_MARKER) -> Path:
    """Check that ``path`` can become a results folder; raise :class:`UserError` if not.

    It may be missing, an empty folder, or an earlier results folder (holding ``marker``), which
    is then replaced as a whole. A file, or a folder of other things, is refused.
    """
    path = check_writable_folder(path)
    if path.is_dir() and any(path.iterdir()) and not (path / marker).is_file():
        raise UserError(f"output folder {path}: exists, is not empty and holds no {marker} "
                        "(not an earlier results folder; refusing to replace it)")
    return path


def _file_digests(folder: Path, skip: str) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` but ``skip``, by POSIX path relative to it."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.relative_to(folder).as_posix() != skip}


def check_generated_folder(path: Path | str, manifest: str, writer: str) -> Path:
    """Check that ``path`` can be (re)written by ``writer``; raise :class:`UserError` if not.

    It may be missing, an empty folder, or a folder that ``writer`` wrote earlier and nobody
    changed since: it holds ``manifest`` (see :func:`write_manifest`) and exactly the files the
    manifest lists, with the same contents. Anything else (a committed source folder, a file
    added or edited by hand) is refused, named in the one-line error.
    """
    path = check_writable_folder(path)
    if not path.is_dir() or not any(path.iterdir()):
        return path
    try:
        listed = json.loads((path / manifest).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        raise UserError(f"output folder {path}: exists, is not empty and was not written by {writer} "
                        f"(no {manifest}); refusing to replace it") from None
    found = _file_digests(path, manifest)
    foreign = sorted(set(found) ^ set(listed)) + sorted(n for n in found if n in listed and found[n] != listed[n])
    if foreign:
        raise UserError(f"output folder {path}: holds files {writer} did not write as they are "
                        f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); refusing to replace it")
    return path


def write_manifest(folder: Path | str, manifest: str, writer: str, **about) -> Path:
    """Write ``folder/manifest``: who wrote the folder, ``about`` it, and the SHA-256 of every
    other file in it (the list :func:`check_generated_folder` compares against)."""
    folder = Path(folder)
    record = {"written_by": writer, **about, "files": _file_digests(folder, manifest)}
    (folder / manifest).write_text(json.dumps(record, indent=1) + "\n")
    return folder / manifest


def check_output_file(path: Path | str) -> Path:
    """Check that the file ``path`` can be written; raise :class:`UserError` if not."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"output file {path}: is a folder")
    _check_parent_writable(path, "output file")
    return path


def _make_parents(folder: Path) -> list[Path]:
    """Create the missing ancestors of ``folder``; return those created, deepest first."""
    created = []
    parent = folder.absolute().parent
    while not parent.exists():
        created.append(parent)
        parent = parent.parent
    for p in reversed(created):
        p.mkdir()
    return created


@contextlib.contextmanager
def results_folder(target: Path | str, marker: str = RESULTS_MARKER) -> Iterator[Path]:
    """Stage a results folder: yields an empty folder beside ``target``; on a clean exit it
    replaces ``target`` as a whole, on any exception (Ctrl-C included) it is removed.

    The body must write ``marker``; a folder without it is never put in place.
    """
    target = check_output_folder(target, marker)
    created = _make_parents(target)
    try:
        staging = Path(tempfile.mkdtemp(dir=target.absolute().parent, prefix=f".{target.name}.partial-"))
    except OSError as exc:
        _remove_empty(created)
        raise UserError(f"output folder {target}: cannot create it: {exc.strerror}") from None
    try:
        os.chmod(staging, 0o777 & ~_umask())
        yield staging
        if not (staging / marker).is_file():
            raise RuntimeError(f"results folder {target}: {marker} was not written")
        with interrupts_held():
            retired = None
            if target.exists():
                retired = Path(tempfile.mkdtemp(dir=staging.parent, prefix=f".{target.name}.old-"))
                os.replace(target, retired / target.name)
            os.replace(staging, target)
            if retired is not None:
                shutil.rmtree(retired, ignore_errors=True)
    except BaseException:
        with interrupts_held():
            shutil.rmtree(staging, ignore_errors=True)
            _remove_empty(created)
        raise


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            break


def write_file_atomically(path: Path | str, text: str) -> Path:
    """Write ``text`` to ``path`` through a file beside it renamed into place (mode as ``open`` gives)."""
    path = check_output_file(path)
    _make_parents(path)
    staging = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        staging.write_text(text)
        os.replace(staging, path)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    return path
