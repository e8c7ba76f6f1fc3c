"""Co-simulation results: streamed to disk as the master produces them, read back the same way.

Two formats, chosen by the file's suffix:

``.csv``
    fmpy's CSV layout (``fmpy.util.write_csv``): a header of quoted names, ``time`` first, then one
    value per column, floats in Python's shortest round-trip form; Booleans as ``1``/``0`` (fmpy's
    writer puts ``True``/``False``, which its own ``read_csv`` cannot read back). Read with
    ``fmpy.util.read_csv(path)`` (every column float) or ``pandas.read_csv(path)``. Good for short
    runs: formatting costs about a microsecond per value.
``.npy``
    NumPy's ``.npy`` format holding one structured array (``time``, then one field per column,
    ``float64`` or ``bool``). Read with ``numpy.load(path, mmap_mode="r")`` (memory-mapped: nothing
    is loaded until touched) or ``pandas.DataFrame(numpy.load(path))``. Written in blocks with
    plain file writes, so memory stays bounded whatever the length of the run.

:func:`open_writer` returns a writer with ``write(block)`` and ``close()``; :func:`read_results`
reads either format into a structured array (memory-mapped for ``.npy``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FORMATS = (".csv", ".npy")


def results_dtype(columns, boolean_columns=()) -> np.dtype:
    """The structured dtype of a result: ``time`` then the columns (``bool`` for Boolean ones)."""
    boolean_columns = set(boolean_columns)
    return np.dtype([("time", np.float64)] + [(name, np.bool_ if name in boolean_columns else np.float64)
                                              for name in columns])


class _Blocks:
    """The writers' side of the master's protocol: :meth:`reserve` a block of rows for the step
    loop to fill in place, :meth:`commit` the rows it filled (written out at once)."""

    def reserve(self, rows: int) -> np.ndarray:
        if getattr(self, "_buffer", None) is None or len(self._buffer) < rows:
            self._buffer = np.empty(rows, dtype=self.dtype)
        return self._buffer[:rows]

    def commit(self, rows: int) -> None:
        self.write(self._buffer[:rows])


class CsvWriter(_Blocks):
    """Appends blocks of rows to an fmpy-style CSV file."""

    def __init__(self, path: Path | str, dtype: np.dtype):
        self.path = Path(path)
        self.dtype = np.dtype(dtype)
        self._file = open(self.path, "w")
        self._file.write(",".join(f'"{name}"' for name in dtype.names) + "\n")
        self._boolean = [dtype[name] == np.bool_ for name in dtype.names]
        self.rows = 0

    def write(self, block: np.ndarray) -> None:
        columns = [block[name].tolist() for name in block.dtype.names]
        lines = []
        for row in zip(*columns):
            lines.append(",".join(("1" if v else "0") if b else repr(v) for v, b in zip(row, self._boolean)))
        if lines:
            self._file.write("\n".join(lines) + "\n")
        self.rows += len(block)

    def close(self) -> None:
        self._file.close()


class NpyWriter(_Blocks):
    """Appends blocks of rows to a ``.npy`` file (format version 2.0); the row count in its
    header is written at :meth:`close`, into room reserved at the start."""

    _MAGIC = b"\x93NUMPY\x02\x00"
    _ROW_DIGITS = 20          # room for any row count

    def __init__(self, path: Path | str, dtype: np.dtype):
        self.path = Path(path)
        self.dtype = np.dtype(dtype)
        self._descr = np.lib.format.dtype_to_descr(self.dtype)
        # magic (8) + header length (4) + header, a multiple of 64 bytes in all
        self._header_length = -(-(12 + len(self._header_text(0)) + self._ROW_DIGITS + 1) // 64) * 64 - 12
        self._file = open(self.path, "wb")
        self._write_header(0)
        self.rows = 0

    def _header_text(self, rows: int) -> str:
        return "{'descr': %r, 'fortran_order': False, 'shape': (%d,), }" % (self._descr, rows)

    def _write_header(self, rows: int) -> None:
        text = self._header_text(rows).ljust(self._header_length - 1) + "\n"
        self._file.seek(0)
        self._file.write(self._MAGIC + self._header_length.to_bytes(4, "little") + text.encode("latin1"))

    def write(self, block: np.ndarray) -> None:
        if block.dtype != self.dtype:
            raise ValueError(f"{self.path}: block of dtype {block.dtype}, expected {self.dtype}")
        self._file.write(np.ascontiguousarray(block).tobytes())
        self.rows += len(block)

    def close(self) -> None:
        self._write_header(self.rows)
        self._file.close()


def check_format(path: Path | str) -> str:
    """The suffix of ``path`` if it names a results format, else ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown results format {suffix!r} (use one of {', '.join(FORMATS)})")
    return suffix


def open_writer(path: Path | str, dtype: np.dtype):
    """A streaming writer for ``path`` by its suffix (``.csv`` or ``.npy``)."""
    return (CsvWriter if check_format(path) == ".csv" else NpyWriter)(path, dtype)


def read_results(path: Path | str) -> np.ndarray:
    """A results file as a structured array (``.npy`` memory-mapped, ``.csv`` read into memory
    with every column float)."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        return np.load(path, mmap_mode="r")
    from fmpy.util import read_csv

    return read_csv(os.fspath(path))
