"""The threads' plan for the compiled step loop (:mod:`quadfmi.master.steploop`): which
component reads which, and which thread steps which components in what order.

Within a step a component reads some inputs fresh (this step's outputs of components before it
in the step order, where the coupling algorithm reads them so: :mod:`quadfmi.master.algorithm`,
:func:`quadfmi.master.ordering.signal_table`) and the others as they were at ``t_k``. Stepped
after the components it reads fresh, and after those it reads as of ``t_k`` are done with the
step before, on whatever thread, it gets the inputs of the sequential order, so the results are
bitwise those of one thread; the threads of ``native/pool.c`` step the lists planned here so,
each running ahead of the others as far as those reads allow (``native/pool.h``). The graph is
the signal table's: under Jacobi it has no fresh edge.

Two plans: where the components fall into independent chains (:func:`chains`: a formation with a
radio, whose quads read each other only through it), whole chains go to each thread
(:func:`pack_chains`), so that the threads meet only where a radio hears a quad of another
thread; otherwise the components of a step are spread over the threads by list scheduling
(:func:`schedule`).
"""

from __future__ import annotations

import heapq
import warnings

import numpy as np

#: what reading a value of another thread costs, in mean components' steps (the cache line's
#: transfer and the wait)
HANDOVER = 0.25


def dependencies(components, n_columns: int) -> list[list[int]]:
    """Per component (in step order): the components it reads a fresh value from (a ``source >=
    n_columns``, an output of this step), in step order.

    A component stepped after all of these, on whatever thread, gets the inputs of the
    sequential order: each fresh value is produced before it is read and every other input comes
    from the values at ``t_k``, which no component writes during the step; so its results are
    bitwise those of the sequential loop.
    """
    owner = _owners(components, n_columns)
    producers = []
    for comp in components:
        sources = np.asarray(comp.sources, dtype=np.intp)
        producers.append(sorted(set(owner[sources[sources >= n_columns] - n_columns].tolist())))
    return producers


def _owners(components, n_columns: int) -> np.ndarray:
    """Per column of the table: the position in step order of the component writing it."""
    owner = np.empty(n_columns, dtype=np.intp)
    for position, comp in enumerate(components):
        owner[comp.slot:comp.slot + len(comp.real_outputs) + len(comp.bool_outputs)] = position
    return owner


def previous_reads(components, n_columns: int) -> list[list[int]]:
    """Per component (in step order): the components whose outputs at ``t_k`` it reads (a
    ``source < n_columns``), itself left out, in step order."""
    owner = _owners(components, n_columns)
    previous = []
    for i, comp in enumerate(components):
        sources = np.asarray(comp.sources, dtype=np.intp)
        previous.append(sorted(set(owner[sources[sources < n_columns]].tolist()) - {i}))
    return previous


def chains(producers, previous) -> list[list[int]]:
    """The components in chains that read each other fresh, each in step order, the chains in the
    order of their first component.

    A chain is a connected part of the graph of fresh reads, with one exception: a component whose
    outputs nobody reads fresh (a plant, a radio: no direct feedthrough) joins the chain of the first
    component that reads it as of ``t_k`` (its receiver), not those it reads fresh from. A radio
    hears several quads fresh; on its receiver's thread it is read without a wait, and the quads it
    hears stay apart. A component read by nobody joins the chain of its first fresh producer.

    Parameters
    ----------
    producers, previous : list of list of int
        :func:`dependencies` and :func:`previous_reads`.
    """
    n = len(producers)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    read_fresh = {j for before in producers for j in before}
    readers: list[list[int]] = [[] for _ in range(n)]
    for i, before in enumerate(previous):
        for j in before:
            readers[j].append(i)
    for i in range(n):
        if i in read_fresh:
            links = producers[i]
        else:                                    # a sink of the fresh reads: with its reader
            links = [j for j in readers[i] if j in read_fresh][:1] or producers[i][:1]
        for j in links:
            parent[root(i)] = root(j)
    found: dict[int, list[int]] = {}
    for i in range(n):
        found.setdefault(root(i), []).append(i)
    return sorted(found.values(), key=lambda chain: chain[0])


#: how much more than an equal share of the cost the busiest thread may get from
#: :func:`pack_chains` before the threads are planned by :func:`schedule` instead
IMBALANCE = 0.15


def pack_chains(chains_, costs, threads: int, caller: float = 0.0) -> list[list[int]] | None:
    """Each thread's components: consecutive chains (:func:`chains`) of about equal cost, each
    list in step order; None when no such split gives every thread work within :data:`IMBALANCE`
    of an equal share (e.g. one chain).

    Consecutive chains keep the quads that hear each other (in a generated formation, quads of
    nearby index) on one thread. ``caller`` is the work a step of the caller's thread (the first
    list) besides its components: it observes every step (records, trace, summary), so its
    chains are that much fewer.
    """
    costs = np.maximum(np.asarray(costs, dtype=float), 1e-9)
    chain_costs = np.array([costs[chain].sum() for chain in chains_])
    share = (chain_costs.sum() + caller) / threads
    ends = caller + np.cumsum(chain_costs)
    cuts = [0]
    for t in range(1, threads):                   # the cut nearest to t shares
        cut = int(np.argmin(np.abs(ends - t * share))) + 1
        cuts.append(max(cut, cuts[-1]))
    cuts.append(len(chains_))
    loads = [chain_costs[a:b].sum() + caller * (a == 0) for a, b in zip(cuts, cuts[1:])]
    if min(b - a for a, b in zip(cuts, cuts[1:])) == 0 or max(loads) > (1 + IMBALANCE) * share:
        return None
    return [sorted(i for chain in chains_[a:b] for i in chain) for a, b in zip(cuts, cuts[1:])]


def plan_threads(producers, previous, costs, threads: int, caller: float = 0.0) -> list[list[int]]:
    """Each thread's components in the order it steps them: whole chains per thread
    (:func:`pack_chains`, the caller's own work a step ``caller``) where they split evenly, else
    :func:`schedule`."""
    return pack_chains(chains(producers, previous), costs, threads, caller) or schedule(producers, costs, threads)


def schedule(producers, costs, threads: int) -> list[list[int]]:
    """Each thread's components, in the order it steps them (list scheduling).

    The components are taken by priority, the costliest chain of fresh reads from them to the
    step's end first (the critical chain gets ahead), each onto the thread that can start it
    soonest: after its thread's previous component and after its producers, those on another
    thread plus :data:`HANDOVER` of a mean component's cost (a value read across cores). Each
    list is in the order of the start times so planned: a producer on the same thread comes
    before its consumer, and the threads cannot wait for each other in a circle (every wait is
    for a component planned to finish earlier; costs are made positive).

    Parameters
    ----------
    producers : list of list of int
        :func:`dependencies`.
    costs : sequence of float
        Per component, e.g. the seconds inside its FMI calls so far.
    threads : int
    """
    n = len(producers)
    costs = np.maximum(np.asarray(costs, dtype=float), 1e-9)
    consumers: list[list[int]] = [[] for _ in range(n)]
    for i, before in enumerate(producers):
        for j in before:
            consumers[j].append(i)
    rank = np.zeros(n)
    for i in reversed(range(n)):                 # producers precede their consumers
        rank[i] = costs[i] + max((rank[c] for c in consumers[i]), default=0.0)
    handover = HANDOVER * float(costs.mean()) if n else 0.0
    waiting = [len(before) for before in producers]
    ready = [(-rank[i], i) for i in range(n) if not waiting[i]]
    heapq.heapify(ready)
    free, finish, thread_of = [0.0] * threads, np.zeros(n), np.zeros(n, dtype=int)
    lists: list[list[int]] = [[] for _ in range(threads)]
    while ready:
        _, i = heapq.heappop(ready)
        starts = [max([free[t]] + [finish[j] + (handover if thread_of[j] != t else 0.0) for j in producers[i]])
                  for t in range(threads)]
        t = int(np.argmin(starts))
        thread_of[i], finish[i], free[t] = t, starts[t] + costs[i], starts[t] + costs[i]
        lists[t].append(i)
        for c in consumers[i]:
            waiting[c] -= 1
            if not waiting[c]:
                heapq.heappush(ready, (-rank[c], c))
    return lists


def check_schedule(producers, lists) -> None:
    """ValueError unless ``lists`` (:func:`schedule`) step every component once, each after its
    producers on the same list, and the threads stepping them (each in its order, waiting for
    producers on other lists) cannot wait for each other in a circle (the pool would hang)."""
    if sorted(i for tasks in lists for i in tasks) != list(range(len(producers))):
        raise ValueError("the schedule must step every component exactly once")
    done, position = np.zeros(len(producers), dtype=bool), [0] * len(lists)
    remaining = len(producers)
    while remaining:
        moved = False
        for t, tasks in enumerate(lists):
            while position[t] < len(tasks) and all(done[j] for j in producers[tasks[position[t]]]):
                done[tasks[position[t]]] = True
                position[t] += 1
                remaining -= 1
                moved = True
        if not moved:
            raise ValueError("in the schedule, threads would wait for each other (a producer after its consumer)")


def capped_threads(ssp, ssd, threads: int) -> int:
    """``threads`` (checked, :func:`quadfmi.master.plan.make_plan`), at most one per component: a
    thread beyond that would have no component to step and only spin at every step's barrier (a
    warning says so)."""
    components = len(ssd.system.elements)
    if threads > components:
        warnings.warn(f"{ssp}: threads = {threads}: capped at {components}, the number of components")
        return components
    return int(threads)
