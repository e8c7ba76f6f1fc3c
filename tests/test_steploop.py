"""The master's compiled step loop against the Python loop it replaced (kept here as the reference).

``PythonStepLoop`` is the master's step loop as it was before the loop moved to C
(quadfmi/master/native/steploop.c): the same signal table and Gauss-Seidel order, stepped from Python
through fmpy's ctypes handles. It takes the compiled loop's place inside the master's own set-up,
initialization and chunk driver (:class:`quadfmi.master.simulation.Simulation`). Both must give bitwise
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

    chunk_seconds = 0.02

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
        if n_in and (status := f["fmi2SetReal"](c, hosting.vr_array(inst.real_inputs), n_in,
                                                 inputs.ctypes.data_as(DOUBLE_P))) > 1:
            return "fmi2SetReal", status, -1
        if (status := f["fmi2DoStep"](c, t, self.step, 1)) > 1:
            return "fmi2DoStep", status, -1
        out = self.current[inst.slot:]
        if n_real and (status := f["fmi2GetReal"](c, hosting.vr_array(inst.real_outputs), n_real,
                                                   out.ctypes.data_as(DOUBLE_P))) > 1:
            return "fmi2GetReal", status, -1
        booleans = (ctypes.c_int * n_bool)()
        if n_bool and (status := f["fmi2GetBoolean"](c, hosting.vr_array(inst.bool_outputs), n_bool,
                                                      booleans)) > 1:
            return "fmi2GetBoolean", status, -1
        out[n_real:n_real + n_bool] = [1.0 if b else 0.0 for b in booleans]
        values = out[:n_real]
        bad = np.flatnonzero(np.isnan(values) | (np.isinf(values) & self.finite[inst.slot:inst.slot + n_real]))
        return ("output check", 0, inst.slot + int(bad[0])) if bad.size else None

    def run(self, k_begin, k_end, records, trace=None, observer=None):
        assert observer is None, "the Python loop feeds no compiled observer"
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


# -- threads: the step as a dataflow graph --------------------------------------------------------

def _loop_components(ssp):
    """The components in step order and the table's column names, as the master hands them to
    the step loop."""
    seen = {}

    class Spy(steploop_module().StepLoop):
        def __init__(self, components, table, finite, start, step, every, dtype, columns, **kwargs):
            seen["components"], seen["columns"] = list(components), list(columns)
            super().__init__(components, table, finite, start, step, every, dtype, columns, **kwargs)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(simulation, "StepLoop", Spy)
        simulate(ssp, parameter_set="example2", stop_time=0.01)
    return seen["components"], seen["columns"]


@pytest.mark.parametrize("archive", ["arrowhead.ssp", "sixquad.ssp"])
def test_the_graph_holds_every_fresh_read_and_no_other(artefacts, archive):
    """Each component's producers are exactly the components whose outputs of this step it reads
    (told from the columns' names, ``component.variable``), all earlier in the step order; the
    graph handed to C is the same; a follower's supervisor waits for its watched neighbours'
    plants, so the longest chain spans quads."""
    from quadfmi.master.schedule import dependencies

    components, columns = _loop_components(artefacts[archive])
    n = len(columns)
    position = {comp.name: i for i, comp in enumerate(components)}
    producers = dependencies(components, n)
    for i, comp in enumerate(components):
        fresh = {position[columns[src - n].partition(".")[0]] for src in comp.sources if src >= n}
        assert producers[i] == sorted(fresh) and all(j < i for j in fresh), comp.name
    loop = steploop_module().StepLoop.__new__(steploop_module().StepLoop)
    loop._keep, loop._producers, loop._previous = [], producers, [[] for _ in producers]
    loop.slots, loop.stall = 2, (0, 0.0)
    g = loop._graph([[0, 2], [1, 3]])
    for i in range(len(components)):
        assert [g.producers[k] for k in range(g.producer_start[i], g.producer_start[i + 1])] == producers[i]
    names = {components[j].name for i, comp in enumerate(components) if comp.name.endswith("_supervisor")
             for j in producers[i]}
    assert any(name.endswith("_plant") for name in names)
    depth = []
    for before in producers:                      # the longest chain of fresh reads ending here
        depth.append(1 + max((depth[j] for j in before), default=0))
    assert len(components) // 4 < max(depth) < len(components)


def _check_schedule(producers, lists):
    """Every component on exactly one list, after its producers on the same list; and the
    module's own check (which StepLoop applies) accepts it."""
    from quadfmi.master.schedule import check_schedule

    assert sorted(i for tasks in lists for i in tasks) == list(range(len(producers)))
    thread_of = {i: t for t, tasks in enumerate(lists) for i in tasks}
    for tasks in lists:
        place = {i: k for k, i in enumerate(tasks)}
        for i in tasks:
            assert all(place[j] < place[i] for j in producers[i] if thread_of[j] == thread_of[i])
    check_schedule(producers, lists)


@pytest.mark.parametrize("threads", [2, 3])
def test_the_schedule_puts_producers_first_and_never_deadlocks(artefacts, threads):
    """The six-quad formation with costs like the measured ones (supervisors and plants
    dearest), and random graphs of fresh reads (each component reading from earlier ones) with
    random costs."""
    from quadfmi.master.schedule import dependencies, schedule

    components, columns = _loop_components(artefacts["sixquad.ssp"])
    producers = dependencies(components, len(columns))
    kind_cost = {"reference": 1.3, "controller": 1.9, "supervisor": 3.2, "plant": 3.0}
    costs = [kind_cost[c.name.rsplit("_", 1)[1]] for c in components]
    lists = schedule(producers, costs, threads)
    _check_schedule(producers, lists)
    assert all(lists)                                # every thread has work
    rng = np.random.default_rng(threads)
    for _ in range(50):
        n = int(rng.integers(1, 60))
        random_producers = [sorted(set(rng.integers(0, i, int(rng.integers(0, 4))).tolist())) if i else []
                            for i in range(n)]
        _check_schedule(random_producers, schedule(random_producers, rng.random(n), threads))


def test_a_schedule_that_would_hang_the_threads_is_refused():
    """A chain 0 -> 1 -> 2 -> 3 on two threads: stepped in order it runs; with 2 before 0 on
    thread 0, thread 0 waits for 1 on thread 1, which waits for 0 behind 2 (a circle); a
    consumer before its producer on one list; a component on two lists."""
    from quadfmi.master.schedule import check_schedule

    chain = [[], [0], [1], [2]]
    check_schedule(chain, [[0, 2], [1, 3]])
    with pytest.raises(ValueError, match="wait for each other"):
        check_schedule(chain, [[2, 0], [1, 3]])
    with pytest.raises(ValueError, match="wait for each other"):
        check_schedule([[], [0], [1]], [[0, 2, 1], []])
    with pytest.raises(ValueError, match="exactly once"):
        check_schedule(chain, [[0, 1], [1, 2, 3]])


def test_a_component_held_up_in_one_timed_chunk_keeps_its_planned_share():
    """Eight quads of two equal components each, timed over seven chunks before the threads are
    planned; in one chunk the system takes the core from quad 1's first component for 2 ms (a
    thousand of its steps). Planned from the median chunk its cost is its usual one and the
    quads split four and four; planned from the sum over the chunks (or their mean) quad 1 would
    weigh as much as all the others together."""
    from quadfmi.master.schedule import pack_chains
    from quadfmi.master.steploop import planning_costs

    rng = np.random.default_rng(1)
    rates = 1e-6 * (1.0 + 0.05 * rng.random((7, 16)))     # seconds a step, per chunk and component
    rates[4, 2] += 2e-3
    costs = planning_costs(rates)
    assert costs[2] < 1.1e-6
    quads = [[2 * q, 2 * q + 1] for q in range(8)]
    assert pack_chains(quads, costs, 2) == [list(range(8)), list(range(8, 16))]
    assert pack_chains(quads, rates.mean(axis=0), 2) is None


def test_the_callers_thread_is_planned_with_its_observing():
    """Ten quads of cost 1 and a caller that observes each step for 2: with the observing counted
    the caller's thread takes four quads (4 + 2 against 6), without it five (5 + 2 against 5);
    a caller busier than a thread's share leaves its thread no chain, and list scheduling plans
    the threads instead."""
    from quadfmi.master.schedule import pack_chains

    quads = [[q] for q in range(10)]
    assert pack_chains(quads, np.ones(10), 2, caller=2.0) == [list(range(4)), list(range(4, 10))]
    assert pack_chains(quads, np.ones(10), 2) == [list(range(5)), list(range(5, 10))]
    assert pack_chains(quads, np.ones(10), 2, caller=12.0) is None


def steploop_module():
    from quadfmi.master import steploop
    return steploop


@pytest.mark.parametrize("archive, stop_time, threads, plan_steps",
                         [("arrowhead.ssp", 5.0, 2, 100), ("sixquad.ssp", 1.0, 3, 0), ("sixquad.ssp", 1.0, 2, 100)])
def test_threads_give_bitwise_the_sequential_results(artefacts, monkeypatch, archive, stop_time, threads, plan_steps):
    """Example 2 (the arrowhead's supervisor engages at 3.7 s): every column of every step the
    same to the bit on one thread (the default) and on several, these planned after the first
    ``plan_steps`` steps (stepped on one thread, timed) or from the first step."""
    monkeypatch.setattr(steploop_module(), "PLAN_STEPS", plan_steps)
    ssp = artefacts[archive]
    one, many = {}, {}
    sequential = simulate(ssp, parameter_set="example2", stop_time=stop_time, stats=one)
    threaded = simulate(ssp, parameter_set="example2", stop_time=stop_time, threads=threads, stats=many)
    assert one["threads"] == 1 and many["threads"] == threads
    for name in sequential.dtype.names:
        assert np.array_equal(sequential[name], threaded[name], equal_nan=True), name
    if archive == "arrowhead.ssp":
        assert sequential["follower2_supervisor.active"].any()


@pytest.mark.parametrize("plan_steps", [0, 100])
def test_a_failure_under_threads_names_the_same_component(arrowhead, monkeypatch, plan_steps):
    """The same message on 1 and 2 threads, whether the threads step from the first step (the
    pool's failure path: the failing plant's consumers skipped, the others stepped) or the
    failure comes in the steps that time the components, on one thread."""
    monkeypatch.setattr(steploop_module(), "PLAN_STEPS", plan_steps)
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
