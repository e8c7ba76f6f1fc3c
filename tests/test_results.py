"""Streamed results (quadfmi.master.results), recorded-column selection and on-the-fly summaries."""

from __future__ import annotations

import numpy as np
import pytest

from quadfmi.master import SSPError, simulate
from quadfmi.master.results import read_results
from quadfmi.master.summary import RunSummary, summarize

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
