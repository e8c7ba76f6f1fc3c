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
from quadfmi.master.hosting import STATUS_LABELS


def reference_run(instances, order, table, columns, start, stop_time, step, n_steps, every, log, progress,
                  stats, recorded, sink, observers):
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
