"""QuadPlant.fmu against an independent NumPy model of eq. (3), through fmpy (no mocks).

Tolerances come from the numerics:
- hover and free fall: RK4 is exact for constant and quadratic-in-time solutions, so only
  rounding remains (a few ulps per step, summed over the steps);
- random flights: the global RK4 error is C h^4; it is estimated a posteriori from the run
  with half the substep (Richardson: err(h) ~ |y_h - y_{h/2}| * 16/15), and halving the
  substep must shrink the error by 16 within the asymptotic-regime slack (13, 19.5);
- ME vs CS: both evaluate the same C++ right-hand side, compiled without FP contraction,
  so one RK4 substep rebuilt in Python from fmi2GetDerivatives matches bitwise.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model, FMU2Slave

from quadfmi.fmu.callbacks import fmi2_callbacks

from bitwise import assert_same_bytes

STATES = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
OUTPUTS = STATES + ["ax", "ay", "az"]
DEFAULTS = dict(m=1.0, Jxx=0.125 / 4, Jyy=0.125 / 4, Jzz=0.25 / 4, Jxy=0.0, Jxz=0.0, Jyz=0.0, g=9.81,
                l=0.2, b=3.13e-5, d=7.5e-7)
PROJECT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------------------------------
# a thin driver over fmpy's FMU classes (also used by test_plant_bad_input.py in a subprocess)

def make_callbacks(messages: list):
    """fmi2CallbackFunctions whose logger appends (status, category, message) to ``messages``."""

    def logger(env, name, status, category, message):
        messages.append((int(status), (category or b"").decode(), (message or b"").decode().replace("%%", "%")))

    cb = fmi2_callbacks(logger)
    cb._keep = logger  # keep the Python function alive with the struct
    return cb


class Plant:
    """One QuadPlant instance (Co-Simulation or Model Exchange) with its parameters set and
    initialised. ``messages`` collects what the FMU logged."""

    def __init__(self, unzipdir, md, kind="CS", name="plant", init=True, rotor_mode=False, **params):
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU2Slave if kind == "CS" else FMU2Model
        self.kind = kind
        self.fmu = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="QuadPlant", instanceName=name)
        self.messages: list = []
        self.callbacks = make_callbacks(self.messages)
        self.fmu.instantiate(callbacks=self.callbacks)
        self.t = 0.0
        if init:
            self.fmu.setupExperiment(startTime=0.0)
            if rotor_mode:
                self.fmu.setBoolean([self.vr["rotor_mode"]], [True])
            self.set(**params)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            if kind == "ME":
                self.fmu.newDiscreteStates()
                self.fmu.enterContinuousTimeMode()

    def set(self, **values):
        if values:
            self.fmu.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names=OUTPUTS) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[k] for k in names]))

    def step(self, h):
        self.fmu.doStep(self.t, h)
        self.t += h  # the tests use h that are exact in binary or compare with the FMU's own time

    def derivatives(self, state) -> np.ndarray:
        x = (ctypes.c_double * 12)(*state)
        self.fmu.setContinuousStates(x, 12)
        dx = (ctypes.c_double * 12)()
        self.fmu.getDerivatives(dx, 12)
        return np.array(dx[:])

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def run_cs(plant: Plant, n_steps: int, h: float, inputs=None) -> np.ndarray:
    """Rows [t, outputs...] at t = k h, k = 0..n_steps (time counted in integer steps)."""
    rows = [np.concatenate([[0.0], plant.get()])]
    for k in range(n_steps):
        if inputs is not None:
            plant.set(**inputs(k))
        plant.fmu.doStep(k * h, h)
        rows.append(np.concatenate([[(k + 1) * h], plant.get()]))
    return np.array(rows)


# ------------------------------------------------------------------------------------------------
# independent NumPy model of eq. (3): L(xi) and J^-1 applied by linear solves, not closed forms

def rhs_numpy(s, Ub, M, m, J, g):
    x, y, z, vx, vy, vz, phi, th, psi, p, q, r = s
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    R = np.array([[ct * cp, cp * st * sf - cf * sp, cp * st * cf + sf * sp],
                  [ct * sp, cf * cp + st * sf * sp, -sf * cp + st * cf * sp],
                  [-st, ct * sf, ct * cf]])
    acc = R @ np.array([0.0, 0.0, -Ub]) / m + np.array([0.0, 0.0, g])
    Mxi = np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])  # w_b = M(xi) dxi/dt
    w = np.array([p, q, r])
    xidot = np.linalg.solve(Mxi, w)
    wdot = np.linalg.solve(J, np.cross(J @ w, w) + np.asarray(M))
    return np.concatenate([[vx, vy, vz], acc, xidot, wdot])


def inertia(p):
    return np.array([[p["Jxx"], p["Jxy"], p["Jxz"]], [p["Jxy"], p["Jyy"], p["Jyz"]], [p["Jxz"], p["Jyz"], p["Jzz"]]])


def rotor_map(l, b, d):
    return np.array([[b, b, b, b], [l * b, 0, -l * b, 0], [0, -l * b, 0, l * b], [d, -d, d, -d]])


# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def plant_dir(plant_fmu_only, tmp_path_factory):
    return extract(str(plant_fmu_only), str(tmp_path_factory.mktemp("QuadPlant")))


@pytest.fixture(scope="module")
def md(plant_fmu_only):
    return read_model_description(str(plant_fmu_only))


def initial(values):
    return {k + "0": v for k, v in zip(STATES, values)}


def test_validate_and_simulate_cs_and_me(plant_fmu_only, md):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant_fmu_only)) == []
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == "QuadPlant"
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in units, v.name
    # the outputs' dependencies: only the accelerations depend on an input (the thrust)
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    inputs = {index[n] for n in ["Ub", "Mx", "My", "Mz", "Omega1_sq", "Omega2_sq", "Omega3_sq", "Omega4_sq"]}
    for u in md.outputs:
        deps = {index[d.name] for d in u.dependencies}
        assert (deps & inputs != set()) == (u.variable.name in ("ax", "ay", "az")), u.variable.name
        if u.variable.name in ("ax", "ay", "az"):
            assert index["Ub"] in deps and not {index["Mx"], index["My"], index["Mz"]} & deps
    start = dict(Ub=9.81, z0=-5.0, x0=1.0)
    for fmi_type in ("CoSimulation", "ModelExchange"):
        res = simulate_fmu(str(plant_fmu_only), fmi_type=fmi_type, start_values=start, stop_time=2.0,
                           output=["x", "z", "vz", "az"])
        assert res["time"][-1] == pytest.approx(2.0)
        np.testing.assert_allclose(res["z"], -5.0, atol=1e-12)
        np.testing.assert_allclose(res["x"], 1.0, atol=1e-12)
    res = simulate_fmu(str(plant_fmu_only), fmi_type="ModelExchange", start_values=dict(Ub=0.0, z0=-5.0),
                       stop_time=1.0, output=["z"], relative_tolerance=1e-8)
    np.testing.assert_allclose(res["z"], -5.0 + 9.81 * res["time"] ** 2 / 2, rtol=1e-6, atol=1e-6)


def test_model_description_generated_from_table():
    """modelDescription.xml, modelDescription3.xml and quad_variables.hpp are what the generator writes."""
    src = PROJECT / "fmu_src"
    before = {f: (src / f).read_text() for f in ("modelDescription.xml", "modelDescription3.xml", "quad_variables.hpp")}
    import runpy

    ns = runpy.run_path(str(src / "generate_model_description.py"), run_name="not_main")
    xml, guid = ns["model_description"]()
    assert xml == before["modelDescription.xml"]
    assert ns["model_description_fmi3"]() == before["modelDescription3.xml"]
    assert ns["header"](guid) == before["quad_variables.hpp"]


def test_the_generator_runs_where_quadfmi_is_not_installed():
    """``python fmu_src/generate_model_description.py`` finds the writer it shares with the
    controllers (quadfmi/fmu/model_description.py) beside itself when quadfmi is not importable
    (``-S``: no site-packages, so no installed or editable quadfmi)."""
    import subprocess
    import sys

    src = PROJECT / "fmu_src"
    code = ("import runpy, sys; ns = runpy.run_path(sys.argv[1], run_name='not_main'); "
            "import quadfmi.fmu.model_description as w; print(w.__file__); "
            "sys.stdout.write(ns['model_description_fmi3']())")
    done = subprocess.run([sys.executable, "-S", "-c", code, str(src / "generate_model_description.py")],
                          cwd=src, capture_output=True, text=True, check=True)
    found, text = done.stdout.split("\n", 1)
    assert Path(found) == PROJECT / "quadfmi" / "fmu" / "model_description.py"
    assert text == (src / "modelDescription3.xml").read_text()


@pytest.mark.parametrize("m,g,psi0", [(1.0, 9.81, 0.0), (1.3, 9.80665, 0.7)])
def test_hover_stays_put(plant_dir, md, m, g, psi0):
    """Ub = m g, zero torques, from rest: the state stays put over 10 s (to rounding)."""
    plant = Plant(plant_dir, md, m=m, g=g, **initial([2.0, -3.0, -5.0, 0, 0, 0, 0, 0, psi0, 0, 0, 0]))
    plant.set(Ub=m * g)
    rows = run_cs(plant, 1000, 0.01)
    expected = np.array([2.0, -3.0, -5.0, 0, 0, 0, 0, 0, psi0, 0, 0, 0, 0, 0, 0])
    # (m g)/m = g up to 1 ulp: at most ~1e-15 m/s2 of residual acceleration, ~1e-13 m after 10 s
    np.testing.assert_allclose(rows[:, 1:], np.tile(expected, (len(rows), 1)), rtol=0, atol=1e-12)
    assert rows[-1, 0] == pytest.approx(10.0)
    plant.free()


def test_free_fall(plant_dir, md):
    """Ub = 0 gives z(t) = z0 + g t^2 / 2 (RK4 is exact for it: only rounding remains)."""
    g = 9.81
    plant = Plant(plant_dir, md, **initial([1.0, 2.0, -5.0, 0, 0, 0, 0.3, -0.2, 0.5, 0, 0, 0]))
    h = 0.01
    rows = run_cs(plant, 300, h)
    t = np.arange(301) * h
    out = dict(zip(["t"] + OUTPUTS, rows.T))
    # 3000 RK4 substeps, each exact up to a few ulps of |z| <= 40: < 1e-11
    np.testing.assert_allclose(out["z"], -5.0 + g * t ** 2 / 2, rtol=0, atol=1e-11)
    np.testing.assert_allclose(out["vz"], g * t, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(out["az"], g)
    for k in ("x", "y", "vx", "vy", "ax", "ay"):
        np.testing.assert_array_equal(out[k], {"x": 1.0, "y": 2.0}.get(k, 0.0))
    plant.free()


def _random_case(rng, full_inertia):
    p = dict(DEFAULTS)
    if full_inertia:
        p.update(Jxy=0.002, Jxz=-0.001, Jyz=0.0015)
    s0 = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1, 1, 3), rng.uniform(-0.4, 0.4, 2),
                         [rng.uniform(-math.pi, math.pi)], rng.uniform(-0.3, 0.3, 3)])
    Ub = p["m"] * p["g"] * rng.uniform(0.7, 1.3)
    M = rng.uniform(-0.005, 0.005, 3)
    return p, s0, Ub, M


@pytest.mark.parametrize("seed,full_inertia", [(1, False), (2, True), (3, False)])
def test_against_numpy_model_fourth_order(plant_dir, md, seed, full_inertia):
    """Random bounded constant inputs from random attitudes and rates: the FMU agrees with a
    tight DOP853 solution of the NumPy model within the RK4 error bound, and halving the
    substep shrinks the error about 16x."""
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(seed)
    p, s0, Ub, M = _random_case(rng, full_inertia)
    J = inertia(p)
    T, H = 2.0, 0.1
    t_eval = np.arange(21) * H
    ref = solve_ivp(lambda t, s: rhs_numpy(s, Ub, M, p["m"], J, p["g"]), (0, T), s0, method="DOP853",
                    t_eval=t_eval, rtol=1e-13, atol=1e-13).y.T
    assert np.abs(ref[:, 7]).max() < 1.45  # the case stays away from the pitch singularity

    runs = {}
    for hsub in (0.1, 0.05, 0.025, 0.0125):
        plant = Plant(plant_dir, md, max_substep=hsub, **p, **initial(s0))
        plant.set(Ub=Ub, Mx=M[0], My=M[1], Mz=M[2])
        runs[hsub] = run_cs(plant, 20, H)[:, 1:13]
        plant.free()
    err = {h: np.abs(y - ref).max() for h, y in runs.items()}
    for h in (0.1, 0.05, 0.025):
        # a-posteriori RK4 bound from the half-substep run, plus the reference's own accuracy
        bound = 16 / 15 * np.abs(runs[h] - runs[h / 2]).max()
        assert err[h] <= 1.5 * bound + 1e-11, (h, err[h], bound)
    for h in (0.1, 0.05, 0.025):
        ratio = err[h] / err[h / 2]
        # 2^4 = 16; the h^5 term of the error and the reference's ~1e-12 allow about +-20 %
        assert 13 < ratio < 19.5, (h, err, ratio)

    # equal substeps that divide the step: doStep(H) with max_substep H/4 == 4 doSteps of H/4
    a = Plant(plant_dir, md, max_substep=0.03, **p, **initial(s0))  # ceil(0.1/0.03) = 4 substeps
    b = Plant(plant_dir, md, max_substep=0.025, **p, **initial(s0))
    for pl in (a, b):
        pl.set(Ub=Ub, Mx=M[0], My=M[1], Mz=M[2])
    ya = run_cs(a, 5, 0.1)[-1]
    yb = run_cs(b, 20, 0.025)[-1]
    np.testing.assert_array_equal(ya[1:], yb[1:])
    a.free()
    b.free()


def test_me_derivatives_equal_cs_rhs(plant_dir, md):
    rng = np.random.default_rng(7)
    p, s0, Ub, M = _random_case(rng, True)
    me = Plant(plant_dir, md, kind="ME", **p)
    me.set(Ub=Ub, Mx=M[0], My=M[1], Mz=M[2])
    J = inertia(p)
    # ME derivatives are eq. (3): the NumPy model to rounding
    for _ in range(5):
        s = _random_case(rng, True)[1]
        np.testing.assert_allclose(me.derivatives(s), rhs_numpy(s, Ub, M, p["m"], J, p["g"]), rtol=1e-12,
                                   atol=1e-14)
    # one CS substep is RK4 over the ME right-hand side to a few ulps: the stages' sines and
    # cosines come from the angle-sum formulas over the start's (a few units of 2^-53 from
    # libm's, as the rounding of the stage's angles moves them), the ME's from libm; a 50 ms
    # substep turns the angles by up to ~1/64 rad per stage, where a term of the Taylor series
    # of sin d or cos d left out would move y by far more than 4 ulps (d^5 / 120: ~1e-12)
    for dt in (1e-3, 0.05):
        cs = Plant(plant_dir, md, max_substep=dt, **p, **initial(s0))
        cs.set(Ub=Ub, Mx=M[0], My=M[1], Mz=M[2])
        cs.fmu.doStep(0.0, dt)
        y_cs = cs.get(STATES)
        s = np.array(s0)
        k1 = me.derivatives(s)
        k2 = me.derivatives(s + (0.5 * dt) * k1)
        k3 = me.derivatives(s + (0.5 * dt) * k2)
        k4 = me.derivatives(s + dt * k3)
        y_py = s + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        scale = np.abs(s) + (dt / 6.0) * (np.abs(k1) + 2.0 * np.abs(k2) + 2.0 * np.abs(k3) + np.abs(k4))
        assert np.all(np.abs(y_cs - y_py) <= 4 * np.finfo(float).eps * scale), (dt, y_cs - y_py)
        # the CS acceleration outputs are the ME velocity derivatives at the same state, bitwise
        np.testing.assert_array_equal(cs.get(["ax", "ay", "az"]), me.derivatives(y_cs)[3:6])
        cs.free()
    np.testing.assert_array_equal(me.get(["der(vx)", "der(vy)", "der(vz)"]), me.get(["ax", "ay", "az"]))
    me.free()


def test_rotor_mode_equals_wrench_mode_through_H(plant_dir, md):
    rng = np.random.default_rng(11)
    p, s0, _, _ = _random_case(rng, False)
    H = rotor_map(p["l"], p["b"], p["d"])
    hover = p["m"] * p["g"] / (4 * p["b"])
    omega_sq = hover * (1 + rng.uniform(-0.05, 0.05, 4))
    wrench = H @ omega_sq
    rot = Plant(plant_dir, md, rotor_mode=True, **p, **initial(s0))
    rot.set(**{f"Omega{i + 1}_sq": w for i, w in enumerate(omega_sq)})
    ub = Plant(plant_dir, md, **p, **initial(s0))
    ub.set(Ub=wrench[0], Mx=wrench[1], My=wrench[2], Mz=wrench[3])
    a = run_cs(rot, 100, 0.01)
    b = run_cs(ub, 100, 0.01)
    # the wrench differs by an ulp (summation order of H @ Omega^2): tiny relative differences
    np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11)
    assert np.abs(a[-1, 1:] - a[0, 1:]).max() > 0.1  # it did move
    rot.free()
    ub.free()


def _inputs(rng, n):
    table = rng.uniform(-1, 1, (n, 4)) * [2.0, 0.01, 0.01, 0.01] + [9.81, 0, 0, 0]
    return lambda k: dict(zip(["Ub", "Mx", "My", "Mz"], table[k]))


def test_fmu_state_get_set_serialize_bitwise(plant_dir, md):
    rng = np.random.default_rng(3)
    inputs = _inputs(rng, 200)
    plant = Plant(plant_dir, md, **initial([0, 0, -5, 0.5, 0, 0, 0.1, 0.2, 0.3, 0.1, -0.1, 0.2]))
    h = 0.01
    for k in range(50):
        plant.set(**inputs(k))
        plant.fmu.doStep(k * h, h)
    saved = plant.fmu.getFMUstate()
    blob = plant.fmu.serializeFMUstate(saved)

    def run_from_t1(pl):
        rows = []
        for k in range(50, 120):
            pl.set(**inputs(k))
            pl.fmu.doStep(k * h, h)
            rows.append(pl.get())
        return np.array(rows)

    first = run_from_t1(plant)
    plant.fmu.setFMUstate(saved)
    second = run_from_t1(plant)
    assert_same_bytes(first, second)
    # a serialized state restored into a fresh instance continues identically
    other = Plant(plant_dir, md, name="other")
    state = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(state)
    third = run_from_t1(other)
    assert_same_bytes(first, third)
    other.fmu.freeFMUstate(state)
    plant.fmu.freeFMUstate(saved)
    plant.free()
    other.free()


def test_two_instances_do_not_interfere(plant_dir, md):
    rng = np.random.default_rng(5)
    inputs = _inputs(rng, 100)
    pa = dict(m=1.0, **initial([0, 0, -5, 0, 0, 0, 0.1, 0, 0, 0, 0.2, 0]))
    pb = dict(m=2.0, Jxx=0.05, Jyy=0.06, Jzz=0.1, max_substep=5e-4, **initial([3, 1, -2, 1, 0, 0, 0, 0.2, 0, 0.1, 0, 0]))
    h = 0.01

    def solo(params):
        pl = Plant(plant_dir, md, **params)
        rows = run_cs(pl, 100, h, inputs)
        pl.free()
        return rows

    alone_a, alone_b = solo(pa), solo(pb)
    a = Plant(plant_dir, md, name="a", **pa)
    b = Plant(plant_dir, md, name="b", **pb)
    rows_a, rows_b = [a.get()], [b.get()]
    for k in range(100):  # interleaved calls in one process
        a.set(**inputs(k))
        b.set(**inputs(k))
        a.fmu.doStep(k * h, h)
        b.fmu.doStep(k * h, h)
        rows_a.append(a.get())
        rows_b.append(b.get())
    assert_same_bytes(np.array(rows_a), alone_a[:, 1:])
    assert_same_bytes(np.array(rows_b), alone_b[:, 1:])
    assert not np.array_equal(alone_a[:, 1:], alone_b[:, 1:])
    a.free()
    b.free()
