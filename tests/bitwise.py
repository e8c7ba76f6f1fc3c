"""Bitwise comparison of large files, archives and arrays that fails with a short message.

``assert a == b`` on two large byte strings makes pytest draw their diff with difflib, which takes
minutes for a megabyte; these compare by SHA-256 and name where the two first differ instead.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path

import numpy as np


def _as_bytes(value) -> bytes:
    if isinstance(value, Path):
        return value.read_bytes()
    if isinstance(value, np.ndarray):
        return value.tobytes()
    return bytes(value)


def first_difference(a: bytes, b: bytes) -> str:
    """Where ``a`` and ``b`` first differ: a zip member's name when both are zip archives, else a
    byte offset (``""`` when they are equal)."""
    if a == b:
        return ""
    if zipfile.is_zipfile(io.BytesIO(a)) and zipfile.is_zipfile(io.BytesIO(b)):
        with zipfile.ZipFile(io.BytesIO(a)) as za, zipfile.ZipFile(io.BytesIO(b)) as zb:
            names_a, names_b = za.namelist(), zb.namelist()
            if names_a != names_b:
                return f"members differ: only in the first {sorted(set(names_a) - set(names_b))[:5]}, " \
                       f"only in the second {sorted(set(names_b) - set(names_a))[:5]}, or their order"
            for name in names_a:
                if za.read(name) != zb.read(name):
                    return f"member {name} ({first_difference(za.read(name), zb.read(name))})"
            return "the same members, different archive bytes (timestamps, permissions or compression)"
    offset = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    return f"byte {offset} of {len(a)} / {len(b)}"


def assert_same_bytes(a, b, what: str = "") -> None:
    """Fail unless ``a`` and ``b`` (bytes, files or arrays) hold the same bytes, naming their
    SHA-256 digests and where they first differ."""
    a, b = _as_bytes(a), _as_bytes(b)
    if a != b:
        digests = " != ".join(hashlib.sha256(x).hexdigest()[:16] for x in (a, b))
        raise AssertionError(f"{what + ': ' if what else ''}sha256 {digests}; first difference at {first_difference(a, b)}")
