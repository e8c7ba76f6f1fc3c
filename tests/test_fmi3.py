"""The FMI 3.0 FMUs (``build/fmi3/``): the same models as the FMI 2.0 ones through
fmu_src/fmi3_layer.cpp, checked through fmpy's FMU3Slave / FMU3Model: standards checks, the
same numbers as FMI 2.0 (bitwise), FMI 3.0's error semantics, FMU states, and the paper's
Examples 1 and 2 in the master through the FMI 3.0 archive against the FMI 2.0 archive.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from bitwise import assert_same_bytes
from quadfmi.fmu.native_build import fmi_headers_dir
from quadfmi.laws.interfaces import CONTROLLERS

MODELS = ["QuadPlant", *CONTROLLERS, "Radio"]
DISCARD, ERROR = 2, 3


@pytest.fixture(scope="module")
def fmi3(artefacts):
    """The FMI 3.0 artefacts by file name (``QuadPlant.fmu``, ``arrowhead.ssp``, ...)."""
    return {name.partition("/")[2]: path for name, path in artefacts.items() if name.startswith("fmi3/")}


class Instance:
    """One FMI 3.0 instance of an extracted FMU, its log kept."""

    def __init__(self, fmu_path, tmp_path, interface="CoSimulation", name="q"):
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        unzipdir = extract(str(fmu_path), str(tmp_path / f"{name}-{interface}"))
        cls = FMU3Slave if interface == "CoSimulation" else FMU3Model
        identifier = getattr(self.md, "coSimulation" if interface == "CoSimulation" else "modelExchange").modelIdentifier
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzipdir, modelIdentifier=identifier,
                       instanceName=name)
        self.messages: list[tuple[int, str]] = []
        self.fmu.instantiate(logMessage=lambda env, status, category, message:
                             self.messages.append((status, message.decode())))

    def status_of(self, call, *args):
        """(status, new log messages) of one call (0 when fmpy raised nothing)."""
        before = len(self.messages)
        try:
            call(*args)
            status = 0
        except FMICallException as exc:
            status = exc.status
        return status, " ".join(m for _, m in self.messages[before:])

    def free(self):
        self.fmu.freeInstance()


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_and_toolbox_checker(fmi3, model):
    """Both checkers accept every FMI 3.0 FMU, whose binary exports every FMI 3.0 function."""
    fmu = fmi3[f"{model}.fmu"]
    assert validate_fmu(str(fmu)) == []
    toolbox = shutil.which("fmutool")
    assert toolbox, "fmu-manipulation-toolbox's fmutool is not on PATH"
    res = subprocess.run([toolbox, "-input", str(fmu), "-check"], capture_output=True, text=True)
    log = res.stdout + res.stderr
    assert res.returncode == 0 and "compliant with FMI-3.0" in log and "No semantic error" in log, log
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.guid == read_model_description(
        str(fmi3[f"{model}.fmu"]).replace("/fmi3/", "/")).guid      # one binary, one token
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        library = zf.read(f"binaries/x86_64-linux/{model}.so")
    assert "sources/fmi3_layer.cpp" in names and "sources/fmi_model.hpp" in names
    header = (fmi_headers_dir() / "fmi3Functions.h").read_text()
    declared = {line.split()[-1].rstrip(";") for line in header.splitlines()
                if line.startswith("FMI3_Export")}
    assert len(declared) > 60
    missing = [name for name in declared if name.encode() + b"\0" not in library]
    assert not missing, missing


def test_plant_cosimulation_bitwise_fmi2(artefacts, fmi3):
    """The same RK4 in both layers: FMI 3.0 Co-Simulation outputs equal FMI 2.0's bit for bit;
    Model Exchange (fmpy's CVode) runs through FMI 3.0 and agrees with the closed form of a
    free fall under Ub = 0 (z = z0 + g t^2 / 2)."""
    kwargs = dict(stop_time=1.0, output_interval=0.01, start_values={"Ub": 9.0, "Mx": 0.01, "theta0": 0.1},
                  output=["x", "z", "vz", "phi", "ax"])
    fmi2 = simulate_fmu(str(artefacts["QuadPlant.fmu"]), **kwargs)
    fmi3_cs = simulate_fmu(str(fmi3["QuadPlant.fmu"]), **kwargs)
    assert_same_bytes(fmi2, fmi3_cs)
    me = simulate_fmu(str(fmi3["QuadPlant.fmu"]), fmi_type="ModelExchange", stop_time=1.0,
                      start_values={"z0": -5.0}, output=["z"], relative_tolerance=1e-8)
    np.testing.assert_allclose(me["z"], -5.0 + 9.81 * me["time"] ** 2 / 2, rtol=1e-6, atol=1e-6)


def test_plant_time_variable_and_error_semantics(fmi3, tmp_path):
    """FMI 3.0's independent variable is served by the layer; bad calls get fmi3Error with the
    cause logged and change nothing; the pitch singularity is a discard with
    terminateSimulation = true and the time reached, after which only fmi3Terminate goes on."""
    q = Instance(fmi3["QuadPlant.fmu"], tmp_path)
    try:
        vr = q.vr
        q.fmu.setFloat64([vr["theta0"], vr["q0"]], [1.5, 2.0])  # reaches pi/2 after ~0.035 s
        q.fmu.enterInitializationMode(startTime=0.25)
        q.fmu.exitInitializationMode()
        assert q.fmu.getFloat64([vr["time"], vr["theta"]]) == [0.25, 1.5]
        status, log = q.status_of(q.fmu.setFloat64, [vr["Ub"]], [math.nan])
        assert status == ERROR and '"Ub"' in log and "non-finite" in log
        status, log = q.status_of(q.fmu.setFloat64, [vr["time"]], [1.0])
        assert status == ERROR and "independent variable" in log
        status, log = q.status_of(q.fmu.setFloat64, [vr["m"]], [2.0])
        assert status == ERROR and '"m"' in log and "fixed" in log
        status, log = q.status_of(q.fmu.fmi3GetFloat64, q.fmu.component,
                                  (ctypes.c_uint * 1)(vr["x"]), 1, (ctypes.c_double * 2)(), 2)
        assert status == ERROR and "2 values for 1 value references" in log
        status, log = q.status_of(q.fmu.getBoolean, [vr["x"]])
        assert status == ERROR and '"x"' in log and "Float64" in log
        status, log = q.status_of(q.fmu.doStep, 0.0, 0.01)
        assert status == ERROR and "does not match" in log
        for t in (0.25, 0.26, 0.27):
            assert q.fmu.doStep(t, 0.01) == (False, False, False, pytest.approx(t + 0.01, abs=1e-15))
        before = len(q.messages)
        try:
            q.fmu.doStep(0.28, 0.01)
            raised = None
        except FMICallException as exc:
            raised = exc.status
        assert raised == DISCARD and "singularity" in " ".join(m for _, m in q.messages[before:])
        # fmpy raises before returning the flags: the layer's answer is read through its own call
        reached = q.fmu.getFloat64([vr["time"]])[0]
        assert 0.28 < reached < 0.29
        assert q.fmu.getFloat64([vr["theta"]])[0] < math.pi / 2
        status, log = q.status_of(q.fmu.doStep, reached, 0.01)
        assert status == ERROR and "terminateSimulation" in log
        q.fmu.terminate()
        status, log = q.status_of(q.fmu.doStep, reached, 0.01)
        assert status == ERROR and "Terminated" in log
    finally:
        q.free()


def test_fmu_state_roundtrip_and_no_fmi2_states(artefacts, fmi3, tmp_path):
    """fmi3Get/Set/Serialize/DeserializeFMUState restore the plant bit for bit; a serialized
    FMI 2.0 state of the same binary is refused by the FMI 3.0 layer (the layers never mix),
    and so is a Model Exchange state in a Co-Simulation instance."""
    from fmpy.fmi2 import FMU2Slave

    q = Instance(fmi3["QuadPlant.fmu"], tmp_path)
    me = Instance(fmi3["QuadPlant.fmu"], tmp_path, interface="ModelExchange", name="me")
    try:
        q.fmu.setFloat64([q.vr["Ub"], q.vr["Mx"]], [9.0, 0.02])
        q.fmu.enterInitializationMode(startTime=0.0)
        q.fmu.exitInitializationMode()
        q.fmu.doStep(0.0, 0.1)
        outputs = [q.vr[n] for n in ("x", "z", "phi", "p", "time")]
        state = q.fmu.getFMUState()
        blob = q.fmu.serializeFMUState(state)
        saved = q.fmu.getFloat64(outputs)
        q.fmu.doStep(0.1, 0.1)
        after = q.fmu.getFloat64(outputs)
        q.fmu.setFMUState(q.fmu.deserializeFMUState(blob))
        assert q.fmu.getFloat64(outputs) == saved
        q.fmu.doStep(0.1, 0.1)
        assert q.fmu.getFloat64(outputs) == after
        q.fmu.freeFMUState(state)

        me_blob = me.fmu.serializeFMUState(me.fmu.getFMUState())
        status, log = q.status_of(lambda: q.fmu.setFMUState(q.fmu.deserializeFMUState(me_blob)))
        assert status == ERROR and "Model Exchange" in log

        unzipdir = extract(str(artefacts["QuadPlant.fmu"]), str(tmp_path / "fmi2"))
        md2 = read_model_description(str(artefacts["QuadPlant.fmu"]))
        fmu2 = FMU2Slave(guid=md2.guid, unzipDirectory=unzipdir, modelIdentifier="QuadPlant",
                         instanceName="fmi2")
        fmu2.instantiate()
        blob2 = fmu2.serializeFMUstate(fmu2.getFMUstate())
        fmu2.freeInstance()
        status, log = q.status_of(q.fmu.deserializeFMUState, blob2)
        assert status == ERROR and ("FMI 2.0 and 3.0" in log or "expected" in log), log
    finally:
        me.free()
        q.free()


@pytest.mark.parametrize("model", list(CONTROLLERS))
def test_controllers_have_no_model_exchange_nor_event_mode(fmi3, model, tmp_path):
    """Co-Simulation only, without event mode: asking for either is refused with the reason."""
    md = read_model_description(str(fmi3[f"{model}.fmu"]))
    assert md.modelExchange is None and md.coSimulation.hasEventMode is False
    unzipdir = extract(str(fmi3[f"{model}.fmu"]), str(tmp_path / model))
    messages = []
    slave = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=model, instanceName="c")
    with pytest.raises(Exception, match="instantiate"):
        slave.instantiate(eventModeUsed=True, logMessage=lambda e, s, c, m: messages.append(m.decode()))
    assert any("hasEventMode=false" in m for m in messages)
    model_exchange = FMU3Model(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=model, instanceName="c")
    with pytest.raises(Exception, match="instantiate"):
        model_exchange.instantiate(logMessage=lambda e, s, c, m: messages.append(m.decode()))
    assert any("no Model Exchange interface" in m for m in messages)


@pytest.mark.parametrize("parameter_set", ["example1", "example2"])
def test_examples_fmi3_archive_bitwise_fmi2_archive(artefacts, fmi3, parameter_set, tmp_path):
    """Examples 1 and 2, 20 s at 1 ms, every step recorded: the master's results through the FMI
    3.0 archive are bitwise those through the FMI 2.0 archive (same binaries, same step loop),
    also as written results files; Example 2's supervisor does act."""
    from quadfmi.master import simulate

    runs = {}
    for version, ssp in (("fmi2", artefacts["arrowhead.ssp"]), ("fmi3", fmi3["arrowhead.ssp"])):
        runs[version] = simulate(ssp, parameter_set=parameter_set, stop_time=20.0, step=0.001,
                                 results_file=tmp_path / f"{version}.npy")
    assert len(runs["fmi2"]) == 20001
    assert runs["fmi2"].dtype == runs["fmi3"].dtype
    assert_same_bytes(runs["fmi2"], runs["fmi3"])
    assert_same_bytes((tmp_path / "fmi2.npy"), (tmp_path / "fmi3.npy"), "fmi2.npy against fmi3.npy")
    if parameter_set == "example2":
        assert runs["fmi3"]["follower2_supervisor.active"].any()


def test_tunable_parameters_in_step_mode(fmi3, tmp_path):
    """A supervisor with a neighbour 1 m ahead (inside d* = 1.5 m): ``enabled`` and ``d_star``
    (tunable) set in StepMode act from the next fmi3DoStep; ``method`` (fixed) and a ``d_star``
    its rule refuses are fmi3Error naming them, and change nothing."""
    s = Instance(fmi3["CollisionSupervisor.fmu"], tmp_path)
    try:
        vr = s.vr
        s.fmu.setBoolean([vr[f"n{k}_enabled"] for k in range(2, 6)], [False] * 4)
        s.fmu.setFloat64([vr["z"], vr["n1_x"], vr["n1_z"], vr["Ub_cmd"]], [-5.0, 1.0, -5.0, 9.81])
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        t = 0.0
        for set_them, active in ((lambda: None, True), (lambda: s.fmu.setBoolean([vr["enabled"]], [False]), False),
                                 (lambda: s.fmu.setBoolean([vr["enabled"]], [True]), True),
                                 (lambda: s.fmu.setFloat64([vr["d_star"]], [0.5]), False)):
            before = s.fmu.getBoolean([vr["active"]])
            set_them()
            assert s.fmu.getBoolean([vr["active"]]) == before
            s.fmu.doStep(t, 0.001)
            t += 0.001
            assert s.fmu.getBoolean([vr["active"]]) == [active]
        status, log = s.status_of(s.fmu.setInt32, [vr["method"]], [1])
        assert status == ERROR and '"method"' in log and "fixed" in log
        status, log = s.status_of(s.fmu.setFloat64, [vr["d_star"]], [-1.0])
        assert status == ERROR and "d_star" in log and "keeps 0.5" in log
        assert s.fmu.getFloat64([vr["d_star"]]) == [0.5] and s.fmu.getInt32([vr["method"]]) == [0]
    finally:
        s.free()
