"""Threads that run ahead of each other (native/pool.h): a formation with a radio planned per
quad chain, bitwise the one-thread results whichever thread is made to lead or to trail."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadfmi.master import SimulationError, simulate, simulation, steploop
from quadfmi.master.schedule import chains, check_schedule, pack_chains, plan_threads
from quadfmi.ssp.formations import generate_formation, with_radio
from quadfmi.ssp.writer import pack_ssp, write_formation_sources

QUADS = 8
SET = "example2-20ms"


@pytest.fixture(scope="module")
def grid_radio(artefacts, tmp_path_factory):
    """An 8-quad grid with a radio (each quad hears quads of lower index)."""
    folder = tmp_path_factory.mktemp("lookahead")
    formation = with_radio(generate_formation(QUADS, layout="grid"))
    source = write_formation_sources(formation, folder / formation.name)
    return pack_ssp(source, artefacts["QuadPlant.fmu"].parent, folder / f"{formation.name}.ssp")


def _run(monkeypatch, ssp, threads, stall=(0, 0.0), plan_steps=0, **kwargs):
    """``simulate`` on ``threads`` threads planned after ``plan_steps`` steps (by default from the
    first), one thread sleeping ``stall`` = (thread, seconds) before each step; returns the results
    and the loop."""
    seen = {}

    class Stalled(steploop.StepLoop):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            self.stall = stall
            self.names = [component.name for component in args[0]]
            seen["loop"] = self

    monkeypatch.setattr(simulation, "StepLoop", Stalled)
    monkeypatch.setattr(steploop, "PLAN_STEPS", plan_steps)
    return simulate(ssp, threads=threads, **kwargs), seen["loop"]


def test_a_radio_formation_is_planned_per_quad_and_one_without_as_before(monkeypatch, grid_radio, arrowhead):
    """With the radio each quad (reference, controller, supervisor, plant and its radio) is a
    chain, consecutive quads on each thread, every thread's list in step order; without it the
    supervisors read their neighbours fresh, the whole formation is one chain and the threads
    are planned by list scheduling, as before."""
    _, loop = _run(monkeypatch, grid_radio, 2, parameter_set=SET, stop_time=0.01)
    found = chains(loop._producers, loop._previous)
    assert len(found) == QUADS
    quad_of = [{loop.names[i].rsplit("_", 1)[0] for i in chain} for chain in found]
    assert all(len(quads) == 1 for quads in quad_of)
    assert all(len(chain) == (4 if i == 0 else 5) for i, chain in enumerate(found))   # the leader hears nobody
    assert loop.lists == [sorted(tasks) for tasks in loop.lists]
    assert [sorted(set(i for chain in found[a:b] for i in chain)) for a, b in ((0, 4), (4, 8))] == loop.lists
    check_schedule(loop._producers, loop.lists)
    _, plain = _run(monkeypatch, arrowhead, 2, parameter_set="example2", stop_time=0.01)
    assert len(chains(plain._producers, plain._previous)) == 1
    assert pack_chains(chains(plain._producers, plain._previous), np.ones(len(plain.plans)), 2) is None
    assert plain.lists == plan_threads(plain._producers, plain._previous, np.ones(len(plain.plans)), 2)


def test_the_callers_thread_is_planned_with_its_timed_observing(monkeypatch, grid_radio):
    """Planned from 20 timed steps on one thread, the threads' plan gets the caller's observing
    of a step (its records, here every output every step) beside the components' FMI times: the
    loop's last timed entry, which the run's ``fmu_time`` leaves out."""
    planned = {}
    plan_threads_ = steploop.plan_threads

    def spy(producers, previous, costs, threads, caller=0.0):
        planned.update(costs=np.asarray(costs), caller=caller)
        return plan_threads_(producers, previous, costs, threads, caller)

    monkeypatch.setattr(steploop, "plan_threads", spy)
    stats = {}
    _, loop = _run(monkeypatch, grid_radio, 2, plan_steps=20, parameter_set=SET, stop_time=0.1,
                   output_interval=0.001, stats=stats)
    assert len(planned["costs"]) == len(loop.plans) == len(loop.fmu_seconds)
    assert planned["caller"] > 0 and np.all(planned["costs"] > 0)
    assert stats["fmu_time"] == loop.fmu_seconds.sum()


@pytest.mark.parametrize("threads, stall", [(2, (0, 0.0)), (3, (0, 0.0)), (2, (1, 2e-4)), (3, (2, 2e-4)),
                                            (2, (0, 2e-4)), (3, (0, 2e-4))])
def test_threads_ahead_or_behind_give_bitwise_one_threads_results(monkeypatch, grid_radio, threads, stall):
    """0.4 s of the 8-quad radio grid, every column of every step bitwise on 1, 2 and 3 threads:
    as they come; the last (downstream) thread slowed, so that the others run as far ahead as
    the ring lets them (a slot overwritten one step early is read wrong); the first (upstream)
    one slowed, so that the others catch up and wait for their senders' values of the step (one
    read a step early is wrong). A ring of four slots, so that it wraps every four steps."""
    monkeypatch.setattr(steploop, "MAX_LEAD", 2)
    one, _ = _run(monkeypatch, grid_radio, 1, parameter_set=SET, stop_time=0.4)
    many, loop = _run(monkeypatch, grid_radio, threads, stall=stall, parameter_set=SET, stop_time=0.4)
    assert loop.slots == 4 and len(loop.lists) == threads
    for name in one.dtype.names:
        assert np.array_equal(one[name], many[name]), name


@pytest.mark.parametrize("stall", [(0, 2e-4), (1, 2e-4)])
def test_quads_that_hear_each_other_across_threads_give_bitwise_one_threads_results(monkeypatch, artefacts, stall):
    """The crossing with the radio: every quad hears the three others, so the reads between two
    threads go both ways; 0.4 s of the barrier filter's set on 2 threads, either one slowed,
    bitwise one thread's."""
    ssp = artefacts["crossing-radio.ssp"]
    one, _ = _run(monkeypatch, ssp, 1, parameter_set="cbf-20ms", stop_time=0.4)
    many, loop = _run(monkeypatch, ssp, 2, stall=stall, parameter_set="cbf-20ms", stop_time=0.4)
    assert len(chains(loop._producers, loop._previous)) == 4 and len(loop.lists) == 2
    for name in one.dtype.names:
        assert np.array_equal(one[name], many[name]), name


def test_the_lead_is_the_rings_whatever_the_latency(monkeypatch, grid_radio):
    """The one-step link (latency 1) on 3 threads, the last one slowed: bitwise one thread's, with
    the others up to the ring's slots - 2 steps ahead of it (as many as 1 MB holds: over 32)."""
    one, _ = _run(monkeypatch, grid_radio, 1, parameter_set="example2-ideal", stop_time=0.2)
    many, loop = _run(monkeypatch, grid_radio, 3, stall=(2, 2e-4), parameter_set="example2-ideal", stop_time=0.2)
    assert loop.slots == steploop.RING_BYTES // (8 * loop.n_columns) > 32
    for name in one.dtype.names:
        assert np.array_equal(one[name], many[name]), name


@pytest.mark.parametrize("stall", [(0, 0.0), (1, 2e-4), (0, 2e-4)])
def test_a_failure_ahead_or_behind_stops_where_one_thread_stops(monkeypatch, grid_radio, stall):
    """A downstream quad's plant fails (a start on its side: fmi2DoStep returns Discard): the same
    message and the same partial rows on 2 threads as on 1, whether the upstream thread had run
    ahead of the failure or trailed it."""
    bad = {"follower6_plant.theta0": 1.5707, "follower6_plant.q0": 5.0}
    outcomes = []
    for threads, s in ((1, (0, 0.0)), (2, stall)):
        with pytest.raises(SimulationError) as failure:
            _run(monkeypatch, grid_radio, threads, stall=s, parameter_set=SET, stop_time=1.0, start_values=bad)
        outcomes.append((str(failure.value), failure.value.partial))
    assert outcomes[0][0] == outcomes[1][0] and "follower6_plant: fmi2DoStep returned Discard" in outcomes[0][0]
    for name in outcomes[0][1].dtype.names:
        assert np.array_equal(outcomes[0][1][name], outcomes[1][1][name]), name


def test_run_on_two_threads_writes_the_same_summary_and_results(grid_radio, tmp_path):
    """``quadfmi run --threads 2`` of the radio grid: the results file and the run summary (its
    compiled accumulator, fed a step at a time as the threads finish it) those of one thread."""
    from quadfmi.cli import main

    outs = {}
    for threads in (1, 2):
        out = tmp_path / f"t{threads}"
        assert main(["run", str(grid_radio), "--parameter-set", SET, "--stop-time", "0.3", "--threads",
                     str(threads), "--no-figures", "--out", str(out)]) == 0
        outs[threads] = out
    summaries = [json.loads((outs[t] / "summary.json").read_text()) for t in (1, 2)]
    for summary in summaries:
        for key in ("threads", "wall_time", "setup_time", "real_time_factor", "fmu_time"):
            summary.pop(key, None)
    assert summaries[0] == summaries[1]
    results = sorted(p.name for p in outs[1].iterdir() if p.suffix in (".csv", ".npy"))
    assert results and all((outs[1] / name).read_bytes() == (outs[2] / name).read_bytes() for name in results)
