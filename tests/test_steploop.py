"""The master's compiled step loop against the Python loop it replaced (kept here as the reference).

``PythonStepLoop`` is the master's step loop as it was before the loop moved to C
(quadfmi/master/native/steploop.c): the same signal table and Gauss-Seidel order, stepped from Python
through fmpy's ctypes handles. It takes the compiled loop's place inside the master's own set-up,
initialization and chunk driver (:func:`quadfmi.master.simulation.drive`). Both must give bitwise
the same results, because they make the same FMI calls with the same arguments in the same order.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from quadfmi.errors import SSPError

from quadfmi.master import SimulationError, hosting, simulate, simulation
from quadfmi.master.steploop import LoopFailure

DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class PythonStepLoop:
    """The step loop in Python, with :class:`quadfmi.master.steploop.StepLoop`'s interface: per
    step, in order, gather the inputs, fmi2SetReal, fmi2DoStep, fmi2GetReal, fmi2GetBoolean, then
    the finiteness check of the component's outputs; a record every ``every``-th step. FMI 2.0
    FMUs only, through fmpy's ctypes handles. The master's own set-up and chunk driver run it."""

    def __init__(self, components, table, finite_at_start, start, step, every, record_dtype, columns,
                 timing=True, threads=1):
        self.components, self.table, self.finite = list(components), table, finite_at_start
        self.n = table.size // 2
        self.current = table[self.n:]
        self.start, self.step, self.every = start, step, every
        self.record_columns = [list(columns).index(name) for name in record_dtype.names[1:]]
        self.fmu_seconds = np.zeros(len(self.components))
        self.threads = threads

    def _step_component(self, inst, t):
        """One component's step; returns the failure ``(function, status, column)`` or None."""
        assert inst.calls.version == 2, "the Python loop steps FMI 2.0 FMUs only"
        f, c = inst.fmu._functions, inst.fmu.component
        n_in, n_real, n_bool = len(inst.real_inputs), len(inst.real_outputs), len(inst.bool_outputs)
        inputs = self.table.take(inst.sources)
        if n_in and (status := f["fmi2SetReal"](c, hosting._vr_array(inst.real_inputs), n_in,
                                                 inputs.ctypes.data_as(DOUBLE_P))) > 1:
            return "fmi2SetReal", status, -1
        if (status := f["fmi2DoStep"](c, t, self.step, 1)) > 1:
            return "fmi2DoStep", status, -1
        out = self.current[inst.slot:]
        if n_real and (status := f["fmi2GetReal"](c, hosting._vr_array(inst.real_outputs), n_real,
                                                   out.ctypes.data_as(DOUBLE_P))) > 1:
            return "fmi2GetReal", status, -1
        booleans = (ctypes.c_int * n_bool)()
        if n_bool and (status := f["fmi2GetBoolean"](c, hosting._vr_array(inst.bool_outputs), n_bool,
                                                      booleans)) > 1:
            return "fmi2GetBoolean", status, -1
        out[n_real:n_real + n_bool] = [1.0 if b else 0.0 for b in booleans]
        values = out[:n_real]
        bad = np.flatnonzero(np.isnan(values) | (np.isinf(values) & self.finite[inst.slot:inst.slot + n_real]))
        return ("output check", 0, inst.slot + int(bad[0])) if bad.size else None

    def run(self, k_begin, k_end, records, trace=None, summary=None):
        assert summary is None, "the Python loop keeps no compiled summary"
        written = traced = 0
        for k in range(k_begin, k_end):
            t = self.start + k * self.step
            self.table[:self.n] = self.current
            for i, inst in enumerate(self.components):
                if (failure := self._step_component(inst, t)) is not None:
                    function, status, column = failure
                    raise LoopFailure(step=k, plan=i, function=function, status=status, column=column,
                                      records=written, trace=traced)
            if trace is not None:
                trace[traced] = self.current
                traced += 1
            if (k + 1) % self.every == 0:
                records[written]["time"] = self.start + (k + 1) * self.step
                for name, column in zip(records.dtype.names[1:], self.record_columns):
                    records[written][name] = self.current[column]
                written += 1
        return written, traced


class Recorder:
    """An observer keeping every row it is given (not a RunSummary: the loop's trace feeds it)."""

    def start(self, columns):
        self.columns, self.times, self.rows = columns, [], []

    def update(self, times, rows):
        self.times.append(np.array(times))
        self.rows.append(np.array(rows))


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


# 8 s covers Example 1's collision (4.77 s) and Example 2's first engagement (3.7 to 6.4 s)
@pytest.mark.parametrize("parameter_set", ["example1", "example2"])
@pytest.mark.parametrize("output_interval", [None, 0.005])
def test_compiled_loop_is_bitwise_the_python_loop(arrowhead, monkeypatch, parameter_set, output_interval):
    seen = {"compiled": Recorder(), "python": Recorder()}
    compiled = simulate(arrowhead, parameter_set=parameter_set, stop_time=8.0, output_interval=output_interval,
                        observers=[seen["compiled"]])
    with monkeypatch.context() as m:
        m.setattr(simulation, "StepLoop", PythonStepLoop)
        reference = simulate(arrowhead, parameter_set=parameter_set, stop_time=8.0,
                             output_interval=output_interval, observers=[seen["python"]])
    # the observers see every step, whatever is recorded, bitwise alike
    for recorder in seen.values():
        assert np.array_equal(np.concatenate(recorder.times), np.arange(8001) * 0.001)
    assert np.array_equal(np.concatenate(seen["compiled"].rows), np.concatenate(seen["python"].rows))
    assert compiled.dtype == reference.dtype
    assert len(compiled) == len(reference) == round(8.0 / (output_interval or 0.001)) + 1
    for name in compiled.dtype.names:
        assert np.array_equal(compiled[name], reference[name]), name
    if parameter_set == "example2":   # the comparison covers a supervisor that engages
        assert compiled["follower2_supervisor.active"].any()


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_a_failing_fmu_is_named_with_the_function_and_time_and_the_rows_before_it(arrowhead, monkeypatch, loop):
    if loop == "python":
        monkeypatch.setattr(simulation, "StepLoop", PythonStepLoop)
    # follower 1 starts pitched beyond what its plant can hold: its plant discards a step
    with pytest.raises(SimulationError) as failure:
        simulate(arrowhead, parameter_set="example1", stop_time=1.0,
                 start_values={"follower1_plant.theta0": 1.5707, "follower1_plant.q0": 5.0})
    message = str(failure.value)
    assert "component follower1_plant: fmi2DoStep returned Discard at t = " in message
    t_fail = float(message.split("at t = ")[1].split(" s")[0])
    partial_rows = failure.value.partial
    # the rows before the failing step, every step recorded: t_0 .. t_fail
    assert len(partial_rows) == round(t_fail / 0.001) + 1
    assert partial_rows["time"][-1] == pytest.approx(t_fail, abs=1e-12)


# -- threads over the waves ------------------------------------------------------------------------

def test_waves_step_every_fresh_value_before_it_is_read_and_none_within_a_wave(arrowhead):
    """The threads' order: each component after every component it reads a fresh value from, in a
    later wave; within a wave no fresh read; each wave but the first reads a fresh value from the
    one just before (no wave could start earlier); the components nobody reads fresh all in the
    last wave."""
    from quadfmi.master.steploop import waves
    stats = {}
    simulate(arrowhead, parameter_set="example2", stop_time=0.01, stats=stats)
    seen = {}

    class Spy(steploop_module().StepLoop):
        def __init__(self, components, table, *args, **kwargs):
            seen["components"], seen["n"] = list(components), table.size // 2
            super().__init__(components, table, *args, **kwargs)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(simulation, "StepLoop", Spy)
        simulate(arrowhead, parameter_set="example2", stop_time=0.01)
    components, n = seen["components"], seen["n"]
    order, starts = waves(components, n)
    assert sorted(order) == list(range(len(components)))
    assert starts[0] == 0 and starts[-1] == len(components) and len(starts) >= 3
    owner = {}
    for position, comp in enumerate(components):
        for c in range(comp.slot, comp.slot + len(comp.real_outputs) + len(comp.bool_outputs)):
            owner[c] = position
    wave_of = {order[k]: w for w in range(len(starts) - 1) for k in range(starts[w], starts[w + 1])}
    read_fresh = set()
    for w in range(len(starts) - 1):
        producers = {owner[int(src) - n] for i in order[starts[w]:starts[w + 1]]
                     for src in components[i].sources if src >= n}
        read_fresh |= producers
        assert all(wave_of[j] < w for j in producers)
        assert w == 0 or any(wave_of[j] == w - 1 for j in producers) or w == len(starts) - 2
    last = set(order[starts[-2]:])
    assert {i for i in range(len(components)) if i not in read_fresh} <= last
    assert components[order[-1]].name.endswith("_plant")
    assert stats["threads"] == 1                 # 12 components: too small to gain (the default)


def steploop_module():
    from quadfmi.master import steploop
    return steploop


@pytest.mark.parametrize("archive, stop_time, threads", [("arrowhead.ssp", 5.0, 2), ("sixquad.ssp", 1.0, 3)])
def test_threads_give_bitwise_the_sequential_results(artefacts, archive, stop_time, threads):
    """Example 2 (the arrowhead's supervisor engages at 3.7 s): every column of every step the
    same to the bit on one and on several threads."""
    ssp = artefacts[archive]
    one, many = {}, {}
    sequential = simulate(ssp, parameter_set="example2", stop_time=stop_time, threads=1, stats=one)
    threaded = simulate(ssp, parameter_set="example2", stop_time=stop_time, threads=threads, stats=many)
    assert one["threads"] == 1 and many["threads"] == threads
    for name in sequential.dtype.names:
        assert np.array_equal(sequential[name], threaded[name], equal_nan=True), name
    if archive == "arrowhead.ssp":
        assert sequential["follower2_supervisor.active"].any()


def test_a_failure_under_threads_names_the_same_component(arrowhead):
    bad = {"follower1_plant.theta0": 1.5707, "follower1_plant.q0": 5.0}
    messages = []
    for threads in (1, 2):
        with pytest.raises(SimulationError) as failure:
            simulate(arrowhead, parameter_set="example1", stop_time=1.0, start_values=bad, threads=threads)
        messages.append(str(failure.value))
    assert messages[0] == messages[1] and "follower1_plant: fmi2DoStep returned Discard" in messages[0]


@pytest.mark.parametrize("threads", [0, -1, 1.5, True])
def test_bad_thread_counts_are_refused(arrowhead, threads):
    with pytest.raises(SSPError, match="threads"):
        simulate(arrowhead, stop_time=0.01, threads=threads)


def test_run_takes_threads_and_reports_them_with_the_set_up_time(arrowhead, tmp_path, capsys):
    import json
    from quadfmi.cli import main
    assert main(["run", str(arrowhead), "--parameter-set", "example2", "--stop-time", "0.5", "--threads", "2",
                 "--no-figures", "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["threads"] == 2
    assert 0.0 < summary["setup_time"] < 30.0 and summary["wall_time"] > 0.0
    assert "2 threads), set-up " in capsys.readouterr().out


def test_a_build_folder_configured_from_moved_sources_is_rebuilt(tmp_path):
    """A ``build/`` made before the sources moved (the step loop was ``quadfmi/native/``): its CMake
    cache names the old source folder, which CMake refuses; the build starts the folder afresh."""
    import shutil as _shutil

    from quadfmi.fmu.native_build import cmake_executable, run_logged
    from quadfmi.master import steploop as steploop_module

    old_sources = tmp_path / "old" / "native"
    _shutil.copytree(steploop_module.SOURCE_DIR, old_sources)
    build_dir = tmp_path / "cmake" / "steploop"
    run_logged([cmake_executable(), "-S", str(old_sources), "-B", str(build_dir)])
    library = steploop_module.build_library(build_dir, force=True)
    assert library.is_file()
    cache = (build_dir / "CMakeCache.txt").read_text()
    assert f"CMAKE_HOME_DIRECTORY:INTERNAL={steploop_module.SOURCE_DIR}" in cache
