"""Shared adapter layer of the controller FMUs (pythonfmu ``Fmi2Slave`` subclass).

* Variables live in one flat list indexed by value reference (``self._v``): ``setReal`` and
  ``getReal`` are list operations instead of pythonfmu's per-variable getter/setter lambdas.
* The model description gets SI units (``UnitDefinitions`` + ``unit`` attributes) and
  ``InitialUnknowns`` for the outputs (``initial="calculated"``: they are computed in
  ``exit_initialization_mode``), which pythonfmu does not write on its own.
* Never raises into pythonfmu: pythonfmu 0.7.0 turns any Python exception into ``fmi2Fatal``
  and releases the Python objects of the instance, which its ``fmi2FreeInstance`` then releases
  a second time (use after free).  Instead, parameter errors at initialization are logged
  (status ``fmi2Error``, category ``logStatusError``, message ``"<instance>: invalid parameter:
  <name> ..."``) and the instance refuses to step; non-finite inputs or a failing law in
  ``doStep`` are logged as ``"invalid input: ..."`` and the step returns ``False``
  (``fmi2Discard`` from pythonfmu); a get/set with an unknown or mistyped value reference, or
  setting an output or (after initialization) a fixed parameter, is logged as ``"invalid call: ..."``
  and ignored; a tunable parameter set after initialization must pass the rules with the others
  (else the same, and it keeps its value).  The status shim (``fmi2_status_shim.c``) in front of pythonfmu's library sees
  these messages and returns ``fmi2Error`` for them.

Bundled into each FMU's resources as ``quadfmi_fmubase.py``.
"""

from __future__ import annotations

from operator import itemgetter
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from quadfmi_laws.interfaces import UNITS
from quadfmi_laws.params import check_parameters

_CLASS = {"Real": (Real, "r"), "Integer": (Integer, "i"), "Boolean": (Boolean, "b")}
_PINNED = []


def pin_module_globals(namespace: dict) -> None:
    """Keep one more reference to an adapter script's globals; call it at the script's top level.

    pythonfmu 0.7.0 (``findClass`` in its ``PySlaveInstance.cpp``) executes the script again in
    its module's globals for every instance it creates and then releases that dict once, although
    ``PyModule_GetDict`` lent it: a reference lost per instance.  A script whose class defines no
    function of its own holds no other reference to the dict, so the first instance freed it and
    the interpreter crashed at exit.  One reference taken per execution balances the one lost
    (the list only grows by one pointer per instance).
    """
    _PINNED.append(namespace)


def _contiguous(vrs):
    """``(first, last + 1)`` when the value references follow one another, else None."""
    return (vrs[0], vrs[-1] + 1) if vrs and vrs == list(range(vrs[0], vrs[-1] + 1)) else None


def _gather(vrs):
    """``values -> tuple of values[vr] for vr in vrs`` (a slice when contiguous)."""
    rng = _contiguous(vrs)
    if rng is not None:
        return lambda values: tuple(values[rng[0]:rng[1]])
    if len(vrs) == 1:
        return lambda values: (values[vrs[0]],)
    return itemgetter(*vrs) if vrs else (lambda values: ())


class FastSlave(Fmi2Slave):
    """Base of the controller FMUs: the variables of ``interface`` (a
    :class:`quadfmi_laws.interfaces.Interface`) in flat storage, its rules checked at the end
    of initialization, its step computed in ``doStep``; units, InitialUnknowns."""

    interface = None
    author = "quadfmi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._v = []          # values by value reference
        self._kind = []       # "r", "i", "b" by value reference
        self._valid_requests = set()  # value-reference lists already checked, see _invalid
        self._units = {}
        self._outputs = []
        self._inputs = set()
        self._in_vrs = self._out_vrs = None
        self._in_rng = self._out_real = None
        for var in self.interface.variables:
            self._declare(var)
        self._batches()
        by_causality = {c: [vr for vr, v in enumerate(self.interface.variables) if v.causality == c]
                        for c in ("input", "parameter", "output")}
        self._parameter_names = [self.interface.variables[vr].name for vr in by_causality["parameter"]]
        self._u = _gather(by_causality["input"])              # slot order = value-reference order
        self._p = _gather(by_causality["parameter"])
        self._y = by_causality["output"]
        self._y_range = _contiguous(self._y)
        self._in_real = _gather(self._in_vrs)
        self._parameters = None

    # -- declaration -------------------------------------------------------------------------
    def _declare(self, var):
        """Register one variable of the interface table; its value reference is its position."""
        cls, kind = _CLASS[var.type]
        vr = len(self._v)
        self._v.append(var.start if var.start is not None else (False if var.type == "Boolean" else 0.0))
        self._kind.append(kind)
        values = self._v
        causality = Fmi2Causality[var.causality]
        fmi_var = cls(var.name, causality=causality, variability=Fmi2Variability[var.variability],
                      initial=Fmi2Initial[var.initial] if var.initial else None,
                      description=var.description,
                      getter=lambda: values[vr], setter=lambda x: values.__setitem__(vr, x))
        self.register_variable(fmi_var, nested=False)
        assert fmi_var.value_reference == vr
        if var.unit:
            self._units[var.name] = var.unit
        if causality == Fmi2Causality.output:
            self._outputs.append(vr)
        elif causality == Fmi2Causality.input:
            self._inputs.add(vr)

    # -- fast access (value references are list indices) -------------------------------------
    def _batches(self):
        """Value references of all Real inputs / Real outputs, and their ranges when contiguous."""
        kind = self._kind
        ins = [i for i, k in enumerate(kind) if k == "r" and i in self._inputs]
        outs = [i for i in self._outputs if kind[i] == "r"]
        self._in_vrs, self._in_rng = ins, _contiguous(ins)
        self._out_vrs, self._out_real = outs, _gather(outs)

    def _invalid(self, vrs, kind, setting):
        """The message for a bad value-reference list, or None (the general path).

        Lists found valid are remembered (per type, direction and initialization phase), so a
        master that sets the same subset of inputs every step pays the check once.
        """
        key = (tuple(vrs), kind, setting, self._initialized)
        if key in self._valid_requests:
            return None
        bad = self._check_request(vrs, kind, setting)
        if bad is None:
            self._valid_requests.add(key)
        return bad

    def _check_request(self, vrs, kind, setting):
        n = len(self._kind)
        for i in vrs:
            if not 0 <= i < n:
                return f"unknown value reference {i}"
            if self._kind[i] != kind:
                return f"{self.vars[i].name} (value reference {i}) is not of the requested type"
            if setting:
                c = self.vars[i].causality
                if (c == Fmi2Causality.parameter and self._initialized
                        and self.vars[i].variability != Fmi2Variability.tunable):
                    return f"parameter {self.vars[i].name} is fixed after initialization"
                if c not in (Fmi2Causality.input, Fmi2Causality.parameter):
                    return f"{self.vars[i].name} is an output and cannot be set"
        return None

    def _bad_call(self, what):
        # logged as an error; the status shim returns fmi2Error for it (never raise: see above)
        self.log(f"{self.instance_name}: invalid call: {what}", Fmi2Status.error)

    def _get(self, vrs, kind, conv):
        bad = self._invalid(vrs, kind, False)
        if bad:
            self._bad_call(bad)
            return [conv(0)] * len(vrs)
        v = self._v
        return [conv(v[i]) for i in vrs]

    def _set(self, vrs, values, kind, conv):
        bad = self._invalid(vrs, kind, True)
        if bad:
            self._bad_call(bad)
            return
        v = self._v
        for i, x in zip(vrs, values):
            before, v[i] = v[i], conv(x)
            if self._initialized and self.vars[i].causality == Fmi2Causality.parameter:
                self._tune(i, before)

    def _tune(self, vr, before):
        """A tunable parameter set after initialization: prepared again when the parameters pass
        the rules, else logged and set back to ``before``."""
        errors = self.configure()
        if errors:
            name, value = self.vars[vr].name, self._v[vr]
            self._v[vr] = before
            self.configure()
            self._bad_call(f"{name} = {value!r} refused, it keeps {before!r}: " + "; ".join(errors))

    def get_real(self, vrs):
        # fast path: the master's one batched call for all Real outputs
        if vrs == self._out_vrs:
            return list(self._out_real(self._v))
        return self._get(vrs, "r", float)

    def set_real(self, vrs, values):
        # fast path: the master's one batched call for all Real inputs
        if vrs == self._in_vrs:
            if self._in_rng is not None:
                a, b = self._in_rng
                self._v[a:b] = values
                return
            v = self._v
            for vr, x in zip(vrs, values):
                v[vr] = float(x)
            return
        self._set(vrs, values, "r", float)

    def get_integer(self, vrs):
        return self._get(vrs, "i", int)

    def set_integer(self, vrs, values):
        self._set(vrs, values, "i", int)

    def get_boolean(self, vrs):
        return self._get(vrs, "b", bool)

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "b", bool)

    # -- initialization and stepping ------------------------------------------------------------
    _failed = False
    _initialized = False
    _t_start = 0.0

    def configure(self) -> list:
        """Read and check the parameters; return the error messages (empty when valid)."""
        parameters = self._p(self._v)
        errors = check_parameters(self.interface.rules, dict(zip(self._parameter_names, parameters)))
        self._parameters = None if errors else self.interface.prepare(parameters)
        return errors

    def update(self, t: float) -> None:
        """Compute the outputs from the inputs at time ``t`` (the interface's step)."""
        v = self._v
        y = self.interface.step(t, self._u(v), self._parameters)
        if self._y_range is not None:
            v[self._y_range[0]:self._y_range[1]] = y
            return
        for vr, value in zip(self._y, y):
            v[vr] = value

    def fail(self, errors):
        """Log every message as an fmi2Error naming the parameter; the instance will not step."""
        self._failed = True
        for msg in errors:
            self.log(f"{self.instance_name}: invalid parameter: {msg}", Fmi2Status.error)

    def _bad_input(self, t, exc=None):
        if exc is None:
            v = self._v
            what = "non-finite input(s) " + ", ".join(
                f"{self.vars[i].name} = {v[i]}" for i in self._in_vrs if not v[i] - v[i] == 0.0)
        else:
            what = f"the control law failed: {exc!r}"
        self.log(f"{self.instance_name}: invalid input: {what} at t = {t}", Fmi2Status.error)
        return False

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t_start = start_time

    def exit_initialization_mode(self):
        self._failed = False
        self._initialized = True
        errors = self.configure()
        if errors:
            self.fail(errors)
            return
        if not self._inputs_finite():
            self._failed = True
            self._bad_input(self._t_start)
            return
        try:
            self.update(self._t_start)
        except Exception as exc:          # never raise into pythonfmu (see the module docstring)
            self._failed = True
            self._bad_input(self._t_start, exc)

    def _inputs_finite(self):
        x = sum(self._in_real(self._v))
        return x - x == 0.0               # False for nan and ±inf

    def do_step(self, current_time, step_size):
        if self._failed:
            self.log(f"{self.instance_name}: not stepping: invalid parameter or input at "
                     "initialization", Fmi2Status.error)
            return False
        if not self._inputs_finite():
            return self._bad_input(current_time)
        try:
            self.update(current_time)
        except Exception as exc:
            return self._bad_input(current_time, exc)
        return True

    # -- model description ---------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        used = sorted(set(self._units.values()))
        if used:
            ud = Element("UnitDefinitions")
            for name in used:
                unit = SubElement(ud, "Unit", name=name)
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
            children = list(root)
            pos = [i for i, c in enumerate(children) if c.tag == "CoSimulation"][0] + 1
            root.insert(pos, ud)
        for sv in root.find("ModelVariables"):
            unit = self._units.get(sv.get("name"))
            if unit:
                sv.find("Real").set("unit", unit)
        structure = root.find("ModelStructure")
        if self._outputs:
            init = SubElement(structure, "InitialUnknowns")
            for vr in self._outputs:
                SubElement(init, "Unknown", index=str(vr + 1))
        return root
