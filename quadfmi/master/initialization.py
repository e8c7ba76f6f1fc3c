"""Initialization of a system's instantiated FMUs: from initialization mode to the first outputs.

Every FMU enters initialization mode, the outputs that depend on no input are read, then in step
order each FMU gets its inputs, leaves initialization mode and reports its outputs. An FMU call
that fails, or an output that is NaN at the end, is a :class:`SimulationError` naming the
component; a non-finite input names the component whose output it was.
"""

from __future__ import annotations

import ctypes

import numpy as np

from quadfmi.errors import SimulationError
from quadfmi.master.hosting import FmuLog, status_label, vr_array

_double_p = ctypes.POINTER(ctypes.c_double)


class _Exchange:
    """FMI get/set calls of the initialization on the signal table ``table`` (two halves: the
    values at the start, then the current ones)."""

    def __init__(self, table: np.ndarray, columns: list[str], log: FmuLog):
        self.table, self.columns, self.log = table, columns, log
        self.n = len(columns)
        self.current = table[self.n:]

    def fail(self, status: int, inst, function: str, t: float):
        """Raise for a failed FMI call; when the FMU was handed a non-finite input, the error names
        the component whose output it was (the receiver refusing it is only the messenger)."""
        label = status_label(status)
        inst.status = max(inst.status, status)
        received = self.table[inst.sources] if len(inst.sources) else np.zeros(0)
        bad = np.flatnonzero(~np.isfinite(received))
        if bad.size:
            source = self.columns[int(inst.sources[bad[0]]) % self.n]
            component = source.partition(".")[0]
            raise SimulationError(f"component {component}: output {source} is not finite "
                                  f"({received[bad[0]]}) at t = {t:.6g} s; it fed {inst.name}."
                                  f"{inst.real_inputs[bad[0]].name}, whose {function} returned {label}"
                                  f"{self.log.tail(component)}")
        raise SimulationError(f"component {inst.name}: {function} returned {label} at t = {t:.6g} s"
                              f"{self.log.tail(inst.name)}")

    def call(self, inst, function: str, t: float, *args) -> None:
        if (status := inst.fmu._functions[function](inst.fmu.component, *args)) > 1:
            self.fail(status, inst, function, t)

    def get_outputs(self, inst, t: float) -> None:
        """Real outputs straight into the current half of the table, Booleans as 0.0 / 1.0."""
        n_real, n_bool = len(inst.real_outputs), len(inst.bool_outputs)
        if n_real:
            self.call(inst, inst.calls.get_real, t, *inst.calls.array_args(
                vr_array(inst.real_outputs), n_real, self.current[inst.slot:].ctypes.data_as(_double_p)))
        if n_bool:
            values = (inst.calls.boolean * n_bool)()
            self.call(inst, inst.calls.get_boolean, t,
                      *inst.calls.array_args(vr_array(inst.bool_outputs), n_bool, values))
            self.current[inst.slot + n_real:inst.slot + n_real + n_bool] = list(values)

    def set_inputs(self, inst, t: float) -> None:
        if inst.real_inputs:
            values = self.table.take(inst.sources)
            self.call(inst, inst.calls.set_real, t, *inst.calls.array_args(
                vr_array(inst.real_inputs), len(inst.real_inputs), values.ctypes.data_as(_double_p)))

    def not_finite(self, order, t: float):
        """Raise for the NaN outputs: of those, the earliest component's in step order is the origin."""
        rank = np.empty(self.n, dtype=np.intp)
        for position, inst in enumerate(order):
            rank[inst.slot:inst.slot + len(inst.real_outputs) + len(inst.bool_outputs)] = position
        bad_columns = np.flatnonzero(np.isnan(self.current))
        column = self.columns[int(bad_columns[np.argmin(rank[bad_columns])])]
        component = column.partition(".")[0]
        raise SimulationError(f"component {component}: output {column} is not finite at t = {t:.6g} s"
                              f"{self.log.tail(component)}")


def initialize(instances, order, table: np.ndarray, columns: list[str], start: float, stop: float,
               log: FmuLog) -> np.ndarray:
    """Take every instance through initialization mode, filling ``table``; return, per column,
    whether the output must stay finite (an output may declare "none" by +inf from the start,
    e.g. a supervisor's distance when it watches none; any other infinity, and any NaN, stops the run)."""
    exchange = _Exchange(table, columns, log)
    for inst in instances:
        try:
            inst.calls.enter_initialization(inst.fmu, start, stop)
        except Exception as exc:
            inst.note(exc)
            raise SimulationError(f"component {inst.name}: {inst.calls.enter_initialization_function} "
                                  f"failed{log.tail(inst.name)}") from exc
    for inst in order:
        exchange.get_outputs(inst, start)
    table[:exchange.n] = exchange.current
    for inst in order:
        exchange.set_inputs(inst, start)
        exchange.call(inst, inst.calls.exit_initialization, start)
        exchange.get_outputs(inst, start)
    if np.isnan(exchange.current).any():
        exchange.not_finite(order, start)
    return np.isfinite(exchange.current)
