"""The three controller FMUs through fmpy: model descriptions, semantics, parameter errors, bundling.

Every shared behaviour runs against both variants (``native``: generated from the laws to C over
the shared FMI layer, the default; ``python``: pythonfmu). Where the native FMUs are stricter the
expectation says so: a non-finite input is refused at fmi2SetReal, not at the next doStep.
"""

import math
import struct
import subprocess
import sys
import zipfile

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from quadfmi.fmu.controllers import FMUInstance, build_controller_fmus, build_native_controller_fmus
from quadfmi.laws import (FIGURE_EIGHT, PathParameters, slot_reference, supervisor_law,
                          tracking_values)
from quadfmi.laws.interfaces import CONTROLLERS, K

STATE = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
REF = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
       "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref"]
AD = ["ad_x", "ad_y", "ad_z", "ad_dot_x", "ad_dot_y", "ad_dot_z", "ad_ddot_x", "ad_ddot_y", "ad_ddot_z"]
GAINS = ["a1", "a2", "b1", "b2", "c1", "c2", "alpha", "beta", "gamma", "delta", "rho", "eta"]
DMAT = [f"{D}_{i}{j}" for D in ("D1", "D2") for i in (1, 2, 3) for j in (1, 2, 3)]
MODEL = ["m", "Jxx", "Jyy", "Jzz", "g"]
NB = [f"n{k}_{v}" for k in (1, 2) for v in ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")]

JERK = ["jx", "jy", "jz"]
#: the tracking controller's partials of a_d (evasive feedforward), appended to both tables
PARTIALS = [f"ad_{what}_{axis}" for what in ("dp", "dv", "dv_dot", "dv_dv") for axis in "xyz"]
NEIGHBOUR = ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"]
EXPECTED = {
    "FormationReference.fmu": dict(
        parameter=["path", "center_x", "center_y", "radius", "omega", "phase", "altitude",
                   "start_x", "start_y", "speed_x", "speed_y", "offset_x", "offset_y",
                   "goal_offset_x", "goal_offset_y", "transition_start", "transition_duration"],
        input=[], output=REF + ["eta"]),
    "TrackingController.fmu": dict(
        parameter=GAINS + DMAT + MODEL, input=STATE + REF,
        output=["Ub", "Mx", "My", "Mz", "phi_d", "theta_d", "psi_d"] + AD + PARTIALS),
    "CollisionSupervisor.fmu": dict(
        # the first table, then what was appended (value references of the first kept)
        parameter=["enabled", "n1_enabled", "n2_enabled", "d_star", "k1", "k2"] + DMAT + MODEL
        + [f"n{k}_enabled" for k in range(3, K + 1)] + ["method", "d_s", "cbf_k0", "cbf_k1", "cbf_a_max"]
        + [f"n{k}_share" for k in range(1, K + 1)] + ["cbf_turn", "cbf_margin", "cbf_snap", "cbf_jerk", "cbf_age_max"],
        input=STATE + ["Ub_cmd", "Mx_cmd", "My_cmd", "Mz_cmd"] + AD + NB
        + [f"n{k}_{v}" for k in (1, 2) for v in JERK + AD]
        + [f"n{k}_{v}" for k in range(3, K + 1) for v in NEIGHBOUR + JERK + AD] + PARTIALS
        + [f"n{k}_age" for k in range(1, K + 1)],
        output=["Ub", "Mx", "My", "Mz", "distance", "a_cmd_x", "a_cmd_y", "a_cmd_z", "active"] + JERK
        + [f"ad_{o}_applied_{a}" for o in ("dot", "ddot") for a in "xyz"]),
}


def bits(values):
    return [struct.pack("<d", v) for v in values]


# The native FMUs evaluate CasADi's C of the traced law, whose operation order differs from the
# Python law's by reassociation: they agree to the norm tests/test_codegen.py checks,
# max |y_native - y_python| <= 1e-12 max |y_python|. The pythonfmu FMUs run the law itself.
REL = 1e-12


def assert_law_outputs(got, want, variant):
    if variant == "python":
        assert bits(got) == bits(want)
    else:
        scale = max(max(abs(w) for w in want), 1e-300)
        assert max(abs(g - w) for g, w in zip(got, want)) <= REL * scale, (got, want)


@pytest.fixture(params=["native", "python"])
def variant(request):
    return request.param


@pytest.fixture
def variant_fmus(request, variant):
    """The controller FMUs of one variant, by file name."""
    return request.getfixturevalue({"native": "controller_fmus", "python": "python_controller_fmus"}[variant])


@pytest.mark.parametrize("name", EXPECTED)
def test_model_description(variant_fmus, name):
    path = variant_fmus[name]
    assert validate_fmu(str(path)) == []
    inst = FMUInstance(path, "md")
    try:
        for causality, names in EXPECTED[name].items():
            got = [v.name for v in inst.md.modelVariables if v.causality == causality]
            assert got == names, causality
        for v in inst.md.modelVariables:
            if v.type == "Real":
                assert v.unit, v.name            # SI units on every Real
        # outputs are InitialUnknowns (calculated at the end of initialization)
        assert len(inst.md.initialUnknowns) == len(EXPECTED[name]["output"])
        assert inst.md.coSimulation.canHandleVariableCommunicationStepSize
    finally:
        inst.free()


@pytest.mark.parametrize("name", EXPECTED)
def test_fmu_bundles_the_laws(python_controller_fmus, name):
    with zipfile.ZipFile(python_controller_fmus[name]) as z:
        names = set(z.namelist())
    for module in ("__init__", "reference", "flatness", "attitude", "tracking", "supervisor", "params"):
        assert f"resources/quadfmi_laws/{module}.py" in names
    assert "resources/quadfmi_fmubase.py" in names
    assert "binaries/linux64/pythonfmu-export.so" in names      # behind the status shim


def test_fmus_run_without_the_quadfmi_package(variant_fmus, tmp_path):
    """In a fresh interpreter where ``import quadfmi`` fails, the FMUs still load and step."""
    code = f"""
import sys
sys.modules['quadfmi'] = None            # any import of quadfmi raises ImportError
from fmpy import simulate_fmu
for p in {[str(p) for p in variant_fmus.values()]!r}:
    r = simulate_fmu(p, stop_time=0.01, step_size=0.001)
    assert len(r) > 0
print('ok')
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr


def test_reference_fmu_semantics(variant_fmus, variant):
    """After init: the reference at the start time; after doStep(t, h): at t (held over the step)."""
    path = variant_fmus["FormationReference.fmu"]
    outs = REF + ["eta"]
    pp = PathParameters(path=FIGURE_EIGHT, radius=6.0, omega=0.5, phase=0.3)
    inst = FMUInstance(path, "ref", start_time=2.0, integer=dict(path=FIGURE_EIGHT),
                       real=dict(radius=6.0, omega=0.5, phase=0.3, offset_x=-1.0, offset_y=1.0))
    try:
        assert_law_outputs(inst.get(outs), slot_reference(pp, 2.0, -1.0, 1.0), variant)
        for k in range(3):
            t = 2.0 + k * 0.01
            inst.fmu.doStep(t, 0.01)
            assert_law_outputs(inst.get(outs), slot_reference(pp, t, -1.0, 1.0), variant)
    finally:
        inst.free()
    inst = FMUInstance(path, "paper", real=dict(offset_x=-1.0, offset_y=-1.0))
    try:
        assert inst.get(["x_ref", "y_ref", "z_ref"]) == pytest.approx([11.0, -1.0, -5.0], abs=1e-14)
    finally:
        inst.free()


def test_tracking_controller_fmu_is_the_law(variant_fmus, variant):
    path = variant_fmus["TrackingController.fmu"]
    state = [12.0, 2.0, -4.5, 0.3, -0.2, 0.1, 0.05, -0.04, 0.01, 0.2, -0.1, 0.05]
    ref = list(slot_reference(PathParameters(), 0.0, -1.0, 1.0)[:15])
    gains = dict(zip(GAINS, [1.1, 0.9, 1.2, 0.8, 1.3, 0.7, 0.9, 1.1, 1.2, 0.8, 2.1, 0.95]))
    inst = FMUInstance(path, "ctl", real={**gains, **dict(zip(STATE + REF, state + ref)), "D1_12": 0.5, "D1_21": 0.5},
                       initialize=False)
    try:
        inst.fmu.exitInitializationMode()
        D1 = (5.0, 0.5, 0.0, 0.5, 5.0, 0.0, 0.0, 0.0, 5.0)
        D2 = (5.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 5.0)
        model = (1.0, 0.125 / 4, 0.125 / 4, 0.25 / 4, 9.81)
        want = tracking_values(state, ref, tuple(gains.values()), D1, D2, model)
        pick = [0, 1, 2, 3, 4, 5, 6] + list(range(13, 34))
        outs = EXPECTED["TrackingController.fmu"]["output"]
        assert_law_outputs(inst.get(outs), [want[i] for i in pick], variant)       # right after init
        state[0] += 0.5
        inst.set(real=dict(zip(STATE, state)))
        inst.fmu.doStep(0.0, 0.001)
        want = tracking_values(state, ref, tuple(gains.values()), D1, D2, model)
        assert_law_outputs(inst.get(outs), [want[i] for i in pick], variant)       # command for t
    finally:
        inst.free()


def supervisor_inputs(dist, command):
    state = [0.0, 0.0, -5.0, 0.4, 0.0, 0.0, 0.03, -0.02, 0.0, 0.1, 0.0, 0.0]
    ad = [0.3, -0.1, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    n1 = [dist, 0.0, -5.0, -0.4, 0.0, 0.0, 0.0, 0.0, 0.0]
    n2 = [-10.0, 3.0, -5.0] + [0.0] * 6
    partials = [-1.5, -0.9, -1.8, -1.2, -1.1, -1.4, 0.3, -0.2, 0.1, 0.4, 0.25, -0.3]
    return dict(zip(STATE + ["Ub_cmd", "Mx_cmd", "My_cmd", "Mz_cmd"] + AD + NB + PARTIALS,
                    state + command + ad + n1 + n2 + partials))


def test_supervisor_fmu_passes_through_bitwise_and_evades(variant_fmus, variant):
    path = variant_fmus["CollisionSupervisor.fmu"]
    command = [9.8100000000000005, -0.0, 5e-324, -1.2345678901234567e-5]   # -0, a denormal
    cmd_out = ["Ub", "Mx", "My", "Mz"]
    unused = {f"n{k}_enabled": False for k in range(3, K + 1)}   # slots 3.. not wired here
    inst = FMUInstance(path, "sup", real=supervisor_inputs(3.0, command), boolean=unused)
    vr_active = inst.vr["active"]
    try:
        assert bits(inst.get(cmd_out)) == bits(command)
        assert inst.fmu.getBoolean([vr_active]) == [False]
        assert inst.get(["distance"]) == [3.0]
        inputs = supervisor_inputs(1.0, command)
        inst.set(real=inputs)
        inst.fmu.doStep(0.0, 0.001)
        assert inst.fmu.getBoolean([vr_active]) == [True]
        v = [inputs[k] for k in STATE]
        want = supervisor_law(v, command, [inputs[k] for k in AD[:3]], [inputs[k] for k in AD[3:6]],
                              [inputs[k] for k in AD[6:]], [[inputs[k] for k in NB[:9]], [inputs[k] for k in NB[9:]]],
                              partials=[inputs[k] for k in PARTIALS])
        got = inst.get(cmd_out + ["distance", "a_cmd_x", "a_cmd_y", "a_cmd_z"])
        assert_law_outputs(got, list(want[2:6]) + [want[1]] + list(want[6:9]), variant)
        assert got[5] < inputs["ad_x"]                  # pushed away from the neighbour ahead
    finally:
        inst.free()
    # disabled: never active, still reports the distance; a disabled slot is ignored
    for params, active, dist in ((dict(enabled=False), False, 1.0), (dict(n1_enabled=False), False, None)):
        inst = FMUInstance(path, "sup_off", real=supervisor_inputs(1.0, command), boolean={**unused, **params})
        try:
            assert inst.fmu.getBoolean([vr_active]) == [active]
            assert bits(inst.get(cmd_out)) == bits(command)
            if dist is None:
                assert inst.get(["distance"])[0] == pytest.approx(math.hypot(10.0, 3.0))
            else:
                assert inst.get(["distance"]) == [dist]
        finally:
            inst.free()


def test_tunable_parameters_change_the_next_step(variant_fmus):
    """``enabled`` and ``d_star`` set between two steps: the outputs stay as they were until the
    next step, which computes them with the new values; a fixed parameter is refused."""
    command = [9.81, 0.0, 0.0, 0.0]
    unused = {f"n{k}_enabled": False for k in range(3, K + 1)}
    inst = FMUInstance(variant_fmus["CollisionSupervisor.fmu"], "tuned", real=supervisor_inputs(1.0, command),
                       boolean=unused)
    f, vr = inst.fmu, inst.vr
    try:
        t = 0.0
        for parameters, active in (({}, True), ({"enabled": False}, False), ({"enabled": True}, True),
                                   ({"d_star": 0.5}, False), ({"d_star": 3.0}, True)):
            before = f.getBoolean([vr["active"]])
            for name, value in parameters.items():
                (f.setBoolean if name == "enabled" else f.setReal)([vr[name]], [value])
            assert f.getBoolean([vr["active"]]) == before
            f.doStep(t, 0.001)
            t += 0.001
            assert f.getBoolean([vr["active"]]) == [active], parameters
            if not active:
                assert inst.get(["Ub", "Mx", "My", "Mz"]) == command
    finally:
        inst.free()


def test_instances_do_not_interfere(variant_fmus):
    path = variant_fmus["TrackingController.fmu"]
    ref = dict(zip(REF, slot_reference(PathParameters(), 0.0)[:15]))
    a = FMUInstance(path, "a", real={**ref, "x": 11.0, "a1": 2.0})
    b = FMUInstance(path, "b", real={**ref, "x": 11.0})
    try:
        ua, ub = a.get(["Ub"])[0], b.get(["Ub"])[0]
        assert ua != ub
        b.fmu.doStep(0.0, 0.001)
        a.fmu.doStep(0.0, 0.001)
        assert (a.get(["Ub"])[0], b.get(["Ub"])[0]) == (ua, ub)
    finally:
        a.free()
        b.free()


BAD = [
    ("FormationReference.fmu", dict(integer=dict(path=5)), "path"),
    ("FormationReference.fmu", dict(real=dict(radius=-1.0)), "radius"),
    ("FormationReference.fmu", dict(real=dict(omega=0.0)), "omega"),
    ("FormationReference.fmu", dict(integer=dict(path=1), real=dict(speed_x=0.0, speed_y=0.0)), "speed_x"),
] + [
    ("TrackingController.fmu", dict(real={g: v}), g) for g in GAINS for v in (0.0,)
] + [
    ("TrackingController.fmu", dict(real=dict(a1=-1.0)), "a1"),
    ("TrackingController.fmu", dict(real=dict(c1=5.0, c2=5.0)), "c1 + c2"),
    ("TrackingController.fmu", dict(real=dict(D1_12=1.0)), "D1 must be symmetric"),
    ("TrackingController.fmu", dict(real=dict(D2_23=1.0, D2_32=1.0 + 1e-6)), "D2 must be symmetric"),
    ("TrackingController.fmu", dict(real=dict(D1_12=6.0, D1_21=6.0)), "D1 must be positive definite"),
    ("TrackingController.fmu", dict(real=dict(D2_33=-5.0)), "D2 must be positive definite"),
    ("TrackingController.fmu", dict(real=dict(m=0.0)), "m ="),
    ("TrackingController.fmu", dict(real=dict(Jxx=-0.1)), "Jxx"),
    ("TrackingController.fmu", dict(real=dict(Jyy=0.0)), "Jyy"),
    ("TrackingController.fmu", dict(real=dict(Jzz=math.nan)), "Jzz"),
    ("CollisionSupervisor.fmu", dict(real=dict(d_star=0.0)), "d_star"),
    ("CollisionSupervisor.fmu", dict(real=dict(k1=-2.5)), "k1"),
    ("CollisionSupervisor.fmu", dict(real=dict(k2=0.0)), "k2"),
    ("CollisionSupervisor.fmu", dict(real=dict(D1_13=0.2)), "D1 must be symmetric"),
    ("CollisionSupervisor.fmu", dict(real=dict(D2_11=0.0)), "D2 must be positive definite"),
    ("CollisionSupervisor.fmu", dict(real=dict(m=-1.0)), "m ="),
    ("CollisionSupervisor.fmu", dict(real=dict(Jyy=-1.0)), "Jyy"),
]


@pytest.mark.parametrize("fmu, params, needle", BAD, ids=[f"{f.split('.')[0]}-{n}" for f, _, n in BAD])
def test_bad_parameter_gives_fmi2Error_with_its_message(variant_fmus, variant, fmu, params, needle):
    if variant == "native" and not all(math.isfinite(v) for v in params.get("real", {}).values()):
        # stricter: a non-finite value is refused at fmi2SetReal already, naming the parameter
        inst = FMUInstance(variant_fmus[fmu], "bad", initialize=False)
        try:
            with pytest.raises(FMICallException) as exc:
                inst.set(**params)
            assert exc.value.status == 3
            assert any(s == 3 and "non-finite" in m and needle in m for s, c, m in inst.messages)
        finally:
            inst.release()
        return
    inst = FMUInstance(variant_fmus[fmu], "bad", initialize=False, **params)
    try:
        with pytest.raises(FMICallException) as exc:
            inst.fmu.exitInitializationMode()
        assert exc.value.status == 3                      # fmi2Error, not fmi2Fatal
        errors = [m for s, c, m in inst.messages if s == 3]
        assert errors and all("invalid parameter" in m for m in errors)
        assert any(needle in m for m in errors), errors
        assert not [m for s, c, m in inst.messages if s == 4]    # no fatal report
        # the instance refuses to step, and works again after fmi2Reset with good parameters
        with pytest.raises(FMICallException) as exc:
            inst.fmu.doStep(0.0, 0.001)
        assert exc.value.status == 3
        inst.fmu.reset()
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        inst.fmu.exitInitializationMode()
        inst.fmu.doStep(0.0, 0.001)
    finally:
        inst.release()


def test_rebuild_only_when_sources_change(tmp_path, monkeypatch):
    """Both variants into one folder, one native compile: each rebuilt only when its sources
    changed, a missing artefact alone rebuilt, and a switch of variant replaces all three.
    Built for linux64 only: the platforms' own builds are tests/test_win64.py's. The rule is
    per FMU, so the table's two small laws show it (tracing the supervisor and compiling its
    1.7 MB of C at each native build here took 14 s of the test's 19.5 s of CPU)."""
    monkeypatch.delitem(CONTROLLERS, "CollisionSupervisor")

    def built(which):
        return build_controller_fmus(tmp_path / "fmus", variant=which, platforms="linux64")

    def times(paths):
        return [p.stat().st_mtime_ns for p in paths]

    before = None
    for which in ("python", "native"):
        first = built(which)
        stamps = times(first)
        if before is not None:                           # the other variant replaced all three
            assert all(t > b for t, b in zip(stamps, before))
        again = built(which)
        assert again == first and times(again) == stamps
        first[1].unlink()                                # a missing artefact is rebuilt, alone
        again = built(which)
        assert first[1].exists() and times(again[:1] + again[2:]) == stamps[:1] + stamps[2:]
        before = times(again)
    assert all(t > b for t, b in zip(times(built("python")), before))   # and back

    # the FMI 3.0 FMUs of the folder compile the sources the native FMI 2.0 ones were generated
    # from, without tracing the laws again; a generated file edited since is generated again
    generated = sorted((tmp_path / "codegen").glob("*/*"))
    assert {p.parent.name for p in generated if p.name == ".generated"} == set(CONTROLLERS)
    assert len(generated) == 6 * len(CONTROLLERS)
    def generated_times():
        return {p: p.stat().st_mtime_ns for p in generated}
    untouched = generated_times()
    from quadfmi.fmu import codegen
    generating = []
    generate = codegen.generate_controller_sources
    monkeypatch.setattr(codegen, "generate_controller_sources",
                        lambda model, out: generating.append(model) or generate(model, out))
    fmi3 = build_native_controller_fmus(tmp_path / "fmi3" / "fmus", fmi_version=3, work_dir=tmp_path,
                                        platforms="linux64")
    assert [p.name for p in fmi3] == [p.name for p in first]
    assert generated_times() == untouched and generating == []
    law = tmp_path / "codegen" / "FormationReference" / "FormationReference_law.c"
    text = law.read_text()
    law.write_text(text + "/* edited */\n")
    edited = generated_times()
    build_native_controller_fmus(tmp_path / "fmi3" / "fmus", fmi_version=3, work_dir=tmp_path, platforms="linux64",
                                 force=True)
    assert law.read_text() == text and generating == ["FormationReference"]
    assert {p for p, t in generated_times().items() if t != edited[p]} <= {law, law.with_name(".generated")}


@pytest.mark.parametrize("fmu, name", [("TrackingController.fmu", "vx"), ("CollisionSupervisor.fmu", "n2_ay")])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_input_gives_fmi2Error_not_nan(variant_fmus, variant, fmu, name, value):
    inst = FMUInstance(variant_fmus[fmu], "nan", logging_on=True)
    try:
        inst.fmu.doStep(0.0, 0.001)
        if variant == "native":          # stricter: refused at fmi2SetReal, naming the variable
            with pytest.raises(FMICallException) as exc:
                inst.set(real={name: value})
            assert any(s == 3 and "non-finite" in m and f'"{name}"' in m for s, c, m in inst.messages)
            inst.fmu.doStep(0.001, 0.001)                # the value was not applied
        else:                            # pythonfmu: accepted, refused at the next doStep
            inst.set(real={name: value})
            with pytest.raises(FMICallException) as exc:
                inst.fmu.doStep(0.001, 0.001)
            assert any(s == 3 and "invalid input" in m and name in m for s, c, m in inst.messages)
        assert exc.value.status == 3
        assert all(math.isfinite(v) for v in inst.get(["Ub", "Mx", "My", "Mz"]))   # outputs held
    finally:
        inst.release()


def test_processes_exit_cleanly(variant_fmus, tmp_path):
    """Load, step and free every controller FMU, then exit: no heap corruption at interpreter exit.

    pythonfmu's exit-time finalizer corrupted the heap when its library stayed loaded behind the
    shim ('corrupted double-linked list' in ~40% of such processes); the shim now unloads it.
    Five processes detect a 40% failure rate with probability 1 - 0.6^5 = 92%.
    """
    code = f"""
from quadfmi.fmu.controllers import FMUInstance
for p in {[str(p) for p in variant_fmus.values()]!r} * 2:
    inst = FMUInstance(p, "x")
    inst.fmu.doStep(0.0, 0.001)
    inst.free()
print("ok")
"""
    import os
    from quadfmi.paths import PROJECT_DIR
    env = dict(os.environ, PYTHONPATH=str(PROJECT_DIR))
    for _ in range(5):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                             timeout=120, env=env)
        assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]
        assert "corrupt" not in res.stderr and "free()" not in res.stderr, res.stderr[-2000:]


def test_invalid_calls_give_fmi2Error_and_change_nothing(variant_fmus):
    inst = FMUInstance(variant_fmus["CollisionSupervisor.fmu"], "calls",
                       real=supervisor_inputs(3.0, [9.81, 0.0, 0.0, 0.0]))
    f, vr = inst.fmu, inst.vr
    try:
        before = inst.get(["Ub", "distance"])
        cases = [   # (call, what each variant's message names)
            (lambda: f.setReal([vr["active"]], [1.0]), ["active"]),       # a Boolean through setReal
            (lambda: f.getReal([vr["enabled"]]), ["enabled"]),
            (lambda: f.getReal([10_000]), ["unknown value reference 10000"]),
            (lambda: f.setReal([vr["Ub"]], [1.0]), ["Ub", "cannot be set"]),     # an output
            (lambda: f.setReal([vr["m"]], [3.0]), ["m", "fixed"]),     # a fixed parameter after init
            (lambda: f.setBoolean([vr["n1_enabled"]], [False]), ["n1_enabled", "fixed"]),
            (lambda: f.setReal([vr["d_star"]], [-1.0]), ["d_star"]),     # a tunable one against its rule
        ]
        for call, words in cases:
            n = len(inst.messages)
            with pytest.raises(FMICallException) as exc:
                call()
            assert exc.value.status == 3
            errors = [m for s, c, m in inst.messages[n:] if s == 3]
            assert errors and all(w in errors[0] for w in words), (words, errors)
        f.doStep(0.0, 0.001)                                       # still works, nothing changed
        assert inst.get(["Ub", "distance"]) == before
        assert f.getBoolean([vr["active"]]) == [False]
    finally:
        inst.free()


def test_adapter_scripts_keep_their_globals(python_controller_fmus, tmp_path):
    """pythonfmu 0.7.0 releases an adapter script's globals once per instance it creates
    (``_base.pin_module_globals``): the references to that dict must not fall as instances come
    and go (when they reached zero, the interpreter crashed at exit).  In a fresh process, as a
    failure frees memory still in use."""
    code = f"""
import sys
from quadfmi.fmu.controllers import FMUInstance
for path, module in {[(str(python_controller_fmus[f"{m}.fmu"]), s) for m, s in
                      (("FormationReference", "formation_reference"), ("TrackingController", "tracking_controller"),
                       ("CollisionSupervisor", "collision_supervisor"))]!r}:
    counts = []
    for k in range(6):
        inst = FMUInstance(path, f"i{{k}}")
        inst.fmu.doStep(0.0, 0.001)
        inst.free()
        counts.append(sys.getrefcount(sys.modules[module].__dict__))
    assert counts == sorted(counts), (module, counts)
print("ok")
"""
    import os
    from quadfmi.paths import PROJECT_DIR
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(PROJECT_DIR)))
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]
