"""Co-simulation results: streamed to disk as the master produces them, read back the same way.

Two formats, chosen by the file's suffix:

``.csv``
    fmpy's CSV layout (``fmpy.util.write_csv``): a header of quoted names, ``time`` first, then one
    value per column, floats in Python's shortest round-trip form; Booleans as ``1``/``0`` (fmpy's
    writer puts ``True``/``False``, which its own ``read_csv`` cannot read back). Read with
    ``fmpy.util.read_csv(path)`` (every column float) or ``pandas.read_csv(path)``. Formatted in C
    (Ryu's shortest digits), tens of nanoseconds a value; still several times the bytes of ``.npy``.
``.npy``
    NumPy's ``.npy`` format holding one structured array (``time``, then one field per column,
    ``float64`` or ``bool``). Read with ``numpy.load(path, mmap_mode="r")`` (memory-mapped: nothing
    is loaded until touched) or ``pandas.DataFrame(numpy.load(path))``. Written in blocks with
    plain file writes, so memory stays bounded whatever the length of the run.

:func:`open_writer` returns a writer with ``write(block)`` and ``close()``; :func:`read_results`
reads either format into a structured array (memory-mapped for ``.npy``, whole for ``.csv``);
:class:`CsvResults` is the light handle :func:`quadfmi.master.simulate` returns for a ``.csv``
file (a column read on demand); :class:`Decimated` keeps a bounded, evenly thinned copy of the
rows while they are written (what the figures of a long run are drawn from).
"""

from __future__ import annotations

import ctypes
import os
import queue
import threading
from pathlib import Path

import numpy as np

from quadfmi.file_versions import read_once_per_version

_long_p = ctypes.POINTER(ctypes.c_long)
_ubyte_p = ctypes.POINTER(ctypes.c_ubyte)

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
        for record in getattr(self, "recorders", ()):
            record(self._buffer[:rows])


class CsvWriter(_Blocks):
    """Appends blocks of rows to an fmpy-style CSV file, formatted in C (``native/csv.c``: each
    float as Python's ``repr``, each Boolean as 1 / 0) without holding Python's lock."""

    #: values formatted at a time (the text of a piece is held in memory)
    PIECE_VALUES = 1 << 16

    def __init__(self, path: Path | str, dtype: np.dtype):
        from quadfmi.master.steploop import library

        self.path = Path(path)
        self.dtype = np.dtype(dtype)
        kinds = {self.dtype[name] for name in self.dtype.names}
        if not kinds <= {np.dtype(np.float64), np.dtype(np.bool_)}:
            raise ValueError(f"{self.path}: CSV fields must be float64 or bool, not {sorted(map(str, kinds))}")
        self._lib = library()
        self._offset = np.array([self.dtype.fields[name][1] for name in self.dtype.names], dtype=np.int_)
        self._boolean = np.array([self.dtype[name] == np.bool_ for name in self.dtype.names], dtype=np.uint8)
        self._piece_rows = max(1, self.PIECE_VALUES // len(self.dtype.names))
        self._text = np.empty(self._lib.quadfmi_csv_capacity(self._piece_rows, len(self.dtype.names)), dtype=np.uint8)
        self._file = open(self.path, "wb")
        self._file.write((",".join(f'"{name}"' for name in self.dtype.names) + "\n").encode())
        self.rows = 0

    def write(self, block: np.ndarray) -> None:
        if block.dtype != self.dtype:
            raise ValueError(f"{self.path}: block of dtype {block.dtype}, expected {self.dtype}")
        block = np.ascontiguousarray(block)
        offset = self._offset.ctypes.data_as(_long_p)
        boolean = self._boolean.ctypes.data_as(_ubyte_p)
        for a in range(0, len(block), self._piece_rows):
            piece = block[a:a + self._piece_rows]
            n = self._lib.quadfmi_csv_rows(piece.ctypes.data, len(piece), self.dtype.itemsize,
                                           len(self.dtype.names), offset, boolean, self._text.ctypes.data)
            self._file.write(self._text[:n].data)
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


class BackgroundWriter:
    """A writer's blocks written on a thread of its own, so that formatting and writing a block
    overlap the stepping of the next one (the CSV's formatting in C and the file writes run
    without Python's lock, on the other core where there is one).

    The sink protocol of :class:`_Blocks` (:meth:`reserve`, :meth:`commit`, :meth:`close`): each
    committed block is handed to the thread whole and the next :meth:`reserve` gets another
    buffer; at most ``depth`` blocks wait, then :meth:`commit` waits for the thread. A write
    that fails (a full disk) is raised by the next :meth:`commit` or by :meth:`close`, which
    writes out every block committed and closes the writer.
    """

    def __init__(self, writer, depth: int = 2):
        self.writer, self.dtype, self.path = writer, writer.dtype, writer.path
        self.rows = 0
        self.recorders = ()
        self._todo: queue.Queue = queue.Queue(maxsize=depth)
        self._free: queue.Queue = queue.Queue()
        self._buffers, self._most = 0, depth + 1
        self._current = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name=f"quadfmi writer of {self.path.name}", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (item := self._todo.get()) is not None:
            buffer, rows = item
            try:
                if self._error is None:
                    self.writer.write(buffer[:rows])
            except BaseException as exc:       # handed to the caller's thread
                self._error = exc
            self._free.put(buffer)

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def reserve(self, rows: int) -> np.ndarray:
        if self._current is None:
            if self._buffers < self._most and self._free.empty():
                self._buffers += 1
                self._current = np.empty(rows, dtype=self.dtype)
            else:
                self._current = self._free.get()
        if len(self._current) < rows:
            self._current = np.empty(rows, dtype=self.dtype)
        return self._current[:rows]

    def commit(self, rows: int) -> None:
        self._raise()
        for record in self.recorders:
            record(self._current[:rows])
        self._todo.put((self._current, rows))
        self._current = None
        self.rows += rows

    def close(self) -> None:
        self._todo.put(None)
        self._thread.join()
        self.writer.close()
        self._raise()


def check_format(path: Path | str) -> str:
    """The suffix of ``path`` if it names a results format, else ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown results format {suffix!r} (use one of {', '.join(FORMATS)})")
    return suffix


def open_writer(path: Path | str, dtype: np.dtype, background: bool = False):
    """A streaming writer for ``path`` by its suffix (``.csv`` or ``.npy``), with ``background``
    writing on a thread of its own (:class:`BackgroundWriter`)."""
    writer = (CsvWriter if check_format(path) == ".csv" else NpyWriter)(path, dtype)
    return BackgroundWriter(writer) if background else writer


#: The largest ``.npy`` header read (NumPy refuses headers above 10000 bytes unless told: a wide
#: result's header, e.g. 48 quads with every output, holds 2800 field names, 131 kB).
MAX_NPY_HEADER = 1 << 26


def load_npy(path: Path | str) -> np.ndarray:
    """A ``.npy`` results file memory-mapped, whatever the width of its header (no pickles; its
    header parsed once per version of the file, :func:`npy_layout`)."""
    shape, fortran_order, dtype, offset = npy_layout(path)
    if dtype.hasobject:
        raise ValueError(f"{path}: holds Python objects (pickles), not results")
    return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran_order else "C")


#: :func:`npy_layout`'s readings, by file version (:func:`quadfmi.file_versions.read_once_per_version`)
_LAYOUTS: dict = {}


def npy_layout(path: Path | str) -> tuple[tuple, bool, np.dtype, int]:
    """Shape, Fortran order, dtype and offset of the first row of the ``.npy`` file ``path``.

    Its header is parsed once for each version of the file (its inode, size and modification
    time): a thousand quads' header of 10,000 fields takes 0.2 s to parse, and a run's views read
    it several times. ValueError for a file that is not ``.npy``.
    """
    return read_once_per_version(_LAYOUTS, path, _read_npy_layout)


def _read_npy_layout(path: Path | str) -> tuple[tuple, bool, np.dtype, int]:
    with open(path, "rb") as f:
        major, _ = np.lib.format.read_magic(f)
        read_header = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, fortran_order, dtype = read_header(f, max_header_size=MAX_NPY_HEADER)
        return shape, fortran_order, dtype, f.tell()


def read_results(path: Path | str) -> np.ndarray:
    """A results file as a structured array (``.npy`` memory-mapped, ``.csv`` read into memory
    with every column float)."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        return load_npy(path)
    from fmpy.util import read_csv

    return read_csv(os.fspath(path))


def npy_column(path: Path | str, name: str, block_bytes: int = 4 << 20) -> np.ndarray:
    """One column of a results ``.npy`` file, read in blocks of rows (about ``block_bytes``)
    through plain file reads: unlike a memory map's pages (and those the kernel maps in around
    each one touched), they do not stay resident with the process."""
    shape, _, dtype, offset = npy_layout(path)
    n = shape[0]
    with open(path, "rb") as f:
        f.seek(offset)
        column = np.empty(n, dtype=dtype[name])
        block_rows = max(1, block_bytes // dtype.itemsize)
        for a in range(0, n, block_rows):
            block = np.fromfile(f, dtype=dtype, count=min(block_rows, n - a))
            column[a:a + len(block)] = block[name]
    return column


def npy_rows(path: Path | str, indices) -> np.ndarray:
    """The rows ``indices`` of a results ``.npy`` file (in that order), each read on its own into
    one buffer (the rows' bytes, not a structured copy field by field: a thousand quads' row has
    10,000 fields)."""
    _, _, dtype, first = npy_layout(path)
    size = dtype.itemsize
    with open(path, "rb") as f:
        buffer = memoryview(bytearray(len(indices) * size))
        for k, i in enumerate(indices):
            f.seek(first + int(i) * size)
            if f.readinto(buffer[k * size:(k + 1) * size]) != size:
                raise ValueError(f"{path}: row {int(i)} is past the end of the file")
    return np.frombuffer(buffer, dtype=dtype)


class CsvResults:
    """A results ``.csv`` file as :func:`quadfmi.master.simulate` returns it: a light handle, not
    the rows (a long run's file may not fit in memory).

    ``handle["comp.var"]`` reads one column (as float, one pass over the file);
    :meth:`read` reads them all (:func:`read_results`).

    Attributes
    ----------
    path : pathlib.Path
    dtype : numpy.dtype
        The rows' structured dtype as written (Booleans as ``bool``).
    rows : int
        The number of rows written.
    """

    def __init__(self, path: Path | str, dtype: np.dtype, rows: int):
        self.path, self.dtype, self.rows = Path(path), np.dtype(dtype), int(rows)

    def __len__(self) -> int:
        return self.rows

    def __repr__(self) -> str:
        return f"CsvResults({str(self.path)!r}, {self.rows} rows, {len(self.dtype.names)} columns)"

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.dtype.names:
            raise KeyError(f"{self.path}: no column {name!r}")
        import pandas

        return pandas.read_csv(self.path, usecols=[name], dtype=np.float64, engine="c")[name].to_numpy()

    def read(self) -> np.ndarray:
        """Every row, read into memory (every column float)."""
        return read_results(self.path)


class Decimated:
    """A bounded copy of the recorded rows, thinned evenly as they come: an observer of a run
    (:mod:`quadfmi.master.observers`) given every recorded row.

    Keeps every ``stride``-th row (``stride`` starts at 1) of the columns matching ``patterns``;
    when ``max_rows`` are kept, every other one is dropped and the stride doubles. So at most
    ``max_rows`` rows (plus the last one) are held, whatever the length of the run, evenly
    spread over it.

    Parameters
    ----------
    max_rows : int
        The most rows kept (even, at least 2).
    patterns : sequence of str, optional
        Glob patterns of the columns kept (default: all); ``time`` is always kept.
    """

    def __init__(self, max_rows: int = 4096, patterns=None):
        self.max_rows = max(2, int(max_rows) // 2 * 2)
        self.patterns = None if patterns is None else list(patterns)
        self.stride = 1
        self.seen = 0          # rows given so far
        self._kept = None
        self._n = 0
        self._last = None

    def _fields(self, dtype: np.dtype) -> list[str]:
        import fnmatch

        names = dtype.names[1:]
        if self.patterns is not None:
            names = [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in self.patterns)]
        return ["time", *names]

    def record(self, block: np.ndarray) -> None:
        """Account for the next recorded rows (a structured array)."""
        if len(block) == 0:
            return
        if self._kept is None:
            fields = self._fields(block.dtype)
            self._dtype = np.dtype([(name, block.dtype[name]) for name in fields])
            # the kept fields in the block's own layout: a view, so rows are copied in one go
            self._view = np.dtype({"names": fields, "formats": [block.dtype[n] for n in fields],
                                   "offsets": [block.dtype.fields[n][1] for n in fields],
                                   "itemsize": block.dtype.itemsize})
            self._kept = np.empty(self.max_rows, dtype=self._dtype)
        # the last row in the block's own dtype, through its bytes (a structured copy goes field
        # by field: 0.7 ms for a 48-quad row)
        self._last = np.frombuffer(block[-1:].tobytes(), dtype=block.dtype)
        block = block.view(self._view)
        first = (-self.seen) % self.stride
        while first < len(block):
            if self._n == self.max_rows:
                self._kept[: self._n // 2] = self._kept[: self._n : 2]
                self._n //= 2
                if (self.seen + first) % (2 * self.stride):
                    first += self.stride
                self.stride *= 2
                continue
            take = block[first::self.stride][: self.max_rows - self._n]
            self._kept[self._n:self._n + len(take)] = take       # field by field, in C
            self._n += len(take)
            first += len(take) * self.stride
        self.seen += len(block)

    def rows(self) -> np.ndarray:
        """The kept rows, the last one given included (a structured array of its own)."""
        if self._kept is None:
            return np.empty(0, dtype=[("time", np.float64)])
        kept = self._kept[: self._n]
        if (self.seen - 1) % self.stride:
            kept = np.concatenate([kept, self._last.view(self._view).astype(self._dtype)])
        return kept.copy()
