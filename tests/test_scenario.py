"""Scenarios (:mod:`quadfmi.master.scenario`): a libcosim scenario file runs here as the same events
through the API, and in libcosim's own scenario manager as in the master under Jacobi; every event
is checked before the first step; ``quadfmi run --scenario`` records the events in summary.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadfmi.cli import main as cli_main
from quadfmi.errors import SSPError
from quadfmi.master import Simulation, simulate
from quadfmi.master.scenario import play, read_scenario

#: a bias on the leader's measured altitude, follower 1's measured x held at 12 m for 0.5 s
EVENTS = {"description": "measurement faults",
          "defaults": {"model": "follower1_controller", "action": "override"},
          "events": [{"time": 0.5, "model": "leader_controller", "variable": "z", "action": "bias", "value": 0.5},
                     {"time": 1.0, "variable": "x", "value": 12.0},
                     {"time": 1.5, "variable": "x", "action": "reset"}]}
#: libcosim's time step counts whole nanoseconds; 2**-9 s makes its times and the master's the
#: same doubles (tests/test_algorithm.py)
EXACT_STEP = 2.0 ** -9


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


def write(tmp_path, data, name="scenario.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_a_scenario_file_is_the_same_events_through_the_api(arrowhead, tmp_path):
    """Ends at 1.8 s: at that step both variables go back to their sources."""
    scenario = write(tmp_path, {**EVENTS, "end": 1.8})
    stats = {}
    played = simulate(arrowhead, parameter_set="example1", stop_time=2.0, scenario=scenario, stats=stats)
    with Simulation(arrowhead, parameter_set="example1", stop_time=2.0) as sim:
        sim.run_until(0.5)
        sim.bias("leader_controller.z", 0.5)
        sim.run_until(1.0)
        sim.set("follower1_controller.x", 12.0)
        sim.run_until(1.5)
        sim.reset("follower1_controller.x")
        sim.run_until(1.8)
        sim.reset("leader_controller.z")
        sim.reset("follower1_controller.x")
        sim.run_until()
        by_hand = sim.results
        assert stats["events"] == sim.events
    assert played.tobytes() == by_hand.tobytes()
    plain = simulate(arrowhead, parameter_set="example1", stop_time=2.0)
    assert not np.array_equal(played["leader_plant.z"], plain["leader_plant.z"])


@pytest.mark.parametrize("end", [None, 1.2, 1.8])
def test_libcosim_plays_the_same_file_as_the_master_in_jacobi(arrowhead, tmp_path, end):
    """Bitwise, with the scenario's end before its last event, after it, or not given (libcosim
    resets every changed variable at the step after the last event, or at ``end`` if later)."""
    pytest.importorskip("libcosimpy")
    from quadfmi import engines
    scenario = write(tmp_path, {**EVENTS, **({} if end is None else {"end": end})})
    positions = engines.plant_positions()
    theirs = engines.run_libcosim(arrowhead, "example1", 2.0, EXACT_STEP, variables=positions, scenario=scenario)
    ours = simulate(arrowhead, parameter_set="example1", stop_time=2.0, step=EXACT_STEP, algorithm="jacobi",
                    scenario=scenario)
    for column in positions:
        assert np.array_equal(ours[column], theirs[column]), column


def test_defaults_fill_what_an_event_leaves_out(tmp_path):
    scenario = read_scenario(write(tmp_path, {
        "defaults": {"model": "leader_controller", "variable": "z", "action": "bias"},
        "events": [{"time": 0.5, "value": 0.5}, {"time": 1.0, "action": "reset"},
                   {"time": 0.2, "model": "follower1_controller", "variable": "x", "action": "override",
                    "value": 3.0}]}))
    assert [(e.time, e.variable, e.action, e.value) for e in scenario.events] == [
        (0.2, "follower1_controller.x", "override", 3.0), (0.5, "leader_controller.z", "bias", 0.5),
        (1.0, "leader_controller.z", "reset", None)]


def test_yaml_and_json_are_one_scenario(tmp_path):
    yaml = pytest.importorskip("yaml")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(EVENTS))
    from_yaml, from_json = read_scenario(tmp_path / "s.yaml"), read_scenario(write(tmp_path, EVENTS))
    assert (from_yaml.events, from_yaml.end, from_yaml.description) == \
        (from_json.events, from_json.end, from_json.description)
    assert len(from_json.events) == 3 and from_json.events[1].variable == "follower1_controller.x"


@pytest.mark.parametrize("event, expected", [
    ({"time": 1.0, "model": "follower2_supervisor", "variable": "method", "value": 1},
     "follower2_supervisor.method is a fixed parameter"),
    ({"time": 1.0, "model": "follower2_supervisor", "variable": "k9", "value": 1.0},
     "component follower2_supervisor has no variable 'k9'"),
    ({"time": 1.0, "model": "follower2_plant", "variable": "x", "value": 1.0},
     "follower2_plant.x is a continuous output"),
])
def test_a_bad_event_is_one_line_before_the_first_step(capsys, arrowhead, tmp_path, event, expected):
    """The bad event comes after a good one: the run is refused before it steps at all, in the
    master and in libcosim."""
    scenario = write(tmp_path, {"events": [EVENTS["events"][0], {**event, "action": "override"}]})
    from quadfmi.engines import missing
    for engine in ("master", *(() if missing(["libcosim"]) else ("libcosim",))):
        code = cli_main(["run", str(arrowhead), "--stop-time", "2.0", "--scenario", str(scenario),
                         "--engine", engine, "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, (engine, err)
        assert expected in err[0] and "event at t = 1 s" in err[0] and str(scenario) in err[0]
        assert not (tmp_path / "out").exists()
    with Simulation(arrowhead, stop_time=2.0) as sim:
        with pytest.raises(SSPError, match=expected):
            play(sim, read_scenario(scenario))
        assert sim.step_index == 0 and sim.events == []


@pytest.mark.parametrize("text, expected", [
    ("{not json", "not JSON"),
    ('{"events": [{"model": "leader_controller", "variable": "z", "action": "bias", "value": 1}]}',
     "event 1: no time"),
    ('{"events": [{"time": -1, "model": "m", "variable": "v", "action": "reset"}]}', "time -1"),
    ('{"events": [{"time": 1, "model": "m", "variable": "v", "action": "scale", "value": 2}]}',
     "action 'scale'"),
    ('{"events": [{"time": 1, "model": "m", "variable": "v", "action": "override"}]}', "override needs a value"),
    ('{"events": {}}', "a list of 'events'"),
])
def test_a_bad_file_is_one_line_naming_it(tmp_path, text, expected):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SSPError, match=expected) as caught:
        read_scenario(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_a_bad_yaml_file_is_one_line_naming_where(tmp_path):
    pytest.importorskip("yaml")
    path = tmp_path / "bad.yaml"
    path.write_text("events:\n  - time: [1\n")
    with pytest.raises(SSPError, match=r"bad\.yaml: not YAML: .* at line 3, column 1$") as caught:
        read_scenario(path)
    assert "\n" not in str(caught.value)


def test_quadfmi_run_records_the_events_in_the_summary(capsys, arrowhead, tmp_path):
    scenario = write(tmp_path, EVENTS)
    code = cli_main(["run", str(arrowhead), "--stop-time", "2.0", "--scenario", str(scenario), "--no-figures",
                     "--no-report", "--algorithm", "jacobi", "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["algorithm"] == "jacobi"
    assert [(e["variable"], e["action"], e["value"]) for e in summary["events"]] == [
        ("leader_controller.z", "bias", 0.5), ("follower1_controller.x", "override", 12.0),
        ("follower1_controller.x", "reset", None),
        # the scenario ends at the step after its last event: every variable it changed is reset
        ("leader_controller.z", "reset", None), ("follower1_controller.x", "reset", None)]
    assert [e["time"] for e in summary["events"]] == pytest.approx([0.5, 1.0, 1.5, 1.501, 1.501], abs=1e-12)


def test_quadfmi_run_engine_libcosim_plays_the_scenario_as_the_master_in_jacobi(capsys, arrowhead, tmp_path):
    """Example 2, follower 2's supervisor (active since 3.71 s) switched off at 3.8 s through its
    tunable ``enabled``, with the measurement faults before: ``--engine libcosim`` and the master
    in Jacobi at 2^-9 s give bitwise the same rows (``quadfmi compare`` at tolerance 0) and list
    the same events in summary.json; the supervisor lets go in both."""
    pytest.importorskip("libcosimpy")
    scenario = write(tmp_path, {"events": [*EVENTS["events"], {
        "time": 3.8, "model": "follower2_supervisor", "variable": "enabled", "action": "override", "value": False}],
        "defaults": EVENTS["defaults"], "end": 4.0})
    common = ["--parameter-set", "example2", "--stop-time", "4.0", "--step", repr(EXACT_STEP),
              "--output-interval", repr(4 * EXACT_STEP), "--scenario", str(scenario), "--no-figures", "--no-report"]
    for name, options in (("libcosim", ["--engine", "libcosim"]), ("master", ["--algorithm", "jacobi"])):
        assert cli_main(["run", str(arrowhead), *common, *options, "--out", str(tmp_path / name)]) == 0, \
            capsys.readouterr().err
    assert cli_main(["compare", str(tmp_path / "master"), str(tmp_path / "libcosim"), "--tolerance", "0",
                     "--no-figure"]) == 0
    theirs, ours = (json.loads((tmp_path / name / "summary.json").read_text()) for name in ("libcosim", "master"))
    assert theirs["engine"] == "libcosim" and theirs["events"] == ours["events"]
    assert [(e["variable"], e["value"]) for e in ours["events"]][3] == ("follower2_supervisor.enabled", False)
    for summary in (theirs, ours):
        follower2 = next(s for s in summary["supervisors"] if s["quad"] == "follower2")
        assert follower2["activations"][-1][1] == pytest.approx(3.8, abs=2 * EXACT_STEP)
