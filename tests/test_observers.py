"""What watches a run (:mod:`quadfmi.master.observers`): the master calls each hook an observer
has, at its moment and with its rows; a compiled part is fed by the step loop in C, and what it
accumulates is bitwise what the same observer accumulates fed from Python."""

from __future__ import annotations

import numpy as np
import pytest

from quadfmi.formation.summary import RunSummary, summarize
from quadfmi.master import simulate
from quadfmi.master.results import Decimated

STOP, STEP, INTERVAL = 0.02, 0.001, 0.005


class Watching:
    """Every hook, each call noted with the rows it was given."""

    def __init__(self):
        self.calls = []

    def start(self, columns):
        self.calls.append(("start", len(columns)))

    def update(self, time, values):
        self.calls.append(("update", len(time)))
        assert values.shape == (len(time), self.calls[0][1])

    def record(self, rows):
        self.calls.append(("record", len(rows)))

    def finish(self):
        self.calls.append(("finish", 0))


class CountingSummary(RunSummary):
    """A run summary counting the rows it is given from Python."""

    def start(self, columns):
        super().start(columns)
        self.python_rows = 0

    def update(self, time, values):
        self.python_rows += len(time)
        super().update(time, values)


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


def test_each_hook_is_called_at_its_moment_with_its_rows(arrowhead):
    watching, recording = Watching(), Decimated(max_rows=64)          # Decimated: record alone
    result = simulate(arrowhead, parameter_set="example2", stop_time=STOP, output_interval=INTERVAL,
                      observers=[watching, recording])
    names = [name for name, _ in watching.calls]
    steps = round(STOP / STEP)
    assert names[0] == "start" and names[-1] == "finish" and names.count("start") == names.count("finish") == 1
    assert sum(n for name, n in watching.calls if name == "update") == steps + 1       # every step and t0
    assert sum(n for name, n in watching.calls if name == "record") == len(result) == steps // 5 + 1
    assert recording.rows().tobytes() == result.tobytes()


def test_the_loop_feeds_one_compiled_part_bitwise_what_python_feeds_another(arrowhead):
    """Two run summaries: the first is fed by the step loop (from Python only the start's row),
    the second every step's rows from Python; both end as summarize over the result."""
    compiled, traced = CountingSummary(0.0, 5.0), CountingSummary(0.0, 5.0)
    result = simulate(arrowhead, parameter_set="example2", stop_time=5.0, observers=[compiled, traced])
    assert (compiled.python_rows, traced.python_rows) == (1, 5001)
    assert compiled.accumulator is None and compiled.compiled is None     # let go when the run closed
    assert compiled.result() == traced.result()
    expected = summarize(result)
    assert compiled.result()["pairs"] == expected["pairs"]
    assert compiled.result()["supervisors"] == expected["supervisors"]
    assert expected["supervisors"][-1]["activations"][0][0] == pytest.approx(3.713)   # follower 2 acted
    assert np.allclose([e["rms"] for e in compiled.result()["formation_error_rms"]],
                       [e["rms"] for e in expected["formation_error_rms"]], rtol=1e-12, atol=0.0)
