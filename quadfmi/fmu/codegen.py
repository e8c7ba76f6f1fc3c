"""Generate the C sources of a native controller FMU from its Python law and interface table.

:func:`generate_controller_sources` writes, for one model of :data:`quadfmi.laws.interfaces.CONTROLLERS`
(``FormationReference``, ``TrackingController``, ``CollisionSupervisor``):

* ``<Model>_law.c``, ``<Model>_law.h``: the law traced with CasADi ``SX`` (through
  :mod:`quadfmi.laws.backend`) and written by ``casadi.CodeGenerator``; needs only libm.  Two
  functions, in CasADi's calling convention (``law_step(arg, res, iw, w, mem)``,
  ``law_step_work(...)``, ...):

  - ``law_step: (t[1], u[nu], p[np]) -> (y[ny])``, the interface's ``step(t, u, prepare(p))``: the outputs from the
    inputs held at ``t`` (sampled data, what the pythonfmu adapter's ``update(t)`` computes);
  - ``law_check: (p[np]) -> (flags[nrules])``, flag ``k`` nonzero when rule ``k`` is violated;

  ``u``, ``p``, ``y`` in value-reference order, Integer and Boolean values as doubles (the
  Boolean output ``active`` as 0.0 / 1.0);
* ``<Model>_table.hpp``: the structs of ``fmu_src/controller_table.hpp`` filled in, in namespace
  ``generated``: the variables in value-reference order, the rules, identifier and GUID;
* ``modelDescription.xml``: FMI 2.0 Co-Simulation, the same variables and ModelStructure as the
  pythonfmu FMU, the same GUID as the table;
* ``modelDescription3.xml``: FMI 3.0 Co-Simulation from the same table (:func:`model_description_fmi3`),
  the GUID as its instantiationToken (the same binary serves both versions).

All five are build outputs (never committed).  CasADi is needed here only, not by the laws.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from xml.sax.saxutils import quoteattr

from quadfmi.fmu.native_build import time_value_reference
from quadfmi.laws.interfaces import CONTROLLERS, UNITS, Interface

_CAUSALITY = {"parameter": "Parameter", "input": "Input", "output": "Output"}


def interface_of(model: str) -> Interface:
    """The interface table of ``model``; ValueError naming the known models otherwise."""
    try:
        return CONTROLLERS[model]
    except KeyError:
        raise ValueError(f"unknown controller model {model!r}; known: {', '.join(CONTROLLERS)}") from None


def trace_laws(interface: Interface) -> list:
    """The interface's step traced to CasADi ``SX`` Functions ``(t, u, p) -> (y)``: one, or one
    per code of its selecting parameter (``interface.variants``) with that code fixed."""
    import casadi as ca

    n_u, names = len(interface.of("input")), [v.name for v in interface.of("parameter")]
    t, u, p = ca.SX.sym("t"), ca.SX.sym("u", n_u), ca.SX.sym("p", len(names))

    def traced(name, fixed=None):
        q = [p[k] for k in range(len(names))]
        if fixed is not None:
            q[names.index(interface.variants[0])] = fixed
        y = interface.step(t, tuple(u[k] for k in range(n_u)), interface.prepare(tuple(q)))
        return ca.Function(name, [t, u, p], [ca.vertcat(*(ca.SX(v) for v in y))], ["t", "u", "p"], ["y"])

    if not interface.variants:
        return [traced("law_step")]
    name, codes = interface.variants
    assert list(codes) == list(range(len(codes))), "variant codes must be 0, 1, ..."
    return [traced(f"law_step_{name}{code}", code) for code in codes]


def trace(interface: Interface):
    """``(law_step, law_check)`` as CasADi Functions traced from the interface's step and rules.

    With variants, ``law_step`` is a run-time switch (casadi's ``conditional``: the law of code k
    for code k, the last code's for any other) over :func:`trace_laws`, so generated code runs
    only the selected law.
    """
    import casadi as ca

    laws = trace_laws(interface)
    names = [v.name for v in interface.of("parameter")]
    if len(laws) == 1:
        step = laws[0]
    else:
        switch = ca.Function.conditional(f"law_step_{interface.variants[0]}", laws[:-1], laws[-1])
        t, u, p = ca.MX.sym("t"), ca.MX.sym("u", len(interface.of("input"))), ca.MX.sym("p", len(names))
        step = ca.Function("law_step", [t, u, p], [switch(p[names.index(interface.variants[0])], t, u, p)],
                           ["t", "u", "p"], ["y"])
    p = ca.SX.sym("p", len(names))
    values = dict(zip(names, (p[k] for k in range(len(names)))))
    flags = [ca.SX(rule.violated(values)) for rule in interface.rules]
    check = ca.Function("law_check", [p], [ca.vertcat(*flags)], ["p"], ["flags"])
    return step, check


def guid(interface: Interface) -> str:
    """Deterministic GUID from the variable table and the rules (as the plant's)."""
    table = repr([tuple(v) for v in interface.variables] + [(r.format, r.args) for r in interface.rules])
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"quadfmi/{interface.model}/" + table)) + "}"


def _slots(interface: Interface) -> list[int]:
    """The slot of each variable (value-reference order) in u, p or y."""
    count = {"input": 0, "parameter": 0, "output": 0}
    out = []
    for v in interface.variables:
        out.append(count[v.causality])
        count[v.causality] += 1
    return out


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(value) -> str:
    return repr(float(0.0 if value is None else value))


def table_header(interface: Interface) -> str:
    """``<Model>_table.hpp``: the structs of ``controller_table.hpp`` filled in."""
    parameters = [v.name for v in interface.of("parameter")]
    slot = {name: k for k, name in enumerate(parameters)}
    L = [f"// generated by quadfmi.fmu.codegen from quadfmi/laws/interfaces.py ({interface.model}): "
         "a build output, do not edit",
         "#pragma once", "", '#include "controller_table.hpp"', "", "namespace generated {", "",
         f"constexpr const char* kModelIdentifier = {_c_string(interface.model)};",
         f"constexpr const char* kGuid = {_c_string(guid(interface))};",
         f"constexpr int kNumInputs = {len(interface.of('input'))};",
         f"constexpr int kNumParameters = {len(parameters)};",
         f"constexpr int kNumOutputs = {len(interface.of('output'))};",
         f"constexpr int kNumRules = {len(interface.rules)};",
         f"constexpr int kNumVariables = {len(interface.variables)};", "",
         "constexpr quadfmi::ControllerVariable kVariables[] = {"]
    for vr, (v, s) in enumerate(zip(interface.variables, _slots(interface))):
        L.append(f"    {{{vr}, {_c_string(v.name)}, quadfmi::VarType::{v.type}, "
                 f"quadfmi::Causality::{_CAUSALITY[v.causality]}, {s}, {_c_double(v.start)}}},")
    L += ["};", "", "constexpr quadfmi::ParameterRule kRules[] = {"]
    for rule in interface.rules:
        args = ", ".join(str(slot[a]) for a in rule.args)
        L.append(f"    {{{_c_string(rule.format)}, {len(rule.args)}, {{{args}}}}},")
    L += ["};", "", "}  // namespace generated", ""]
    return "\n".join(L)


def _xml_start(v) -> str:
    if v.start is None:
        return ""
    if v.type == "Boolean":
        return ' start="true"' if v.start else ' start="false"'
    if v.type == "Integer":
        return f' start="{int(v.start)}"'
    return f' start="{float(v.start)!r}"'


def _units_and_log_categories(interface: Interface) -> list[str]:
    """The ``UnitDefinitions`` (the units the interface uses) and ``LogCategories`` elements,
    the same in both FMI versions."""
    L = ["  <UnitDefinitions>"]
    for name in sorted({v.unit for v in interface.variables if v.unit}):
        attrs = " ".join(f'{k}="{e}"' for k, e in UNITS[name].items())
        L.append(f'    <Unit name="{name}"><BaseUnit {attrs}/></Unit>')
    return L + ["  </UnitDefinitions>",
                "  <LogCategories>",
                '    <Category name="logStatusError" description="errors: bad input, bad parameters, calls out of order"/>',
                '    <Category name="logStatusDiscard" description="discarded steps"/>',
                '    <Category name="logStatusWarning" description="warnings"/>',
                "  </LogCategories>"]


def _variable_attributes(vr: int, v) -> tuple[str, str]:
    """A variable's common attributes (name ... initial) and its unit attribute, both versions."""
    attrs = f'name="{v.name}" valueReference="{vr}"'
    if v.description:
        attrs += f" description={quoteattr(v.description)}"
    attrs += f' causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    return attrs, f' unit="{v.unit}"' if v.unit else ""


def model_description(interface: Interface) -> str:
    """``modelDescription.xml`` (FMI 2.0 Co-Simulation) of the native controller FMU."""
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         "<!-- generated by quadfmi.fmu.codegen from quadfmi/laws/interfaces.py: a build output -->",
         f'<fmiModelDescription fmiVersion="2.0" modelName="{interface.model}" guid="{guid(interface)}"',
         f"  description={quoteattr(interface.description)} author=\"quadfmi\"",
         '  generationTool="quadfmi" variableNamingConvention="structured" numberOfEventIndicators="0">',
         f'  <CoSimulation modelIdentifier="{interface.model}" needsExecutionTool="false" '
         'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
         'maxOutputDerivativeOrder="0" canBeInstantiatedOnlyOncePerProcess="false" '
         'canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" '
         'canSerializeFMUstate="true" providesDirectionalDerivative="false"/>',
         ]
    L += _units_and_log_categories(interface)
    L.append("  <ModelVariables>")
    for vr, v in enumerate(interface.variables):
        attrs, unit = _variable_attributes(vr, v)
        L += [f"    <!-- index {vr + 1} -->",
              f"    <ScalarVariable {attrs}>",
              f"      <{v.type}{_xml_start(v)}{unit}/>",
              "    </ScalarVariable>"]
    outputs = [vr + 1 for vr, v in enumerate(interface.variables) if v.causality == "output"]
    L += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    L += [f'      <Unknown index="{i}"/>' for i in outputs]
    L += ["    </Outputs>", "    <InitialUnknowns>"]
    L += [f'      <Unknown index="{i}"/>' for i in outputs]
    L += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(L)


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def model_description_fmi3(interface: Interface) -> str:
    """``modelDescription3.xml`` (FMI 3.0 Co-Simulation) of the native controller FMU.

    The variables, units and ModelStructure of :func:`model_description` in FMI 3.0's form
    (typed elements, references by value reference); Integer variables are ``Int32``. As in the
    FMI 2.0 description the outputs list no ``dependencies`` (they may depend on every input).
    """
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         "<!-- generated by quadfmi.fmu.codegen from quadfmi/laws/interfaces.py: a build output -->",
         f'<fmiModelDescription fmiVersion="3.0" modelName="{interface.model}" '
         f'instantiationToken="{guid(interface)}"',
         f"  description={quoteattr(interface.description)} author=\"quadfmi\"",
         '  generationTool="quadfmi" variableNamingConvention="structured">',
         f'  <CoSimulation modelIdentifier="{interface.model}" needsExecutionTool="false" '
         'canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" '
         'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" '
         'canSerializeFMUState="true" providesDirectionalDerivatives="false" hasEventMode="false"/>',
         ]
    L += _units_and_log_categories(interface)
    L += ["  <ModelVariables>",
          f'    <Float64 name="time" valueReference="{time_value_reference()}" description="simulation time" '
          'causality="independent" variability="continuous"/>']
    for vr, v in enumerate(interface.variables):
        attrs, unit = _variable_attributes(vr, v)
        L.append(f"    <{_FMI3_TYPE[v.type]} {attrs}{unit}{_xml_start(v)}/>")
    outputs = [vr for vr, v in enumerate(interface.variables) if v.causality == "output"]
    L += ["  </ModelVariables>", "  <ModelStructure>"]
    L += [f'    <Output valueReference="{vr}"/>' for vr in outputs]
    L += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in outputs]
    L += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(L)


def _write(path: Path, text: str) -> None:
    """Write ``text`` through a temporary file renamed over ``path`` (never half-written)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def generate_controller_sources(model: str, out_dir) -> dict[str, Path]:
    """Write the generated sources of one controller into ``out_dir`` (created if missing).

    Parameters
    ----------
    model : str
        ``"FormationReference"``, ``"TrackingController"`` or ``"CollisionSupervisor"``.
    out_dir : path-like
        Destination folder.

    Returns
    -------
    dict
        ``{"law_c": <Model>_law.c, "law_h": <Model>_law.h, "table_hpp": <Model>_table.hpp,
        "model_description": modelDescription.xml, "model_description_fmi3":
        modelDescription3.xml}``, absolute paths.
    """
    import casadi as ca

    interface = interface_of(model)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    step, check = trace(interface)
    stage = out_dir / f".{model}.{os.getpid()}.casadi"
    stage.mkdir(exist_ok=True)
    try:
        generator = ca.CodeGenerator(f"{model}_law.c", {"with_header": True})
        generator.add(step)
        generator.add(check)
        generator.generate(str(stage) + os.sep)
        for suffix in ("c", "h"):
            os.replace(stage / f"{model}_law.{suffix}", out_dir / f"{model}_law.{suffix}")
    finally:
        for leftover in stage.iterdir():
            leftover.unlink()
        stage.rmdir()
    _write(out_dir / f"{model}_table.hpp", table_header(interface))
    _write(out_dir / "modelDescription.xml", model_description(interface))
    _write(out_dir / "modelDescription3.xml", model_description_fmi3(interface))
    return {"law_c": out_dir / f"{model}_law.c", "law_h": out_dir / f"{model}_law.h",
            "table_hpp": out_dir / f"{model}_table.hpp",
            "model_description": out_dir / "modelDescription.xml",
            "model_description_fmi3": out_dir / "modelDescription3.xml"}
