"""The master's compiled step loop against the Python loop it replaced (kept here as the reference).

``reference_run`` is the master's step loop as it was before the loop moved to C
(quadfmi/master/native/steploop.c): the same signal table and Gauss-Seidel order, stepped from Python
through fmpy's ctypes handles. Both must give bitwise the same results, because they make the
same FMI calls with the same arguments in the same order.
"""

from __future__ import annotations

import ctypes
from functools import partial

import numpy as np
import pytest

from quadfmi.master import hosting, simulation
from quadfmi.master import SimulationError, simulate
from quadfmi.errors import SSPError
from quadfmi.master.hosting import STATUS_LABELS


def reference_run(instances, order, table, columns, start, stop_time, step, n_steps, every, log, progress,
                  stats, recorded, sink, observers, threads=None, entered=None):
    """The Python step loop (per step: gather, fmi2SetReal, fmi2DoStep, fmi2GetReal,
    fmi2GetBoolean per FMU in order, then a finiteness check of the whole table); FMI 2.0 FMUs
    only (``stop_time`` went to fmi2SetupExperiment already)."""
    n = len(columns)
    current = table[n:]
    double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    base = table.ctypes.data
    plans = []
    for inst in order:
        f = inst.fmu._functions
        c = inst.fmu.component
        n_in, n_real, n_bool = len(inst.real_inputs), len(inst.real_outputs), len(inst.bool_outputs)
        in_buffer = np.zeros(n_in)
        bool_buffer = np.zeros(n_bool, dtype=np.int32)
        gather = partial(table.take, inst.sources, out=in_buffer) if n_in else None
        set_args = (c, hosting._vr_array(inst.real_inputs), n_in, in_buffer.ctypes.data_as(double_p)) if n_in else None
        get_args = (c, hosting._vr_array(inst.real_outputs), n_real, ctypes.cast(base + 8 * (n + inst.slot), double_p))
        bool_slot = inst.slot + n_real
        bool_args = (c, hosting._vr_array(inst.bool_outputs), n_bool, bool_buffer.ctypes.data_as(int_p)) if n_bool else None
        plans.append((inst, c, gather, f["fmi2SetReal"], set_args, f["fmi2DoStep"], f["fmi2GetReal"], get_args,
                      f["fmi2GetBoolean"], bool_args, bool_buffer, slice(bool_slot, bool_slot + n_bool)))

    def fail(status, inst, function, t):
        raise SimulationError(f"component {inst.name}: {function} returned {STATUS_LABELS[status]} "
                              f"at t = {t:.6g} s")

    def exchange(plan, t, do_step):
        inst, c, gather, set_real, set_args, do_step_f, get_real, get_args, get_bool, bool_args, \
            bool_buffer, bool_slice = plan
        if gather is not None:
            gather()
        if set_args is not None and (status := set_real(*set_args)) > 1:
            fail(status, inst, "fmi2SetReal", t)
        if do_step:
            if (status := do_step_f(c, t, step, 1)) > 1:
                fail(status, inst, "fmi2DoStep", t)
        elif (status := inst.fmu._functions["fmi2ExitInitializationMode"](c)) > 1:
            fail(status, inst, "fmi2ExitInitializationMode", t)
        if get_args[2] and (status := get_real(*get_args)) > 1:
            fail(status, inst, "fmi2GetReal", t)
        if bool_args is not None:
            if (status := get_bool(*bool_args)) > 1:
                fail(status, inst, "fmi2GetBoolean", t)
            current[bool_slice] = bool_buffer

    for inst in instances:
        inst.fmu.enterInitializationMode()
    for plan in plans:
        if plan[7][2] and (status := plan[6](*plan[7])) > 1:
            fail(status, plan[0], "fmi2GetReal", start)
    table[:n] = current
    for plan in plans:
        exchange(plan, start, do_step=False)
    finite_at_start = np.isfinite(current)
    records = np.empty((n_steps // every + 1, n))
    records[0] = current
    row = 1
    for k in range(n_steps):
        t = start + k * step
        table[:n] = current
        for plan in plans:
            exchange(plan, t, True)
        bad = np.isnan(current) | (np.isinf(current) & finite_at_start)
        if bad.any():
            raise SimulationError(f"output {columns[np.flatnonzero(bad)[0]]} is not finite")
        if (k + 1) % every == 0:
            records[row] = current
            row += 1
    block = sink.reserve(row)
    block["time"] = start + np.arange(row) * every * step
    for name, column in zip(sink.dtype.names[1:], recorded):
        block[name] = records[:row, column]
    sink.commit(row)


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


# 8 s covers Example 1's collision (4.77 s) and Example 2's first engagement (3.7 to 6.4 s)
@pytest.mark.parametrize("parameter_set", ["example1", "example2"])
@pytest.mark.parametrize("output_interval", [None, 0.005])
def test_compiled_loop_is_bitwise_the_python_loop(arrowhead, monkeypatch, parameter_set, output_interval):
    compiled = simulate(arrowhead, parameter_set=parameter_set, stop_time=8.0, output_interval=output_interval)
    with monkeypatch.context() as m:
        m.setattr(simulation, "_run", reference_run)
        reference = simulate(arrowhead, parameter_set=parameter_set, stop_time=8.0,
                             output_interval=output_interval)
    assert compiled.dtype == reference.dtype
    assert len(compiled) == len(reference) == round(8.0 / (output_interval or 0.001)) + 1
    for name in compiled.dtype.names:
        assert np.array_equal(compiled[name], reference[name]), name
    if parameter_set == "example2":   # the comparison covers a supervisor that engages
        assert compiled["follower2_supervisor.active"].any()


def test_a_failing_fmu_is_named_with_the_function_and_time_and_the_rows_before_it(arrowhead):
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

def test_waves_split_exactly_where_a_fresh_value_is_read(arrowhead):
    """Each wave reads no fresh value from itself (so its components may step at once) and each
    wave but the first reads one from the wave just before (so no wave could be longer)."""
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
    starts = waves(components, n)
    assert starts[0] == 0 and starts[-1] == len(components) and len(starts) >= 3
    owner = {}
    for position, comp in enumerate(components):
        for c in range(comp.slot, comp.slot + len(comp.real_outputs) + len(comp.bool_outputs)):
            owner[c] = position
    wave_of = {i: w for w in range(len(starts) - 1) for i in range(starts[w], starts[w + 1])}
    for w in range(len(starts) - 1):
        fresh_from = {wave_of[owner[int(src) - n]] for comp in components[starts[w]:starts[w + 1]]
                      for src in comp.sources if src >= n}
        assert w not in fresh_from
        assert w == 0 or (w - 1) in fresh_from
    # the arrowhead: references and the leader's controller, then controllers, supervisors, plants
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
