"""SSP 1.0 systems: write a formation's sources, pack ``.ssp`` archives.

Sources (committed, readable) live in ``ssp/<formation>/``::

    SystemStructure.ssd                    flat SSP 1.0 system, one component per FMU instance
    resources/<set>/<component>.ssv        one parameter set per component and set

Each component carries one ``ParameterBinding`` per set, pointing to an ``.ssv``
whose ``ParameterSet`` is named after the set and uses the component's local
variable names: the one layout that fmpy, libcosim and ecos all apply (see
``docs/architecture.md``, "The SSP systems", and docs/interop.md). The model parameters of a quad come
from one entry of the formation (:class:`quadfmi.ssp.formations.Formation`), so its
plant, controller and supervisor are written with the same values.

:func:`build_ssp_archives` packs every source folder of ``ssp/`` with the built
FMUs under ``resources/`` into ``build/ssp/<formation>.ssp``.

``python -m quadfmi.ssp`` rewrites the committed sources ``ssp/<formation>/`` from
:data:`quadfmi.ssp.formations.FORMATIONS` (a test fails when they are stale).
"""

from __future__ import annotations

import os
import tempfile
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET
from xml.parsers import expat

from quadfmi.errors import SSPError
from quadfmi.fmu.build_cache import inputs_digest, is_up_to_date, record_build, report_built
from quadfmi.fmu.native_build import add_to_zip
from quadfmi.laws.interfaces import CONTROLLERS
from quadfmi.laws.interfaces import PARTIALS as TRACKING_PARTIALS
from quadfmi.paths import PROJECT_DIR
from quadfmi.ssp.formations import (FORMATIONS, SUPERVISOR_NEIGHBOUR_SLOTS, Formation, ParameterSet, Quad,
                                    barrier_share, latency_steps, watched)
from quadfmi.ssp.ssd import NAMESPACES, SSD_NAME

#: the SSP 1.0 namespaces by prefix (one table: :data:`quadfmi.ssp.ssd.NAMESPACES`)
NS = NAMESPACES
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SOURCE_DIR = PROJECT_DIR / "ssp"
#: What ``quadfmi formation`` writes beside the sources it generated: how, and every file's SHA-256.
FORMATION_MANIFEST = "formation.json"

#: The FMU of each component role: the controllers' of the table (:data:`CONTROLLERS`, in its
#: order: reference, controller, supervisor), then the plant.
ROLE_FMU = {**{c.role: f"{c.model}.fmu" for c in CONTROLLERS.values() if c.role is not None},
            "plant": "QuadPlant.fmu"}
#: the FMU of the radio role, a component per quad of a formation with a radio (:func:`roles`)
RADIO_FMU = "Radio.fmu"

STATE = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
REFERENCE = tuple(f"{d}{axis}_ref" for d in ("", "v", "a", "j", "s") for axis in "xyz")
COMMAND = ("Ub", "Mx", "My", "Mz")
DESIRED_ACCELERATION = tuple(f"ad{order}_{axis}" for order in ("", "_dot", "_ddot") for axis in "xyz")
#: the tracking controller's partials of a_d, wired into its own supervisor (evasive feedforward)
PARTIALS = tuple(name for name, _, _ in TRACKING_PARTIALS)
NEIGHBOUR = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
#: the supervisor's jerk outputs, wired into the neighbour-jerk inputs of whoever watches it
JERK = ("jx", "jy", "jz")
#: the supervisor's a_d rates under the applied command, wired into the nominal-rate inputs
#: (``n<k>_ad_dot_*``, ``n<k>_ad_ddot_*``) of whoever watches it; the value ``a_d`` comes from the
#: controller
APPLIED_RATES = tuple((f"ad_{order}_applied_{axis}", f"ad_{order}_{axis}") for order in ("dot", "ddot") for axis in "xyz")

#: Outputs that no other component reads but that are declared as connectors so that every tool
#: shows them: the plant's acceleration, the desired attitude, the path heading and the
#: supervisor's state.
MONITORED = {
    "reference": ("eta",),
    "controller": ("phi_d", "theta_d", "psi_d"),
    "supervisor": ("active", "distance", "a_cmd_x", "a_cmd_y", "a_cmd_z") + JERK,
    "plant": ("ax", "ay", "az"),
}
BOOLEAN_CONNECTORS = {"active"} | {f"n{slot}_arrived" for slot in range(1, SUPERVISOR_NEIGHBOUR_SLOTS + 1)}


def component_name(quad: str, role: str) -> str:
    return f"{quad}_{role}"


def has_radio(formation: Formation, quad: Quad) -> bool:
    """Whether ``quad`` has a radio component: in a formation with a radio, when it has neighbours."""
    return formation.has_radio and bool(quad.neighbours)


def roles(formation: Formation, quad: Quad) -> dict[str, str]:
    """The component roles of ``quad`` and their FMUs: :data:`ROLE_FMU`, then the radio's
    (:func:`has_radio`)."""
    return {**ROLE_FMU, "radio": RADIO_FMU} if has_radio(formation, quad) else dict(ROLE_FMU)


def monitored(formation: Formation, quad: Quad, role: str) -> tuple[str, ...]:
    """The outputs of a component declared as connectors though no one reads them
    (:data:`MONITORED`; a radio's age and arrival flag of each slot in use)."""
    if role == "radio":
        return tuple(f"n{slot}_{v}" for slot in range(1, len(quad.neighbours) + 1) for v in ("age", "arrived"))
    return MONITORED[role]


def neighbour_broadcast(other: str, slot: int) -> list[tuple[str, str, str]]:
    """What a supervisor's slot ``slot`` reads of the quad ``other``: ``(component, output, the
    slot's input)``, the supervisor's input names ``n<slot>_<signal>``."""
    return ([(component_name(other, "plant"), v, f"n{slot}_{v}") for v in NEIGHBOUR] +
            [(component_name(other, "supervisor"), v, f"n{slot}_{v}") for v in JERK] +
            [(component_name(other, "controller"), v, f"n{slot}_{v}") for v in DESIRED_ACCELERATION[:3]] +
            [(component_name(other, "supervisor"), v, f"n{slot}_{w}") for v, w in APPLIED_RATES])


def formation_connections(formation: Formation) -> list[tuple[str, str, str, str]]:
    """Connections ``(start component, start connector, end component, end connector)``.

    With a radio, each neighbour's broadcast goes into the quad's radio component (its inputs are
    the supervisor's names) and the radio's held copies ``<input>_held`` and each slot's age
    ``n<k>_age`` into the supervisor; the radio reads its own quad's position for the range.
    """
    connections = []
    for quad in formation.quads:
        ref, ctrl, sup, plant = (component_name(quad.name, role) for role in ROLE_FMU)
        connections += [(ref, v, ctrl, v) for v in REFERENCE]
        connections += [(plant, v, ctrl, v) for v in STATE]
        connections += [(plant, v, sup, v) for v in STATE]
        connections += [(ctrl, v, sup, f"{v}_cmd") for v in COMMAND]
        connections += [(ctrl, v, sup, v) for v in DESIRED_ACCELERATION + PARTIALS]
        connections += [(sup, v, plant, v) for v in COMMAND]
        radio = component_name(quad.name, "radio")
        if has_radio(formation, quad):
            connections += [(plant, v, radio, v) for v in STATE[:3]]
        for slot, other in enumerate(quad.neighbours, start=1):
            if formation.has_radio:
                connections.append((radio, f"n{slot}_age", sup, f"n{slot}_age"))
            for source, output, slot_input in neighbour_broadcast(other, slot):
                if formation.has_radio:
                    connections += [(source, output, radio, slot_input), (radio, f"{slot_input}_held", sup, slot_input)]
                else:
                    connections.append((source, output, sup, slot_input))
    return connections


def _attitude_gains_of(values: dict) -> dict:
    """The attitude gains ``D1_..``, ``D2_..`` of eq. (11) among ``values``."""
    return {k: v for k, v in values.items() if k.startswith(("D1_", "D2_"))}


def component_parameters(formation: Formation, quad: Quad, role: str, parameter_set: ParameterSet) -> dict:
    """Start values of one component in one parameter set (local variable names)."""
    if role == "reference":
        goal = {} if quad.goal_offset is None else dict(zip(("goal_offset_x", "goal_offset_y"), quad.goal_offset))
        return {**formation.path, "offset_x": quad.offset[0], "offset_y": quad.offset[1], **goal}
    if role == "controller":
        # under a barrier filter the tracking controller flies with the filter's attitude gains too:
        # a released filter hands the plant back to it, and with the paper's slower loop the
        # attitude rate of the release swung the realised acceleration past the command
        # (BARRIER_ATTITUDE_GAINS)
        barrier = _attitude_gains_of(parameter_set.barrier) if parameter_set.method in (1, 2) else {}
        return {**formation.tracking_gains, **formation.model, **barrier}
    if role == "supervisor":
        gains = _attitude_gains_of(formation.tracking_gains)
        used = len(watched(formation, quad, parameter_set))
        slots = {f"n{slot}_enabled": slot <= used for slot in range(1, SUPERVISOR_NEIGHBOUR_SLOTS + 1)}
        barrier = {}
        if parameter_set.method in (1, 2):
            # the filter's constants and attitude gains (in place of the tracking ones); half of
            # each pair's deficit when the neighbour watches back, all of it otherwise (the
            # leader's share when it yields)
            barrier = {**parameter_set.barrier,
                       **{f"n{slot}_share": barrier_share(formation, quad, other, parameter_set)
                          for slot, other in enumerate(quad.neighbours, start=1)}}
        return {"enabled": parameter_set.supervisor_enabled, **slots, **parameter_set.supervisor,
                **gains, **formation.model, "method": parameter_set.method, **barrier}
    if role == "plant":
        initial = dict.fromkeys((f"{v}0" for v in STATE), 0.0)
        initial.update(zip(("x0", "y0", "z0"), quad.initial_position))
        return {**formation.model, **initial}
    if role == "radio":
        link = parameter_set.radio
        channel = {name: float(getattr(link, name)) for name in ("p_good_bad", "p_bad_good", "loss_good", "loss_bad",
                                                                 "noise_position", "noise_velocity", "range")}
        return {**latency_steps(link, formation.step), **channel, "seed": int(link.seed),
                "receiver": formation.quads.index(quad)}
    raise ValueError(f"unknown component role {role!r}")


def _typed_value(parent: ET.Element, prefix: str, value) -> None:
    if isinstance(value, bool):
        ET.SubElement(parent, f"{{{NS[prefix]}}}Boolean", value="true" if value else "false")
    elif isinstance(value, int):
        ET.SubElement(parent, f"{{{NS[prefix]}}}Integer", value=str(value))
    else:
        ET.SubElement(parent, f"{{{NS[prefix]}}}Real", value=repr(float(value)))


def _write_xml(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)


def write_parameter_set(values: dict, name: str, path: Path) -> None:
    """Write one SSP 1.0 ``.ssv`` file."""
    root = ET.Element(f"{{{NS['ssv']}}}ParameterSet", version="1.0", name=name)
    parameters = ET.SubElement(root, f"{{{NS['ssv']}}}Parameters")
    for variable, value in values.items():
        parameter = ET.SubElement(parameters, f"{{{NS['ssv']}}}Parameter", name=variable)
        _typed_value(parameter, "ssv", value)
    _write_xml(root, path)


def write_formation_sources(formation: Formation, folder: Path) -> Path:
    """Write ``SystemStructure.ssd`` and the ``.ssv`` parameter sets of a formation into ``folder``."""
    folder = Path(folder)
    connections = formation_connections(formation)
    connectors: dict[str, dict[str, str]] = {}
    for start, start_connector, end, end_connector in connections:
        connectors.setdefault(start, {})[start_connector] = "output"
        connectors.setdefault(end, {})[end_connector] = "input"

    ssd, ssc = NS["ssd"], NS["ssc"]
    root = ET.Element(f"{{{ssd}}}SystemStructureDescription", version="1.0", name=formation.name)
    system = ET.SubElement(root, f"{{{ssd}}}System", name=formation.name, description=formation.description)
    elements = ET.SubElement(system, f"{{{ssd}}}Elements")
    for quad in formation.quads:
        for role, fmu in roles(formation, quad).items():
            name = component_name(quad.name, role)
            component = ET.SubElement(elements, f"{{{ssd}}}Component", name=name,
                                      type="application/x-fmu-sharedlibrary", source=f"resources/{fmu}")
            own = connectors.get(name, {})
            own.update({v: "output" for v in monitored(formation, quad, role)})
            xml_connectors = ET.SubElement(component, f"{{{ssd}}}Connectors")
            for kind in ("input", "output"):
                for connector in (c for c, k in own.items() if k == kind):
                    element = ET.SubElement(xml_connectors, f"{{{ssd}}}Connector", name=connector, kind=kind)
                    ET.SubElement(element, f"{{{ssc}}}{'Boolean' if connector in BOOLEAN_CONNECTORS else 'Real'}")
            bindings = ET.SubElement(component, f"{{{ssd}}}ParameterBindings")
            for parameter_set in formation.parameter_sets:
                source = f"resources/{parameter_set.name}/{name}.ssv"
                ET.SubElement(bindings, f"{{{ssd}}}ParameterBinding", source=source)
                write_parameter_set(component_parameters(formation, quad, role, parameter_set),
                                    parameter_set.name, folder / source)
    xml_connections = ET.SubElement(system, f"{{{ssd}}}Connections")
    for start, start_connector, end, end_connector in connections:
        ET.SubElement(xml_connections, f"{{{ssd}}}Connection", startElement=start,
                      startConnector=start_connector, endElement=end, endConnector=end_connector)

    experiment = ET.SubElement(root, f"{{{ssd}}}DefaultExperiment", startTime="0.0",
                               stopTime=repr(formation.stop_time))
    annotation = ET.SubElement(ET.SubElement(experiment, f"{{{ssd}}}Annotations"),
                               f"{{{ssc}}}Annotation", type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(annotation, f"{{{NS['osp']}}}Algorithm"),
                  f"{{{NS['osp']}}}FixedStepAlgorithm", baseStepSize=repr(formation.step))
    _write_xml(root, folder / SSD_NAME)
    return folder


def write_formation_folder(formation: Formation, folder: Path | str, **about) -> Path:
    """:func:`write_formation_sources` into ``folder`` as a whole: staged beside it and renamed
    into place, so an interrupted or failed write leaves nothing, with :data:`FORMATION_MANIFEST`
    listing the files written (and ``about``: how the formation was generated). ``folder`` must
    be missing, empty or one this function wrote and nobody changed since (then it is replaced,
    with no stale files): never a committed source folder, nor one edited by hand."""
    from quadfmi.output import check_generated_folder, results_folder, write_manifest

    writer = "quadfmi formation"
    folder = check_generated_folder(folder, FORMATION_MANIFEST, writer)
    with results_folder(folder, marker=FORMATION_MANIFEST) as staging:
        write_formation_sources(formation, staging)
        write_manifest(staging, FORMATION_MANIFEST, writer, formation=formation.name, **about)
    return folder


def source_folders(source_dir: Path = SOURCE_DIR) -> list[Path]:
    """The SSP source folders (each holding a ``SystemStructure.ssd``) under ``source_dir``."""
    return sorted(p.parent for p in Path(source_dir).glob(f"*/{SSD_NAME}"))


def referenced_fmus(ssd_path: Path) -> list[str]:
    """The ``source`` attribute of every component of an SSD, without duplicates.

    Read as a stream (expat's start tags, no tree): a 1000-quad SSD is tens of megabytes, whose
    tree was a million Python objects built and collected for a few thousand attributes.

    Raises :class:`~quadfmi.errors.SSPError` naming the SSD when it is not well-formed XML.
    """
    component, sources = f"{NS['ssd']} Component", set()

    def start(name, attributes):
        if name == component and "source" in attributes:
            sources.add(attributes["source"])

    parser = expat.ParserCreate(namespace_separator=" ")
    parser.StartElementHandler = start
    try:
        with open(ssd_path, "rb") as stream:
            parser.ParseFile(stream)
    except expat.ExpatError as exc:
        raise SSPError(f"{ssd_path}: not a readable SSD ({exc})") from None
    return sorted(sources)


def pack_ssp(source: Path, fmu_dir: Path, archive: Path) -> Path:
    """Zip a source folder and the FMUs its SSD names (``resources/X.fmu`` from ``fmu_dir``).

    Reproducible: the same files give the same bytes (entries in the order of their names, the
    sources' first, with a fixed date and mode), so a rebuild of unchanged sources and FMUs
    leaves the archive's digest, which a sweep's resume checks, as it was.
    """
    source, fmu_dir, archive = Path(source), Path(fmu_dir), Path(archive)
    archive.parent.mkdir(parents=True, exist_ok=True)
    fmus = referenced_fmus(source / SSD_NAME)
    for fmu_source in fmus:
        if not (fmu_dir / Path(fmu_source).name).exists():
            raise SSPError(f"{source / SSD_NAME}: component FMU {fmu_source} is not built "
                           f"({fmu_dir / Path(fmu_source).name} missing)")
    # a staging file of this call's own: two processes packing the same archive do not share one
    handle, staged = tempfile.mkstemp(dir=archive.parent, prefix=f".{archive.name}.", suffix=".partial")
    os.close(handle)
    partial = Path(staged)
    partial.chmod(0o644)                    # as an archive written in place would be (mkstemp: 0600)
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(p.relative_to(source).as_posix() for p in source.rglob("*") if p.is_file()):
                add_to_zip(zf, name, (source / name).read_bytes())
            for fmu_source in fmus:
                add_to_zip(zf, fmu_source, (fmu_dir / Path(fmu_source).name).read_bytes())
        partial.replace(archive)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return archive


def build_ssp_archives(ssp_dir: Path, fmu_dir: Path, force: bool = False,
                       source_dir: Path = SOURCE_DIR) -> list[Path]:
    """Pack every SSP source folder under ``source_dir`` into ``ssp_dir/<name>.ssp`` when its
    sources or FMUs changed (or ``force``), each packed archive one line on stderr."""
    archives = []
    for source in source_folders(source_dir):
        archive = Path(ssp_dir) / f"{source.name}.ssp"
        fmus = [Path(fmu_dir) / Path(s).name for s in referenced_fmus(source / SSD_NAME)]
        inputs = [p for p in source.rglob("*") if p.is_file()] + [f for f in fmus if f.exists()]
        digest = inputs_digest(inputs)
        if force or not is_up_to_date(archive, digest):
            started = time.monotonic()
            pack_ssp(source, fmu_dir, archive)
            record_build(archive, digest)
            report_built(archive, started)
        archives.append(archive)
    return archives


def write_committed_sources() -> None:
    """Rewrite ``ssp/<formation>/`` for every formation of :data:`quadfmi.ssp.formations.FORMATIONS`."""
    for formation in FORMATIONS:
        folder = write_formation_sources(formation, SOURCE_DIR / formation.name)
        print(f"{formation.name}: {folder}")

