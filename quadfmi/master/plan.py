"""A run's plan: what a run is, worked out once from the archive and the options, then frozen.

:func:`make_plan` is the one place that applies the options' defaults (:mod:`quadfmi.defaults`)
and checks their values, each with one error message: the parameter set (resolved: the first
when none is named), the stop time and step (:func:`~quadfmi.ssp.reader.communication_steps`),
the output interval (:class:`~quadfmi.master.records.Steps`), the threads, the results format,
the coupling algorithm and the scenario. :func:`quadfmi.master.simulate`, :class:`Simulation`,
``quadfmi run``, the sweep's workers and the stability analysis take a :class:`RunPlan`;
``simulate(archive, parameter_set=..., stop_time=...)`` builds one from its keywords.

A plan holds the :class:`~quadfmi.ssp.reader.System` it was built from, so that a run reads its
archive once. Pickled (a sweep sends one plan per point to its workers) it leaves the system
behind; :meth:`RunPlan.on` binds it to the worker's copy of the same archive.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from quadfmi import defaults
from quadfmi.errors import SSPError
from quadfmi.master.algorithm import Algorithm, coupling_algorithm
from quadfmi.master.records import Steps
from quadfmi.master.results import FORMATS
from quadfmi.master.scenario import Scenario, read_scenario
from quadfmi.master.schedule import capped_threads
from quadfmi.ssp.reader import System, choose_parameter_set, communication_steps, read_ssp, set_values

__all__ = ["RunPlan", "make_plan"]


@dataclass(frozen=True)
class RunPlan:
    """A run, decided: every value resolved and checked (:func:`make_plan` builds it)."""

    ssp: Path                             # the archive (named in the errors)
    parameter_set: str | None             # the set applied (None: the archive binds none)
    steps: Steps                          # start, step, number of steps, output interval
    threads: int
    algorithm: Algorithm
    outputs: tuple[str, ...] | None = None       # glob patterns of the recorded columns (None: all)
    results_format: str | None = None     # "csv" or "npy" (``quadfmi run``'s file), None: the caller's
    start_values: tuple = ()              # ``(("component.variable", value), ...)``, after the set
    scenario: Scenario | None = None
    engine: str = defaults.ENGINE
    system: System | None = field(default=None, compare=False, repr=False)

    @property
    def start(self) -> float:
        return self.steps.start

    @property
    def step(self) -> float:
        return self.steps.step

    @property
    def n_steps(self) -> int:
        return self.steps.n_steps

    @property
    def stop(self) -> float:
        return self.steps.stop

    @property
    def output_interval(self) -> float:
        """The recording interval (s): as given, or the step."""
        return self.step if self.steps.output_interval is None else float(self.steps.output_interval)

    @property
    def set_label(self) -> str:
        """The parameter set's name, or :data:`quadfmi.defaults.NO_PARAMETER_SET`."""
        return self.parameter_set if self.parameter_set is not None else defaults.NO_PARAMETER_SET

    def replace(self, **changes) -> "RunPlan":
        """A copy with ``changes`` (values already checked: ``start_values`` a mapping, ``outputs``
        a sequence, ``output_interval`` a whole multiple of the step)."""
        if "start_values" in changes:
            changes["start_values"] = tuple(dict(changes["start_values"] or {}).items())
        if "outputs" in changes and changes["outputs"] is not None:
            changes["outputs"] = tuple(changes["outputs"])
        if "output_interval" in changes:
            changes["steps"] = dataclasses.replace(self.steps, output_interval=changes.pop("output_interval"))
        return dataclasses.replace(self, **changes)

    def on(self, system: System) -> "RunPlan":
        """This plan bound to ``system``, read from the same archive (a worker's copy of it)."""
        return dataclasses.replace(self, ssp=system.path, system=system,
                                   steps=dataclasses.replace(self.steps, ssp=system.path))

    def __getstate__(self) -> dict:
        state = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        state["system"] = None               # not picklable (parsed XML); bound again by :meth:`on`
        return state

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)


def make_plan(ssp: Path | str | System, parameter_set: str | None = None, stop_time: float | None = None,
              step: float | None = None, start_values: Mapping | None = None,
              output_interval: float | None = None, outputs: Sequence[str] | str | None = None,
              results_format: str | None = None, threads: int | None = None,
              algorithm: str | Algorithm | None = None, scenario: Scenario | Path | str | None = None,
              engine: str | None = None) -> RunPlan:
    """The :class:`RunPlan` of a run of ``ssp`` (an ``.ssp`` archive, read here once, or the
    :class:`~quadfmi.ssp.reader.System` read from it) with these options (those of
    :func:`quadfmi.master.simulate`; ``results_format`` ``"csv"`` or ``"npy"``, ``engine`` a name
    of :data:`quadfmi.engines.ENGINES`, checked there).

    Raises :class:`~quadfmi.errors.SSPError`, one message per bad value, before anything is loaded.
    """
    system = ssp if isinstance(ssp, System) else read_ssp(ssp)
    path = system.path
    chosen = choose_parameter_set(path, system.parameter_sets, parameter_set)
    set_values(system, chosen)                 # a value of a type no parameter has: now
    steps = Steps(*communication_steps(system, stop_time, step), output_interval=output_interval, ssp=path)
    if threads is None:
        threads = defaults.THREADS
    if isinstance(threads, bool) or not isinstance(threads, (int, float)) or int(threads) != threads or threads < 1:
        raise SSPError(f"{path}: threads = {threads!r}: a whole number >= 1")
    if results_format is not None and f".{results_format}" not in FORMATS:
        raise SSPError(f"results format {results_format!r}: use one of {', '.join(f[1:] for f in FORMATS)}")
    if scenario is not None and not isinstance(scenario, Scenario):
        scenario = read_scenario(scenario)
    return RunPlan(ssp=path, parameter_set=chosen, steps=steps,
                   threads=capped_threads(path, system.ssd, int(threads)),
                   # another engine steps Jacobi: its default (the master's, Gauss-Seidel, refused there)
                   algorithm=coupling_algorithm("jacobi" if algorithm is None and engine not in (None, defaults.ENGINE)
                                                else algorithm),
                   outputs=None if outputs is None else tuple([outputs] if isinstance(outputs, str) else outputs),
                   results_format=results_format, start_values=tuple(dict(start_values or {}).items()),
                   scenario=scenario, engine=defaults.ENGINE if engine is None else engine, system=system)
