"""Streamed results (quadfmi.master.results), recorded-column selection and on-the-fly summaries."""

from __future__ import annotations

import numpy as np
import pytest

from quadfmi.master import SSPError, simulate
from quadfmi.master.results import read_results
from quadfmi.formation.summary import RunSummary, summarize

STOP = 6.0   # covers Example 2's first engagement, 3.7 s to 6.4 s


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


@pytest.fixture(scope="module")
def in_memory(arrowhead):
    return simulate(arrowhead, parameter_set="example2", stop_time=STOP)


def test_npy_and_csv_streams_hold_the_in_memory_result(arrowhead, in_memory, tmp_path):
    npy = simulate(arrowhead, parameter_set="example2", stop_time=STOP, results_file=tmp_path / "r.npy")
    assert isinstance(npy, np.memmap) and npy.dtype == in_memory.dtype
    assert np.array_equal(np.asarray(npy), in_memory)        # bitwise, every column
    csv = simulate(arrowhead, parameter_set="example2", stop_time=STOP, results_file=tmp_path / "r.csv")
    assert csv.dtype.names == in_memory.dtype.names
    for name in in_memory.dtype.names:      # shortest round-trip floats: exact; Booleans as 0/1
        assert np.array_equal(csv[name], in_memory[name].astype(float)), name
    assert read_results(tmp_path / "r.npy").shape == in_memory.shape


def test_an_unknown_results_format_is_refused_before_the_run(arrowhead, tmp_path):
    with pytest.raises(ValueError, match=r"r\.txt: unknown results format"):
        simulate(arrowhead, parameter_set="example2", stop_time=STOP, results_file=tmp_path / "r.txt")


def test_output_patterns_choose_the_recorded_columns(arrowhead, in_memory):
    result = simulate(arrowhead, parameter_set="example2", stop_time=1.0,
                      outputs=["*_plant.x", "follower2_supervisor.active"], output_interval=0.01)
    # in the order of the full result (the SSD's component order)
    assert result.dtype.names == ("time",) + tuple(
        n for n in in_memory.dtype.names if n.endswith("_plant.x") or n == "follower2_supervisor.active")
    assert len(result.dtype.names) == 5
    assert len(result) == 101
    assert np.array_equal(result["follower1_plant.x"], in_memory["follower1_plant.x"][:1001:10])
    with pytest.raises(SSPError, match=r"output pattern '\*_plant\.w' matches no output"):
        simulate(arrowhead, parameter_set="example2", stop_time=1.0, outputs=["*_plant.w"])


def test_the_summary_on_the_fly_sees_every_step_whatever_is_recorded(arrowhead, in_memory):
    summary = RunSummary(0.0, STOP)
    recorded = simulate(arrowhead, parameter_set="example2", stop_time=STOP, output_interval=0.5,
                        outputs=["leader_plant.x"], observers=[summary])
    assert len(recorded) == 13
    expected = summarize(in_memory)
    got = summary.result()
    for p, q in zip(got["pairs"], expected["pairs"]):
        assert (p["a"], p["b"], p["t_min"], p["collision"]) == (q["a"], q["b"], q["t_min"], q["collision"])
        assert p["min_distance"] == q["min_distance"]
    assert got["supervisors"] == expected["supervisors"]
    assert got["supervisors"][-1]["activations"]           # follower 2 engaged in this window
    for e, f in zip(got["formation_error_rms"], expected["formation_error_rms"]):
        assert e["quad"] == f["quad"] and e["from_time"] == f["from_time"]
        # sums in another order: a few ulps of the RMS
        assert e["rms"] == pytest.approx(f["rms"], rel=1e-12)


def test_a_result_too_large_for_memory_is_refused_before_the_run(arrowhead, tmp_path):
    # 1e6 s at 1 ms, every step of ~150 columns: over a terabyte
    with pytest.raises(SSPError, match=r"GiB in memory: stream them to a file"):
        simulate(arrowhead, parameter_set="example2", stop_time=1e6)


def test_a_wide_npy_result_reads_back(tmp_path):
    """48 quads with every output: 2800 columns, a header far above NumPy's default 10000-byte limit."""
    from quadfmi.master.results import open_writer, results_dtype

    dtype = results_dtype([f"follower{q}_plant.output_number_{k}" for q in range(48) for k in range(59)])
    writer = open_writer(tmp_path / "wide.npy", dtype)
    block = writer.reserve(3)
    block[:] = 0.0
    block["time"] = [0.0, 0.5, 1.0]
    writer.commit(3)
    writer.close()
    result = read_results(tmp_path / "wide.npy")
    assert len(result.dtype.names) == 1 + 48 * 59 and list(result["time"]) == [0.0, 0.5, 1.0]


def test_a_rewritten_npy_file_is_read_anew_not_from_its_earlier_header(tmp_path):
    """The header of a ``.npy`` file is parsed once per version of the file: one rewritten in place
    with the same size (other names, other rows) is read as it is now, by every reader."""
    import os

    from quadfmi.master.results import load_npy, npy_column, npy_rows

    path = tmp_path / "r.npy"
    first = np.zeros(4, dtype=[("time", "f8"), ("a.x", "f8")])
    first["time"] = [0.0, 1.0, 2.0, 3.0]
    np.save(path, first)
    assert load_npy(path).dtype.names == ("time", "a.x")
    stat = os.stat(path)
    second = np.zeros(4, dtype=[("time", "f8"), ("b.y", "f8")])
    second["time"], second["b.y"] = [5.0, 6.0, 7.0, 8.0], [1.0, 2.0, 3.0, 4.0]
    with open(path, "r+b") as f:                    # in place: the same file, the same size
        np.save(f, second)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert os.stat(path).st_size == stat.st_size and os.stat(path).st_ino == stat.st_ino
    assert np.array_equal(load_npy(path), second)
    assert list(npy_column(path, "b.y")) == [1.0, 2.0, 3.0, 4.0]
    assert np.array_equal(npy_rows(path, [3, 0]), second[[3, 0]])


def _repr_csv(rows: np.ndarray) -> list[str]:
    """The CSV lines as the writer wrote them value by value before it was compiled: ``repr`` of
    each float, Booleans as 1 / 0."""
    return [",".join("1" if v is True else "0" if v is False else repr(v) for v in row) for row in rows.tolist()]


def test_the_compiled_csv_text_is_pythons_repr_of_every_value(tmp_path):
    """Ryu's digits as Python's ``repr``: random bit patterns (every exponent, subnormals, NaNs
    with payloads and signs), every power of two and its neighbours (where the interval of
    doubles that read back is lopsided), round decimals, and the switches between positional and
    exponential form (1e-05 / 0.0001, 1e+16 / 1000000000000000.0)."""
    from quadfmi.master.results import CsvWriter

    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, 100_000, dtype=np.uint64) | (rng.integers(0, 2, 100_000, dtype=np.uint64) << np.uint64(63))
    powers = np.ldexp(1.0, np.arange(-1074, 1024))
    values = np.concatenate([
        bits.view(np.float64), powers, np.nextafter(powers, 0.0), np.nextafter(powers, np.inf), -powers,
        rng.integers(-99999, 99999, 20_000) * 10.0 ** rng.integers(-12, 22, 20_000),
        [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 1e-5, 1e-4, 9.999e-5, 1e15, 1e16, 9999999999999998.0,
         123456789012345678.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1 / 3, 100.0]])
    dtype = np.dtype([("time", np.float64), ("active", np.bool_), ("x", np.float64)])
    rows = np.zeros(len(values), dtype=dtype)
    rows["time"], rows["x"] = values, values[::-1]
    rows["active"] = rng.integers(0, 2, len(values)).astype(bool)
    writer = CsvWriter(tmp_path / "r.csv", dtype)
    writer.write(rows[:5])                  # two writes: appended
    writer.write(rows[5:])
    writer.close()
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == '"time","active","x"'
    assert lines[1:] == _repr_csv(rows)
    assert writer.rows == len(rows)


def test_the_background_writer_writes_every_block_in_order_and_raises_a_failed_write(tmp_path):
    from quadfmi.master.results import BackgroundWriter, CsvWriter, results_dtype

    dtype = results_dtype(["a.x", "a.on"], {"a.on"})
    writer = BackgroundWriter(CsvWriter(tmp_path / "r.csv", dtype), depth=1)
    expected = []
    for k in range(20):                     # more blocks than buffers: they are recycled
        block = writer.reserve(k + 1)
        block["time"], block["a.x"], block["a.on"] = k, np.arange(k + 1) / 7.0, k % 2 == 0
        expected.append(block.copy())
        writer.commit(k + 1)
    writer.close()
    assert writer.rows == sum(range(1, 21))
    assert (tmp_path / "r.csv").read_text().splitlines()[1:] == _repr_csv(np.concatenate(expected))

    class Full(CsvWriter):
        def write(self, block):
            raise OSError(28, "No space left on device")

    failing = BackgroundWriter(Full(tmp_path / "full.csv", dtype))
    failing.reserve(1)["time"] = 0.0
    failing.commit(1)
    with pytest.raises(OSError, match="No space left"):
        try:
            for _ in range(10):             # a later commit sees the error, else the close
                failing.reserve(1)["time"] = 0.0
                failing.commit(1)
        finally:
            failing.close()
    assert not failing._thread.is_alive()
