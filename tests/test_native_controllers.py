"""The native controller FMUs at the FMU level, through fmpy: standards checks, no libpython,
every bad call answered with fmi2Error/fmi2Discard and its logged cause, FMU state, and the
rebuild from the FMU's own ``sources/`` with CMake alone.

The models: ``GainController`` (the layer's law-independent test model, tests/gain_controller.py,
built here) and the three controllers built from the laws by ``quadfmi build`` (native).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime
from fmpy.validation import validate_fmu

from gain_controller import law, write_gain_controller
from quadfmi.fmu.controllers import FMUInstance, build_native_fmus
from quadfmi.fmu.native_build import cmake_executable, fmi_headers_dir
from quadfmi.laws.interfaces import CONTROLLERS
from quadfmi.paths import build_dir

OK, DISCARD, ERROR = 0, 2, 3
MODELS = ["GainController", *CONTROLLERS]


@pytest.fixture(scope="module")
def gain_fmu() -> Path:
    sources = write_gain_controller(build_dir() / "codegen-tests" / "GainController")
    return build_native_fmus({"GainController": sources["modelDescription.xml"].parent},
                             build_dir() / "tests-native" / "fmus",
                             build_dir() / "cmake" / "tests-native")[0]


@pytest.fixture
def native_fmu(request, gain_fmu):
    """model identifier -> its native FMU (the laws' controllers built only when asked for)."""
    def get(model: str) -> Path:
        if model == "GainController":
            return gain_fmu
        return request.getfixturevalue("controller_fmus")[f"{model}.fmu"]
    return get


def call(inst: FMUInstance, fn, *args):
    """(status, the messages logged by the call); fn may also return a raw FMI status."""
    before = len(inst.messages)
    try:
        result = fn(*args)
        status = result if isinstance(result, int) else OK
    except FMICallException as exc:
        status = exc.status
    return status, " | ".join(m for _, _, m in inst.messages[before:])


def first(md, causality, type_="Real"):
    return next((v.name for v in md.modelVariables if v.causality == causality and v.type == type_), None)


# ------------------------------------------------------------------------------------------------
# standards and binaries

@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_and_toolbox_checker(native_fmu, model):
    path = native_fmu(model)
    assert validate_fmu(str(path)) == []
    res = subprocess.run([shutil.which("fmutool"), "-input", str(path), "-check"], capture_output=True,
                         text=True, timeout=120)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log
    assert "compliant with FMI-2.0" in log and "No semantic error" in log, log
    md = read_model_description(str(path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.modelExchange is None


@pytest.mark.parametrize("model", MODELS + ["QuadPlant"])
def test_no_libpython_in_native_binaries(native_fmu, plant_fmu_only, tmp_path, model):
    path = plant_fmu_only if model == "QuadPlant" else native_fmu(model)
    with zipfile.ZipFile(path) as zf:
        binary = tmp_path / f"{model}.so"
        binary.write_bytes(zf.read(f"binaries/linux64/{model}.so"))
        assert not any(n.startswith("resources/") for n in zf.namelist())   # needs no resources
    dynamic = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = [line for line in dynamic.splitlines() if "(NEEDED)" in line]
    assert needed and not [line for line in needed if "python" in line.lower()], needed


# ------------------------------------------------------------------------------------------------
# GainController: the semantics, each bad call

def test_sampled_data_semantics(gain_fmu):
    inst = FMUInstance(gain_fmu, "gain", start_time=2.0, real=dict(u0=1.5, u1=3.0, k=4.0),
                       integer=dict(n=2))
    vr = inst.vr
    try:
        assert inst.get(["y0", "y1"]) == list(law(2.0, 1.5, 3.0, 4.0, 2, True)[:2])   # at the start time
        assert inst.fmu.getBoolean([vr["active"]]) == [True]
        inst.set(real=dict(u0=-1.0))
        inst.fmu.doStep(2.0, 0.5)                        # outputs from the inputs held at t = 2
        assert inst.get(["y0", "y1"]) == list(law(2.0, -1.0, 3.0, 4.0, 2, True)[:2])
        assert inst.fmu.getBoolean([vr["active"]]) == [False]
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 2.5
        inst.fmu.doStep(2.5, 0.5)                        # the FMU is at t + h
        assert inst.get(["y0"]) == [law(2.5, -1.0, 3.0, 4.0, 2, True)[0]]
        assert inst.fmu.getInteger([vr["n"]]) == [2]
    finally:
        inst.free()


def test_bad_parameters_log_every_rule_and_refuse_to_step(gain_fmu):
    inst = FMUInstance(gain_fmu, "badgain", real=dict(k=0.0), integer=dict(n=0), initialize=False)
    try:
        status, text = call(inst, inst.fmu.exitInitializationMode)
        assert status == ERROR
        errors = [(c, m) for s, c, m in inst.messages if s == ERROR]
        assert [m.split("invalid parameter: ")[1] for _, m in errors] == ["k = 0 must be > 0", "n = 0 must be >= 1"]
        assert all(c == "logStatusError" and "badgain" in m for c, m in errors)
        status, text = call(inst, inst.fmu.doStep, 0.0, 0.1)
        assert status == ERROR and "out of order" in text
        inst.set(real=dict(k=1e-300), integer=dict(n=1))  # still in initialization mode: correctable
        inst.fmu.exitInitializationMode()
        inst.fmu.doStep(0.0, 0.1)
    finally:
        inst.free()


@pytest.mark.parametrize("label, action, status, words", [
    ("NaN input", lambda f, vr: f.setReal([vr["u0"]], [math.nan]), ERROR, ["non-finite", '"u0"']),
    ("inf input", lambda f, vr: f.setReal([vr["u1"]], [-math.inf]), ERROR, ["non-finite", '"u1"']),
    ("set an output", lambda f, vr: f.setReal([vr["y0"]], [1.0]), ERROR, ['"y0"', "cannot be set"]),
    ("set a Boolean output", lambda f, vr: f.setBoolean([vr["active"]], [True]), ERROR, ['"active"', "cannot be set"]),
    ("parameter after init", lambda f, vr: f.setReal([vr["k"]], [3.0]), ERROR, ['"k"', "fixed"]),
    ("Integer parameter after init", lambda f, vr: f.setInteger([vr["n"]], [3]), ERROR, ['"n"', "fixed"]),
    ("unknown vr", lambda f, vr: f.getReal([999]), ERROR, ["unknown value reference 999"]),
    ("Real through getBoolean", lambda f, vr: f.getBoolean([vr["y0"]]), ERROR, ['"y0"', "is a Real variable"]),
    ("Boolean through setReal", lambda f, vr: f.setReal([vr["enabled"]], [0.0]), ERROR, ['"enabled"', "Boolean"]),
    ("h = 0", lambda f, vr: f.doStep(0.0, 0.0), ERROR, ["step size h = 0", "positive"]),
    ("h < 0", lambda f, vr: f.doStep(0.0, -1e-3), ERROR, ["step size h = -0.001"]),
    ("h = NaN", lambda f, vr: f.doStep(0.0, math.nan), ERROR, ["step size h = nan"]),
    ("not the FMU's time", lambda f, vr: f.doStep(0.25, 1e-3), ERROR, ["communication point t = 0.25", "does not match"]),
    ("Model Exchange call", lambda f, vr: f.dll.fmi2GetDerivatives(ctypes.c_void_p(f.component), None,
                                                                    ctypes.c_size_t(0)),
     ERROR, ["Model Exchange function", "Co-Simulation"]),
])
def test_bad_call_is_refused_and_changes_nothing(gain_fmu, label, action, status, words):
    inst = FMUInstance(gain_fmu, "calls", real=dict(u0=1.0, u1=2.0))
    try:
        before = inst.get(["u0", "u1", "k", "y0", "y1"])
        got, text = call(inst, action, inst.fmu, inst.vr)
        assert got == status, (label, text)
        for w in words:
            assert w in text, (label, w, text)
        assert inst.get(["u0", "u1", "k", "y0", "y1"]) == before
        inst.fmu.doStep(0.0, 1e-3)                 # still usable
    finally:
        inst.free()


def test_failing_law_discards_and_keeps_the_last_outputs(gain_fmu):
    """A NaN output (here sqrt of a negative u1) discards the step and keeps the last outputs;
    an infinite one (k u0 overflowing) is a value and passes (the supervisor's distance is +inf
    with no neighbour enabled)."""
    inst = FMUInstance(gain_fmu, "overflow", real=dict(u0=1.0, u1=1.0, k=4.0))
    try:
        inst.set(real=dict(u0=1.7e308))
        inst.fmu.doStep(0.0, 0.1)
        assert inst.get(["y0"]) == [math.inf]
        good = inst.get(["y0", "y1"])
        inst.set(real=dict(u0=1.0, u1=-1.0))
        status, text = call(inst, inst.fmu.doStep, 0.1, 0.1)
        assert status == DISCARD and "for the outputs y1;" in text and "overflow" in text, text
        assert any(c == "logStatusDiscard" for s, c, _ in inst.messages if s == DISCARD)
        assert inst.get(["y0", "y1"]) == good
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.1, abs=0.0)
        status, text = call(inst, inst.fmu.doStep, 0.1, 0.1)
        assert status == ERROR and "StepFailed" in text
        inst.fmu.terminate()
    finally:
        inst.release()


def test_calls_after_terminate(gain_fmu):
    inst = FMUInstance(gain_fmu, "term")
    try:
        inst.fmu.terminate()
        for fn, args in ((inst.fmu.doStep, (0.0, 0.1)), (inst.fmu.setReal, ([inst.vr["u0"]], [1.0])),
                         (inst.fmu.terminate, ()), (inst.fmu.exitInitializationMode, ())):
            status, text = call(inst, fn, *args)
            assert status == ERROR and "out of order" in text and "Terminated" in text, text
        assert inst.get(["y0"]) == [0.0]           # getReal stays allowed
    finally:
        inst.release()


# ------------------------------------------------------------------------------------------------
# FMU state

def test_fmu_state_roundtrip_and_foreign_or_crafted_states(gain_fmu, plant_fmu_only):
    inst = FMUInstance(gain_fmu, "state", real=dict(u0=0.123456789, k=3.0))
    plant = FMUInstance(plant_fmu_only, "plant")
    try:
        inst.fmu.doStep(0.0, 0.1)
        saved = inst.fmu.getFMUstate()
        blob = bytes(inst.fmu.serializeFMUstate(saved))
        y = inst.get(["y0"])
        inst.set(real=dict(u0=5.0))
        inst.fmu.doStep(0.1, 0.1)
        inst.fmu.setFMUstate(saved)
        assert inst.get(["y0", "u0"]) == [y[0], 0.123456789]
        inst.fmu.doStep(0.1, 0.1)                            # the restored time is 0.1
        # another FMU's state, in memory and serialized
        other = plant.fmu.getFMUstate()
        status, text = call(inst, inst.fmu.setFMUstate, other)
        assert status == ERROR and '"QuadPlant"' in text and "GainController" in text, text
        plant_blob = bytes(plant.fmu.serializeFMUstate(other))
        status, text = call(inst, inst.fmu.deSerializeFMUstate, plant_blob)
        assert status == ERROR and "is not a GainController FMU state" in text, text
        plant.fmu.freeFMUstate(other)
        # a crafted body: valid header, k = -1 (breaks the rule k > 0), u0 = NaN
        k_at = blob.find(struct.pack("<d", 3.0))
        u_at = blob.find(struct.pack("<d", 0.123456789))
        for at, value, words in ((k_at, -1.0, "k = -1 must be > 0"), (u_at, math.nan, "not finite")):
            crafted = blob[:at] + struct.pack("<d", value) + blob[at + 8:]
            status, text = call(inst, inst.fmu.deSerializeFMUstate, crafted)
            assert status == ERROR and words in text, text
        restored = inst.fmu.deSerializeFMUstate(blob)        # the untouched bytes are accepted
        inst.fmu.setFMUstate(restored)
        assert inst.get(["u0"]) == [0.123456789]
        inst.fmu.freeFMUstate(restored)
        inst.fmu.freeFMUstate(saved)
    finally:
        inst.free()
        plant.free()


# ------------------------------------------------------------------------------------------------
# sources/ rebuild the binary with CMake alone

def _real_cmake() -> str:
    """The cmake binary itself (the one on PATH may be a Python entry point)."""
    try:
        import cmake
        exe = Path(cmake.CMAKE_BIN_DIR) / "cmake"
        if exe.exists():
            return str(exe)
    except ImportError:
        pass
    return cmake_executable()


@pytest.mark.parametrize("model", MODELS)
def test_rebuild_from_the_fmus_sources(native_fmu, model, tmp_path):
    path = native_fmu(model)
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path / "fmu")
    sources = tmp_path / "fmu" / "sources"
    assert not [p for p in sources.iterdir() if p.suffix == ".py"]
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}         # no Python environment, no CasADi
    cmake = _real_cmake()
    subprocess.run([cmake, "-S", str(sources), "-B", str(tmp_path / "build"), "-DCMAKE_BUILD_TYPE=Release",
                    f"-DFMI2_INCLUDE_DIR={fmi_headers_dir()}"], check=True, capture_output=True, env=env)
    subprocess.run([cmake, "--build", str(tmp_path / "build")], check=True, capture_output=True, env=env)
    shutil.copy(tmp_path / "build" / f"{model}.so", tmp_path / "fmu" / "binaries" / "linux64" / f"{model}.so")
    md = read_model_description(str(path))
    inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    results = []
    for where in (path, tmp_path / "fmu"):
        inst = FMUInstance(where, "rebuilt", unzip_dir=None if where == path else str(where))
        try:
            rows = []
            for k in range(5):
                inst.set(real={name: 0.1 * (k + 1) * (i + 1) for i, name in enumerate(inputs)})
                inst.fmu.doStep(k * 0.01, 0.01)
                rows.append([struct.pack("<d", v) for v in inst.get(outputs)])
            results.append(rows)
        finally:
            inst.free()
    assert results[0] == results[1]                     # bitwise the shipped binary's outputs


# ------------------------------------------------------------------------------------------------
# the paper's examples: native against pythonfmu controllers in the project's master

@pytest.mark.parametrize("parameter_set", ["example1", "example2", "cbf"])
def test_examples_native_against_python_controllers(artefacts, python_artefacts, parameter_set):
    """Examples 1 and 2 and the barrier filter's set ``cbf`` (its own attitude gains, the
    reciprocal wiring), 11 s at 1 ms (both of Example 2's activations, the second ending at
    10.255 s), every step recorded: the plants' positions with the native controllers against
    those with the pythonfmu ones (the laws themselves), within the 1e-9 m issue 9 asks for (the
    laws agree to 1e-12 relative per call, tests/test_codegen.py), and the supervisors'
    activations identical step by step."""
    from quadfmi import engines

    native = engines.run_master(artefacts["arrowhead.ssp"], parameter_set, 11.0, 0.001)
    python = engines.run_master(python_artefacts["arrowhead.ssp"], parameter_set, 11.0, 0.001)
    assert len(native) == len(python) == 11001
    assert engines.position_gap(native, python, 0.001) <= 1e-9
    for quad in ("leader", "follower1", "follower2"):
        column = f"{quad}_supervisor.active"
        assert np.array_equal(native[column], python[column]), column
    if parameter_set != "example1":
        assert native["follower2_supervisor.active"].any()
