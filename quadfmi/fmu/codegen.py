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
  the GUID as its instantiationToken (the same binary serves both versions);

both from :func:`model_info` by the writer of every FMU's descriptions,
:mod:`quadfmi.fmu.model_description`.

All five are build outputs (never committed).  CasADi is needed here only, not by the laws.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

from quadfmi.fmu.model_description import ModelInfo, ModelVariable, fmi2_model_description, fmi3_model_description
from quadfmi.fmu.native_build import time_value_reference
from quadfmi.laws.interfaces import CONTROLLERS, UNITS, Interface

if TYPE_CHECKING:   # CasADi is imported where a law is traced, not at import
    import casadi

CAUSALITY = {"parameter": "Parameter", "input": "Input", "output": "Output"}


def interface_of(model: str) -> Interface:
    """The interface table of ``model``; ValueError naming the known models otherwise."""
    try:
        return CONTROLLERS[model]
    except KeyError:
        raise ValueError(f"unknown controller model {model!r}; known: {', '.join(CONTROLLERS)}") from None


def _slotted(tree) -> bool:
    """A law's own value object with ``__slots__`` (``PathParameters``, ``Jet``)."""
    return hasattr(type(tree), "__slots__") and type(tree).__module__.startswith("quadfmi.")


def _leaves(tree, out: list) -> list:
    """The leaves (numbers, symbols) of nested tuples, lists and slotted objects, in order."""
    if isinstance(tree, (tuple, list)):
        for item in tree:
            _leaves(item, out)
    elif _slotted(tree):
        for name in type(tree).__slots__:
            _leaves(getattr(tree, name), out)
    else:
        out.append(tree)
    return out


def _rebuilt(tree, leaves):
    """``tree`` with its leaves taken in order from the iterator ``leaves`` (types kept)."""
    if isinstance(tree, tuple) and hasattr(tree, "_fields"):
        return type(tree)._make(_rebuilt(item, leaves) for item in tree)
    if isinstance(tree, (tuple, list)):
        return type(tree)(_rebuilt(item, leaves) for item in tree)
    if _slotted(tree):
        copy = object.__new__(type(tree))
        for name in type(tree).__slots__:
            setattr(copy, name, _rebuilt(getattr(tree, name), leaves))
        return copy
    return next(leaves)


class _Branches:
    """Records the symbolic :func:`quadfmi.laws.backend.branch` calls of one traced function.

    Each side is traced as a function of its own over the traced function's inputs
    (``symbols``) and the branch's other arguments (symbols of their own: ``x``; number
    arguments stay constants), the two joined by ``casadi.Function.if_else`` (an ``if`` in the
    generated C), and the branch returns fresh symbols standing for its results;
    :func:`_function` then wires the pieces together in MX.  An argument that is an input is
    read by the side from the input itself: only the computed ones travel through ``x``.
    """

    def __init__(self, name: str, symbols: list, names: list):
        self.name, self.symbols, self.names, self.records = name, symbols, names, []
        self._inputs = {symbols[k].nz[j].element_hash() for k in range(len(symbols))
                        for j in range(symbols[k].nnz())}

    def __call__(self, cond, then, otherwise, args):
        import casadi as ca

        leaves = _leaves(args, [])

        def computed(v):
            return isinstance(v, ca.SX) and not (v.is_symbolic() and v.element_hash() in self._inputs)

        symbolic = [v for v in leaves if computed(v)]
        x = ca.SX.sym("x", len(symbolic))
        it = iter(range(len(symbolic)))
        inner = _rebuilt(args, iter([x[next(it)] if computed(v) else v for v in leaves]))
        name = f"{self.name}_if{len(self.records)}"
        results = {}

        def side(label, law):
            def build():
                results[label] = law(*inner)
                return _leaves(results[label], [])
            return _function(f"{name}_{label}", self.symbols + [x], self.names + ["x"], build)

        yes, no = side("then", then), side("else", otherwise)
        n_out = yes.size1_out(0)
        if no.size1_out(0) != n_out:
            raise ValueError(f"{name}: the two sides of a branch return {n_out} and "
                             f"{no.size1_out(0)} values")
        out = ca.SX.sym(f"{name}_y", n_out)
        self.records.append((ca.SX(cond), ca.vertcat(*symbolic), ca.Function.if_else(name, yes, no), out))
        return _rebuilt(results["then"], iter(out[k] for k in range(n_out)))


def _function(name: str, symbols: list, names: list, build) -> "casadi.Function":
    """A CasADi Function of ``symbols`` (SX) whose outputs ``build()`` traces (a flat list).

    Without a symbolic branch in the law: one SX Function.  With branches: an MX Function that
    calls, per branch in order, an SX Function for its condition and arguments and then the
    branch, and last an SX Function for the outputs.  Each piece computes what depends on the
    latest branch's results; what a later piece needs and could be computed earlier is computed
    earlier and handed on (``casadi.extract_parametric``), so nothing is computed twice.
    """
    import casadi as ca
    import numpy as np

    from quadfmi.laws.backend import deferred_branches

    with deferred_branches(_Branches(name, symbols, names)) as branches:
        y = ca.vertcat(*(ca.SX(v) for v in build()))
    records = branches.records
    if not records:
        return ca.Function(name, symbols, [y], names, ["y"])
    # stage k (k = 0..n) knows the inputs and the results of branches 0..k-1; walking back from
    # the outputs, each stage's needs are split into what the stage before can compute
    stages = []
    need = [y]
    for k in range(len(records), 0, -1):
        earlier = ca.vertcat(*symbols, *(r[3] for r in records[:k - 1]))
        rest, carried, values = ca.extract_parametric(ca.vertcat(*need), earlier)
        sizes = [0] + list(np.cumsum([x.numel() for x in need]))
        stages.append((ca.vertsplit(rest, [int(n) for n in sizes]), ca.vertcat(*carried)))
        need = [records[k - 1][0], records[k - 1][1], ca.vertcat(*values)]
    stages.append((need, ca.SX(0, 1)))
    stages.reverse()
    mx = [ca.MX.sym(n, s.sparsity()) for n, s in zip(names, symbols)]
    known, values, carried = list(symbols), list(mx), ca.MX(0, 1)
    for k, (outputs, carried_in) in enumerate(stages):
        # separate outputs (condition, arguments, handed on): the generated C passes each by
        # pointer, no copy
        out = ca.Function(f"{name}_{k}", known + [carried_in], outputs).call(values + [carried])
        if k == len(records):
            return ca.Function(name, mx, out, names, ["y"])
        known.append(records[k][3])
        values.append(records[k][2](out[0], *mx, out[1]))
        carried = out[2]


def sx_parts(function) -> list:
    """The SX Functions a traced law is made of (itself when it is one)."""
    if function.is_a("SXFunction"):
        return [function]
    return [f for f in function.find_functions() if f.is_a("SXFunction")]


def _variant_fixings(variants) -> list[dict]:
    """Per leaf law (the product of the variant axes, the last axis fastest) its fixed parameters."""
    fixings = [{}]
    for variant in variants:
        fixings = [{**f, **variant.fixed(code)} for f in fixings for code in variant.codes]
    return fixings


def trace_laws(interface: Interface) -> list:
    """The interface's step traced to CasADi Functions ``(t, u, p) -> (y)``: one, or one per
    combination of the codes of its :class:`~quadfmi.laws.interfaces.Variant` axes (the last
    axis fastest), with that combination's parameters fixed."""
    import casadi as ca

    n_u, names = len(interface.of("input")), [v.name for v in interface.of("parameter")]
    t, u, p = ca.SX.sym("t"), ca.SX.sym("u", n_u), ca.SX.sym("p", len(names))

    def traced(label, fixed):
        q = [fixed.get(name, p[k]) for k, name in enumerate(names)]
        return _function(f"law_step{label}", [t, u, p], ["t", "u", "p"], lambda: interface.step(
            t, tuple(u[k] for k in range(n_u)), interface.prepare(tuple(q))))

    if not interface.variants:
        return [traced("", {})]
    labels = [""]
    for variant in interface.variants:
        labels = [f"{label}_{variant.name}{code}" for label in labels for code in variant.codes]
    return [traced(label, fixed) for label, fixed in zip(labels, _variant_fixings(interface.variants))]


def _variant_index(interface: Interface, p):
    """The leaf law's index in :func:`trace_laws` order from the parameters ``p`` (SX)."""
    from quadfmi.laws.backend import select

    values = dict(zip((v.name for v in interface.of("parameter")), (p[k] for k in range(p.numel()))))
    index, stride = 0.0, 1
    for variant in reversed(interface.variants):
        code, position = variant.code(values), float(len(variant.codes) - 1)
        for j, c in reversed(list(enumerate(variant.codes[:-1]))):
            position = select(code == c, float(j), position)
        index, stride = index + stride * position, stride * len(variant.codes)
    return index


def trace(interface: Interface):
    """``(law_step, law_check)`` as CasADi Functions traced from the interface's step and rules.

    With variants, ``law_step`` is a run-time switch (casadi's ``conditional``) over
    :func:`trace_laws` by :func:`_variant_index`, so generated code runs only the selected law.
    """
    import casadi as ca

    laws = trace_laws(interface)
    names = [v.name for v in interface.of("parameter")]
    p = ca.SX.sym("p", len(names))
    if len(laws) == 1:
        step = laws[0]
    else:
        index = ca.Function("law_variant", [p], [ca.SX(_variant_index(interface, p))])
        switch = ca.Function.conditional("law_step_variants", laws[:-1], laws[-1])
        t, u, q = ca.MX.sym("t"), ca.MX.sym("u", len(interface.of("input"))), ca.MX.sym("p", len(names))
        step = ca.Function("law_step", [t, u, q], [switch(index(q), t, u, q)], ["t", "u", "p"], ["y"])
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


def c_string(text: str) -> str:
    """``text`` as a C string literal."""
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
         f"constexpr const char* kModelIdentifier = {c_string(interface.model)};",
         f"constexpr const char* kGuid = {c_string(guid(interface))};",
         f"constexpr int kNumInputs = {len(interface.of('input'))};",
         f"constexpr int kNumParameters = {len(parameters)};",
         f"constexpr int kNumOutputs = {len(interface.of('output'))};",
         f"constexpr int kNumRules = {len(interface.rules)};",
         f"constexpr int kNumVariables = {len(interface.variables)};", "",
         "constexpr quadfmi::ControllerVariable kVariables[] = {"]
    for vr, (v, s) in enumerate(zip(interface.variables, _slots(interface))):
        L.append(f"    {{{vr}, {c_string(v.name)}, quadfmi::VarType::{v.type}, "
                 f"quadfmi::Causality::{CAUSALITY[v.causality]}, {s}, {_c_double(v.start)}, "
                 f"{'true' if v.variability == 'tunable' else 'false'}}},")
    L += ["};", "", "constexpr quadfmi::ParameterRule kRules[] = {"]
    for rule in interface.rules:
        args = ", ".join(str(slot[a]) for a in rule.args)
        L.append(f"    {{{c_string(rule.format)}, {len(rule.args)}, {{{args}}}}},")
    L += ["};", "", "}  // namespace generated", ""]
    return "\n".join(L)


#: the native FMUs' interface elements (the same binary serves FMI 2.0 and 3.0)
_FMI2_INTERFACES = (("CoSimulation", {
    "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0", "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false"}),)
_FMI3_INTERFACES = (("CoSimulation", {
    "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
    "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false", "hasEventMode": "false"}),)
_LOG_CATEGORIES = (("logStatusError", "errors: bad input, bad parameters, calls out of order"),
                   ("logStatusDiscard", "discarded steps"), ("logStatusWarning", "warnings"))


def model_info(interface: Interface, feedthrough: bool = True) -> ModelInfo:
    """The interface as the table of :mod:`quadfmi.fmu.model_description`: its variables in
    value-reference order, the units it uses (sorted), its outputs listing no ``dependencies``
    (they may depend on every input), or empty ones with ``feedthrough=False``; the initial
    unknowns (the outputs) keep depending on every input."""
    variables = tuple(
        ModelVariable(v.name, vr, v.type, v.causality, v.variability, initial=v.initial, description=v.description,
                      unit=v.unit, start=v.start, dependencies=None if feedthrough or v.causality != "output" else (),
                      initial_unknown=v.causality == "output")
        for vr, v in enumerate(interface.variables))
    return ModelInfo(
        name=interface.model, guid=guid(interface), description_xml=quoteattr(interface.description),
        comment="generated by quadfmi.fmu.codegen from quadfmi/laws/interfaces.py: a build output",
        variables=variables, units={name: UNITS[name] for name in sorted({v.unit for v in interface.variables if v.unit})},
        log_categories=_LOG_CATEGORIES, fmi2_interfaces=_FMI2_INTERFACES, fmi3_interfaces=_FMI3_INTERFACES,
        time_value_reference=time_value_reference(), author="quadfmi")


def model_description(interface: Interface, feedthrough: bool = True) -> str:
    """``modelDescription.xml`` (FMI 2.0 Co-Simulation) of the native controller FMU (or of the
    radio, :mod:`quadfmi.fmu.radio`): :func:`model_info` written by
    :func:`~quadfmi.fmu.model_description.fmi2_model_description`.

    ``feedthrough=False`` declares that no output depends on an input within a step (empty
    ``dependencies``); the initial unknowns keep depending on every input.
    """
    return fmi2_model_description(model_info(interface, feedthrough))


def model_description_fmi3(interface: Interface, feedthrough: bool = True) -> str:
    """``modelDescription3.xml`` (FMI 3.0 Co-Simulation) of the native controller FMU: the same
    table as :func:`model_description` in FMI 3.0's form (typed elements, references by value
    reference; Integer variables are ``Int32``)."""
    return fmi3_model_description(model_info(interface, feedthrough))


def write_generated(path: Path, text: str) -> None:
    """Write ``text`` through a temporary file renamed over ``path`` (never half-written)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    _replace_if_changed(tmp, path)


def _replace_if_changed(staged: Path, path: Path) -> None:
    """Rename ``staged`` over ``path``, or drop it when ``path`` holds the same bytes already: an
    unchanged file keeps its time stamp, so the build tool does not compile it again (the FMI 3.0
    FMUs regenerate the sources the FMI 2.0 ones were just compiled from)."""
    if path.is_file() and path.read_bytes() == staged.read_bytes():
        staged.unlink()
    else:
        os.replace(staged, path)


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
            _replace_if_changed(stage / f"{model}_law.{suffix}", out_dir / f"{model}_law.{suffix}")
    finally:
        for leftover in stage.iterdir():
            leftover.unlink()
        stage.rmdir()
    files = source_paths(model, out_dir)
    write_generated(files["table_hpp"], table_header(interface))
    write_generated(files["model_description"], model_description(interface))
    write_generated(files["model_description_fmi3"], model_description_fmi3(interface))
    return files


def source_paths(model: str, out_dir) -> dict[str, Path]:
    """Where :func:`generate_controller_sources` writes ``model``'s sources in ``out_dir``, by the
    keys it returns them under."""
    out_dir = Path(out_dir)
    return {"law_c": out_dir / f"{model}_law.c", "law_h": out_dir / f"{model}_law.h",
            "table_hpp": out_dir / f"{model}_table.hpp",
            "model_description": out_dir / "modelDescription.xml",
            "model_description_fmi3": out_dir / "modelDescription3.xml"}
