"""Scenarios: variable actions at times, in libcosim's scenario format (JSON or YAML), so that one
file runs in cosim-cli (``cosim run --scenario``), in libcosim's scenario manager and here.

The format (libcosim's ``scenario_parser``)::

    {"description": "follower 2's supervisor blinded at 5 s",
     "defaults": {"model": "follower2_supervisor", "action": "override"},
     "events": [{"time": 5.0, "variable": "n1_x", "value": 1000.0},
                {"time": 5.5, "model": "leader_controller", "variable": "z", "action": "bias", "value": 0.5},
                {"time": 6.0, "variable": "n1_x", "action": "reset"}],
     "end": 8.0}

``model`` is a component of the system, ``variable`` one of its variables (an input or a tunable
parameter), ``action`` ``override``, ``bias`` or ``reset``; ``defaults`` fills the ``model``,
``variable`` and ``action`` an event leaves out. As libcosim's scenario manager does (libcosimpy 0.0.6, measured against it:
``tests/test_scenario.py``), an event at ``t`` s from the start acts from the first communication
point at or after it on (before that step), and the scenario ends at the step after its last
event, or at ``end`` when that is later: every variable an event changed is then reset (an event
after ``end`` still happens). Each event is carried out by
:class:`quadfmi.master.simulation.Simulation`'s ``set`` / ``bias`` / ``reset``, the code of the
API, and every one is checked against the model descriptions before the first step.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from quadfmi.errors import SSPError
from quadfmi.master.manipulation import ACTIONS

__all__ = ["Event", "Scenario", "check_events", "read_scenario", "play", "schedule"]


@dataclass(frozen=True)
class Event:
    """One variable action of a scenario."""

    time: float
    variable: str          # component.variable
    action: str
    value: object = None

    def as_dict(self) -> dict:
        return {"time": self.time, "variable": self.variable, "action": self.action, "value": self.value}


@dataclass(frozen=True)
class Scenario:
    """A scenario: its events in time order (an event's place among those at the same time kept)."""

    events: tuple
    end: float | None = None
    description: str | None = None
    source: str = "scenario"       # named in the errors
    path: Path | None = None       # the file it was read from (another engine plays the file)


def read_scenario(path: Path | str) -> Scenario:
    """Read a scenario file (``.json``, ``.yaml`` or ``.yml``); an :class:`SSPError` of one line
    naming the file, and the event, for anything it cannot use."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SSPError(f"scenario {path}: {exc.strerror}") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:       # json's message names the line and column, yaml's mark does
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise SSPError(f"scenario {path}: not {'YAML' if path.suffix.lower() in ('.yaml', '.yml') else 'JSON'}: "
                       f"{problem}{where}") from None
    return dataclasses.replace(scenario_from(data, source=f"scenario {path}"), path=path)


def scenario_from(data, source: str = "scenario") -> Scenario:
    """A :class:`Scenario` from the parsed file (a mapping in libcosim's format)."""
    if not isinstance(data, dict) or not isinstance(data.get("events"), list):
        raise SSPError(f"{source}: expected a mapping with a list of 'events'")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise SSPError(f"{source}: 'defaults' must be a mapping (model, variable, action)")
    events = []
    for number, entry in enumerate(data["events"], start=1):
        where = f"{source}: event {number}"
        if not isinstance(entry, dict):
            raise SSPError(f"{where}: expected a mapping (time, model, variable, action, value)")
        merged = {**{k: defaults[k] for k in ("model", "variable", "action") if k in defaults}, **entry}
        missing = [k for k in ("time", "model", "variable", "action") if k not in merged]
        if missing:
            raise SSPError(f"{where}: no {', '.join(missing)}")
        time = _time(merged["time"], where)
        if merged["action"] not in ACTIONS:
            raise SSPError(f"{where}: action {merged['action']!r}: use one of {', '.join(ACTIONS)}")
        if merged["action"] != "reset" and "value" not in merged:
            raise SSPError(f"{where}: {merged['action']} needs a value")
        events.append(Event(time, f"{merged['model']}.{merged['variable']}", merged["action"],
                            merged.get("value")))
    end = None if data.get("end") is None else _time(data["end"], f"{source}: end")
    events.sort(key=lambda e: e.time)
    return Scenario(tuple(events), end, data.get("description"), source)


def _time(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise SSPError(f"{where}: time {value!r}: a number of seconds >= 0")
    return float(value)


def check_events(scenario: Scenario, check) -> list:
    """Every event's value as ``check(variable, action, value)`` types it (one that raises an
    :class:`SSPError` is named with its time), before the first step."""
    typed = []
    for event in scenario.events:
        try:
            typed.append(check(event.variable, event.action, event.value))
        except SSPError as exc:
            raise SSPError(f"{scenario.source}: event at t = {event.time:g} s: {exc}") from None
    return typed


def schedule(scenario: Scenario, steps) -> list[tuple[int, Event]]:
    """The actions of ``scenario`` in a run of ``steps`` (:class:`~quadfmi.master.records.Steps`),
    in the order they are carried out, each with the step ``k`` before which it acts: its events
    up to the stop time, then, as libcosim's scenario manager ends a scenario, a reset of every
    variable they changed at the step after the last event, or at ``end`` if later."""
    due = [steps.first_at(event.time) for event in scenario.events]
    actions = [(k, event) for k, event in zip(due, scenario.events) if k is not None]
    if not scenario.events or None in due or due[-1] + 1 > steps.n_steps:
        return actions
    end = due[-1] + 1
    if scenario.end is not None:
        at_end = steps.first_at(scenario.end)
        if at_end is None:
            return actions
        end = max(end, at_end)
    return actions + [(end, Event(end * steps.step, name, "reset"))
                      for name in dict.fromkeys(event.variable for event in scenario.events)]


def play(sim, scenario: Scenario) -> None:
    """Run ``sim`` (a fresh :class:`~quadfmi.master.simulation.Simulation`) to its stop time with
    the events of ``scenario`` (:func:`schedule`), each checked against the model descriptions
    before the first step."""
    check_events(scenario, sim.check)
    acts = {"override": sim.set, "bias": sim.bias, "reset": lambda name, _value: sim.reset(name)}
    for k, event in schedule(scenario, sim.plan.steps):
        sim.step(k - sim.step_index)
        acts[event.action](event.variable, event.value)
    sim.run_until()
