"""The generated C of the controller laws against the Python laws, the rules, the table header
and the model description (quadfmi.fmu.codegen).

Agreement norm: at each point, ``max_i |y_C,i - y_Py,i| <= 1e-12 max(max_i |y_Py,i|, 1e-300)``
(the infinity norm of the difference relative to the infinity norm of the Python output).  The
C and the Python law do the same IEEE operations (glibc's libm on both sides, ``gcc -O2`` keeps
IEEE semantics), except where CasADi rewrites an expression (``x**0.5 -> sqrt``, constant
folding, ``x + y`` for ``x - (-y)``): a few ulps per operation over a few hundred operations,
far below 1e-12 relative and far above what a wrong branch gives.
"""

from __future__ import annotations

import ctypes
import math
import random
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description

from quadfmi.fmu.codegen import generate_controller_sources, interface_of, source_paths, sx_parts, trace, trace_laws
from quadfmi.laws.barrier import BarrierParameters
from quadfmi.laws.interfaces import CONTROLLERS, K
from quadfmi.laws.params import check_parameters

MODELS = list(CONTROLLERS)
FMU_SRC = Path(__file__).resolve().parents[1] / "fmu_src"
REL = 1e-12


def bits(values):
    return [struct.pack("<d", float(v)) for v in values]


class CompiledFunction:
    """A CasADi-generated C function ``name(arg, res, iw, w, mem)`` called through ctypes."""

    def __init__(self, lib, name, n_in, n_out):
        c_int = ctypes.c_longlong                     # casadi_int
        sizes = [c_int() for _ in range(4)]
        getattr(lib, f"{name}_work")(*[ctypes.byref(s) for s in sizes])
        n_arg, n_res, n_iw, n_w = (s.value for s in sizes)
        self._fn = getattr(lib, name)
        self._in = [(ctypes.c_double * max(n, 1))() for n in n_in]
        self._out = (ctypes.c_double * n_out)()
        self._n_out = n_out
        self._arg = (ctypes.c_void_p * n_arg)(*[ctypes.addressof(a) for a in self._in])
        self._res = (ctypes.c_void_p * n_res)(ctypes.addressof(self._out))
        self._iw = (c_int * max(n_iw, 1))()
        self._w = (ctypes.c_double * max(n_w, 1))()

    def __call__(self, *vectors):
        for buf, values in zip(self._in, vectors):
            for k, v in enumerate(values):
                buf[k] = v
        assert self._fn(self._arg, self._res, self._iw, self._w, 0) == 0
        return list(self._out[:self._n_out])


class CompiledLaw:
    def __init__(self, model, lib_path, compiler_messages):
        interface = interface_of(model)
        self.interface = interface
        self.lib_path, self.compiler_messages = lib_path, compiler_messages
        self.lib = ctypes.CDLL(str(lib_path))
        nu, np_ = len(interface.of("input")), len(interface.of("parameter"))
        self.step = CompiledFunction(self.lib, "exported_law_step", [1, nu, np_], len(interface.of("output")))
        self.check = CompiledFunction(self.lib, "exported_law_check", [np_], len(interface.rules))


@pytest.fixture(scope="module")
def generated(controller_fmus, build_root, tmp_path_factory) -> dict[str, dict[str, Path]]:
    """The sources the run's build generated and compiled its controller FMUs from (a copy:
    tracing the laws again is most of a minute of CPU; test_generation_is_deterministic does it
    once and compares)."""
    out = tmp_path_factory.mktemp("generated")
    files = {}
    for m in MODELS:
        (out / m).mkdir()
        files[m] = {key: Path(shutil.copy2(path, out / m))
                    for key, path in source_paths(m, build_root / "codegen" / m).items()}
    return files


#: exports the law's two functions and their work sizes from a shared library of the FMU build's
#: object (whose symbols are hidden: -fvisibility=hidden)
EXPORTS = """typedef long long int casadi_int;
typedef double casadi_real;
#define EXPORT(name, args, call) int name args; __attribute__((visibility("default"))) int exported_##name args { return name call; }
EXPORT(law_step, (const casadi_real** a, casadi_real** r, casadi_int* iw, casadi_real* w, int m), (a, r, iw, w, m))
EXPORT(law_check, (const casadi_real** a, casadi_real** r, casadi_int* iw, casadi_real* w, int m), (a, r, iw, w, m))
EXPORT(law_step_work, (casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w), (a, r, iw, w))
EXPORT(law_check_work, (casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w), (a, r, iw, w))
"""


@pytest.fixture(scope="module")
def compiled(generated, build_root, tmp_path_factory) -> dict[str, CompiledLaw]:
    """Each law as the run's build compiled it into its FMU (the object file of its CMake folder,
    at the FMUs' flags, -Wall -Wextra among them), linked alone into a shared library that
    exports its functions; with the compiler's messages on that law from the folder's build log
    (every compile of the folder, for test_generated_c_compiles_cleanly_...)."""
    from quadfmi.fmu.native_build import BUILD_LOG

    cmake = build_root / "cmake" / "controllers"
    log = (cmake / BUILD_LOG).read_text()
    out = tmp_path_factory.mktemp("compiled")
    wrapper = out / "exports.c"
    wrapper.write_text(EXPORTS)
    laws = {}
    for m, files in generated.items():
        objects = sorted((cmake / "CMakeFiles" / f"{m}.dir").rglob(f"{m}_law.c.o"))
        assert len(objects) == 1, objects
        assert f"Building C object CMakeFiles/{m}.dir/" in log, f"{cmake / BUILD_LOG} holds no compile of {m}'s law"
        lib = out / f"lib{m}_law.so"
        subprocess.run(["gcc", "-fPIC", "-shared", "-o", str(lib), str(wrapper), str(objects[0]), "-lm"],
                       check=True, capture_output=True, text=True)
        messages = [line for line in log.splitlines() if f"{m}_law.c:" in line]
        laws[m] = CompiledLaw(m, lib, "\n".join(messages))
    return laws


def parameter_starts(model):
    return [float(v.start) for v in interface_of(model).of("parameter")]


def python_step(interface, t, u, p):
    """The Python law as law_step computes it: ``step(t, u, prepare(p))``."""
    return interface.step(t, tuple(u), interface.prepare(tuple(p)))


def assert_agrees(c_out, py_out, what):
    py = [float(v) for v in py_out]
    scale = max(max(abs(v) for v in py), 1e-300)
    err = max(abs(a - b) for a, b in zip(c_out, py))
    assert err <= REL * scale, (what, err / scale, c_out, py)


# -- the generated C itself ----------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_generated_c_compiles_cleanly_and_needs_only_libm(generated, compiled, model):
    files = generated[model]
    assert {p.name for p in files.values()} == {f"{model}_law.c", f"{model}_law.h", f"{model}_table.hpp",
                                                "modelDescription.xml", "modelDescription3.xml"}
    assert compiled[model].compiler_messages == ""
    # what the law's library needs from others (strong references: the C runtime's weak hooks,
    # __cxa_finalize and the like, are in every shared library)
    symbols = subprocess.run(["nm", "-D", "--undefined-only", str(compiled[model].lib_path)], capture_output=True,
                             text=True, check=True).stdout.splitlines()
    undefined = {line.split()[-1].split("@")[0] for line in symbols if line.split()[0] == "U"}
    libm = subprocess.run(["gcc", "-print-file-name=libm.so.6"], capture_output=True, text=True).stdout.strip()
    exported = {line.split()[-1].split("@")[0] for line in subprocess.run(
        ["nm", "-D", "--defined-only", libm], capture_output=True, text=True, check=True).stdout.splitlines()}
    # and memset (string.h): casadi's run-time switch between a controller's variants clears its
    # work vectors with it; the C standard library's, present wherever C runs
    assert undefined and undefined <= exported | {"memset"}, undefined - exported
    # exactly the two functions of the contract
    text = files["law_h"].read_text()
    assert "int law_step(const casadi_real** arg, casadi_real** res" in text
    assert "int law_check(const casadi_real** arg, casadi_real** res" in text


def test_unknown_model_is_named(tmp_path):
    with pytest.raises(ValueError, match="'Plant'.*FormationReference"):
        generate_controller_sources("Plant", tmp_path)
    assert not any(tmp_path.iterdir())


# -- no law calls math on a symbol -----------------------------------------------------------------

def nan_constants(fn):
    import casadi as ca
    return [k for k in range(fn.n_instructions())
            if fn.instruction_id(k) == ca.OP_CONST and math.isnan(fn.instruction_constant(k))]


def test_nan_detector_catches_math_on_a_symbol():
    """The check below can fail: ``math.sin`` on an SX gives a nan constant, silently."""
    import casadi as ca
    x = ca.SX.sym("x")
    assert nan_constants(ca.Function("f", [x], [x + math.sin(x)])) != []
    assert nan_constants(ca.Function("f", [x], [x + ca.sin(x)])) == []


@pytest.mark.parametrize("model", MODELS)
def test_traced_laws_hold_no_nan_constant(model):
    laws = trace_laws(interface_of(model))
    _, check = trace(interface_of(model))
    assert nan_constants(check) == []
    for law in laws:
        parts = sx_parts(law)                     # the pieces around its run-time branches
        assert [k for part in parts for k in nan_constants(part)] == []
        # the law is there, not a constant (one constant and one output instruction per output);
        # the straight line's reference, the smallest, takes 44 for 16 outputs
        assert sum(part.n_instructions() for part in parts) > 2 * law.nnz_out()


def test_laws_do_not_import_casadi():
    code = ("import sys, quadfmi.laws, quadfmi.laws.interfaces; "
            "assert 'casadi' not in sys.modules, 'casadi imported'; print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


# -- law_step against the Python law -----------------------------------------------------------

def random_reference_parameters(rnd, path, transition=False):
    """A path, an offset and, with ``transition``, a transition over part of ``[0, 60]`` s."""
    U = rnd.uniform
    return [path, U(-5, 5), U(-5, 5), U(0.5, 12), U(0.05, 1.2) * rnd.choice((-1, 1)), U(-3.2, 3.2),
            U(-8, -1), U(-5, 5), U(-5, 5), U(-1.5, 1.5), U(-1.5, 1.5), U(-2, 2), U(-2, 2),
            U(-6, 6), U(-6, 6), U(0, 30), U(0.5, 30) if transition else 0.0]


def test_reference_law_step(compiled):
    law = compiled["FormationReference"]
    rnd = random.Random(11)
    counts = {}
    for k in range(3000):
        path, transition = k % 3, k % 2 == 1
        p = random_reference_parameters(rnd, path, transition)
        t = rnd.uniform(0.0, 60.0)
        key = (path, p[4] > 0, transition)
        counts[key] = counts.get(key, 0) + 1
        assert_agrees(law.step([t], [], p), python_step(law.interface, t, [], p), (path, p, t))
    # every path code, with both signs of omega, with and without a transition, many times
    assert len(counts) == 12 and min(counts.values()) > 200


def random_spd(rnd):
    """A random symmetric positive definite 3x3 (row-major): A Aᵀ + I."""
    A = [[rnd.uniform(-1.5, 1.5) for _ in range(3)] for _ in range(3)]
    return [sum(A[i][k] * A[j][k] for k in range(3)) + (1.0 if i == j else 0.0) for i in range(3) for j in range(3)]


def random_tracking_parameters(rnd):
    gains = [rnd.uniform(0.3, 2.0) for _ in range(12)]
    gains[4], gains[5] = rnd.uniform(0.2, 4.0), rnd.uniform(0.2, 4.0)      # c1 + c2 < g
    model = [rnd.uniform(0.5, 2.0), rnd.uniform(0.01, 0.1), rnd.uniform(0.01, 0.1), rnd.uniform(0.02, 0.2),
             rnd.uniform(9.0, 10.0)]
    return gains + random_spd(rnd) + random_spd(rnd) + model


def random_state(rnd):
    return ([rnd.uniform(-5, 5) for _ in range(3)] + [rnd.uniform(-2, 2) for _ in range(3)]
            + [rnd.uniform(-0.5, 0.5), rnd.uniform(-0.5, 0.5), rnd.uniform(-1, 1)]
            + [rnd.uniform(-1, 1) for _ in range(3)])


def test_tracking_law_step(compiled):
    law = compiled["TrackingController"]
    rnd = random.Random(12)
    for _ in range(1200):
        u = random_state(rnd) + [rnd.uniform(-5, 5) for _ in range(3)] + [rnd.uniform(-2, 2) for _ in range(12)]
        p = random_tracking_parameters(rnd)
        t = rnd.uniform(0, 20)
        assert_agrees(law.step([t], u, p), python_step(law.interface, t, u, p), (u, p))


def neighbour_at(rnd, state, direction, distance):
    n = math.sqrt(sum(c * c for c in direction))
    return ([state[i] + distance * direction[i] / n for i in range(3)]
            + [rnd.uniform(-1.5, 1.5) for _ in range(3)] + [rnd.uniform(-2, 2) for _ in range(3)])


SUPERVISOR_CASES = ("inactive", "first close", "second close", "both close, first nearer",
                    "both close, second nearer", "both close, equal distance", "at distance 0",
                    "close one disabled", "both slots disabled", "supervisor disabled", "at d_star exactly")


def supervisor_case(rnd, case):
    """Inputs u, parameters p and the expected ``active`` of one random case."""
    state = random_state(rnd)
    command = [rnd.uniform(5, 15)] + [rnd.uniform(-0.1, 0.1) for _ in range(3)]
    if rnd.random() < 0.3:
        command[1:3] = [-0.0, 5e-324]                        # -0 and a denormal pass through bitwise
    desired = [rnd.uniform(-2, 2) for _ in range(9)]
    d_star = rnd.uniform(1.0, 2.5)
    dirs = [[rnd.gauss(0, 1) for _ in range(3)] for _ in range(2)]
    far = lambda: rnd.uniform(d_star * 1.01, 3 * d_star)
    near = lambda: rnd.uniform(0.05 * d_star, 0.99 * d_star)
    enabled, slots, active = 1.0, [1.0, 1.0], True
    if case == "inactive":
        dist, active = [far(), far()], False
    elif case == "first close":
        dist = [near(), far()]
    elif case == "second close":
        dist = [far(), near()]
    elif case.startswith("both close"):
        a, b = sorted((near(), near()))
        dist = {"first nearer": [a, b], "second nearer": [b, a], "equal distance": [a, a]}[case[12:]]
        if case.endswith("equal distance"):
            dirs[1] = [-c for c in dirs[0]]                  # mirrored: the same s to the last bit
    elif case == "at distance 0":
        dist = [0.0, rnd.choice((near(), far()))]
        active = dist[1] < d_star
    elif case == "close one disabled":
        dist, slots, active = [near(), far()], [0.0, 1.0], False
    elif case == "both slots disabled":                    # distance inf: no neighbour
        dist, slots, active = [near(), near()], [0.0, 0.0], False
    elif case == "supervisor disabled":
        dist, enabled, active = [near(), near()], 0.0, False
    else:                                                   # s = d_star is not closer than d*
        dist, active = [d_star, far()], None
    nbs = [neighbour_at(rnd, state, dirs[k], dist[k]) for k in range(2)]
    if case == "at d_star exactly":
        nbs[0][:3] = [state[0] + d_star, state[1], state[2]]
        s = math.sqrt((nbs[0][0] - state[0]) ** 2)
        active = s < d_star
    if case.endswith("equal distance"):       # offsets and positions on a 2^-20 grid: exact differences
        grid = lambda v: round(v * 2 ** 20) / 2 ** 20
        state[:3] = [grid(c) for c in state[:3]]
        off = [grid(nbs[0][i] - state[i]) for i in range(3)]
        nbs[0][:3] = [state[i] + off[i] for i in range(3)]
        nbs[1][:3] = [state[i] - off[i] for i in range(3)]
        d = [nbs[1][i] - state[i] for i in range(3)]
        e = [nbs[0][i] - state[i] for i in range(3)]
        assert math.sqrt(sum(c * c for c in d)) == math.sqrt(sum(c * c for c in e))
    model = [rnd.uniform(0.5, 2.0), rnd.uniform(0.01, 0.1), rnd.uniform(0.01, 0.1), rnd.uniform(0.02, 0.2), 9.81]
    p = [enabled, *slots, d_star, rnd.uniform(0.5, 4), rnd.uniform(0.2, 2)] + random_spd(rnd) + random_spd(rnd) + model
    u = state + command + desired + [v for nb in nbs for v in nb]
    # the slots and parameters appended to the first table: jerks, far slots 3.. (disabled or
    # not), the paper's rule
    for k in range(2):                                          # jerk, nominal a_d and derivatives
        u += [rnd.uniform(-3, 3) for _ in range(3)] + [rnd.uniform(-2, 2) for _ in range(9)]
    for k in range(2, K):
        u += (neighbour_at(rnd, state, [rnd.gauss(0, 1) for _ in range(3)], far())
              + [rnd.uniform(-3, 3) for _ in range(3)] + [rnd.uniform(-2, 2) for _ in range(9)])
    u += [rnd.uniform(-2, 2) for _ in range(12)]                 # the tracking controller's partials of a_d
    u += [0.0] * K                                               # the neighbours' ages (method 2)
    assert len(u) == len(interface_of("CollisionSupervisor").of("input"))
    p += [rnd.random() < 0.5 and case != "both slots disabled" for _ in range(2, K)] + [0, 1.2, 1.0, 2.0, 0.0]
    p += [rnd.choice((0.5, 1.0)) for _ in range(K)]             # the barrier's shares
    p += [rnd.choice((0.0, 1.0, rnd.uniform(0.2, 3.0)))]         # the right-hand rule's gain
    p += [0.0]                                                   # the margin on d_s
    p += [BarrierParameters().snap, BarrierParameters().jerk, BarrierParameters().age_max]   # method 2
    assert len(p) == len(interface_of("CollisionSupervisor").of("parameter"))
    return u, p, active


@pytest.mark.parametrize("case", SUPERVISOR_CASES)
def test_supervisor_law_step(compiled, case):
    law = compiled["CollisionSupervisor"]
    rnd = random.Random(SUPERVISOR_CASES.index(case))
    n = 1000 if case.startswith("both close") else 200           # the branches of the order: 1000 each
    for _ in range(n):
        u, p, active = supervisor_case(rnd, case)
        c = law.step([0.0], u, p)
        py = python_step(law.interface, 0.0, u, p)
        assert py[8] == active and c[8] == float(active), case
        if active:
            assert_agrees(c, py, (case, u, p))
        else:
            assert bits(c[:4]) == bits(u[12:16])                 # the command, bitwise
            assert bits(c[4:8]) == bits(py[4:8])                 # distance and a_d, bitwise
            assert (c[4] == math.inf) == (case == "both slots disabled")


@pytest.mark.parametrize("case", [c for c in SUPERVISOR_CASES if c.startswith("both close")])
def test_supervisor_order_matters_in_these_cases(monkeypatch, case):
    """In the two-neighbour cases the order changes the command, so the comparison above fails
    for a sorting network that orders them wrongly (here: nearest first)."""
    import quadfmi.laws.supervisor as supervisor
    interface = interface_of("CollisionSupervisor")
    rnd = random.Random(5)
    cases = [supervisor_case(rnd, case)[:2] for _ in range(50)]
    right = [python_step(interface, 0.0, u, p) for u, p in cases]
    farthest_first = supervisor.farthest_first
    monkeypatch.setattr(supervisor, "farthest_first", lambda entries: farthest_first(entries)[::-1])
    wrong = [python_step(interface, 0.0, u, p) for u, p in cases]
    differ = sum(max(abs(a - b) for a, b in zip(x[:4], y[:4])) > 1e-6 * max(map(abs, x[:4]))
                 for x, y in zip(right, wrong))
    assert differ >= 45


# -- law_check against the Python rules ------------------------------------------------------------

def violation(model, rule, p):
    """Parameter vector ``p`` changed so that ``rule`` alone is violated."""
    names = [v.name for v in interface_of(model).of("parameter")]
    q = dict(zip(names, p))
    f = rule.format
    if "must be > 0" in f:
        q[rule.args[0]] = -0.5 if "m =" in f else 0.0
    elif "symmetric" in f:
        q[rule.args[0]] = q[rule.args[1]] + 0.25
    elif "positive definite" in f:
        D = rule.args
        q[D[1]] = q[D[3]] = 6.0                     # symmetric, eigenvalues 11, -1, 5
    elif f.startswith("c1 + c2"):
        q["c1"], q["c2"] = 5.0, q["g"] - 5.0
    elif f.startswith("path ="):
        q["path"] = 3
    elif f.startswith("radius"):
        q["radius"] = -1.0
    elif f.startswith("omega"):
        q["omega"] = 0.0
    elif f.startswith("speed_x"):
        q.update(path=1, speed_x=0.0, speed_y=0.0)
    elif f.startswith("method"):
        q["method"] = 3
    elif f.startswith("cbf_k1^2"):
        q["cbf_k0"] = q["cbf_k1"] ** 2 / 4 * (1 + 1e-12)
    elif "with method" in f:
        q.update(method=2, cbf_a_max=0.0)
    elif f.startswith(("cbf_snap", "cbf_jerk")):
        q[rule.args[0]] = -1e-300
    elif f.startswith("cbf_a_max"):
        q["cbf_a_max"] = -1e-300
    elif f.startswith("cbf_turn"):
        q["cbf_turn"] = -1e-300
    elif f.startswith("cbf_margin"):
        q["cbf_margin"] = -1e-300
    elif f.startswith("transition_duration"):
        q["transition_duration"] = -1e-300
    elif "must be in (0, 1]" in f:
        q[rule.args[0]] = 1.0 + 2 ** -52
    else:
        raise AssertionError(f"no violation for rule {f!r}")
    return [q[n] for n in names]


IMPLIED = {("TrackingController", "g = %.17g must be > 0"):
           ("c1 + c2 must be < g (no free fall, eq. 8): c1 = %.17g, c2 = %.17g, g = %.17g",),
           ("CollisionSupervisor", "cbf_k1 = %.17g must be > 0"):
           ("cbf_k1^2 must be >= 4 cbf_k0 (real poles of h'' + k1 h' + k0 h): cbf_k0 = %.17g, cbf_k1 = %.17g",)}


def snprintf(fmt, values):
    libc = ctypes.CDLL(None)
    buf = ctypes.create_string_buffer(512)
    libc.snprintf(buf, len(buf), fmt.encode(), *[ctypes.c_double(v) for v in values])
    return buf.value.decode()


@pytest.mark.parametrize("model", MODELS)
def test_rules_flag_exactly_what_python_rejects(compiled, model):
    law = compiled[model]
    interface = law.interface
    names = [v.name for v in interface.of("parameter")]
    start = parameter_starts(model)
    assert law.check(start) == [0.0] * len(interface.rules)
    assert check_parameters(interface.rules, dict(zip(names, start))) == []
    formats = [r.format for r in interface.rules]
    for k, rule in enumerate(interface.rules):
        p = violation(model, rule, start)
        # g <= 0 < c1 + c2 breaks the free-fall rule too, k1 = 0 < 4 k0 the real-pole rule: the
        # rules that cannot fail alone
        also = [formats.index(f) for f in IMPLIED.get((model, rule.format), ())]
        flags = law.check(p)
        assert flags == [1.0 if j == k or j in also else 0.0 for j in range(len(flags))], rule.format
        values = dict(zip(names, p))
        messages = [r.format % tuple(values[a] for a in r.args) for j, r in enumerate(interface.rules)
                    if j == k or j in also]
        assert check_parameters(interface.rules, values) == messages
        message = rule.format % tuple(values[a] for a in rule.args)
        assert message in messages
        assert snprintf(rule.format, [values[a] for a in rule.args]) == message   # the C side's text


@pytest.mark.parametrize("model", MODELS)
def test_rules_agree_on_random_parameter_sets(compiled, model):
    """Random sets near the boundaries: C flags = the Python rules, valid ones flag nothing."""
    law = compiled[model]
    interface = law.interface
    names = [v.name for v in interface.of("parameter")]
    rnd = random.Random(len(model))
    valid = 0
    for _ in range(1000):
        p = [float(v) for v in parameter_starts(model)]
        for j, var in enumerate(interface.of("parameter")):
            if var.type == "Integer":
                p[j] = rnd.choice((0, 1, 2, 2, 1, 0, 3, -1))
            elif var.type == "Boolean":
                p[j] = rnd.choice((0.0, 1.0))
            elif rnd.random() < 0.08:
                p[j] = rnd.choice((0.0, -p[j], rnd.uniform(-1, 1), p[j] * (1 + 1e-13)))
        if model == "TrackingController" and rnd.random() < 0.1:
            p[names.index("c1")] = p[names.index("g")] - p[names.index("c2")]
        values = dict(zip(names, p))
        want = [1.0 if r.violated(values) else 0.0 for r in interface.rules]
        assert law.check(p) == want
        messages = check_parameters(interface.rules, values)
        assert messages == [r.format % tuple(values[a] for a in r.args)
                            for r, w in zip(interface.rules, want) if w]
        valid += not messages
    assert 100 < valid < 900                     # both directions are exercised


# -- the table header and the model description ------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_table_header_is_the_interface(generated, model, tmp_path):
    """Compile a program against ``<Model>_table.hpp`` that prints it; compare with the table."""
    main = tmp_path / "print_table.cpp"
    main.write_text(f'''
#include <cstdio>
#include "{model}_table.hpp"
int main() {{
    static_assert(sizeof(generated::kVariables) / sizeof(generated::kVariables[0]) == generated::kNumVariables, "");
    static_assert(sizeof(generated::kRules) / sizeof(generated::kRules[0]) == generated::kNumRules, "");
    std::printf("%s %s %d %d %d\\n", generated::kModelIdentifier, generated::kGuid, generated::kNumInputs,
                generated::kNumParameters, generated::kNumOutputs);
    for (const auto& v : generated::kVariables)
        std::printf("%u %s %d %d %d %.17g\\n", v.vr, v.name, int(v.type), int(v.causality), v.slot, v.start);
    for (const auto& r : generated::kRules) {{
        std::printf("%s|%d", r.format, r.nargs);
        for (int k = 0; k < r.nargs; ++k) std::printf(" %d", r.args[k]);
        std::printf("\\n");
    }}
}}
''')
    exe = tmp_path / "print_table"
    subprocess.run(["g++", "-std=c++17", "-Wall", "-Werror", f"-I{FMU_SRC}", f"-I{generated[model]['table_hpp'].parent}",
                    str(main), "-o", str(exe)], check=True, capture_output=True, text=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()
    interface = interface_of(model)
    md = read_model_description(str(generated[model]["model_description"]), validate=True)
    assert lines[0] == (f"{model} {md.guid} {len(interface.of('input'))} {len(interface.of('parameter'))} "
                        f"{len(interface.of('output'))}")
    slot = {"input": 0, "parameter": 0, "output": 0}
    types = {"Real": 0, "Integer": 1, "Boolean": 2}
    causalities = {"parameter": 0, "input": 1, "output": 2}
    names = [v.name for v in interface.of("parameter")]
    for vr, (line, v) in enumerate(zip(lines[1:], interface.variables)):
        start = "%.17g" % float(v.start or 0)
        assert line == f"{vr} {v.name} {types[v.type]} {causalities[v.causality]} {slot[v.causality]} {start}"
        slot[v.causality] += 1
    rules = lines[1 + len(interface.variables):]
    assert rules == [f"{r.format}|{len(r.args)}" + "".join(f" {names.index(a)}" for a in r.args)
                     for r in interface.rules]


ATTRIBUTES = ("name", "valueReference", "type", "causality", "variability", "initial", "unit", "description",
              "declaredType")


def start_value(v):
    if v.start is None:
        return None
    if v.type == "Boolean":
        return str(v.start).lower() in ("true", "1")
    return float(v.start)


def units(md):
    fields = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")
    return {u.name: [getattr(u.baseUnit, f) for f in fields] for u in md.unitDefinitions}


@pytest.mark.parametrize("model", MODELS)
def test_model_description_equals_the_pythonfmu_one(generated, controller_fmus, model):
    ours = read_model_description(str(generated[model]["model_description"]), validate=True)
    theirs = read_model_description(str(controller_fmus[f"{model}.fmu"]), validate=True)
    assert len(ours.modelVariables) == len(theirs.modelVariables)
    for a, b in zip(ours.modelVariables, theirs.modelVariables):
        assert [getattr(a, k) for k in ATTRIBUTES] == [getattr(b, k) for k in ATTRIBUTES], a.name
        assert start_value(a) == start_value(b), a.name
    for part in ("outputs", "initialUnknowns", "derivatives"):
        got = [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in getattr(ours, part)]
        assert got == [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in getattr(theirs, part)]
    assert units(ours) == units(theirs)
    cs = ours.coSimulation
    assert (cs.modelIdentifier, cs.canGetAndSetFMUstate, cs.canSerializeFMUstate,
            cs.canHandleVariableCommunicationStepSize, cs.needsExecutionTool) == (model, True, True, True, False)
    assert [c for c in ours.logCategories] and {c.name for c in ours.logCategories} == \
        {"logStatusError", "logStatusDiscard", "logStatusWarning"}
    assert ours.description == theirs.description


def test_generation_is_deterministic(generated, tmp_path):
    """The supervisor's sources generated again equal the run's build's, file for file."""
    again = generate_controller_sources("CollisionSupervisor", tmp_path)
    for key, path in again.items():
        assert path.read_text() == generated["CollisionSupervisor"][key].read_text(), key


# -- the barrier filter (method 1): every active set -----------------------------------------------

def barrier_case(rnd, bound):
    """A random method-1 case: four neighbours, each either approaching fast inside a few d_s or far."""
    u, p, _ = supervisor_case(rnd, "inactive")
    names_u = [v.name for v in interface_of("CollisionSupervisor").of("input")]
    names_p = [v.name for v in interface_of("CollisionSupervisor").of("parameter")]
    U, P = {n: k for k, n in enumerate(names_u)}, {n: k for k, n in enumerate(names_p)}
    d_s = rnd.uniform(0.8, 1.5)
    state = u[:12]
    for k in range(1, K + 1):
        direction = [rnd.gauss(0, 1) for _ in range(3)]
        if rnd.random() < 0.3:
            direction[2] *= 0.1 if rnd.random() < 0.5 else 1.0
        n = math.sqrt(sum(c * c for c in direction))
        close = rnd.random() < 0.6
        dist = rnd.uniform(1.05 * d_s, 2.5 * d_s) if close else rnd.uniform(4 * d_s, 8 * d_s)
        speed = rnd.uniform(0.5, 3.0) if close else 0.0
        for c, axis in enumerate("xyz"):
            u[U[f"n{k}_{axis}"]] = state[c] + dist * direction[c] / n
            u[U[f"n{k}_v{axis}"]] = state[3 + c] - speed * direction[c] / n + rnd.uniform(-0.3, 0.3)
        p[P[f"n{k}_enabled"]] = rnd.random() < 0.9
    p[P["method"]], p[P["d_s"]] = 1, d_s
    p[P["cbf_k0"]] = rnd.uniform(0.3, 3.0)
    p[P["cbf_k1"]] = 2 * math.sqrt(p[P["cbf_k0"]]) * rnd.uniform(1.0, 2.0)
    p[P["cbf_a_max"]] = rnd.uniform(0.5, 3.0) if bound else 0.0
    p[P["cbf_margin"]] = rnd.choice((0.0, rnd.uniform(0.0, 0.2)))
    p[P["cbf_turn"]] = rnd.choice((0.0, 1.0, rnd.uniform(0.2, 3.0)))
    for k in range(1, K + 1):
        p[P[f"n{k}_share"]] = rnd.choice((0.5, 1.0, rnd.uniform(0.1, 1.0)))
    return u, p


def barrier_decision(interface, u, p):
    """The active set the Python law takes (``"none"`` if infeasible), from the value level, and
    whether the right-hand rule turns the nominal."""
    from quadfmi.laws.barrier import choose_active_set, half_space, turned_nominal
    q = interface.prepare(tuple(p))
    P = {v.name: k for k, v in enumerate(interface.of("parameter"))}
    U = {v.name: k for k, v in enumerate(interface.of("input"))}
    own = u[:6]
    ad = tuple(u[U[f"ad_{a}"]] for a in "xyz")
    c, b, valid = [], [], []
    for k in range(1, K + 1):
        d = tuple(own[i] - u[U[f"n{k}_{a}"]] for i, a in enumerate("xyz"))
        e = tuple(own[3 + i] - u[U[f"n{k}_v{a}"]] for i, a in enumerate("xyz"))
        an = tuple(u[U[f"n{k}_ad_{a}"]] for a in "xyz")
        use = bool(p[P[f"n{k}_enabled"]])
        if use:
            c.append(d)
            b.append(half_space(d, e, ad, an, q[-2], p[P[f"n{k}_share"]]))
            valid.append(True)
    target, turning = turned_nominal(c, ad, b, valid, q[-2])
    sets, found = choose_active_set(c, b, target, valid)
    return (sets[0][0] if found else "none"), turning


def test_barrier_law_step_in_every_active_set(compiled):
    """C against Python for the barrier filter, counted per active set (sizes 0-3 many times, 4
    and 5, which only soft constraints reach, at least ten times; never none), with the bound on
    the change and with the right-hand rule acting: every branch."""
    law = compiled["CollisionSupervisor"]
    rnd = random.Random(21)
    counts = {}
    for n in range(6000):
        u, p = barrier_case(rnd, bound=n % 4 == 3)
        c = law.step([0.0], u, p)
        py = python_step(law.interface, 0.0, u, p)
        decision, turning = barrier_decision(law.interface, u, p)
        size = "none" if decision == "none" else len(decision)
        counts[size] = counts.get(size, 0) + 1
        counts["turning"] = counts.get("turning", 0) + turning
        assert c[8] == float(py[8]) and py[8] == (decision != () or turning), decision
        if py[8]:
            assert_agrees(c, py, (decision, u, p))
        else:
            assert bits(c[:4]) == bits(u[12:16])
    assert min(counts.get(k, 0) for k in (0, 1, 2, 3)) >= 100, counts
    # the soft constraints always have an optimal set; four or five in force at once happen too
    assert counts.get("none", 0) == 0 and counts.get(4, 0) + counts.get(5, 0) >= 10 and counts["turning"] >= 100, counts


def test_age_aware_law_step_agrees_with_python(compiled):
    """C against Python for the age-aware filter (method 2): the cases of the barrier filter with
    every slot's copy 0 to 0.3 s old (past age_max = 0.2 s too), active or not."""
    law = compiled["CollisionSupervisor"]
    U = {v.name: k for k, v in enumerate(law.interface.of("input"))}
    P = {v.name: k for k, v in enumerate(law.interface.of("parameter"))}
    rnd = random.Random(22)
    active = 0
    for n in range(1500):
        u, p = barrier_case(rnd, bound=True)
        p[P["method"]] = 2
        for k in range(1, K + 1):
            u[U[f"n{k}_age"]] = rnd.choice((0.0, 0.001, rnd.uniform(0.0, 0.3)))
        c = law.step([0.0], u, p)
        py = python_step(law.interface, 0.0, u, p)
        assert c[8] == float(py[8])
        if py[8]:
            active += 1
            assert_agrees(c, py, (u, p))
        else:
            assert bits(c[:4]) == bits(u[12:16])
    assert active >= 300 and 1500 - active >= 30, active          # both branches (1460 active)
