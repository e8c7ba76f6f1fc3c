"""The master's set-up made linear in the components: the system read with the archive opened once,
the step order by predecessor counts, fmpy slaves copied. Each against the plain way it replaced."""

from __future__ import annotations

import random
import warnings
import zipfile
from types import SimpleNamespace

import fmpy.ssp.ssd as fmpy_ssd
import pytest

from quadfmi.errors import SSPError
from quadfmi.master.ordering import _on_cycle, _order, _slot_read
from quadfmi.ssp.reader import parameter_sets, read_system


def test_the_system_read_once_is_fmpys_and_fmpy_is_left_as_it_was(artefacts):
    ssp = artefacts["sixquad.ssp"]
    fast = read_system(ssp)
    assert fmpy_ssd.zipfile is zipfile and fmpy_ssd.validate_tree.__module__ == "fmpy.ssp.ssd"
    plain = fmpy_ssd.read_ssd(str(ssp))                       # fmpy on its own
    assert [e.name for e in fast.system.elements] == [e.name for e in plain.system.elements]
    assert [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in fast.system.connections] == \
           [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in plain.system.connections]
    assert parameter_sets(fast) == parameter_sets(plain) and len(parameter_sets(fast)) == 3


def test_a_bad_parameter_file_is_still_named(artefacts, tmp_path):
    ssp = tmp_path / "bad.ssp"
    with zipfile.ZipFile(artefacts["arrowhead.ssp"]) as src, zipfile.ZipFile(ssp, "w") as dst:
        victim = next(n for n in src.namelist() if n.endswith(".ssv"))
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(b"<ssv:Parameters>", b"<ssv:Parameterz>") if name == victim else data)
    with pytest.raises(SSPError, match=victim.replace(".", r"\.")):
        read_system(ssp)
    assert fmpy_ssd.zipfile is zipfile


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
            got = [inst.name for inst in _order(instances, edges)]
            cuts = len(new)
        with warnings.catch_warnings(record=True) as old:
            warnings.simplefilter("always")
            assert got == quadratic_order(instances, edges)
        assert cuts == len(old)
        cut += bool(cuts)
    assert 50 < cut < 350          # graphs with loops to cut and graphs without, many of each
