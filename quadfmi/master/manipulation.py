"""Changing a variable during a run: libcosim's variable actions (override, bias, reset) on the
master's components, between two steps.

One code path for :meth:`quadfmi.master.simulation.Simulation.set` / ``bias`` / ``reset`` and
the events of a scenario file (:mod:`quadfmi.master.scenario`). Only inputs and tunable
parameters can be changed; every action is checked against the model description first.

* A connected Real input is changed by the step loop itself, after it gathers the inputs of each
  step (:meth:`quadfmi.master.steploop.StepLoop.manipulate`): ``override`` replaces the value its
  source gives, ``bias`` adds to it, every step from the next one on, until ``reset``.
* Any other input, and a tunable parameter, is set in the FMU once (it holds the value):
  ``override`` sets the value, ``bias`` the value the FMU held before its first action plus the
  bias, ``reset`` that value again.

As in libcosim, an action replaces the variable's previous one (biases do not add up).
"""

from __future__ import annotations

from pathlib import Path

from quadfmi.errors import SSPError
from quadfmi.master.hosting import kind
from quadfmi.ssp.reader import parse_value

#: libcosim's variable actions
ACTIONS = ("override", "bias", "reset")


def check_action(ssp: Path, variables: dict, name: str, action: str, value=None):
    """The value of ``action`` on ``name`` (``component.variable``) typed as the variable is
    (None for ``reset``); an :class:`SSPError` of one line naming the variable when the model
    description does not allow it. ``variables``: per component, its model variables by name."""
    if action not in ACTIONS:
        raise SSPError(f"{ssp}: {name}: action {action!r}: use one of {', '.join(ACTIONS)}")
    variable = model_variable(ssp, variables, name)
    if action == "reset":
        return None
    if action == "bias" and kind(variable) != "Real":
        raise SSPError(f"{ssp}: {name} is {kind(variable)}: only a Real variable takes a bias")
    if value is None:
        raise SSPError(f"{ssp}: {name}: {action} needs a value")
    try:
        return parse_value(kind(variable), value)
    except ValueError as exc:
        raise SSPError(f"{ssp}: {name}: {exc}") from None


def model_variable(ssp: Path, variables: dict, name: str, settable: bool = True):
    """The model variable of ``name`` (``variables`` as :func:`check_action` takes them); with
    ``settable``, only an input or a tunable parameter."""
    component, _, variable_name = name.partition(".")
    if component not in variables:
        raise SSPError(f"{ssp}: {name}: no component {component!r} (components: {', '.join(sorted(variables))})")
    variable = variables[component].get(variable_name)
    if variable is None:
        raise SSPError(f"{ssp}: {name}: component {component} has no variable {variable_name!r}")
    if settable and not (variable.causality == "input"
                         or variable.causality == "parameter" and variable.variability == "tunable"):
        what = f"{variable.variability} {variable.causality}" if variable.variability else variable.causality
        raise SSPError(f"{ssp}: {name} is a {what}: only inputs and tunable parameters "
                       "can be changed during a run")
    return variable


class Manipulator:
    """The variable actions of one run.

    Parameters
    ----------
    ssp : path
        The archive (named in the errors).
    order : list
        The components in step order (:mod:`quadfmi.master.hosting`'s instances).
    loop : quadfmi.master.steploop.StepLoop
        The run's step loop.
    log : quadfmi.master.hosting.FmuLog
        The FMUs' messages: a refused set names the FMU's reason (a tunable value its rules refuse).
    """

    def __init__(self, ssp: Path, order, loop, log):
        self.ssp, self.loop, self.log = ssp, loop, log
        self._by_name = {inst.name: inst for inst in order}
        self._variables = {inst.name: inst.variables for inst in order}
        self._position = {inst.name: i for i, inst in enumerate(order)}
        self._changes: dict[str, dict[int, tuple[bool, float]]] = {}   # per component, the loop's
        self._base: dict[str, object] = {}          # per directly set variable, its value before

    def check(self, name: str, action: str, value=None):
        """:func:`check_action` on this run's components."""
        return check_action(self.ssp, self._variables, name, action, value)

    def apply(self, name: str, action: str, value=None):
        """Carry out ``action`` on ``name`` from the next step on, checked first (:meth:`check`);
        return the value as typed."""
        typed = self.check(name, action, value)
        inst, variable = self._variable(name)
        if variable in inst.real_inputs:
            changes = self._changes.setdefault(inst.name, {})
            index = inst.real_inputs.index(variable)
            if action == "reset":
                changes.pop(index, None)
            else:
                changes[index] = (action == "bias", typed)
            self.loop.manipulate(self._position[inst.name], changes)
            return typed
        base = self._base.setdefault(name, self.get(name))
        new = base if action == "reset" else base + typed if action == "bias" else typed
        try:
            getattr(inst.fmu, inst.calls.setters[kind(variable)])([variable.valueReference], [new])
        except Exception as exc:
            inst.note(exc)
            raise SSPError(f"{self.ssp}: setting {name} = {new!r} failed: {exc}{self.log.tail(inst.name, 2)}") from None
        return typed

    def get(self, name: str):
        """The value the FMU holds for the input or parameter ``name``."""
        inst, variable = self._variable(name, settable=False)
        getter = getattr(inst.fmu, inst.calls.setters[kind(variable)].replace("set", "get", 1))
        return getter([variable.valueReference])[0]

    def _variable(self, name: str, settable: bool = True):
        """The component and model variable of ``name`` (:func:`model_variable`)."""
        variable = model_variable(self.ssp, self._variables, name, settable)
        return self._by_name[name.partition(".")[0]], variable
