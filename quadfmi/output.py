"""Result files and folders that are either complete or absent, and that replace only what quadfmi wrote.

A results folder is staged beside its target (``.<name>.partial-<pid>-*``, same file system) and
renamed onto it when every file is written: an interrupted or failed run leaves no partial folder,
and a rerun replaces the whole folder (no stale figures). SIGINT, SIGTERM and SIGHUP are held back
during the swap itself, so a signal lands before it (nothing changed) or after it (the new folder
complete). Files and folders get the usual modes (0644 / 0755 under a 022 umask), as ``open``
gives them. A staging folder or file left by a process that was killed (its pid is in its name,
and no such process runs any more) is removed by the next write beside it
(:func:`remove_abandoned`).

What quadfmi wrote into a folder is listed in the folder's :data:`MANIFEST`, ``{"files": {name:
{"written_by": ..., ...}}}``: a results folder lists its files as ``quadfmi run``'s, a single
file (a video of ``quadfmi animate``, an FMU of ``quadfmi container``) is added to the manifest
of the folder it lands in with its SHA-256. A results folder is replaced only when it holds
nothing but the files its manifest lists (:func:`check_output_folder`), and a single file only
when the manifest of its folder records it with its contents as they are
(:func:`check_replaceable_file`): a user's own file is never deleted nor overwritten.

The checks (:func:`check_output_folder`, :func:`check_output_file`) run before any work starts,
so a path that cannot be written fails at once, not after the simulation or the analysis.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from quadfmi.errors import UserError
from quadfmi.interrupts import interrupts_held

#: The file that marks a folder as a complete results folder (written last).
RESULTS_MARKER = "summary.json"
#: The record, in a folder quadfmi writes into, of the files it wrote there.
MANIFEST = ".quadfmi-manifest.json"
#: A staging file or folder: ``.<name>.partial-<pid>...`` (or ``.old-``, a folder being retired).
_STAGING = re.compile(r"\.(?P<name>.+)\.(partial|old)-(?P<pid>\d+)(-.*)?")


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


def read_manifest(folder: Path | str) -> dict[str, dict]:
    """The files :data:`MANIFEST` of ``folder`` lists, ``{name: {"written_by": ..., ...}}`` ({}
    without one); :class:`UserError` if it cannot be read."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return {}
    try:
        files = json.loads(path.read_text())["files"]
        if isinstance(files, dict) and all(isinstance(e, dict) for e in files.values()):
            return files
    except (OSError, ValueError, KeyError, TypeError):
        pass
    raise UserError(f"{path}: not a manifest quadfmi wrote (unreadable); refusing to replace what it lists")


def sha256_of(path: Path) -> str:
    """The SHA-256 of the file ``path``, read in blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _written_as_recorded(path: Path, entry: dict | None) -> bool:
    """Whether ``path`` is the file ``entry`` records (any file of the name if it has no digest)."""
    return entry is not None and path.is_file() and ("sha256" not in entry or sha256_of(path) == entry["sha256"])


def _foreign_files(folder: Path) -> list[str]:
    """The names in ``folder`` that its manifest does not list (or lists with other contents)."""
    listed = read_manifest(folder)
    return sorted(p.name for p in folder.iterdir()
                  if p.name != MANIFEST and not _written_as_recorded(p, listed.get(p.name)))


def check_output_folder(path: Path | str) -> dict[str, dict]:
    """Check that ``path`` can become a results folder; return its manifest's files ({} if none).

    It may be missing, an empty folder, or an earlier results folder holding nothing but the
    files its :data:`MANIFEST` lists, which is then replaced as a whole. A file, a folder without
    a manifest, or one that holds anything else (a user's notes, a file changed since it was
    written) is refused in one line naming what it holds. Staging that a killed process left in
    it (a video of ``quadfmi animate``) is removed first (:func:`remove_abandoned`).
    """
    path = check_writable_folder(path)
    if not path.is_dir():
        return {}
    remove_abandoned(path)
    if not any(path.iterdir()):
        return {}
    if not (path / MANIFEST).is_file():
        raise UserError(f"output folder {path}: exists, is not empty and holds no {MANIFEST} "
                        "(not a folder quadfmi wrote; refusing to replace it)")
    foreign = _foreign_files(path)
    if foreign:
        raise UserError(f"output folder {path}: holds {', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}, "
                        "which quadfmi did not write (or not as it is now); refusing to replace it "
                        "(move it away, or choose another folder)")
    return read_manifest(path)


def check_replaceable_file(path: Path | str) -> Path:
    """Check that the file ``path`` can be written (:func:`check_output_file`) and, if it exists,
    that quadfmi wrote it: the :data:`MANIFEST` of its folder lists it with its contents as they
    are. Raise :class:`UserError` if not."""
    path = check_output_file(path)
    if (path.exists() or path.is_symlink()) and not _written_as_recorded(path, read_manifest(path.parent).get(path.name)):
        raise UserError(f"output file {path}: exists and quadfmi did not write it (or not as it is now: "
                        f"{path.parent / MANIFEST} does not list it so); refusing to replace it")
    return path


def record_file(folder: Path | str, name: str, writer: str, digest: bool = True, **about) -> None:
    """List ``folder/name`` in the folder's :data:`MANIFEST` as written by ``writer`` (with its
    SHA-256 if ``digest``, and ``about`` it), replacing any earlier entry of the name."""
    folder = Path(folder)
    files = read_manifest(folder)
    files[name] = {"written_by": writer, **({"sha256": sha256_of(folder / name)} if digest else {}), **about}
    _write_manifest(folder, files)


def _write_manifest(folder: Path, files: dict[str, dict]) -> None:
    write_file_atomically(folder / MANIFEST, json.dumps({"files": files}, indent=1, sort_keys=True) + "\n")


def remove_abandoned(folder: Path | str) -> list[str]:
    """Remove the staging files and folders in ``folder`` whose process is gone; return their names.

    They are those named ``.<name>.partial-<pid>...`` or ``.<name>.old-<pid>...`` (what this
    module stages) whose ``pid`` no process has (a live process's, or another user's, are left).
    """
    removed = []
    for entry in Path(folder).iterdir():
        match = _STAGING.fullmatch(entry.name)
        if match is None or _process_exists(int(match["pid"])):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry.name)
    return removed


def _process_exists(pid: int) -> bool:
    """Whether some process (another user's too) has ``pid``; an impossible pid counts as one."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        pass
    return True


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
def results_folder(target: Path | str, marker: str = RESULTS_MARKER, writer: str | None = None) -> Iterator[Path]:
    """Stage a results folder: yields an empty folder beside ``target``; on a clean exit it
    replaces ``target`` as a whole, on any exception (Ctrl-C included) it is removed.

    The body must write ``marker``; a folder without it is never put in place. With ``writer``
    (``"quadfmi run"``) the folder keeps a :data:`MANIFEST`: ``target`` must pass
    :func:`check_output_folder`, before staging and again just before the swap (a file put into
    it meanwhile is not deleted), and every staged file the body did not record itself
    (:func:`record_file`) is listed as ``writer``'s. Without, ``target`` may be missing, empty or
    hold ``marker`` (a folder its caller checked).
    """
    target = Path(target)
    _check_folder(target, marker, writer)
    created = _make_parents(target)
    remove_abandoned(target.absolute().parent)
    try:
        staging = Path(tempfile.mkdtemp(dir=target.absolute().parent, prefix=f".{target.name}.partial-{os.getpid()}-"))
    except OSError as exc:
        _remove_empty(created)
        raise UserError(f"output folder {target}: cannot create it: {exc.strerror}") from None
    try:
        os.chmod(staging, 0o777 & ~_umask())
        yield staging
        if not (staging / marker).is_file():
            raise RuntimeError(f"results folder {target}: {marker} was not written")
        if writer is not None:
            files = read_manifest(staging)
            files.update({p.name: {"written_by": writer} for p in staging.iterdir()
                          if p.name not in files and p.name != MANIFEST})
            _write_manifest(staging, files)
        with interrupts_held():
            _check_folder(target, marker, writer)
            retired = None
            if target.exists():
                retired = Path(tempfile.mkdtemp(dir=staging.parent, prefix=f".{target.name}.old-{os.getpid()}-"))
                os.replace(target, retired / target.name)
            os.replace(staging, target)
            if retired is not None:
                shutil.rmtree(retired, ignore_errors=True)
    except BaseException:
        with interrupts_held():
            shutil.rmtree(staging, ignore_errors=True)
            _remove_empty(created)
        raise


def _check_folder(target: Path, marker: str, writer: str | None) -> None:
    """:func:`check_output_folder` for a folder that keeps a manifest, else: missing, empty or holding ``marker``."""
    if writer is not None:
        check_output_folder(target)
    elif check_writable_folder(target).is_dir() and any(target.iterdir()) and not (target / marker).is_file():
        raise UserError(f"output folder {target}: exists, is not empty and holds no {marker}; refusing to replace it")


@contextlib.contextmanager
def staged_file(path: Path | str, writer: str, check=None, **about) -> Iterator[Path]:
    """Stage one output file: yields a path beside ``path`` (same suffix) for the body to write.

    ``path`` must pass :func:`check_replaceable_file`. On a clean exit ``check(staged path)``
    (if given) may raise to refuse what was written; else the file is renamed onto ``path`` and
    recorded in its folder's :data:`MANIFEST` as ``writer``'s (with its SHA-256 and ``about``).
    On any exception the staged file, and the folders created for it, are removed: ``path`` is
    as it was.
    """
    path = check_replaceable_file(path)
    created = _make_parents(path)
    remove_abandoned(path.parent)
    staging = path.with_name(f".{path.name}.partial-{os.getpid()}-{os.urandom(4).hex()}{path.suffix}")
    try:
        yield staging
        if check is not None:
            check(staging)
        with interrupts_held():
            check_replaceable_file(path)
            os.replace(staging, path)
            record_file(path.parent, path.name, writer, **about)
    except BaseException:
        with interrupts_held():
            staging.unlink(missing_ok=True)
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
