"""The master's set-up made linear in the components: the system read with the archive opened once
(by our own reader, against fmpy's), the step order by predecessor counts, fmpy slaves copied, a
run unpacking only what it loads. Each against the plain way it replaced."""

from __future__ import annotations

import io
import random
import re
import warnings
import zipfile
from pathlib import Path
from types import SimpleNamespace

import fmpy.ssp.ssd as fmpy_ssd
import pytest

from quadfmi.errors import SSPError
from quadfmi.master import simulate
from quadfmi.master.hosting import UnpackedArchive
from quadfmi.master.ordering import _on_cycle, _slot_read, order_components
from quadfmi.ssp.reader import read_system, parameter_sets, read_ssp

ARCHIVES = ["arrowhead.ssp", "crossing.ssp", "sixquad.ssp", "fmi3/arrowhead.ssp", "fmi3/sixquad.ssp"]


def as_read(ssd):
    """Everything of a read system the project uses, as plain values (ours and fmpy's alike)."""
    system = ssd.system
    return (ssd.name, system.name,
            [(e.name, e.source, e.type, [(c.name, c.kind) for c in e.connectors],
              [(b.source, [(s.name, [(p.name, p.type, p.value, p.unit) for p in s.parameters])
                           for s in b.parameterValues]) for b in e.parameterBindings])
             for e in system.elements],
            [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections])


@pytest.mark.parametrize("name", ARCHIVES)
def test_the_system_read_is_fmpys_with_the_archive_opened_once(artefacts, name, monkeypatch):
    ssp = artefacts[name]
    opened = []
    real = zipfile.ZipFile.__init__

    def counted(self, file, *args, **kwargs):
        opened.append(file)
        real(self, file, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "__init__", counted)
    ours = read_system(ssp)
    assert len(opened) <= 2          # is_zipfile's look, then one open (fmpy: one per binding)
    monkeypatch.undo()
    plain = fmpy_ssd.read_ssd(str(ssp))                       # fmpy on its own, schema-validated
    assert as_read(ours) == as_read(plain)
    assert parameter_sets(ours) == parameter_sets(plain) and len(parameter_sets(ours)) >= 2
    assert sum(len(e.parameterBindings) for e in ours.system.elements) == \
        len(ours.system.elements) * len(parameter_sets(ours))


def rewritten(archive, target, member, old, new):
    """A copy of ``archive`` with ``old`` replaced by ``new`` (once) in ``member``; and the line
    of ``member`` the replacement starts on."""
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == member:
                text = data.decode()
                assert old in text, f"{old!r} not in {member}"
                line = text[:text.index(old)].count("\n") + 1
                data = text.replace(old, new, 1).encode()
            dst.writestr(name, data)
    return target, line


def test_a_bad_parameter_file_is_still_named(artefacts, tmp_path):
    ssp = tmp_path / "bad.ssp"
    with zipfile.ZipFile(artefacts["arrowhead.ssp"]) as src, zipfile.ZipFile(ssp, "w") as dst:
        victim = next(n for n in src.namelist() if n.endswith(".ssv"))
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(b"<ssv:Parameters>", b"<ssv:Parameterz>") if name == victim else data)
    with pytest.raises(SSPError, match=rf"bad\.ssp: {re.escape(victim)}: ") as error:
        read_system(ssp)
    assert "\n" not in str(error.value) and "SystemStructure.ssd" not in str(error.value)


SSD = "SystemStructure.ssd"
FIRST_BINDING = '<ssd:ParameterBinding source="resources/example1/leader_reference.ssv" />'
FIRST_CONNECTION = ('<ssd:Connection startElement="leader_reference" startConnector="x_ref" '
                    'endElement="leader_controller" endConnector="x_ref" />')


@pytest.mark.parametrize("old, new, expected", [
    # what the master would otherwise read and silently ignore
    (FIRST_BINDING, FIRST_BINDING.replace("source=", 'prefix="leader." source='),
     "component leader_reference: a parameter binding with prefix='leader.': not supported"),
    (FIRST_BINDING, FIRST_BINDING.replace(" />", '><ssd:ParameterMapping source="resources/map.ssm" />'
                                                 "</ssd:ParameterBinding>"),
     "component leader_reference: a parameter binding with a parameter mapping: not supported"),
    (FIRST_CONNECTION, FIRST_CONNECTION.replace(" />", '><ssc:LinearTransformation factor="2.0" />'
                                                       "</ssd:Connection>"),
     "connection leader_reference.x_ref -> leader_controller.x_ref: transformations are not supported"),
    ("    <ssd:Elements>", '    <ssd:ParameterBindings><ssd:ParameterBinding source="resources/example1/'
                           'leader_plant.ssv" /></ssd:ParameterBindings>\n    <ssd:Elements>',
     "parameter bindings of the system itself (bind them to its components): not supported"),
    # a binding of a file that is not there
    (FIRST_BINDING, FIRST_BINDING.replace("example1/leader_reference", "example9/leader_reference"),
     "component leader_reference: the parameter binding's source 'resources/example9/leader_reference.ssv' "
     "is not in the archive"),
    # the schema's own message, the namespace as its prefix
    ('<ssd:Component name="leader_reference" type="application/x-fmu-sharedlibrary" '
     'source="resources/FormationReference.fmu">',
     '<ssd:Component name="leader_reference" type="application/x-fmu-sharedlibrary">',
     "Element 'ssd:Component': The attribute 'source' is required but missing."),
])
def test_what_the_reader_refuses_is_named_with_file_and_line(artefacts, tmp_path, old, new, expected):
    ssp, line = rewritten(artefacts["arrowhead.ssp"], tmp_path / "odd.ssp", SSD, old, new)
    with pytest.raises(SSPError) as error:
        read_ssp(ssp)
    assert str(error.value) == f"{ssp}: {SSD}: line {line}: {expected}"


def test_comments_are_read_past_as_fmpy_does(artefacts, tmp_path):
    ssp, _ = rewritten(artefacts["arrowhead.ssp"], tmp_path / "comments.ssp", SSD, FIRST_CONNECTION,
                       FIRST_CONNECTION.replace(" />", "><!-- a note --></ssd:Connection>"))
    member = "resources/example2/follower2_supervisor.ssv"
    commented, _ = rewritten(ssp, tmp_path / "both.ssp", member, '<ssv:Parameter name="enabled">',
                             '<ssv:Parameter name="enabled"><!-- a note -->')
    ours = read_system(commented)
    assert as_read(ours) == as_read(fmpy_ssd.read_ssd(str(commented)))
    assert parameter_sets(ours)["example2"]["follower2_supervisor.enabled"] == ("Boolean", "true", member)


def test_a_nested_system_is_refused_by_name(artefacts, tmp_path):
    nested = ('<ssd:System name="inner"><ssd:Elements><ssd:Component name="c" source="resources/QuadPlant.fmu" />'
              '</ssd:Elements></ssd:System>\n    </ssd:Elements>')
    ssp, _ = rewritten(artefacts["arrowhead.ssp"], tmp_path / "nested.ssp", SSD, "</ssd:Elements>", nested)
    with pytest.raises(SSPError, match=r"nested\.ssp: element 'inner' is not an FMU component \(only flat"):
        read_ssp(ssp)


def quadratic_order(instances, edges):
    """The step order as the master computed it before (every round scans every pending edge)."""
    by_name = {inst.name: inst for inst in instances}
    feeding = [(a, b, bv) for a, av, b, bv in edges if av in by_name[a].feedthrough and a != b]
    pending = {(a, b) for a, b, _ in feeding}
    remaining = [inst.name for inst in instances]
    order = []
    while remaining:
        ready = [n for n in remaining if not any(b == n and a in remaining for a, b in pending)]
        if not ready:
            victim = next(n for n in remaining if _on_cycle(n, pending, set(remaining)))
            loop = sorted(a for a, b in pending if b == victim and a in remaining)
            if any(b == victim and a in loop and _slot_read(by_name[victim], bv, {}) for a, b, bv in feeding):
                warnings.warn(f"loop through {victim}")
            pending -= {(a, victim) for a in loop}
            ready = [victim]
        order.append(ready[0])
        remaining.remove(ready[0])
    return [by_name[n].name for n in order]


def test_the_order_is_the_quadratic_definitions_on_random_graphs():
    rnd = random.Random(3)
    cut = 0
    for _ in range(400):
        n = rnd.randint(1, 12)
        instances = [SimpleNamespace(name=f"c{i}", feedthrough={"y"} if rnd.random() < 0.8 else set(), variables={})
                     for i in range(n)]
        edges = [(f"c{rnd.randrange(n)}", rnd.choice("yz"), f"c{rnd.randrange(n)}", f"u{k}")
                 for k in range(rnd.randint(0, 3 * n))]
        with warnings.catch_warnings(record=True) as new:
            warnings.simplefilter("always")
            got = [inst.name for inst in order_components(instances, edges)]
            cuts = len(new)
        with warnings.catch_warnings(record=True) as old:
            warnings.simplefilter("always")
            assert got == quadratic_order(instances, edges)
        assert cuts == len(old)
        cut += bool(cuts)
    assert 50 < cut < 350          # graphs with loops to cut and graphs without, many of each


@pytest.mark.parametrize("name, platform", [("arrowhead.ssp", "linux64"), ("fmi3/arrowhead.ssp", "x86_64-linux")])
def test_a_run_unpacks_only_what_it_loads_into_one_folder(artefacts, name, platform):
    """Each FMU's binaries for this platform, nothing else (no sources, no other platform's binaries,
    no model description on disk), and the four FMUs in one folder: a directory is milliseconds
    to remove."""
    ssp = artefacts[name]
    with zipfile.ZipFile(ssp) as zf:
        sources = sorted({e.source for e in read_ssp(ssp).ssd.system.elements})
        identifiers = []
        for source in sources:
            with zipfile.ZipFile(io.BytesIO(zf.read(source))) as fz:
                names = fz.namelist()
                assert any(n.startswith("sources/") for n in names)        # what there is to leave out
                identifiers += [Path(n).name for n in names if n.startswith(f"binaries/{platform}/")]
    with UnpackedArchive(ssp) as unpacked:
        simulate(ssp, parameter_set="example2", stop_time=0.01, unpacked=unpacked)
        on_disk = sorted(str(p.relative_to(unpacked.folder)) for p in unpacked.folder.rglob("*"))
        assert {folder for _, folder in unpacked._fmus.values()} == {unpacked.folder}
    assert on_disk == ["binaries", f"binaries/{platform}", *sorted(f"binaries/{platform}/{i}" for i in identifiers)]
    assert len(identifiers) == len(sources) == 4
