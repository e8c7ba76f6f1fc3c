"""`quadfmi container`: a whole formation, or one quad of it, as one FMU (fmu-manipulation-toolbox).

:func:`container_description` turns an ``.ssp`` archive and one of its parameter sets into the
JSON description that ``fmucontainer`` reads; :func:`build_container` writes it beside the
archive's FMUs and runs ``fmucontainer`` on it. The container FMU then holds every FMU of the
system (or of one quad), their connections, and the container runtime for each platform all the
FMUs carry (linux64 and win64 when they were built with ``--platforms linux64,win64``).

Its interface (``docs/interop.md``):

outputs
    ``<plant>.x, y, z, vx, vy, vz, phi, theta, psi`` of every plant and ``<supervisor>.active``,
    ``<supervisor>.distance`` of every supervisor; for one quad (``quad=``) also every output
    the SSP connects to another quad, so that quad FMUs can be wired together;
parameters
    ``<component>.<parameter>`` for every parameter the set gives and the ones a user tunes
    (:data:`TUNABLE`: d*, k1, k2, d_s, start positions), the set's values as start values;
inputs
    for one quad, ``<component>.<input>`` of every input the SSP feeds from another quad; and one
    ``unconnected`` input feeding the inputs no connection drives (the supervisors' unused
    neighbour slots, the rotor-speed inputs), which the FMUs leave at their own start values, 0.

Scheduling: with ``sequential=True`` (the default) the container steps its FMUs one after the
other in an order that makes it read every connection as the project's Gauss-Seidel master does
(:func:`step_order`); the container's default mode steps them all on the previous step's values.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import tempfile
import warnings
import zipfile
from pathlib import Path
from types import SimpleNamespace

from fmpy import read_model_description

from quadfmi.errors import SSPError, UserError
from quadfmi.master.ordering import order_components, feedthrough_outputs
from quadfmi.ssp.reader import (choose_parameter_set, communication_steps, parameter_sets, read_parameter_set,
                                read_system)

PLANT_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")
SUPERVISOR_OUTPUTS = ("active", "distance")
#: model identifier -> parameters always exposed (beside those the parameter set gives)
TUNABLE = {
    "CollisionSupervisor": ("d_star", "k1", "k2", "d_s"),
    "QuadPlant": ("x0", "y0", "z0"),
}
UNCONNECTED = "unconnected"
#: fmu-manipulation-toolbox 2.0's container runtime logs ``Solver configure....`` at status Error
#: whenever it is instantiated (a trace in its ``solver_new``; the call succeeds), so every
#: ``simulate_fmu`` of a container printed ``[ERROR] Solver configure....``. That one call is
#: filtered at its source: per runtime binary (by SHA-256), the file offset of the call and its
#: bytes, replaced in the container by a 5-byte NOP. A runtime of another version is left as it is.
SOLVER_TRACE_CALLS = {
    "d2d94cfb3c01253ba1a0615f7b813f262dd51db1b78e23602ae8a878711d0397": (0x17212, "e8f9c50100"),  # linux64 .so
    "a39feb5b3b09cb59f4a58b01797d372e38c9cfdf6bc84acb21555bf9808bd167": (0x12cce, "e8fdb70100"),  # win64 .dll
}
NOP5 = bytes.fromhex("0f1f440000")


def _components(ssp: Path, ssd, quad: str | None) -> list:
    components = list(ssd.system.elements)
    if quad is not None:
        components = [c for c in components if c.name.startswith(f"{quad}_")]
        if not components:
            quads = sorted({c.name.rpartition("_")[0] for c in ssd.system.elements})
            raise SSPError(f"{ssp}: no quad named {quad!r} (quads: {', '.join(quads)})")
    return components


def _descriptions(ssp: Path, ssd, folder: Path) -> dict[str, object]:
    """Extract each FMU the archive holds into ``folder``; return its model description by source."""
    out = {}
    with zipfile.ZipFile(ssp) as zf:
        for source in dict.fromkeys(c.source for c in ssd.system.elements):
            path = folder / Path(source).name
            path.write_bytes(zf.read(source))
            out[source] = read_model_description(str(path))
    return out


def step_order(names: list[str], connections, md_of: dict, values: dict) -> list[str]:
    """The order in which a sequential container steps the FMUs: the master's Gauss-Seidel order
    (:mod:`quadfmi.master.ordering`), with the FMUs that have outputs depending on no input (the
    plants' states) moved last, so that every FMU reads those as of the start of the step.

    The master reads an output fresh (after its FMU stepped) when it has direct feedthrough and
    its FMU comes earlier in the order, otherwise as of the start of the step; a sequential
    container reads fresh whatever an earlier FMU wrote. The two agree on every connection but
    the feedthrough outputs of a plant (``ax, ay, az``) that the master reads fresh in a
    neighbour's supervisor stepped after that plant: here they are read as of the start of the
    step, with the plant's position (``docs/interop.md`` measures what that changes).
    ``values`` are the start values applied (``component.variable``), as the master takes them.
    """
    feedthrough = {n: feedthrough_outputs(md) for n, md in md_of.items()}
    edges = [(a, av, b, bv) for a, av, b, bv in connections if a in md_of and b in md_of]
    instances = [SimpleNamespace(name=n, feedthrough=feedthrough[n],
                                 variables={v.name: v for v in md_of[n].modelVariables}) for n in names]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the loop the master cuts is cut the same way here
        master = order_components(instances, edges, values)
    stateful = {n for n, md in md_of.items() if any(u.variable.name not in feedthrough[n] for u in md.outputs)}
    return sorted((inst.name for inst in master), key=lambda n: n in stateful)


def container_description(ssp: Path | str, parameter_set: str | None, fmu_dir: Path | str,
                          quad: str | None = None, name: str = "formation", sequential: bool = True) -> dict:
    """The ``fmucontainer`` JSON description of ``ssp`` (see the module docstring).

    Parameters
    ----------
    ssp : path
        The ``.ssp`` archive; its FMUs are extracted into ``fmu_dir``, where ``fmucontainer``
        then finds them.
    parameter_set : str, optional
        The set whose values become the container's start values (default: the first).
    quad : str, optional
        Only this quad's components (its inputs from the other quads become container inputs).
    name : str
        The container's model identifier (the FMU is ``<name>.fmu``).
    sequential : bool
        Step the FMUs one after the other in :func:`step_order` (Gauss-Seidel, as the master).
    """
    ssp, fmu_dir = Path(ssp), Path(fmu_dir)
    ssd = read_system(ssp)
    _, step, _ = communication_steps(ssp)
    values = read_parameter_set(ssp, parameter_set)
    components = _components(ssp, ssd, quad)
    descriptions = _descriptions(ssp, ssd, fmu_dir)
    md_of = {c.name: descriptions[c.source] for c in components}
    names = [c.name for c in components]
    connections = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections]
    order = step_order(names, connections, md_of, values)
    # the embedded FMUs are named <component>_fmu: the container names the local variable of each
    # connection <FMU>.<output>, and <component>.<output> is the name of an exposed output
    fmu = {n: f"{n}_fmu.fmu" for n in names}
    description = {
        "name": f"{name}.fmu", "step_size": step, "mt": False, "sequential": sequential,
        "auto_link": False, "auto_input": False, "auto_output": False, "auto_parameter": False,
        "fmu": [fmu[n] for n in order],
        "path": {fmu[c.name]: Path(c.source).name for c in components},
        "link": [[fmu[a], av, fmu[b], bv] for a, av, b, bv in connections if a in fmu and b in fmu],
        "input": [], "output": [], "start": [], "drop": [],
    }
    _wire(description, connections, md_of, fmu, values)
    return description


def _wire(description: dict, connections, md_of: dict, fmu: dict, values: dict) -> None:
    """Fill the description's inputs, outputs, start values and dropped outputs."""
    fed = {(b, bv) for a, av, b, bv in connections if b in fmu}
    read = {(a, av) for a, av, b, bv in connections if a in fmu and b in fmu}
    to_others = {(a, av) for a, av, b, bv in connections if a in fmu and b not in fmu}
    for n, md in md_of.items():
        model = md.coSimulation.modelIdentifier
        exposed = {"QuadPlant": PLANT_OUTPUTS, "CollisionSupervisor": SUPERVISOR_OUTPUTS}.get(model, ())
        for v in md.modelVariables:
            if v.causality == "output":
                if v.name in exposed or (n, v.name) in to_others:
                    description["output"].append([fmu[n], v.name, f"{n}.{v.name}"])
                elif (n, v.name) not in read:
                    description["drop"].append([fmu[n], v.name])
            elif v.causality == "input" and (n, v.name) not in fed:
                if v.start is not None and float(v.start) != 0.0:
                    raise SSPError(f"{n}.{v.name}: an unconnected input with start value {v.start} (not 0)")
                description["input"].append([UNCONNECTED, fmu[n], v.name])
            elif v.causality == "input" and not any(b == n and bv == v.name and a in fmu
                                                    for a, _, b, bv in connections):
                description["input"].append([f"{n}.{v.name}", fmu[n], v.name])
            elif v.causality == "parameter" and (f"{n}.{v.name}" in values or v.name in TUNABLE.get(model, ())):
                description["input"].append([f"{n}.{v.name}", fmu[n], v.name])
                value = values.get(f"{n}.{v.name}", v.start)
                if value is not None:
                    description["start"].append([fmu[n], v.name, _start_text(value)])
    if any(i[0] == UNCONNECTED for i in description["input"]):
        first = next(i for i in description["input"] if i[0] == UNCONNECTED)
        description["start"].append([first[1], first[2], "0.0"])


def _start_text(value) -> str | bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    return repr(float(value)) if not isinstance(value, int) else str(value)


def model_identifier(stem: str) -> str:
    """A C identifier for the container's model identifier, from any file name's stem: every
    character other than an ASCII letter, digit or ``_`` becomes ``_``, and a leading digit
    (or an empty stem) gets a ``_`` in front (``arrowhead-example1`` -> ``arrowhead_example1``)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", stem)
    return name if name[:1].isalpha() or name[:1] == "_" else f"_{name}"


def without_solver_trace(runtime: bytes) -> bytes:
    """The container runtime ``runtime`` without its ``Solver configure....`` call
    (:data:`SOLVER_TRACE_CALLS`), or unchanged when it is not a runtime listed there."""
    known = SOLVER_TRACE_CALLS.get(hashlib.sha256(runtime).hexdigest())
    if known is None:
        return runtime
    offset, call = known
    if runtime[offset:offset + len(NOP5)] != bytes.fromhex(call):
        raise ValueError(f"the container runtime has no call at {offset:#x}")
    return runtime[:offset] + NOP5 + runtime[offset + len(NOP5):]


def _write_without_solver_trace(built: Path, out: Path) -> None:
    """``built`` (the FMU fmucontainer wrote) as ``out``, each runtime binary through
    :func:`without_solver_trace`, every other member and every member's metadata as they are."""
    with zipfile.ZipFile(built) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename.startswith("binaries/") and item.filename.count("/") == 2:
                data = without_solver_trace(data)
            dst.writestr(item, data)


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record):
        self.records.append(record)


def build_container(ssp: Path | str, out: Path | str, parameter_set: str | None = None,
                    quad: str | None = None, fmi_version: int = 2, sequential: bool = True) -> Path:
    """Build the container FMU ``out`` of ``ssp`` with ``fmucontainer``; return its path.

    Parameters
    ----------
    ssp : path
        The ``.ssp`` archive (its FMUs embedded as they are: FMI 2.0 or 3.0).
    out : path
        The FMU to write, any name ending in ``.fmu``; its stem, made an identifier
        (:func:`model_identifier`), is the container's model identifier.
    parameter_set, quad, sequential
        See :func:`container_description`.
    fmi_version : {2, 3}
        The container's own FMI version.

    Raises
    ------
    UserError
        ``fmucontainer`` reported an error (every ``ERROR`` line it logged is in the message).
    """
    from fmu_manipulation_toolbox.assembly import Assembly, AssemblyError
    from fmu_manipulation_toolbox.container import FMUContainerError

    from quadfmi.output import staged_file

    if fmi_version not in (2, 3):
        raise UserError(f"--fmi must be 2 or 3, not {fmi_version}")
    out = Path(out)
    if out.suffix != ".fmu":
        raise UserError(f"{out}: a container is an .fmu file (give a name ending in .fmu)")
    name = model_identifier(out.stem)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        description = container_description(ssp, parameter_set, folder, quad=quad, name=name, sequential=sequential)
        path = folder / f"{name}.json"
        path.write_text(json.dumps(description, indent=1))
        logger = logging.getLogger("fmu_manipulation_toolbox")
        records = _Records()
        logger.addHandler(records)
        try:
            assembly = Assembly(str(path), fmu_directory=folder)
            assembly.make_fmu(fmi_version=fmi_version)
        except (AssemblyError, FMUContainerError) as exc:
            raise UserError(f"{ssp}: fmucontainer: {exc}") from exc
        finally:
            logger.removeHandler(records)
        errors = [r.getMessage() for r in records.records if r.levelno >= logging.ERROR]
        if errors:
            raise UserError(f"{ssp}: fmucontainer reported {len(errors)} errors: {'; '.join(errors[:5])}")
        built = folder / f"{name}.fmu"
        if not built.exists():
            raise UserError(f"{ssp}: fmucontainer wrote no {built.name}")
        with staged_file(out, "quadfmi container") as staging:
            _write_without_solver_trace(built, staging)
    return out


def container_cli(args) -> int:
    """``quadfmi container SSP [--parameter-set NAME] [--fmi 2|3] [--quad NAME] [--out F.fmu]``.

    A source folder of the project's ``ssp/`` stands for its built archive (with ``--fmi 3``,
    the archive of FMI 3.0 FMUs); the default ``--out`` is ``<system>[_<quad>]_<set>.fmu``.
    """
    from quadfmi.build import project_artefacts
    from quadfmi.output import check_output_file
    from quadfmi.build import resolve_ssp

    ssp = resolve_ssp(args.ssp)
    artefacts = project_artefacts()
    if args.fmi == 3 and ssp.name in artefacts and ssp.resolve() == artefacts[ssp.name].resolve():
        ssp = artefacts[f"fmi3/{ssp.name}"]
    parameter_set = choose_parameter_set(ssp, parameter_sets(read_system(ssp)), args.parameter_set)
    name = "_".join(p for p in (ssp.stem, args.quad, parameter_set) if p)
    out = check_output_file(args.out or f"{name}.fmu")
    sequential = args.schedule == "sequential"
    fmu = build_container(ssp, out, parameter_set=parameter_set, quad=args.quad, fmi_version=args.fmi,
                          sequential=sequential)
    print(f"{fmu}: FMI {args.fmi}.0 container of {ssp.name}"
          f"{f' (quad {args.quad})' if args.quad else ''}, parameter set {parameter_set}, {args.schedule}")
    return 0
