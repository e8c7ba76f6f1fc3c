"""The wiring of a formation, seen in what the FMUs get: after initialization every connected input
holds its source's output, and each supervisor's neighbour slots are fed from the quads it
watches (``quadfmi.ssp.writer.formation_connections``, written anew here from the formations,
not the committed sources).

Short runs of generated and committed formations through the real FMUs.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from quadfmi.master import simulate, simulation
from quadfmi.ssp.formations import SIX_QUAD, generate_formation, watched
from quadfmi.ssp.reader import read_ssp
from quadfmi.ssp.writer import pack_ssp, write_formation_folder

#: a start value no source gives at t = 0: an input that still holds it was never set
SENTINEL = 12345.678


def _archive(formation, artefacts, tmp_path):
    source = write_formation_folder(formation, tmp_path / formation.name)
    return pack_ssp(source, artefacts["QuadPlant.fmu"].parent, tmp_path / f"{formation.name}.ssp")


def _read(inst, names):
    vrs = [inst.variables[name].valueReference for name in names]
    return list(inst.fmu.getReal(vrs) if inst.calls.version == 2 else inst.fmu.getFloat64(vrs))


def test_after_initialization_every_connected_input_holds_its_sources_output(artefacts, tmp_path, monkeypatch):
    """Every connected input starts at :data:`SENTINEL` (a start value, so that an input left
    unset before leaving initialization keeps it: the formations' inputs last by value
    reference are all 0 at t = 0, like the FMUs' own start values). Once initialized (when the
    step loop is built), each equals its source's output, read from the source FMU. Each
    follower watches only earlier quads, so there is no loop to cut and every input is the
    source's final value."""
    ssp = _archive(generate_formation(4, "vee", 1.0, watch=2), artefacts, tmp_path)
    connections = read_ssp(ssp).ssd.system.connections
    seen = {}

    def check_then_step(order, *args, **kwargs):
        by_name = {inst.name: inst for inst in order}
        for c in connections:
            seen[f"{c.endElement}.{c.endConnector}"] = (_read(by_name[c.endElement], [c.endConnector])[0],
                                                        _read(by_name[c.startElement], [c.startConnector])[0])
        return real_loop(order, *args, **kwargs)

    real_loop = simulation.StepLoop
    monkeypatch.setattr(simulation, "StepLoop", check_then_step)
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no algebraic loop cut
        simulate(ssp, parameter_set="example2", stop_time=0.001,
                 start_values={f"{c.endElement}.{c.endConnector}": SENTINEL for c in connections})
    assert len(seen) == len(connections) > 300
    wrong = {name: values for name, values in seen.items() if values[0] != values[1]}
    assert wrong == {}, f"{len(wrong)} inputs differ from their sources, e.g. {list(wrong.items())[:3]}"
    assert sum(source != 0.0 for _, source in seen.values()) > len(seen) // 3   # not a sea of zeros


def _distance(result, a, b):
    return np.sqrt(sum((result[f"{a}_plant.{v}"] - result[f"{b}_plant.{v}"]) ** 2 for v in "xyz"))


@pytest.mark.parametrize("set_name", ["example2", "cbf"])
def test_each_supervisor_measures_the_quads_it_watches(artefacts, tmp_path, set_name):
    """Six quads (Fig. 3), each supervisor with several neighbour slots, some of them off: the
    ``distance`` a supervisor reports at t_k + h is the distance, at t_k, to the nearest of the
    quads it watches in the set (:func:`quadfmi.ssp.formations.watched`), and to no other. A slot
    fed from another quad, or a slot's position from the wrong one, changes it."""
    parameter_set = next(s for s in SIX_QUAD.parameter_sets if s.name == set_name)
    ssp = _archive(SIX_QUAD, artefacts, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the barrier filter's reciprocal slots are a loop, cut
        result = simulate(ssp, parameter_set=set_name, stop_time=0.2)
    checked = 0
    for quad in SIX_QUAD.quads:
        others = watched(SIX_QUAD, quad, parameter_set)
        reported = result[f"{quad.name}_supervisor.distance"]
        if not others:
            assert np.isinf(reported).all()
            continue
        nearest = np.min([_distance(result, quad.name, other) for other in others], axis=0)
        np.testing.assert_allclose(reported[1:], nearest[:-1], rtol=1e-12, atol=0,
                                   err_msg=f"{quad.name} watching {others}")
        checked += 1
    assert checked == 5
