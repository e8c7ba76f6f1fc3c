"""Instances reused between runs: a LoadedSystem's components reset (fmi2Reset / fmi3Reset) and
initialized again give bitwise the results of freshly instantiated ones."""

from __future__ import annotations

import numpy as np
import pytest

from quadfmi.master import LoadedSystem, SimulationError, simulate
from quadfmi.master import simulation


def same(a, b):
    assert a.dtype == b.dtype
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.fixture
def instantiations(monkeypatch):
    """Counts the systems instantiated (one call instantiates every component)."""
    calls = []
    original = simulation.instantiate

    def counting(*args):
        calls.append(args[0])
        return original(*args)

    monkeypatch.setattr(simulation, "instantiate", counting)
    return calls


@pytest.mark.parametrize("archive", ["arrowhead.ssp", "fmi3/arrowhead.ssp"])
def test_reset_runs_are_bitwise_fresh_runs(artefacts, instantiations, archive):
    ssp = artefacts[archive]
    runs = [("example2", {"follower1_plant.x0": -2.5}), ("example2", {}), ("example1", {})]
    fresh = [simulate(ssp, parameter_set=s, stop_time=4.5, start_values=v) for s, v in runs]
    assert len(instantiations) == 3
    stats = []
    with LoadedSystem(ssp) as loaded:
        for (s, v), expected in zip(runs, fresh):
            stats.append({})
            same(simulate(ssp, parameter_set=s, stop_time=4.5, start_values=v, unpacked=loaded,
                          stats=stats[-1]), expected)
        assert loaded.runs == 3 and len(loaded.instances) == 12
    assert len(instantiations) == 4                          # the loaded system's once
    assert loaded.instances == [] and not loaded.folder.exists()
    # the start value moved the run (so that a reset keeping it would show)
    assert not np.array_equal(fresh[0]["follower1_plant.x"], fresh[1]["follower1_plant.x"])
    assert all(s["setup_time"] > 0.0 for s in stats)


def test_a_failed_run_leaves_the_next_one_right(artefacts, instantiations):
    ssp = artefacts["arrowhead.ssp"]
    bad = {"follower1_plant.theta0": 1.5707, "follower1_plant.q0": 5.0}
    expected = simulate(ssp, parameter_set="example2", stop_time=1.0)
    with LoadedSystem(ssp) as loaded:
        simulate(ssp, parameter_set="example2", stop_time=1.0, unpacked=loaded)
        with pytest.raises(SimulationError, match="follower1_plant: fmi2DoStep returned Discard"):
            simulate(ssp, parameter_set="example1", stop_time=1.0, start_values=bad, unpacked=loaded)
        same(simulate(ssp, parameter_set="example2", stop_time=1.0, unpacked=loaded), expected)
    assert len(instantiations) == 2                          # a Discard is reset, not re-instantiated


def test_a_loaded_system_of_another_archive_is_refused(artefacts):
    with LoadedSystem(artefacts["arrowhead.ssp"]) as loaded:
        with pytest.raises(Exception, match="the unpacked archive given is"):
            simulate(artefacts["sixquad.ssp"], stop_time=0.01, unpacked=loaded)
