#!/usr/bin/env python3
"""Generate ``modelDescription.xml`` (FMI 2.0), ``modelDescription3.xml`` (FMI 3.0) and
``quad_variables.hpp`` of QuadPlant from one table.

All three outputs are committed beside this script; a test checks that running it again changes
nothing. The two descriptions are written by the project's one writer of them,
:mod:`quadfmi.fmu.model_description` (the controllers' and the radio's too).  Run ``python fmu_src/generate_model_description.py`` after editing the table.

Dependencies are derived from the equations (3)-(5): each unknown lists the symbols it may
depend on; for ``Outputs`` and ``Derivatives`` only inputs and states are kept, for
``InitialUnknowns`` states are replaced by their initial-value parameters (``x`` -> ``x0``).
The derivative and acceleration entries list the union over both input modes (``Ub, M``
mode and rotor mode) and over a full inertia matrix.
"""

from __future__ import annotations

import sys
import uuid
from pathlib import Path

HERE = Path(__file__).resolve().parent
try:
    from quadfmi.fmu.model_description import ModelInfo, ModelVariable, fmi2_model_description, fmi3_model_description
except ImportError:  # run from a checkout where quadfmi is not installed
    sys.path.insert(0, str(HERE.parent))
    from quadfmi.fmu.model_description import ModelInfo, ModelVariable, fmi2_model_description, fmi3_model_description

STATES = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
STATE_UNITS = ["m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s"]
DER_UNITS = ["m/s", "m/s", "m/s", "m/s2", "m/s2", "m/s2", "rad/s", "rad/s", "rad/s",
             "rad/s2", "rad/s2", "rad/s2"]
STATE_DESCR = [
    "north position", "east position", "down position (NED: z < 0 is above ground)",
    "north velocity", "east velocity", "down velocity",
    "roll angle", "pitch angle (must stay in (-pi/2, pi/2))", "yaw angle",
    "body roll rate", "body pitch rate", "body yaw rate",
]

WRENCH = ["Ub", "Mx", "My", "Mz"]
ROTORS = ["Omega1_sq", "Omega2_sq", "Omega3_sq", "Omega4_sq"]
INPUT_SYMBOLS = set(WRENCH + ROTORS)

# (name, vr, unit, start, description)
PARAMETERS = [
    ("m", 30, "kg", 1.0, "mass (> 0)"),
    ("Jxx", 31, "kg.m2", 0.125 / 4, "inertia J(1,1)"),
    ("Jyy", 32, "kg.m2", 0.125 / 4, "inertia J(2,2)"),
    ("Jzz", 33, "kg.m2", 0.250 / 4, "inertia J(3,3)"),
    ("Jxy", 34, "kg.m2", 0.0, "inertia J(1,2) = J(2,1) (the matrix entry; J must be positive definite)"),
    ("Jxz", 35, "kg.m2", 0.0, "inertia J(1,3) = J(3,1)"),
    ("Jyz", 36, "kg.m2", 0.0, "inertia J(2,3) = J(3,2)"),
    ("g", 37, "m/s2", 9.81, "gravitational acceleration (along +z, NED)"),
] + [
    (s + "0", 40 + i, STATE_UNITS[i], 0.0, "initial value of " + s) for i, s in enumerate(STATES)
] + [
    ("max_substep", 52, "s", 1e-3, "largest RK4 substep inside fmi2DoStep (> 0)"),
    ("l", 53, "m", 0.2, "rotor arm length (rotor mode)"),
    ("b", 54, "N.s2", 3.13e-5, "rotor thrust factor, f_i = b Omega_i^2 (rotor mode)"),
    ("d", 55, "N.m.s2", 7.5e-7, "rotor drag factor (rotor mode)"),
]
ROTOR_MODE_VR = 80
TIME_VR = 999999  # FMI 3.0's independent variable, served by the layer (kTimeValueReference)

UNITS = {  # name -> SI base-unit exponents
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "rad2/s2": {"rad": 2, "s": -2}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "s": {"s": 1}, "N.s2": {"kg": 1, "m": 1}, "N.m.s2": {"kg": 1, "m": 2},
}

J_PARAMS = {"Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz"}
THRUST = {"Ub", "m", "b", "rotor_mode"} | set(ROTORS)
TORQUE = {"Mx", "My", "Mz", "l", "b", "d", "rotor_mode"} | set(ROTORS) | J_PARAMS
# what each derivative may depend on (eq. 3 with F from eq. 4/5)
DER_DEPS = {
    "x": {"vx"}, "y": {"vy"}, "z": {"vz"},
    "vx": {"phi", "theta", "psi"} | THRUST,
    "vy": {"phi", "theta", "psi"} | THRUST,
    "vz": {"phi", "theta", "g"} | THRUST,
    "phi": {"phi", "theta", "p", "q", "r"},
    "theta": {"phi", "q", "r"},
    "psi": {"phi", "theta", "q", "r"},
    "p": {"p", "q", "r"} | TORQUE,
    "q": {"p", "q", "r"} | TORQUE,
    "r": {"p", "q", "r"} | TORQUE,
}


def _variables():
    """List of dicts in ModelVariables order (index = position + 1)."""
    out = []
    for i, s in enumerate(STATES):
        out.append(dict(name=s, vr=i, type="Real", causality="output", variability="continuous",
                        initial="calculated", unit=STATE_UNITS[i], descr=STATE_DESCR[i], kind="state"))
    for j, (a, axis) in enumerate(zip(["ax", "ay", "az"], ["north", "east", "down"])):
        out.append(dict(name=a, vr=12 + j, type="Real", causality="output", variability="continuous",
                        initial="calculated", unit="m/s2", descr=f"{axis} acceleration (inertial)",
                        kind="accel", deps=DER_DEPS[STATES[3 + j]]))
    for j, (u, unit, descr) in enumerate(zip(
            WRENCH, ["N", "N.m", "N.m", "N.m"],
            ["total thrust, along -z_b", "body torque about x_b", "body torque about y_b",
             "body torque about z_b"])):
        out.append(dict(name=u, vr=20 + j, type="Real", causality="input", variability="continuous",
                        start=0.0, unit=unit, descr=descr + " (used when rotor_mode = false)", kind="input"))
    for j, u in enumerate(ROTORS):
        out.append(dict(name=u, vr=24 + j, type="Real", causality="input", variability="continuous",
                        start=0.0, unit="rad2/s2", descr=f"squared speed of rotor {j + 1} (used when rotor_mode = true)",
                        kind="input"))
    for i, s in enumerate(STATES):
        out.append(dict(name=f"der({s})", vr=60 + i, type="Real", causality="local", variability="continuous",
                        initial="calculated", unit=DER_UNITS[i], descr=f"time derivative of {s}",
                        kind="derivative", state=s, deps=DER_DEPS[s]))
    for name, vr, unit, start, descr in PARAMETERS:
        out.append(dict(name=name, vr=vr, type="Real", causality="parameter", variability="fixed",
                        initial="exact", start=start, unit=unit, descr=descr, kind="parameter"))
    out.append(dict(name="rotor_mode", vr=ROTOR_MODE_VR, type="Boolean", causality="parameter",
                    variability="fixed", initial="exact", start=False,
                    descr="true: inputs Omega1_sq..Omega4_sq through H of eq. (5); false: inputs Ub, Mx, My, Mz",
                    kind="parameter"))
    return out


def _dependencies(symbols, initial: bool) -> tuple[str, ...]:
    """The variables the unknown depends on: of ``symbols``, the states (their initial-value
    parameters for an initial unknown: ``x`` -> ``x0``) and inputs, and for an initial unknown
    the parameters too."""
    out = set()
    for s in symbols:
        if s in STATES:
            out.add(s + "0" if initial else s)
        elif s in INPUT_SYMBOLS or initial:
            out.add(s)
    return tuple(sorted(out))


def _guid(vars_) -> str:
    """The GUID (FMI 2.0) and instantiationToken (FMI 3.0): the same binary serves both."""
    table = repr([(v["name"], v["vr"], v["type"], v["causality"], v.get("start"), v.get("unit")) for v in vars_])
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "quadfmi/QuadPlant/" + table)) + "}"


DESCRIPTION = ("Rigid-body quadrotor of Arogeti and Ailon, eq. (3)-(5); NED frame, z down; "
               "Ub > 0 pushes along -z_b")
_COMMON2 = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
            "canNotUseMemoryManagementFunctions": "true", "providesDirectionalDerivative": "false"}
_COMMON3 = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false"}


def _model_variable(v) -> ModelVariable:
    """A row of the table as the writer's variable."""
    unknown = v["kind"] in ("state", "accel", "derivative")
    deps = {v["name"]} if v["kind"] == "state" else v.get("deps", ())
    return ModelVariable(v["name"], v["vr"], v["type"], v["causality"], v["variability"], initial=v.get("initial"),
                         description=v["descr"], unit=v.get("unit"), start=v.get("start"), derivative=v.get("state"),
                         dependencies=_dependencies(deps, False) if unknown else None, initial_unknown=unknown,
                         initial_dependencies=_dependencies(deps, True) if unknown else None)


def model_info() -> ModelInfo:
    """The table as :mod:`quadfmi.fmu.model_description` writes it (both FMI versions)."""
    vars_ = _variables()
    return ModelInfo(
        name="QuadPlant", guid=_guid(vars_), description_xml=f'"{DESCRIPTION}"',  # its ">" unescaped, as ever
        comment="generated by fmu_src/generate_model_description.py: edit the table there, not this file",
        variables=tuple(_model_variable(v) for v in vars_), units=UNITS,
        log_categories=(("logStatusError", "errors: bad input, bad parameters, calls out of order"),
                        ("logStatusDiscard", "discarded steps (pitch singularity)"),
                        ("logStatusWarning", "warnings")),
        fmi2_interfaces=(("ModelExchange", {"completedIntegratorStepNotNeeded": "true", **_COMMON2}),
                         ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
                                           "maxOutputDerivativeOrder": "0", **_COMMON2})),
        fmi3_interfaces=(("ModelExchange", {"needsCompletedIntegratorStep": "false", **_COMMON3}),
                         ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true",
                                           "maxOutputDerivativeOrder": "0", "hasEventMode": "false", **_COMMON3})),
        time_value_reference=TIME_VR, time_unit="s",
        default_experiment={"startTime": "0.0", "stopTime": "10.0", "stepSize": "0.001"},
        # the plant's FMI 2.0 variables were first written with the description last and the unit first
        scalar_variable_order=("name", "valueReference", "causality", "variability", "initial", "description"),
        type_element_order=("unit", "start", "derivative"))


def model_description() -> tuple[str, str]:
    """Return (modelDescription.xml text, GUID)."""
    model = model_info()
    return fmi2_model_description(model), model.guid


def model_description_fmi3() -> str:
    """The FMI 3.0 ``modelDescription.xml`` from the same table (references by value reference)."""
    return fmi3_model_description(model_info())


def header(guid: str) -> str:
    vars_ = _variables()
    L = ["// generated by fmu_src/generate_model_description.py from the same table as",
         "// modelDescription.xml: edit the table there, not this file.",
         "#pragma once", "", '#include "fmi_model.hpp"', "", "namespace quadplant {", "",
         f'constexpr const char* kGuid = "{guid}";', ""]
    L.append("// value references of the Real variables")
    for v in vars_:
        if v["type"] == "Real":
            cname = v["name"].replace("der(", "der_").replace(")", "")
            L.append(f"constexpr unsigned kVr_{cname} = {v['vr']};")
    L.append("// value reference of the Boolean parameter")
    L.append(f"constexpr unsigned kVr_rotor_mode = {ROTOR_MODE_VR};")
    L += ["", "// first value references of the contiguous blocks",
          "constexpr unsigned kVrStates = 0;       // x .. r (12)",
          "constexpr unsigned kVrAccel = 12;       // ax, ay, az",
          "constexpr unsigned kVrWrench = 20;      // Ub, Mx, My, Mz",
          "constexpr unsigned kVrRotors = 24;      // Omega1_sq .. Omega4_sq",
          "constexpr unsigned kVrInitial = 40;     // x0 .. r0 (12)",
          "constexpr unsigned kVrDerivatives = 60; // der(x) .. der(r) (12)",
          "", "struct RealParameterInfo { unsigned vr; const char* name; double start; };",
          "constexpr RealParameterInfo kRealParameters[] = {"]
    for name, vr, unit, start, descr in PARAMETERS:
        L.append(f'    {{{vr}, "{name}", {start!r}}},')
    L += ["};", "constexpr bool kRotorModeStart = false;", "",
          "// the variable behind a value reference, for the FMI layer's checks (fmi_model.hpp)",
          "inline bool variable_info(unsigned vr, quadfmi::VariableInfo* info) {",
          "    using quadfmi::Causality;",
          "    using quadfmi::VarType;",
          "    switch (vr) {"]
    for v in vars_:
        causality = v["causality"].capitalize()
        L.append(f'    case {v["vr"]}: *info = {{"{v["name"]}", VarType::{v["type"]}, Causality::{causality}}}; return true;')
    L += ["    default: return false;", "    }", "}", "", "}  // namespace quadplant", ""]
    return "\n".join(L)


def main() -> None:
    xml, guid = model_description()
    (HERE / "modelDescription.xml").write_text(xml)
    (HERE / "modelDescription3.xml").write_text(model_description_fmi3())
    (HERE / "quad_variables.hpp").write_text(header(guid))


if __name__ == "__main__":
    main()
