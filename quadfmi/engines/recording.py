"""An engine's run recorded as the master records one: results file, observers, decimated rows.

:func:`simulator` gives ``quadfmi run`` (:func:`quadfmi.run.run_formation`) a function that runs
a :class:`~quadfmi.master.plan.RunPlan` with :func:`quadfmi.master.simulate`'s recording keywords
in any engine, so that the results file, the summary and the figures come out of the same code
whatever the engine. Another engine runs to the stop time first, every step recorded in memory;
then the observers (the summary) see every step, the results file gets the rows at the output
interval, and the figures their decimated copy. libcosim plays the plan's scenario file through
its own scenario manager; its events are checked before the run and listed as the master lists
them (:func:`quadfmi.master.scenario.schedule`).
"""

from __future__ import annotations

import time
import zipfile
from pathlib import Path

import numpy as np

from quadfmi import defaults
from quadfmi.engines import require, runner
from quadfmi.engines.common import recorded
from quadfmi.errors import UserError
from quadfmi.master.manipulation import check_action
from quadfmi.master.observers import having
from quadfmi.master.plan import RunPlan
from quadfmi.master.records import MemoryRecords, recorded_columns
from quadfmi.master.results import check_format, open_writer, results_dtype
from quadfmi.master.scenario import check_events, schedule
from quadfmi.ssp.reader import set_values

#: the engines that play a scenario file
SCENARIO_ENGINES = ("libcosim",)


def simulator(engine: str | None):
    """:func:`quadfmi.master.simulate` for the master (``None`` too), else :func:`record`
    (``engine`` checked: :func:`quadfmi.engines.require`)."""
    if engine in (None, defaults.ENGINE):
        from quadfmi.master import simulate

        return simulate
    require([engine], f"--engine {engine}")
    return record


def _refuse_master_options(plan: RunPlan) -> None:
    engine = plan.engine
    given = [name for name, value in (("--start-value", plan.start_values),
                                      (f"--threads {plan.threads}", plan.threads != defaults.THREADS),
                                      ("--scenario (libcosim plays one too)",
                                       plan.scenario is not None and engine not in SCENARIO_ENGINES))
             if value]
    if plan.algorithm.name != "jacobi":
        given.append(f"--algorithm {plan.algorithm.name} ({engine} steps Jacobi)")
    if given:
        raise UserError(f"--engine {engine}: {', '.join(given)}: the master's only")


def _component_variables(plan: RunPlan) -> dict:
    """Per component of the plan's system, its model variables by name (as the master hosts them)."""
    from fmpy import read_model_description

    variables = {}
    with zipfile.ZipFile(plan.ssp) as zf:
        for element in plan.system.ssd.system.elements:
            with zf.open(element.source) as fmu:
                md = read_model_description(fmu, validate=False)
            variables[element.name] = {v.name: v for v in md.modelVariables}
    return variables


def scenario_events(plan: RunPlan) -> list[dict]:
    """The events of the plan's scenario as a master's run lists them (``time``, ``variable``,
    ``action``, ``value`` typed), each checked against the model descriptions first."""
    if plan.scenario is None:
        return []
    if plan.scenario.path is None:
        raise UserError(f"--engine {plan.engine}: {plan.scenario.source}: plays a scenario file only")
    variables = _component_variables(plan)
    typed = dict(zip(plan.scenario.events, check_events(
        plan.scenario, lambda name, action, value: check_action(plan.ssp, variables, name, action, value))))
    return [{"time": plan.start + k * plan.step, "variable": event.variable, "action": event.action,
             "value": typed.get(event)} for k, event in schedule(plan.scenario, plan.steps)]


def record(run_plan: RunPlan, results_file: Path | str | None = None, observers=(), progress=None,
           stats: dict | None = None, plan=None) -> np.ndarray:
    """Run ``run_plan`` in its engine and record it as :func:`quadfmi.master.simulate` does.

    The parameters are :func:`~quadfmi.master.simulate`'s recording keywords (``plan`` is
    called with the run's size before it is recorded). Start values, threads, an algorithm other than Jacobi and (but in
    libcosim) a scenario are the master's only (a :class:`~quadfmi.errors.UserError`). ``stats``
    gets ``wall_time`` (the engine's whole run, its set-up included: ``fmu_time`` is the same and
    ``setup_time`` 0), ``threads`` 1, ``algorithm`` ``"jacobi"``, ``events`` (the scenario's, as
    the master lists them), ``applied`` (the set's values) and ``engine``.

    Returns
    -------
    numpy.ndarray
        The recorded rows (those written to ``results_file``).
    """
    _refuse_master_options(run_plan)
    events = scenario_events(run_plan)
    points = run_plan.steps
    started = time.perf_counter()
    scenario = {} if run_plan.scenario is None else {"scenario": run_plan.scenario.path}
    every_step = runner(run_plan.engine)(run_plan.system, run_plan.parameter_set, run_plan.stop, run_plan.step,
                                         **scenario)
    wall = time.perf_counter() - started
    columns = list(every_step.dtype.names[1:])
    chosen = [columns[i] for i in recorded_columns(run_plan.ssp, columns, run_plan.outputs)]
    rows = every_step[recorded(points)]             # a row per step: keep every ``every``-th
    dtype = results_dtype(chosen, [c for c in chosen if every_step.dtype[c] == np.bool_])
    if plan is not None:
        plan({"steps": points.n_steps, "rows": len(rows), "dtype": dtype, "results_file": results_file})
    if results_file is not None:
        check_format(results_file)
    sink = open_writer(results_file, dtype) if results_file is not None else MemoryRecords(len(rows), dtype)
    sink.recorders = having(observers or (), "record")
    block = sink.reserve(len(rows))
    for name in dtype.names:
        block[name] = rows[name]
    sink.commit(len(rows))
    sink.close()
    values = np.column_stack([every_step[c].astype(np.float64) for c in columns])
    for begin in having(observers or (), "start"):
        begin(columns)
    for update in having(observers or (), "update"):
        update(np.ascontiguousarray(every_step["time"]), np.ascontiguousarray(values))
    for finish in having(observers or (), "finish"):
        finish()
    if progress is not None:
        progress(1.0)
    if stats is not None:
        stats.update(wall_time=wall, fmu_time=wall, setup_time=0.0, steps=points.n_steps, step=points.step,
                     threads=1, algorithm="jacobi", events=events, engine=run_plan.engine,
                     applied=set_values(run_plan.system, run_plan.parameter_set))
    return np.array(block)
