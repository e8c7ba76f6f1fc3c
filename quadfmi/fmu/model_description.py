"""The one writer of the project's FMI 2.0 and 3.0 ``modelDescription.xml`` files.

Every FMU's two descriptions are written here from one table, a :class:`ModelInfo` and its
:class:`ModelVariable` rows: the plant's (``fmu_src/generate_model_description.py``, committed
as ``fmu_src/modelDescription.xml`` and ``modelDescription3.xml``), the controllers'
(:mod:`quadfmi.fmu.codegen`) and the radio's (:mod:`quadfmi.fmu.radio`, through codegen).
FMI 2.0 refers to a variable by its index (its position in the table, from 1), FMI 3.0 by its
value reference; both list the same variables, units and model structure.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

#: FMI 3.0's element of each FMI 2.0 type
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
#: the order of the attributes of an FMI 2.0 ``ScalarVariable`` and of its type element
#: (``<Real start=... unit=.../>``), unless a model gives its own (:class:`ModelInfo`)
SCALAR_VARIABLE_ORDER = ("name", "valueReference", "description", "causality", "variability", "initial")
TYPE_ELEMENT_ORDER = ("start", "unit", "derivative")
#: the order of the attributes of an FMI 3.0 variable element
FMI3_VARIABLE_ORDER = SCALAR_VARIABLE_ORDER + ("unit", "start", "derivative")


@dataclass(frozen=True)
class ModelVariable:
    """One variable of a model description.

    ``type`` is the FMI 2.0 type (``Real``, ``Integer``, ``Boolean``); ``derivative`` the name of
    the state whose derivative it is. ``dependencies`` (of an output or a derivative) and
    ``initial_dependencies`` (of an initial unknown) are names of variables; ``None`` leaves the
    attribute out (it depends on everything), ``()`` writes it empty (on nothing).
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    initial: str | None = None
    description: str | None = None
    unit: str | None = None
    start: float | int | bool | None = None
    derivative: str | None = None
    dependencies: tuple[str, ...] | None = None
    initial_unknown: bool = False
    initial_dependencies: tuple[str, ...] | None = None


@dataclass(frozen=True)
class ModelInfo:
    """What a model description says besides its variables.

    ``description_xml`` is the model's ``description`` attribute as written, quotes included
    (:func:`xml.sax.saxutils.quoteattr` of the text, or the text as the committed files have it).
    ``fmi2_interfaces`` / ``fmi3_interfaces``: the interface elements (``ModelExchange``,
    ``CoSimulation``), each with its attributes after ``modelIdentifier``, in order.
    ``units``: the ``UnitDefinitions``, name -> SI base-unit exponents, in order.
    """

    name: str
    guid: str
    description_xml: str
    comment: str
    variables: tuple[ModelVariable, ...]
    units: dict
    log_categories: tuple[tuple[str, str], ...]
    fmi2_interfaces: tuple[tuple[str, dict], ...]
    fmi3_interfaces: tuple[tuple[str, dict], ...]
    time_value_reference: int
    time_unit: str | None = None
    author: str | None = None
    default_experiment: dict | None = None
    scalar_variable_order: tuple[str, ...] = SCALAR_VARIABLE_ORDER
    type_element_order: tuple[str, ...] = TYPE_ELEMENT_ORDER


def _start(v: ModelVariable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))
    return repr(float(v.start))


def _attributes(v: ModelVariable, ref: dict) -> dict[str, str]:
    """The attributes a variable has, by name, written (``ref``: a variable's index or value
    reference by name, for ``derivative``)."""
    out = {"name": f'"{v.name}"', "valueReference": f'"{v.value_reference}"'}
    if v.description:
        out["description"] = quoteattr(v.description)
    out["causality"], out["variability"] = f'"{v.causality}"', f'"{v.variability}"'
    if v.initial:
        out["initial"] = f'"{v.initial}"'
    if v.unit:
        out["unit"] = f'"{v.unit}"'
    if v.start is not None:
        out["start"] = f'"{_start(v)}"'
    if v.derivative is not None:
        out["derivative"] = f'"{ref[v.derivative]}"'
    return out


def _joined(attributes: dict[str, str], order: tuple[str, ...]) -> str:
    """`` name="..." ...`` of the attributes present, in ``order``."""
    return "".join(f" {k}={attributes[k]}" for k in order if k in attributes)


def _dependencies(names, ref: dict) -> str:
    """`` dependencies="..."`` (the references sorted), or nothing for ``None``."""
    if names is None:
        return ""
    return ' dependencies="' + " ".join(str(i) for i in sorted({ref[n] for n in names})) + '"'


def _head(model: ModelInfo, version: str, token: str, naming: str, interfaces) -> list[str]:
    """From the XML declaration to the interface elements."""
    author = f' author="{model.author}"' if model.author else ""
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         f"<!-- {model.comment} -->",
         f'<fmiModelDescription fmiVersion="{version}" modelName="{model.name}" {token}="{model.guid}"',
         f"  description={model.description_xml}{author}",
         f'  generationTool="quadfmi" variableNamingConvention="structured"{naming}>']
    for element, attributes in interfaces:
        rest = " ".join(f'{k}="{v}"' for k, v in attributes.items())
        L.append(f'  <{element} modelIdentifier="{model.name}" {rest}/>')
    return L


def _units_and_categories(model: ModelInfo) -> list[str]:
    """``UnitDefinitions``, ``LogCategories`` and ``DefaultExperiment``, the same in both versions."""
    L = ["  <UnitDefinitions>"]
    for name, exponents in model.units.items():
        base = " ".join(f'{k}="{e}"' for k, e in exponents.items())
        L.append(f'    <Unit name="{name}"><BaseUnit {base}/></Unit>')
    L += ["  </UnitDefinitions>", "  <LogCategories>"]
    L += [f'    <Category name="{name}" description="{text}"/>' for name, text in model.log_categories]
    L.append("  </LogCategories>")
    if model.default_experiment is not None:
        attributes = " ".join(f'{k}="{v}"' for k, v in model.default_experiment.items())
        L.append(f"  <DefaultExperiment {attributes}/>")
    return L


def fmi2_model_description(model: ModelInfo) -> str:
    """The FMI 2.0 ``modelDescription.xml`` text of ``model``."""
    index = {v.name: k + 1 for k, v in enumerate(model.variables)}
    L = _head(model, "2.0", "guid", ' numberOfEventIndicators="0"', model.fmi2_interfaces)
    L += _units_and_categories(model)
    L.append("  <ModelVariables>")
    for k, v in enumerate(model.variables):
        attributes = _attributes(v, index)
        L += [f"    <!-- index {k + 1} -->",
              f"    <ScalarVariable{_joined(attributes, model.scalar_variable_order)}>",
              f"      <{v.type}{_joined(attributes, model.type_element_order)}/>",
              "    </ScalarVariable>"]
    L += ["  </ModelVariables>", "  <ModelStructure>"]
    sections = [("Outputs", [(v, v.dependencies) for v in model.variables if v.causality == "output"]),
                ("Derivatives", [(v, v.dependencies) for v in model.variables if v.derivative is not None]),
                ("InitialUnknowns", [(v, v.initial_dependencies) for v in model.variables if v.initial_unknown])]
    for section, unknowns in sections:
        if section == "Derivatives" and not unknowns:
            continue
        L.append(f"    <{section}>")
        L += [f'      <Unknown index="{index[v.name]}"{_dependencies(deps, index)}/>' for v, deps in unknowns]
        L.append(f"    </{section}>")
    L += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(L)


def fmi3_model_description(model: ModelInfo) -> str:
    """The FMI 3.0 ``modelDescription.xml`` text of ``model`` (with the independent ``time``)."""
    vr = {v.name: v.value_reference for v in model.variables}
    L = _head(model, "3.0", "instantiationToken", "", model.fmi3_interfaces)
    L += _units_and_categories(model)
    time_unit = f' unit="{model.time_unit}"' if model.time_unit else ""
    L += ["  <ModelVariables>",
          f'    <Float64 name="time" valueReference="{model.time_value_reference}" description="simulation time" '
          f'causality="independent" variability="continuous"{time_unit}/>']
    L += [f"    <{FMI3_TYPES[v.type]}{_joined(_attributes(v, vr), FMI3_VARIABLE_ORDER)}/>" for v in model.variables]
    L += ["  </ModelVariables>", "  <ModelStructure>"]
    L += [f'    <Output valueReference="{v.value_reference}"{_dependencies(v.dependencies, vr)}/>'
          for v in model.variables if v.causality == "output"]
    L += [f'    <ContinuousStateDerivative valueReference="{v.value_reference}"{_dependencies(v.dependencies, vr)}/>'
          for v in model.variables if v.derivative is not None]
    L += [f'    <InitialUnknown valueReference="{v.value_reference}"{_dependencies(v.initial_dependencies, vr)}/>'
          for v in model.variables if v.initial_unknown]
    L += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(L)
