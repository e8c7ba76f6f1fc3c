"""A controller FMU added by one entry of the controllers' table (docs/controllers.md, "Add a
controller FMU"): tests/gain_controller.py's ``GainController``, put into
:data:`quadfmi.laws.interfaces.CONTROLLERS` and nowhere else, is generated from its law, compiled,
packed, and co-simulated by the master in an SSP of two of them, A feeding B.
"""

from __future__ import annotations

import math
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from gain_controller import GAIN_CONTROLLER, MODEL
from quadfmi.fmu.controllers import build_native_controller_fmus, controller_models
from quadfmi.laws.interfaces import CONTROLLERS
from quadfmi.master import simulate
from quadfmi.ssp.writer import NS, SSD_NAME, pack_ssp, write_parameter_set

H, STOP = 0.01, 0.5
A = {"k": 2.0, "n": 1, "u0": 0.5, "u1": 4.0}      # A's parameters and (unconnected) inputs
B = {"k": 3.0, "n": 2}                            # B's inputs are A's outputs y0, y1


@pytest.fixture(scope="module")
def table():
    """The table with the one entry added (removed again after the module)."""
    with pytest.MonkeyPatch.context() as m:
        m.setitem(CONTROLLERS, MODEL, GAIN_CONTROLLER)
        yield CONTROLLERS


def test_the_entry_joins_the_build_list_and_no_formation_role(table):
    from quadfmi.ssp.writer import ROLE_FMU

    assert controller_models()[-1] == MODEL and len(controller_models()) == len(table)
    assert f"{MODEL}.fmu" not in ROLE_FMU.values()      # role None: no formation wires it


def _write_system(folder):
    """Two GainControllers, A.y0 -> B.u0 and A.y1 -> B.u1, and one parameter set."""
    ssd, ssc = NS["ssd"], NS["ssc"]
    root = ET.Element(f"{{{ssd}}}SystemStructureDescription", version="1.0", name="gains")
    system = ET.SubElement(root, f"{{{ssd}}}System", name="gains")
    elements = ET.SubElement(system, f"{{{ssd}}}Elements")
    for name, values in (("A", A), ("B", B)):
        component = ET.SubElement(elements, f"{{{ssd}}}Component", name=name,
                                  type="application/x-fmu-sharedlibrary", source=f"resources/{MODEL}.fmu")
        connectors = ET.SubElement(component, f"{{{ssd}}}Connectors")
        for connector, kind in (("u0", "input"), ("u1", "input"), ("y0", "output"), ("y1", "output")):
            ET.SubElement(ET.SubElement(connectors, f"{{{ssd}}}Connector", name=connector, kind=kind),
                          f"{{{ssc}}}Real")
        bindings = ET.SubElement(component, f"{{{ssd}}}ParameterBindings")
        ET.SubElement(bindings, f"{{{ssd}}}ParameterBinding", source=f"resources/set/{name}.ssv")
        write_parameter_set(values, "set", folder / "resources" / "set" / f"{name}.ssv")
    connections = ET.SubElement(system, f"{{{ssd}}}Connections")
    for variable in ("0", "1"):
        ET.SubElement(connections, f"{{{ssd}}}Connection", startElement="A", startConnector=f"y{variable}",
                      endElement="B", endConnector=f"u{variable}")
    ET.indent(root)
    ET.ElementTree(root).write(folder / SSD_NAME, encoding="UTF-8", xml_declaration=True)
    return folder


def test_built_from_the_table_alone_and_co_simulated(table, tmp_path):
    fmu = build_native_controller_fmus(tmp_path / "fmus", work_dir=tmp_path, models=[MODEL])[0]
    archive = pack_ssp(_write_system(tmp_path / "gains"), fmu.parent, tmp_path / "gains.ssp")
    result = simulate(archive, parameter_set="set", stop_time=STOP, step=H)
    assert len(result) == round(STOP / H) + 1
    # Gauss-Seidel, A then B (every output depends on the inputs): the row at t_k holds the outputs
    # of the step from t_(k-1) (of the initialization at k = 0), B's computed from A's of that step
    s = np.maximum(np.arange(len(result)) - 1, 0) * H
    a0, a1 = A["k"] * A["u0"] + s, A["n"] * math.sqrt(A["u1"]) / A["k"]
    np.testing.assert_allclose(result["A.y0"], a0, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(result["A.y1"], a1, rtol=1e-15)
    np.testing.assert_allclose(result["B.y0"], B["k"] * a0 + s, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(result["B.y1"], B["n"] * np.sqrt(a1) / B["k"], rtol=1e-15)
    assert result["A.active"].all() and result["B.active"].all()      # u0 > 0 for both
    # the set's values were applied (not the FMU's defaults: k = 2, n = 1 for B as well)
    assert not np.allclose(result["B.y0"], 2.0 * a0 + s)
