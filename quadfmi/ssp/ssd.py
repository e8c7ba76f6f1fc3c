"""The SSD and SSV files of an ``.ssp`` archive, read by a reader of our own.

:func:`read_ssd` reads what the master runs of ``SystemStructure.ssd`` and the ``.ssv``
parameter files it binds: the components (name, FMU source, type, connectors), their
parameter bindings and sets, the connections. It gives what fmpy's ``fmpy.ssp.ssd.read_ssd``
gives of such a system, under the same attribute names (``ssd.system.elements``,
``component.parameterBindings``, ``binding.parameterValues``, ``parameter_set.parameters``,
``connection.startElement``, ...; ``tests/test_setup.py`` compares the two on the project's
archives), and validates each file against the SSP 1.0 schemas fmpy ships, as fmpy does.
Unlike fmpy 0.3.32 it opens the archive once (fmpy reopens it and reloads the schema for every
parameter binding: 384 times, seconds, at 48 quads) and refuses what the master would otherwise
ignore: nested systems, signal dictionaries, parameter bindings of the system itself, parameter
mappings, binding prefixes and connection transformations. Every error is an
:class:`~quadfmi.errors.SSPError` on one line naming the archive, the member file, and the
element (with its line) at fault.
"""

from __future__ import annotations

import os
import threading
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from quadfmi.errors import SSPError

SSD_NAME = "SystemStructure.ssd"
NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
_SSD, _SSV = (f"{{{NAMESPACES[p]}}}" for p in ("ssd", "ssv"))
#: The value elements of an SSV parameter, in the order fmpy looks for them.
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
_VALUE_TAGS = {_SSV + kind: kind for kind in VALUE_TYPES}
_PARAMETER = _SSV + "Parameter"
#: What zipfile and zlib raise for a damaged entry (bad CRC, bad deflate stream, cut short).
DAMAGED_ENTRY = (zipfile.BadZipFile, zlib.error, EOFError)
#: How an ``.ssv`` value of each type must read (SSP 1.0's xs:double, xs:int, xs:boolean).
_VALUE_CHECKS = {"Real": float, "Integer": int,
                 "Boolean": lambda text: {"true": True, "false": False, "1": True, "0": False}[text.strip()]}
_VALUE_WORDS = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false"}


@dataclass
class Parameter:
    name: str
    type: str | None = None           # one of VALUE_TYPES
    value: str | None = None          # the text of its value attribute
    unit: str | None = None


@dataclass
class ParameterSet:
    name: str | None
    parameters: list = field(default_factory=list)


@dataclass
class ParameterBinding:
    source: str | None                # the .ssv member, None for inline values
    type: str | None = None
    parameterValues: list = field(default_factory=list)     # ParameterSet, as fmpy names it


@dataclass
class Connector:
    name: str
    kind: str


@dataclass
class Component:
    name: str
    source: str
    type: str | None = None
    connectors: list = field(default_factory=list)
    parameterBindings: list = field(default_factory=list)


@dataclass
class Connection:
    startElement: str | None
    startConnector: str
    endElement: str | None
    endConnector: str


@dataclass
class System:
    name: str
    description: str | None = None
    elements: list = field(default_factory=list)
    connections: list = field(default_factory=list)


@dataclass
class SystemStructureDescription:
    name: str
    version: str | None
    system: System
    root: object = field(repr=False, compare=False, default=None)    # the SSD's XML root element


def read_ssd(ssp: Path, zf: zipfile.ZipFile) -> SystemStructureDescription:
    """The flat system of the archive ``ssp`` (open as ``zf``): its SSD and every ``.ssv`` it
    binds, each read once and schema-validated; :class:`SSPError` for anything unreadable or
    unsupported."""
    root = _validated(ssp, zf, SSD_NAME, "SystemStructureDescription.xsd")
    system = root.find(f"{_SSD}System")
    where = _Where(ssp, SSD_NAME)
    for tag, what in (("ParameterBindings", "parameter bindings of the system itself (bind them to its components)"),
                      ("SignalDictionaries", "signal dictionaries")):
        if system.find(_SSD + tag) is not None:
            raise where.error(system.find(_SSD + tag), f"{what}: not supported")
    result = System(name=system.get("name"), description=system.get("description"))
    read_sets: dict[str | bytes, ParameterSet] = {}     # by member name and by content
    for element in system.iterfind(f"{_SSD}Elements/*"):
        if element.tag != f"{_SSD}Component":
            raise SSPError(f"{ssp}: element {element.get('name')!r} is not an FMU component "
                           "(only flat systems of FMU components are supported)")
        component = Component(name=element.get("name"), source=element.get("source"), type=element.get("type"),
                              connectors=[Connector(c.get("name"), c.get("kind"))
                                          for c in element.iterfind(f"{_SSD}Connectors/{_SSD}Connector")])
        for binding in element.iterfind(f"{_SSD}ParameterBindings/{_SSD}ParameterBinding"):
            component.parameterBindings.append(_binding(where, zf, component.name, binding, read_sets))
        result.elements.append(component)
    for c in system.iterfind(f"{_SSD}Connections/{_SSD}Connection"):
        # most connections have no child at all: their children looked for only where there are
        # some (a thousand quads' 110,000 connections: 0.17 s of the generator otherwise)
        transformation = next((child for child in c.iterfind("*")
                               if etree.QName(child).localname.endswith("Transformation")), None) if len(c) else None
        if transformation is not None:
            raise where.error(transformation, f"connection {c.get('startElement')}.{c.get('startConnector')} -> "
                                              f"{c.get('endElement')}.{c.get('endConnector')}: "
                                              "transformations are not supported")
        result.connections.append(Connection(c.get("startElement"), c.get("startConnector"),
                                             c.get("endElement"), c.get("endConnector")))
    return SystemStructureDescription(name=root.get("name"), version=root.get("version"), system=result, root=root)


def _binding(where: "_Where", zf: zipfile.ZipFile, component: str, element, read_sets: dict) -> ParameterBinding:
    """One ``ssd:ParameterBinding`` of ``component``: its ``.ssv`` (read once however many
    components bind it, parsed once however many files hold the same bytes; ``read_sets`` keys
    both) or its inline ``ssv:ParameterSet``s."""
    if element.get("prefix"):
        unsupported = f"prefix={element.get('prefix')!r}"
    elif element.get("sourceBase", "SSD") != "SSD":
        unsupported = f"sourceBase={element.get('sourceBase')!r}"
    elif element.find(f"{_SSD}ParameterMapping") is not None:
        unsupported = "a parameter mapping"
    else:
        unsupported = None
    if unsupported:
        raise where.error(element, f"component {component}: a parameter binding with {unsupported}: not supported")
    source = element.get("source")
    binding = ParameterBinding(source=source, type=element.get("type"))
    if source is not None:
        if source not in read_sets:
            if source not in zf.NameToInfo:
                raise where.error(element, f"component {component}: the parameter binding's source "
                                           f"{source!r} is not in the archive")
            data = _member(where.ssp, zf, source)
            # a generated formation's followers bind equal files (half of a thousand quads' 8000):
            # each content is parsed and validated once, its first file named by any error
            if data not in read_sets:
                read_sets[data] = _parameter_set(_Where(where.ssp, source), _validated(
                    where.ssp, zf, source, "SystemStructureParameterValues.xsd", data=data))
            read_sets[source] = read_sets[data]
        binding.parameterValues.append(read_sets[source])
    for inline in element.iterfind(f"{_SSD}ParameterValues/{_SSV}ParameterSet"):
        binding.parameterValues.append(_parameter_set(where, inline))
    return binding


#: Each parameter of an ``ssv:ParameterSet`` followed by its first child, in document order:
#: the schema's choice of one value element comes first in an ``ssv:Parameter``.
_PARAMETERS_AND_VALUES = etree.XPath("ssv:Parameters/ssv:Parameter | ssv:Parameters/ssv:Parameter/*[1]",
                                     namespaces=NAMESPACES)


def _parameter_set(where: "_Where", element) -> ParameterSet:
    """An ``ssv:ParameterSet`` (schema-validated); a value its type cannot read names the parameter.

    One XPath lists the parameters and their values (lxml walks the tree in C): a thousand quads
    bind 4000 distinct ``.ssv`` files of 40 parameters each.
    """
    parameters = []
    for node in _PARAMETERS_AND_VALUES(element):
        tag = node.tag
        if tag == _PARAMETER:
            parameter = Parameter(name=node.get("name"))
            parameters.append(parameter)
        elif tag in _VALUE_TAGS:
            parameter.type = kind = _VALUE_TAGS[tag]
            parameter.value = node.get("value")
            parameter.unit = node.get("unit") if kind == "Real" else None
    return ParameterSet(name=element.get("name"), parameters=parameters)


def _bad_value(element) -> str | None:
    """``"parameter NAME: Real value '1,5' is not a number"`` for the first value of an ``.ssv``
    that its type cannot read, or None."""
    for parameter in element.iter(f"{_SSV}Parameter"):
        for value in parameter:
            kind, text = _VALUE_TAGS.get(value.tag), value.get("value")
            if kind not in _VALUE_CHECKS or text is None:
                continue
            try:
                _VALUE_CHECKS[kind](text)
            except (ValueError, KeyError):
                return f"parameter {parameter.get('name')}: {kind} value {text!r} is not {_VALUE_WORDS[kind]}"
    return None


@dataclass(frozen=True)
class _Where:
    """The archive and member file an element comes from, for errors naming both."""

    ssp: Path
    member: str

    def error(self, element, message: str) -> SSPError:
        return SSPError(f"{self.ssp}: {self.member}: line {element.sourceline}: {message}")


def _member(ssp: Path, zf: zipfile.ZipFile, member: str) -> bytes:
    """The bytes of the archive's ``member`` (:class:`SSPError` if its entry is damaged)."""
    try:
        return zf.read(member)
    except DAMAGED_ENTRY as exc:
        raise SSPError(f"{ssp}: entry {member} is damaged ({exc})") from None


def _validated(ssp: Path, zf: zipfile.ZipFile, member: str, schema_file: str, data: bytes | None = None):
    """The root element of the archive's ``member`` (its bytes ``data`` if read already), parsed
    and checked against ``schema_file`` (a value its type cannot read named by its parameter)."""
    data = _member(ssp, zf, member) if data is None else data
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise SSPError(f"{ssp}: {member}: not well-formed XML: {exc}") from None
    schema = _schema(schema_file)
    with _SCHEMA_LOCK:               # a schema's validate() keeps its error log: one thread at a time
        valid = schema.validate(root)
        errors = [] if valid else list(schema.error_log)
    if errors:
        # a value its type cannot read is named by its parameter, not by the schema's type
        problem = _bad_value(root)
        if problem:
            raise SSPError(f"{ssp}: {member}: {problem}")
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise SSPError(f"{ssp}: {member}: line {errors[0].line}: {_short(errors[0].message)}{more}")
    return root


def _short(message: str) -> str:
    """A schema message with the namespaces written as their prefixes (``ssd:Component``)."""
    for prefix, uri in NAMESPACES.items():
        message = message.replace(f"{{{uri}}}", f"{prefix}:")
    return message


_SCHEMAS: dict = {}
_SCHEMA_LOCK = threading.Lock()


def _schema(schema_file: str):
    """The SSP 1.0 schema ``schema_file`` (fmpy's copy), loaded once per process."""
    with _SCHEMA_LOCK:
        if schema_file not in _SCHEMAS:
            import fmpy.ssp

            folder = os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema")
            _SCHEMAS[schema_file] = etree.XMLSchema(file=os.path.join(folder, schema_file))
        return _SCHEMAS[schema_file]
