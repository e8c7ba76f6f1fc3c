"""The step order of a system's components and the signal table that wires them."""

from __future__ import annotations

import heapq
import re
import warnings

import numpy as np

from quadfmi.master.algorithm import GAUSS_SEIDEL, Algorithm


def feedthrough_outputs(md) -> set[str]:
    """Names of outputs that depend on an input (missing ``dependencies`` counts as depending on all)."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    result = set()
    for unknown in md.outputs:
        deps = unknown.dependencies
        if deps is None or any(d.name in inputs for d in deps):
            result.add(unknown.variable.name)
    return result


#: A supervisor's input ``n<k>_<variable>`` is of its neighbour slot ``k``, which its parameter
#: ``n<k>_enabled`` switches on (:mod:`quadfmi.ssp.writer`'s connectors): a slot switched off
#: is not read, so an input of it cut out of a loop changes nothing.
_SLOT = re.compile(r"(n\d+)_")


def _slot_read(inst, connector: str, applied: dict) -> bool:
    """Whether ``inst`` reads its input ``connector``: not when it is of a neighbour slot whose
    ``n<k>_enabled`` is false as applied (or, when not applied, by its start value)."""
    slot = _SLOT.match(connector)
    switch = inst.variables.get(f"{slot[1]}_enabled") if slot else None
    if switch is None:
        return True
    value = applied.get(f"{inst.name}.{switch.name}", switch.start)
    return value not in (False, "false", "0", 0)


def order_components(instances: list, edges: list[tuple[str, str, str, str]], applied: dict | None = None,
           algorithm: Algorithm = GAUSS_SEIDEL) -> list:
    """Topological order over feedthrough edges ``(start, its output, end, its input)``.

    When every remaining component waits for another, the loop is cut at the earliest component
    (in SSD order) that lies on a cycle: it goes next, so its inputs from the remaining components
    are read as of the start of the step (:func:`signal_table` reads an input fresh only from a
    component earlier in the order), with a warning when it reads any of them (``applied``, the
    start values set: a supervisor does not read a neighbour slot switched off) and the
    ``algorithm`` reads fresh at all. A component that merely waits downstream of a loop is never cut.
    """
    by_name = {inst.name: inst for inst in instances}
    applied = applied or {}
    feeding = [(a, b, bv) for a, av, b, bv in edges if av in by_name[a].feedthrough and a != b]
    pending = {(a, b) for a, b, _ in feeding}
    place = {inst.name: i for i, inst in enumerate(instances)}
    remaining = dict.fromkeys(place)            # in SSD order
    # per component, the pending edges into it from the remaining ones (kept as they go: a scan
    # of every edge per component was quadratic, seconds for 48 quads)
    waiting = {n: 0 for n in remaining}
    successors: dict[str, list[str]] = {}
    for a, b in pending:
        waiting[b] += 1
        successors.setdefault(a, []).append(b)
    # the remaining components that wait for none, by their place in the SSD: the first goes next
    # (a scan of the remaining ones per component was quadratic, 0.3 s for 4000 components)
    ready = [place[n] for n in remaining if not waiting[n]]
    heapq.heapify(ready)
    order = []
    while remaining:
        if ready:
            chosen = instances[heapq.heappop(ready)].name
        else:
            victim = next(n for n in remaining if _on_cycle(n, pending, set(remaining)))
            loop = sorted(a for a, b in pending if b == victim and a in remaining)
            read = sorted({a for a, b, bv in feeding if b == victim and a in loop
                           and _slot_read(by_name[victim], bv, applied)})
            if read and algorithm.fresh:
                warnings.warn(f"algebraic loop through {victim} (inputs from {', '.join(read)}): "
                              f"those inputs are read as of the start of each step")
            pending -= {(a, victim) for a in loop}
            waiting[victim] -= len(loop)
            chosen = victim
        order.append(chosen)
        del remaining[chosen]
        for b in successors.get(chosen, ()):
            if (chosen, b) in pending:
                waiting[b] -= 1
                if not waiting[b]:
                    heapq.heappush(ready, place[b])
    return [by_name[n] for n in order]


def _on_cycle(name: str, edges: set, among: set) -> bool:
    """True when ``name`` reaches itself along ``edges`` through components of ``among``."""
    successors: dict[str, list[str]] = {}
    for a, b in edges:
        if a in among and b in among:
            successors.setdefault(a, []).append(b)
    seen, stack = set(), list(successors.get(name, []))
    while stack:
        node = stack.pop()
        if node == name:
            return True
        if node not in seen:
            seen.add(node)
            stack.extend(successors.get(node, []))
    return False


def signal_table(instances, order, edges, algorithm: Algorithm = GAUSS_SEIDEL):
    """Lay out every output in one float table; return it (two halves) and the column names.

    ``table[:n]`` holds the values at the start of the step, ``table[n:]`` the current ones; each
    input's source (``inst.sources``) is in the current half where the ``algorithm`` reads it
    fresh (:meth:`~quadfmi.master.algorithm.Algorithm.reads_fresh`).
    """
    columns, slot_of = [], {}
    for inst in instances:
        inst.slot = len(columns)
        for v in inst.real_outputs + inst.bool_outputs:
            slot_of[(inst.name, v.name)] = len(columns)
            columns.append(f"{inst.name}.{v.name}")
    n = len(columns)
    position = {inst.name: i for i, inst in enumerate(order)}
    feedthrough = {inst.name: inst.feedthrough for inst in instances}
    inputs: dict[str, list] = {}
    for a, av, b, bv in edges:
        fresh = algorithm.reads_fresh(av in feedthrough[a], position[a] < position[b])
        inputs.setdefault(b, []).append((bv, slot_of[(a, av)] + (n if fresh else 0)))
    for inst in instances:
        # in value-reference order: FMUs may have a fast path for their declared input order
        own = sorted(inputs.get(inst.name, []), key=lambda item: inst.variables[item[0]].valueReference)
        inst.real_inputs = [inst.variables[name] for name, _ in own]
        inst.sources = np.array([src for _, src in own], dtype=np.intp)
    return np.zeros(2 * n), columns
