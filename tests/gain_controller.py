"""A small controller model, written by hand in the form quadfmi.fmu.codegen generates, for the
tests of the shared FMI layer and of the native controller build that must not depend on the
laws: ``GainController``.

Variables (value reference = index): inputs ``u0, u1``; parameters ``k`` (Real, > 0), ``n``
(Integer, >= 1), ``enabled`` (Boolean); outputs ``y0 = k u0 + t``, ``y1 = n sqrt(u1) / k``
(NaN for u1 < 0: a law that fails) and ``active = enabled and u0 > 0`` (Boolean). Rules:
``k > 0``, ``n >= 1``.

``write_gain_controller(out_dir) -> dict[str, Path]`` writes ``GainController_law.c/.h``
(CasADi's C of ``law_step`` and ``law_check``), ``GainController_table.hpp`` and
``modelDescription.xml``.

``GAIN_CONTROLLER`` is the same model as an entry of the controllers' table
(:class:`quadfmi.laws.interfaces.Interface`: its variables, rules and law), from which
``VARIABLES`` and ``RULES`` of the hand-written sources are read; the test that adds a controller
through the table alone (``tests/test_add_controller.py``) builds it from there.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path

from quadfmi.laws.backend import both, select, sqrt
from quadfmi.laws.interfaces import (Interface, boolean_output, boolean_parameter, integer_parameter, real_input,
                                     real_output, real_parameter)
from quadfmi.laws.params import Rule, positive

MODEL = "GainController"


def gain_step(t, u, p):
    """The law, traceable (:mod:`quadfmi.laws.backend`): ``y0 = k u0 + t``, ``y1 = n sqrt(u1) / k``,
    ``active = enabled and u0 > 0``."""
    k, n, enabled = p
    return k * u[0] + t, n * sqrt(u[1]) / k, select(both(enabled, u[0] > 0), 1.0, 0.0)


GAIN_CONTROLLER = Interface(
    MODEL, "A test controller: y0 = k u0 + t, y1 = n sqrt(u1) / k, active = enabled and u0 > 0",
    (real_input("u0"), real_input("u1"), real_parameter("k", 2.0), integer_parameter("n", 1),
     boolean_parameter("enabled", True), real_output("y0"), real_output("y1"), boolean_output("active")),
    (positive("k"), Rule("n = %.17g must be >= 1", ("n",), lambda p: p["n"] < 1)),
    tuple, gain_step)
# (name, type, causality, slot, start) of the hand-written table
VARIABLES = [(v.name, v.type, v.causality.capitalize(), [w.name for w in GAIN_CONTROLLER.of(v.causality)].index(v.name),
              float(v.start or 0.0)) for v in GAIN_CONTROLLER.variables]
RULES = [(rule.format, [[v.name for v in GAIN_CONTROLLER.of("parameter")].index(a) for a in rule.args])
         for rule in GAIN_CONTROLLER.rules]
GUID = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "quadfmi/tests/" + repr(VARIABLES))) + "}"


def law(t, u0, u1, k, n, enabled):
    """The outputs in Python, for the tests."""
    return (k * u0 + t, n * math.sqrt(u1) / k, 1.0 if enabled and u0 > 0 else 0.0)


def _generate_law(out_dir: Path) -> None:
    import casadi as ca

    t, u, p = ca.SX.sym("t", 1), ca.SX.sym("u", 2), ca.SX.sym("p", 3)
    y = ca.vertcat(p[0] * u[0] + t, p[1] * ca.sqrt(u[1]) / p[0], ca.if_else(u[0] > 0, p[2], 0))
    step = ca.Function("law_step", [t, u, p], [y])
    check = ca.Function("law_check", [p], [ca.vertcat(p[0] <= 0, p[1] < 1)])
    gen = ca.CodeGenerator(f"{MODEL}_law.c", {"with_header": True})
    gen.add(step)
    gen.add(check)
    gen.generate(str(out_dir) + "/")


def _table() -> str:
    counts = {c: sum(1 for v in VARIABLES if v[2] == c) for c in ("Input", "Parameter", "Output")}
    rows = "\n".join(
        f'    {{{i}, "{name}", quadfmi::VarType::{typ}, quadfmi::Causality::{caus}, {slot}, {start!r}}},'
        for i, (name, typ, caus, slot, start) in enumerate(VARIABLES))
    rules = "\n".join(f'    {{"{fmt}", {len(args)}, {{{", ".join(map(str, args))}}}}},' for fmt, args in RULES)
    return f"""// hand-written like a generated table (tests/gain_controller.py)
#pragma once
#include "controller_table.hpp"

namespace generated {{
constexpr const char* kModelIdentifier = "{MODEL}";
constexpr const char* kGuid = "{GUID}";
constexpr int kNumInputs = {counts["Input"]};
constexpr int kNumParameters = {counts["Parameter"]};
constexpr int kNumOutputs = {counts["Output"]};
constexpr int kNumRules = {len(RULES)};
constexpr int kNumVariables = {len(VARIABLES)};
constexpr quadfmi::ControllerVariable kVariables[] = {{
{rows}
}};
constexpr quadfmi::ParameterRule kRules[] = {{
{rules}
}};
}}  // namespace generated
"""


def _model_description() -> str:
    vars_xml = []
    outputs = []
    for i, (name, typ, caus, slot, start) in enumerate(VARIABLES):
        causality = caus.lower()
        variability = {"Parameter": "fixed", "Input": "continuous"}.get(
            caus, "discrete" if typ == "Boolean" else "continuous")
        attrs = f'name="{name}" valueReference="{i}" causality="{causality}" variability="{variability}"'
        if causality == "parameter":
            attrs += ' initial="exact"'
        elif causality == "output":
            attrs += ' initial="calculated"'
            outputs.append(i + 1)
        value = {"Real": repr(start), "Integer": str(int(start)),
                 "Boolean": "true" if start else "false"}[typ]
        inner = "" if causality == "output" else f' start="{value}"'
        vars_xml.append(f'    <ScalarVariable {attrs}><{typ}{inner}/></ScalarVariable>')
    unknowns = "\n".join(f'      <Unknown index="{k}"/>' for k in outputs)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{MODEL}" guid="{GUID}" generationTool="quadfmi tests"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{MODEL}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" needsExecutionTool="false"/>
  <LogCategories>
    <Category name="logStatusError"/>
    <Category name="logStatusDiscard"/>
    <Category name="logStatusWarning"/>
  </LogCategories>
  <ModelVariables>
{chr(10).join(vars_xml)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
    <InitialUnknowns>
{unknowns}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def write_gain_controller(out_dir: Path | str) -> dict[str, Path]:
    """Write the generated-style sources of GainController into ``out_dir``; return them by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _generate_law(out)
    (out / f"{MODEL}_table.hpp").write_text(_table())
    (out / "modelDescription.xml").write_text(_model_description())
    names = [f"{MODEL}_law.c", f"{MODEL}_law.h", f"{MODEL}_table.hpp", "modelDescription.xml"]
    return {name: out / name for name in names}
