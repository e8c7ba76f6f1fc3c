"""The step-by-step API (:class:`quadfmi.master.Simulation`): stepped in pieces it is bitwise
:func:`~quadfmi.master.simulate`; a variable changed between steps changes the run from the next
step on and not before; what cannot be changed is refused in one line naming it."""

from __future__ import annotations

import pytest

import quadfmi
from quadfmi.errors import SSPError
from quadfmi.master import Simulation, simulate
from quadfmi.formation.summary import RunSummary

#: follower 2's supervisor's view of follower 1 (its neighbour slot 1): moved 1 km away, the
#: supervisor sees no one within d* and lets go
FAR = {f"follower2_supervisor.n1_{axis}": 1000.0 for axis in ("x", "y", "z")}


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


def test_stepped_in_pieces_is_bitwise_simulate(arrowhead):
    """Pieces of 1, 7 and 1000 steps, then to the stop time, recording every 5th step (a record
    falls inside a piece, at its end or not at all) and with a run summary observing."""
    kwargs = dict(parameter_set="example2", stop_time=2.0, output_interval=0.005)
    whole_summary, pieces_summary = RunSummary(0.0, 2.0), RunSummary(0.0, 2.0)
    whole = simulate(arrowhead, observers=[whole_summary], **kwargs)
    with quadfmi.Simulation(arrowhead, observers=[pieces_summary], **kwargs) as sim:
        for n in (1, 7, 1000):
            sim.step(n)
        assert sim.time == 1008 * 0.001
        sim.run_until(1.5)
        sim.run_until()
        pieces = sim.results
    assert pieces.dtype == whole.dtype and pieces.tobytes() == whole.tobytes()
    assert pieces_summary.result() == whole_summary.result()


def test_set_changes_the_run_from_that_step_on_and_not_before(arrowhead):
    """Example 2, follower 2's supervisor active since 3.71 s: at 5 s it is shown follower 1 far
    away; it lets go at the very next step, the rows up to 5 s are the plain run's."""
    plain = simulate(arrowhead, parameter_set="example2", stop_time=5.1)
    with Simulation(arrowhead, parameter_set="example2", stop_time=5.1) as sim:
        sim.run_until(5.0)
        assert sim.get("follower2_supervisor.active") is True
        for name, value in FAR.items():
            sim.set(name, value)
        sim.step(1)
        assert sim.get("follower2_supervisor.active") is False
        sim.run_until()
        changed = sim.results
    k = 5000
    assert changed[:k + 1].tobytes() == plain[:k + 1].tobytes()
    assert plain["follower2_supervisor.active"][k + 1] and not changed["follower2_supervisor.active"][k + 1]
    assert changed["follower2_plant.x"][k + 1] != plain["follower2_plant.x"][k + 1]


@pytest.mark.parametrize("enabled", [False, True])
def test_a_supervisor_switched_at_5s_through_its_tunable_enabled(arrowhead, enabled):
    """Example 2, follower 2 within d* of follower 1 at 5 s: its supervisor (``enabled``, a
    tunable parameter) switched off, or on in a run started without it. The rows up to 5 s are
    bitwise those of the run left alone, the next one has the new ``active`` and the quad then
    flies another path."""
    start = {"follower2_supervisor.enabled": not enabled}
    alone = simulate(arrowhead, parameter_set="example2", stop_time=5.1, start_values=start)
    with Simulation(arrowhead, parameter_set="example2", stop_time=5.1, start_values=start) as sim:
        sim.run_until(5.0)
        assert sim.get("follower2_supervisor.active") is not enabled
        sim.set("follower2_supervisor.enabled", enabled)
        sim.run_until()
        switched = sim.results
    k = 5000
    assert switched[:k + 1].tobytes() == alone[:k + 1].tobytes()
    assert bool(alone["follower2_supervisor.active"][k + 1]) is not enabled
    assert bool(switched["follower2_supervisor.active"][k + 1]) is enabled
    assert switched["follower2_plant.x"][k + 2] != alone["follower2_plant.x"][k + 2]


def changed_at(arrowhead, threads: int, time: float = 4.0, stop_time: float = 4.5):
    """Example 2 with follower 2's supervisor blinded at ``time``, stepped on ``threads`` threads."""
    with Simulation(arrowhead, parameter_set="example2", stop_time=stop_time, threads=threads) as sim:
        sim.run_until(time)
        for name, value in FAR.items():
            sim.set(name, value)
        sim.run_until()
        return sim.results


def test_a_change_on_two_threads_is_bitwise_the_change_on_one(arrowhead):
    """The threads read the loop's changed inputs as the caller's thread does (the first 100
    steps run on one thread, the rest on two: the change at 4 s falls in the threads' part)."""
    one, two = changed_at(arrowhead, 1), changed_at(arrowhead, 2)
    assert one.tobytes() == two.tobytes()
    assert not one["follower2_supervisor.active"][4001]


def test_bias_then_reset_before_a_step_leaves_the_run_as_it_was(arrowhead):
    plain = simulate(arrowhead, parameter_set="example1", stop_time=0.5)
    with Simulation(arrowhead, parameter_set="example1", stop_time=0.5) as sim:
        sim.run_until(0.25)
        sim.bias("follower1_controller.x", 0.1)
        sim.reset("follower1_controller.x")
        sim.run_until()
        assert sim.results.tobytes() == plain.tobytes()
        assert [e["action"] for e in sim.events] == ["bias", "reset"]


def test_bias_on_a_measured_input_moves_the_quad_by_minus_the_bias(arrowhead):
    """A bias b on the leader controller's measured z: the controller holds the measured z on
    its reference, so the true z settles at the reference - b. The altitude loop settles within
    about 2 s (offset -0.455 m at 2 s for b = 0.5 m); at 3 s the offset is -b within its
    overshoot (4 % measured, 10 % allowed)."""
    bias = 0.5
    plain = simulate(arrowhead, parameter_set="example1", stop_time=3.0)
    with Simulation(arrowhead, parameter_set="example1", stop_time=3.0) as sim:
        sim.bias("leader_controller.z", bias)
        sim.run_until()
        biased = sim.results
    offset = biased["leader_plant.z"][-1] - plain["leader_plant.z"][-1]
    assert abs(offset + bias) < 0.1 * bias


def test_an_unconnected_input_is_set_in_its_fmu(arrowhead):
    """An input no connection feeds (slot 3 of a supervisor that watches two) is set in the FMU,
    which holds it: override, bias from the value before the first action, reset to that."""
    name = "follower1_supervisor.n3_x"
    with Simulation(arrowhead, stop_time=0.01) as sim:
        before = sim.get(name)
        sim.set(name, 7.5)
        assert sim.get(name) == 7.5
        sim.bias(name, 1.0)
        assert sim.get(name) == before + 1.0
        sim.reset(name)
        assert sim.get(name) == before


@pytest.mark.parametrize("name, action, message", [
    ("follower2_supervisor.method", "override",
     r"follower2_supervisor\.method is a fixed parameter: only inputs and tunable parameters can be changed"),
    ("follower2_plant.x", "override", r"follower2_plant\.x is a continuous output"),
    ("follower2_supervisor.nope", "override", r"component follower2_supervisor has no variable 'nope'"),
    ("nobody.x", "bias", r"nobody\.x: no component 'nobody'"),
    ("follower2_controller.x", "scale", r"follower2_controller\.x: action 'scale'"),
])
def test_what_cannot_be_changed_is_refused_in_one_line(arrowhead, name, action, message):
    with Simulation(arrowhead, stop_time=0.01) as sim:
        with pytest.raises(SSPError, match=message) as caught:
            sim.check(name, action, 1.0)
        assert "\n" not in str(caught.value)


def test_a_tunable_value_its_rules_refuse_is_one_line_and_changes_nothing(arrowhead):
    """``d_star = -1`` at 0.1 s: one line naming the rule the FMU logged; the run goes on with
    the value before, bitwise the run left alone."""
    plain = simulate(arrowhead, parameter_set="example2", stop_time=0.2)
    with Simulation(arrowhead, parameter_set="example2", stop_time=0.2) as sim:
        sim.run_until(0.1)
        with pytest.raises(SSPError, match=r"follower2_supervisor\.d_star = -1\.0 failed: .*d_star = -1 must be > 0")\
                as caught:
            sim.set("follower2_supervisor.d_star", -1.0)
        assert "\n" not in str(caught.value) and sim.get("follower2_supervisor.d_star") == 1.5
        sim.run_until()
        assert sim.results.tobytes() == plain.tobytes()


def test_steps_stay_within_the_run(arrowhead):
    with Simulation(arrowhead, stop_time=0.01) as sim:
        with pytest.raises(SSPError, match="not a communication point"):
            sim.run_until(0.0055)
        with pytest.raises(SSPError, match="go past the stop time"):
            sim.step(11)
        sim.run_until(0.005)
        with pytest.raises(SSPError, match="already"):
            sim.run_until(0.002)
    with pytest.raises(SSPError, match="closed"):
        sim.step(1)
