"""What is kept of a file by its size and modification time is taken anew when the file changes
at the same size: the digests of a source folder's files (quadfmi.fmu.build_cache.FileDigests;
a folder packed by ``resolve_ssp`` is packed anew) and a results folder's ``summary.json`` as the
views read it (quadfmi.views.flight.load_summary)."""

from __future__ import annotations

import hashlib
import os
import shutil
import time

from quadfmi.build import resolve_ssp
from quadfmi.fmu.build_cache import FileDigests
from quadfmi.paths import PROJECT_DIR
from quadfmi.ssp.reader import read_parameter_set
from quadfmi.views.flight import load_summary


def set_mtime(path, seconds_ago: float) -> None:
    """Date ``path`` ``seconds_ago`` back (older than the digests' racy window)."""
    then = time.time_ns() - int(seconds_ago * 1e9)
    os.utime(path, ns=(then, then))


def digest_then_rewrite_keeping_size_and_time(file, kept, text: str) -> None:
    """Keep ``file``'s digest in ``kept``, then write ``text`` (of the same length) into it and
    put its modification time back: a change that its size and time do not show."""
    digests = FileDigests(kept)
    digests.of(file)
    digests.save()
    stat = file.stat()
    file.write_text(text)
    os.utime(file, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def test_a_file_changed_at_the_same_size_is_read_again_and_an_unchanged_one_is_not(tmp_path):
    file, kept = tmp_path / "a.ssv", tmp_path / "digests.json"
    file.write_text("x0 = 12.0")
    set_mtime(file, 100)
    assert FileDigests(kept).of(file) == hashlib.sha256(b"x0 = 12.0").digest()
    digest_then_rewrite_keeping_size_and_time(file, kept, "x0 = 13.0")
    # the same size and time, other bytes: taken from the digests kept (the file is not read)
    assert FileDigests(kept).of(file) == hashlib.sha256(b"x0 = 12.0").digest()
    # the same size, a new time: read again
    set_mtime(file, 50)
    assert FileDigests(kept).of(file) == hashlib.sha256(b"x0 = 13.0").digest()


def test_a_file_modified_just_before_its_digest_is_read_again_the_next_time(tmp_path):
    """A change in the same tick of the clock as the digest keeps the file's size and time."""
    file, kept = tmp_path / "a.ssv", tmp_path / "digests.json"
    file.write_text("x0 = 12.0")
    digest_then_rewrite_keeping_size_and_time(file, kept, "x0 = 13.0")
    assert FileDigests(kept).of(file) == hashlib.sha256(b"x0 = 13.0").digest()


def test_a_source_folder_edited_at_the_same_size_is_packed_anew(artefacts, tmp_path):
    folder = tmp_path / "twin"
    shutil.copytree(PROJECT_DIR / "ssp" / "arrowhead", folder)
    for file in folder.rglob("*"):
        set_mtime(file, 100)
    ssv = folder / "resources" / "example1" / "follower1_plant.ssv"
    first = resolve_ssp(folder)
    assert read_parameter_set(first, "example1")["follower1_plant.x0"] == 12.0
    assert resolve_ssp(folder) == first                      # unchanged: reused
    text = ssv.read_text()
    edited = text.replace('<ssv:Parameter name="x0">\n      <ssv:Real value="12.0" />',
                          '<ssv:Parameter name="x0">\n      <ssv:Real value="13.0" />')
    assert edited != text and len(edited) == len(text)
    ssv.write_text(edited)
    set_mtime(ssv, 50)
    second = resolve_ssp(folder)
    assert second != first and not first.exists()
    assert read_parameter_set(second, "example1")["follower1_plant.x0"] == 13.0


def test_a_summary_rewritten_at_the_same_size_is_read_anew(tmp_path):
    summary = tmp_path / "summary.json"
    summary.write_text('{"stop_time": 2.0}')
    set_mtime(summary, 100)
    assert load_summary(tmp_path) == {"stop_time": 2.0}
    assert load_summary(tmp_path) is load_summary(tmp_path)          # read once
    summary.write_text('{"stop_time": 3.0}')
    set_mtime(summary, 50)
    assert load_summary(tmp_path) == {"stop_time": 3.0}
