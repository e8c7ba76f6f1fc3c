"""Bad input to QuadPlant.fmu: each case runs in its own Python subprocess (so a crash fails the
test instead of killing the run) and must give the standard status and a logged message naming
the cause, never a crash and never NaN in the outputs.

Run one case by hand:  python tests/test_plant_bad_input.py <extracted FMU dir> <case>
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


# ------------------------------------------------------------------------------------------------
# the subprocess side

class Recorder:
    def __init__(self, plant):
        self.plant = plant
        self.events = {}

    def __call__(self, label, fn, *args):
        from fmpy.fmi1 import FMICallException

        before = len(self.plant.messages)
        try:
            result = fn(*args)
            status = OK
        except FMICallException as e:
            result, status = None, e.status
        self.events[label] = {"status": status,
                              "messages": [m for _, _, m in self.plant.messages[before:]]}
        return result

    def outputs_finite(self):
        from test_plant import OUTPUTS

        values = self.plant.fmu.getReal([self.plant.vr[k] for k in OUTPUTS[:12]])
        return all(math.isfinite(v) for v in values)


def raw(fmu, name, *args):
    """Call an FMI function of the loaded binary directly (also one fmpy's class for the other
    interface type does not offer); raise FMICallException like fmpy when status > warning."""
    import ctypes
    from fmpy.fmi1 import FMICallException

    f = getattr(fmu.dll, name)
    f.restype = ctypes.c_int
    status = f(ctypes.c_void_p(fmu.component), *args)
    if status > WARNING:
        raise FMICallException(function=name, status=status)
    return status


def _case(unzipdir: str, case: str) -> dict:
    sys.path.insert(0, str(HERE))
    from fmpy import read_model_description
    from test_plant import Plant

    md = read_model_description(unzipdir)
    out: dict = {}

    def plant(**kw):
        return Plant(unzipdir, md, **kw)

    if case == "nonfinite_input":
        p = plant(z0=-5.0)
        rec = Recorder(p)
        rec("set Ub nan", lambda: p.set(Ub=float("nan")))
        rec("set Mx inf", lambda: p.set(Mx=float("inf")))
        rec("set m nan", lambda: p.fmu.setReal([p.vr["m"]], [float("-inf")]))
        rec("doStep", p.fmu.doStep, 0.0, 0.1)
        out["z"] = p.get(["z"])[0]  # the rejected values were not applied: free fall from -5
        out["finite"] = rec.outputs_finite()
    elif case in ("mass_zero", "mass_negative", "inertia_zero", "inertia_not_pd", "pitch_initial",
                  "substep_zero"):
        params = {"mass_zero": dict(m=0.0), "mass_negative": dict(m=-1.0), "inertia_zero": dict(Jyy=0.0),
                  "inertia_not_pd": dict(Jxy=0.05),  # |Jxy| > sqrt(Jxx Jyy) = 0.03125
                  "pitch_initial": dict(theta0=math.pi / 2), "substep_zero": dict(max_substep=0.0)}[case]
        p = plant(init=False)
        rec = Recorder(p)
        p.fmu.setupExperiment(startTime=0.0)
        p.set(**params)
        p.fmu.enterInitializationMode()
        rec("exitInitializationMode", p.fmu.exitInitializationMode)
        rec("doStep", p.fmu.doStep, 0.0, 0.01)  # still in initialization mode: refused
        out["finite"] = rec.outputs_finite()
    elif case == "pitch_crossing":
        p = plant(theta0=1.5, q0=2.0)  # pitch rate 2 rad/s: reaches pi/2 after about 0.035 s
        rec = Recorder(p)
        rec("doStep", p.fmu.doStep, 0.0, 0.1)
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

        out["last_successful_time"] = p.fmu.getRealStatus(fmi2LastSuccessfulTime)
        out["terminated"] = p.fmu.getBooleanStatus(fmi2Terminated)
        out["theta"] = p.get(["theta"])[0]
        out["finite"] = rec.outputs_finite()
        rec("doStep again", p.fmu.doStep, out["last_successful_time"], 0.1)
        rec("terminate", p.fmu.terminate)
        me = plant(kind="ME", name="me")
        rec2 = Recorder(me)
        state = [0.0] * 12
        state[7] = math.pi / 2
        rec2("getDerivatives at pi/2", me.derivatives, state)
        rec.events.update(rec2.events)
    elif case == "step_nonpositive":
        p = plant()
        rec = Recorder(p)
        rec("doStep h=0", p.fmu.doStep, 0.0, 0.0)
        rec("doStep h<0", p.fmu.doStep, 0.0, -1e-3)
        rec("doStep h=nan", p.fmu.doStep, 0.0, float("nan"))
        rec("doStep wrong t", p.fmu.doStep, 0.5, 1e-3)
        rec("doStep ok", p.fmu.doStep, 0.0, 1e-3)
        out["finite"] = rec.outputs_finite()
    elif case == "out_of_order":
        p = plant(init=False)
        rec = Recorder(p)
        rec("doStep before init", p.fmu.doStep, 0.0, 1e-3)
        rec("exit before enter", p.fmu.exitInitializationMode)
        rec("terminate before init", p.fmu.terminate)
        p.fmu.setupExperiment(startTime=0.0)
        p.fmu.enterInitializationMode()
        p.fmu.exitInitializationMode()
        rec("setup after init", p.fmu.setupExperiment, None, 0.0)
        rec("set parameter after init", lambda: p.fmu.setReal([p.vr["m"]], [2.0]))
        rec("set output", lambda: p.fmu.setReal([p.vr["x"]], [1.0]))
        rec("unknown vr", lambda: p.fmu.getReal([9999]))
        import ctypes

        rec("ME call on CS", raw, p.fmu, "fmi2GetDerivatives", (ctypes.c_double * 12)(), ctypes.c_size_t(12))
        rec("doStep ok", p.fmu.doStep, 0.0, 1e-3)
        out["finite"] = rec.outputs_finite()
        rec("terminate", p.fmu.terminate)
        rec("doStep after terminate", p.fmu.doStep, 1e-3, 1e-3)
        rec("terminate twice", p.fmu.terminate)
        me = plant(kind="ME", name="me")
        rec2 = Recorder(me)
        rec2("short state array", lambda: me.fmu.setContinuousStates((ctypes.c_double * 3)(), 3))
        rec2("nan state", lambda: me.fmu.setContinuousStates((ctypes.c_double * 12)(float("nan")), 12))
        rec2("CS call on ME", raw, me.fmu, "fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), ctypes.c_int(1))
        rec.events.update(rec2.events)
    elif case == "substep_cap":
        p = plant(z0=-5.0, max_substep=1e-12)  # h = 1e-3 would need 1e9 RK4 substeps
        rec = Recorder(p)
        rec("doStep 1e9 substeps", p.fmu.doStep, 0.0, 1e-3)
        q = plant(z0=-5.0, name="long")  # max_substep = 1e-3: h = 1e6 would need 1e9 substeps
        rec2 = Recorder(q)
        rec2("doStep h=1e6", q.fmu.doStep, 0.0, 1e6)
        rec2("doStep at the cap", q.fmu.doStep, 0.0, 1000.0)  # 1e6 substeps: allowed
        rec.events.update(rec2.events)
        rec("doStep after the refusal", p.fmu.doStep, 0.0, 1e-10)  # nothing changed: still at t = 0
        out["z"] = p.get(["z"])[0]
        out["finite"] = rec.outputs_finite()
    elif case == "crafted_state":
        # unique values, so that their bytes can be found in the serialized state
        p = plant(x0=12.3456789012345, m=1.2345678901234, Jxx=0.0312345678901)
        rec = Recorder(p)
        p.fmu.doStep(0.0, 1e-3)
        blob = bytes(p.fmu.serializeFMUstate(p.fmu.getFMUstate()))

        def crafted(old, new):
            import struct

            at = blob.find(struct.pack("<d", old))
            assert at >= 0, old
            return blob[:at] + struct.pack("<d", new) + blob[at + 8:]

        x_now = p.get(["x"])[0]
        cases = {"x nan": crafted(x_now, float("nan")), "m -1": crafted(1.2345678901234, -1.0),
                 "m 0": crafted(1.2345678901234, 0.0), "Jxx -0.03": crafted(0.0312345678901, -0.03),
                 "Jxx inf": crafted(0.0312345678901, float("inf"))}
        fresh = plant(name="fresh")
        rec2 = Recorder(fresh)
        for label, data in cases.items():
            rec2(label, fresh.fmu.deSerializeFMUstate, data)
        rec2("untouched", fresh.fmu.deSerializeFMUstate, blob)
        out["x_fresh"] = fresh.get(["x"])[0]  # no crafted state was applied
        rec.events.update(rec2.events)
        out["finite"] = rec2.outputs_finite()
    else:
        raise SystemExit(f"unknown case {case}")
    out["events"] = rec.events
    return out


# ------------------------------------------------------------------------------------------------
# the pytest side

@pytest.fixture(scope="module")
def plant_dir(plant_fmu_only, tmp_path_factory):
    from fmpy import extract

    return extract(str(plant_fmu_only), str(tmp_path_factory.mktemp("QuadPlantBad")))


def run_case(plant_dir, case) -> dict:
    res = subprocess.run([sys.executable, __file__, plant_dir, case], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, f"case {case} died with {res.returncode}:\n{res.stdout}\n{res.stderr}"
    return json.loads(res.stdout.strip().splitlines()[-1])


def expect(events, label, status, *words):
    ev = events[label]
    assert ev["status"] == status, (label, ev)
    if status >= DISCARD:
        text = " ".join(ev["messages"]).lower()
        for w in words:
            assert w.lower() in text, (label, w, ev["messages"])


def test_nonfinite_input(plant_dir):
    r = run_case(plant_dir, "nonfinite_input")
    e = r["events"]
    expect(e, "set Ub nan", ERROR, "non-finite", '"Ub"')
    expect(e, "set Mx inf", ERROR, "non-finite", '"Mx"')
    expect(e, "set m nan", ERROR, "non-finite", '"m"')
    expect(e, "doStep", OK)
    assert r["z"] == pytest.approx(-5.0 + 9.81 * 0.1 ** 2 / 2, abs=1e-12)
    assert r["finite"]


@pytest.mark.parametrize("case,words", [
    ("mass_zero", ["mass m must be positive", "m = 0"]),
    ("mass_negative", ["mass m must be positive", "m = -1"]),
    ("inertia_zero", ["inertia J is not positive definite", "Jyy = 0"]),
    ("inertia_not_pd", ["inertia J is not positive definite", "Jxy = 0.05"]),
    ("pitch_initial", ["theta0", "singularity"]),
    ("substep_zero", ["max_substep"]),
])
def test_bad_parameters(plant_dir, case, words):
    r = run_case(plant_dir, case)
    e = r["events"]
    expect(e, "exitInitializationMode", ERROR, "fmi2ExitInitializationMode", *words)
    expect(e, "doStep", ERROR, "out of order", "InitializationMode")
    assert r["finite"]


def test_pitch_singularity(plant_dir):
    r = run_case(plant_dir, "pitch_crossing")
    e = r["events"]
    expect(e, "doStep", DISCARD, "singularity", "theta", "discarded")
    assert 0.0 < r["last_successful_time"] < 0.1
    assert r["terminated"] is True
    assert abs(r["theta"]) < math.pi / 2 and r["finite"]
    expect(e, "doStep again", ERROR, "out of order", "StepFailed")
    expect(e, "terminate", OK)
    expect(e, "getDerivatives at pi/2", DISCARD, "singularity", "theta")


def test_nonpositive_step(plant_dir):
    r = run_case(plant_dir, "step_nonpositive")
    e = r["events"]
    expect(e, "doStep h=0", ERROR, "step size h = 0", "positive")
    expect(e, "doStep h<0", ERROR, "step size h = -0.001", "positive")
    expect(e, "doStep h=nan", ERROR, "step size", "positive")
    expect(e, "doStep wrong t", ERROR, "communication point", "does not match")
    expect(e, "doStep ok", OK)
    assert r["finite"]


def test_calls_out_of_order(plant_dir):
    r = run_case(plant_dir, "out_of_order")
    e = r["events"]
    expect(e, "doStep before init", ERROR, "fmi2DoStep", "out of order", "Instantiated")
    expect(e, "exit before enter", ERROR, "fmi2ExitInitializationMode", "out of order")
    expect(e, "terminate before init", ERROR, "fmi2Terminate", "out of order")
    expect(e, "setup after init", ERROR, "fmi2SetupExperiment", "out of order", "StepComplete")
    expect(e, "set parameter after init", ERROR, '"m"', "fixed")
    expect(e, "set output", ERROR, '"x"', "cannot be set")
    expect(e, "unknown vr", ERROR, "unknown value reference 9999")
    expect(e, "ME call on CS", ERROR, "Model Exchange function", "Co-Simulation")
    expect(e, "doStep ok", OK)
    assert r["finite"]
    expect(e, "terminate", OK)
    expect(e, "doStep after terminate", ERROR, "out of order", "Terminated")
    expect(e, "terminate twice", ERROR, "fmi2Terminate", "out of order")
    expect(e, "short state array", ERROR, "12 states", "got 3")
    expect(e, "nan state", ERROR, "non-finite", '"x"')
    expect(e, "CS call on ME", ERROR, "Co-Simulation function", "Model Exchange")


def test_substep_cap(plant_dir):
    """A doStep that would need more than 1e6 RK4 substeps is refused at once, naming the cap
    (today's main ran 1e9 substeps: minutes, and the subprocess would time out)."""
    r = run_case(plant_dir, "substep_cap")
    e = r["events"]
    expect(e, "doStep 1e9 substeps", ERROR, "cap of 1000000 substeps", "max_substep = 1e-12")
    expect(e, "doStep h=1e6", ERROR, "cap of 1000000 substeps", "h = 1e+06")
    expect(e, "doStep at the cap", OK)
    expect(e, "doStep after the refusal", OK)
    assert r["z"] == pytest.approx(-5.0, abs=1e-15)   # the refused step changed nothing
    assert r["finite"]


def test_crafted_fmu_state_is_rejected(plant_dir):
    """A serialized state with a valid header but a crafted body fails the parameter and state
    checks of the plant (today's main accepted it and returned NaN from getReal)."""
    r = run_case(plant_dir, "crafted_state")
    e = r["events"]
    expect(e, "x nan", ERROR, "fmi2DeSerializeFMUstate", "not finite")
    expect(e, "m -1", ERROR, "mass m must be positive", "m = -1")
    expect(e, "m 0", ERROR, "mass m must be positive", "m = 0")
    expect(e, "Jxx -0.03", ERROR, "inertia J is not positive definite")
    expect(e, "Jxx inf", ERROR, "not finite")
    expect(e, "untouched", OK)
    assert r["x_fresh"] == 0.0 and r["finite"]


if __name__ == "__main__":
    print(json.dumps(_case(sys.argv[1], sys.argv[2])))
