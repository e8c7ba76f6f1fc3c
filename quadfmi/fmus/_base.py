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
  setting an output or (after initialization) a parameter, is logged as ``"invalid call: ..."``
  and ignored.  The status shim (``fmi2_status_shim.c``) in front of pythonfmu's library sees
  these messages and returns ``fmi2Error`` for them.

Bundled into each FMU's resources as ``quadfmi_fmubase.py``.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

# unit name -> SI base-unit exponents
UNITS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m/s4": {"m": 1, "s": -4},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
    "s/m": {"m": -1, "s": 1},
    "1/s2": {"s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
}


class FastSlave(Fmi2Slave):
    """Base of the controller FMUs: flat variable storage, units, InitialUnknowns."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._v = []          # values by value reference
        self._kind = []       # "r", "i", "b" by value reference
        self._valid_requests = set()  # value-reference lists already checked, see _invalid
        self._units = {}
        self._outputs = []
        self._inputs = set()
        self._in_vrs = self._out_vrs = None
        self._in_rng = self._out_rng = None

    # -- declaration -------------------------------------------------------------------------
    def _add(self, cls, kind, name, start, causality, variability, initial=None, unit=None,
             description=None):
        vr = len(self._v)
        self._v.append(start)
        self._kind.append(kind)
        values = self._v
        var = cls(name, causality=causality, variability=variability, initial=initial,
                  description=description,
                  getter=lambda: values[vr], setter=lambda x: values.__setitem__(vr, x))
        self.register_variable(var, nested=False)
        assert var.value_reference == vr
        if unit:
            self._units[name] = unit
        if causality == Fmi2Causality.output:
            self._outputs.append(vr)
        elif causality == Fmi2Causality.input:
            self._inputs.add(vr)
        self._batches()
        return vr

    def real_parameter(self, name, start, unit=None, description=None):
        return self._add(Real, "r", name, float(start), Fmi2Causality.parameter,
                         Fmi2Variability.fixed, Fmi2Initial.exact, unit, description)

    def integer_parameter(self, name, start, description=None):
        return self._add(Integer, "i", name, int(start), Fmi2Causality.parameter,
                         Fmi2Variability.fixed, Fmi2Initial.exact, None, description)

    def boolean_parameter(self, name, start, description=None):
        return self._add(Boolean, "b", name, bool(start), Fmi2Causality.parameter,
                         Fmi2Variability.fixed, Fmi2Initial.exact, None, description)

    def real_input(self, name, start=0.0, unit=None, description=None):
        return self._add(Real, "r", name, float(start), Fmi2Causality.input,
                         Fmi2Variability.continuous, None, unit, description)

    def real_output(self, name, unit=None, description=None):
        return self._add(Real, "r", name, 0.0, Fmi2Causality.output,
                         Fmi2Variability.continuous, None, unit, description)

    def boolean_output(self, name, description=None):
        return self._add(Boolean, "b", name, False, Fmi2Causality.output,
                         Fmi2Variability.discrete, None, None, description)

    # -- fast access (value references are list indices) -------------------------------------
    def _batches(self):
        """Value references of all Real inputs / Real outputs, and their ranges when contiguous."""
        kind = self._kind
        ins = [i for i, k in enumerate(kind) if k == "r" and i in self._inputs]
        outs = [i for i in self._outputs if kind[i] == "r"]
        def rng(vrs):
            return (vrs[0], vrs[-1] + 1) if vrs and vrs == list(range(vrs[0], vrs[-1] + 1)) else None
        self._in_vrs, self._in_rng = ins, rng(ins)
        self._out_vrs, self._out_rng = outs, rng(outs)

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
                if c == Fmi2Causality.parameter and self._initialized:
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
            v[i] = conv(x)

    def get_real(self, vrs):
        # fast path: the master's one batched call for all Real outputs
        if vrs == self._out_vrs and self._out_rng is not None:
            a, b = self._out_rng
            return self._v[a:b]
        return self._get(vrs, "r", float)

    def set_real(self, vrs, values):
        # fast path: the master's one batched call for all Real inputs
        if vrs == self._in_vrs and self._in_rng is not None:
            a, b = self._in_rng
            self._v[a:b] = values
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
        return []

    def update(self, t: float) -> None:
        """Compute the outputs from the inputs at time ``t``."""
        raise NotImplementedError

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
        rng = self._in_rng
        if rng is None:
            return True
        x = sum(self._v[rng[0]:rng[1]])
        return x - x == 0.0               # False for nan and ±inf

    def do_step(self, current_time, step_size):
        if self._failed:
            self.log(f"{self.instance_name}: not stepping: invalid parameter or input at "
                     "initialization", Fmi2Status.error)
            return False
        rng = self._in_rng
        if rng is not None:
            x = sum(self._v[rng[0]:rng[1]])
            if not x - x == 0.0:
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


# -- declarations shared by the tracking controller and the supervisor -------------------------
STATE = (("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
         ("phi", "rad"), ("theta", "rad"), ("psi", "rad"),
         ("p", "rad/s"), ("q", "rad/s"), ("r", "rad/s"))
MODEL = (("m", 1.0, "kg"), ("Jxx", 0.125 / 4, "kg.m2"), ("Jyy", 0.125 / 4, "kg.m2"),
         ("Jzz", 0.25 / 4, "kg.m2"), ("g", 9.81, "m/s2"))

def declare_attitude_gains(slave):
    """``D1_11 ... D1_33``, ``D2_11 ... D2_33`` (paper: 5 I); returns the first value reference."""
    first = len(slave._v)
    for D in ("D1", "D2"):
        for i in range(3):
            for j in range(3):
                slave.real_parameter(f"{D}_{i + 1}{j + 1}", 5.0 if i == j else 0.0,
                                     "1/s2" if D == "D1" else "1/s",
                                     f"attitude gain {D} (eq. 11), row {i + 1}, column {j + 1}")
    return first


def declare_model(slave):
    first = len(slave._v)
    for name, start, unit in MODEL:
        slave.real_parameter(name, start, unit)
    return first
