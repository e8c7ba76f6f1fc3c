"""The FMUs and the arrowhead ``.ssp`` in other FMI tools (issue 6, items 1 and 2).

Tools: libcosim through ``libcosimpy`` (``CosimExecution.from_ssp_file``), the ``ecos`` engine of
the ``ecospy`` wheel (its Python API and its native ``ecos simulate`` command line), fmpy's
``simulate_ssp`` and ``simulate_fmu``. See docs/engines.md.

What to expect of each master, against the project's Gauss-Seidel master
-----------------------------------------------------------------------
libcosim, ecos and fmpy's ``simulate_ssp`` are fixed-step **Jacobi** masters: every FMU steps from
``t_k`` with the inputs its sources held at ``t_k``. The project's master is Gauss-Seidel
(reference -> controller -> supervisor -> plant), so the controller and supervisor outputs, which
have direct feedthrough, reach the plant in the same step. Under Jacobi each of the two
feedthrough hops controller -> supervisor -> plant costs one step: the plant's commands come
``2h`` late. (The reference and the plant states have no feedthrough; both masters read them as of
``t_k``.) fmpy's ``simulate_ssp`` also starts every connected input at 0.0 instead of reading the
outputs after initialization, a disturbance lasting two steps. All of these differences are
O(h): the gap ``e(h)`` between a tool and the project's master is ``C h + D h^2 + ...``, so

* halving the step halves the gap: ``r = e(h) / e(h/2) = 2 (1 + D h / 2C + ...)``, and
* the Richardson extrapolation ``2 e(h/2) - e(h)`` (the gap left as h -> 0) is ``-D h^2/2``:
  the tool converges to the project's result, not to something else.

``|D / C|`` is a rate of the closed loop; it is bounded by the fastest pole ``lambda_max`` of the
linearised error dynamics (13), which for the paper's gains is the attitude loop's
``s^2 + 5 s + 5`` root at 3.62 1/s. Hence the tolerances below: ``|r - 2| <= lambda_max h`` and
``|2 e(h/2) - e(h)| <= lambda_max h e(h/2)``, plus what a tool's output rounding adds (ecos's
CSV has six decimals: +-5e-7 m per value). libcosim and ecos implement the same Jacobi step
with the same initialization, so they must agree with each other to floating-point rounding.

Example 2's supervisor switches on when the distance crosses ``d*``, a non-smooth event the step
grid quantises; the smooth O(h) argument holds up to the switch, and the switch time may differ
by the distance gap divided by the closing speed plus one step.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest


def _require(module: str) -> None:
    """Skip without ``module`` on a developer's machine; under CI (env ``CI`` set, as ``.ci/run``
    exports it) its absence fails the run instead of silently skipping these tests."""
    import os

    try:
        __import__(module)
    except ImportError as exc:
        if os.environ.get("CI"):
            raise RuntimeError(f"CI: the interoperability tests need {module} ({exc}); "
                               "install the 'test' extra") from exc
        pytest.skip(f"{module} is not installed", allow_module_level=True)


_require("libcosimpy")
_require("ecospy")

from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from bitwise import assert_same_bytes  # noqa: E402
from quadfmi import engines  # noqa: E402
from quadfmi.ssp.reader import read_parameter_set  # noqa: E402

HORIZON = 1.0                      # s, Example 1 convergence runs
STEPS = (0.004, 0.002, 0.001)      # s, halved twice
EX2_HORIZON = 5.0                  # s, past the supervisor's switch-on (about 3.7 s)
EX2_STEPS = (0.004, 0.002)
ECOS_ROUNDING = 0.5e-6             # m, half a unit of ecos's sixth decimal
FLOAT_NOISE = 1e-9                 # m, rounding of two implementations of the same arithmetic

#: every engine but the master, and ecos's command line (six decimals)
TOOLS = {**{name: engines.runner(name) for name in engines.ENGINES if name != "master"},
         "ecos_cli": engines.run_ecos_cli}
OTHERS = [name for name in engines.ENGINES if name != "master"]


@pytest.fixture(scope="module")
def arrowhead(artefacts, tmp_path_factory):
    """A private copy of build/ssp/arrowhead.ssp: every tool in this module runs the same archive
    even if build/ is rebuilt meanwhile."""
    copy = tmp_path_factory.mktemp("interop") / "arrowhead.ssp"
    shutil.copy2(artefacts["arrowhead.ssp"], copy)
    return copy


def fastest_pole(ssp, parameter_set: str = "example1") -> float:
    """Fastest pole of the linearised error dynamics (13) over the quads of ``ssp`` (1/s).

    Per axis ``s^2 + (a1+a2) beta s + a1 alpha`` (x; likewise y, z with b, delta, gamma and c,
    eta, rho) and, for the attitude loop, ``s^2 + D2 s + D1`` with diagonal D1, D2."""
    values = read_parameter_set(ssp, parameter_set)
    controllers = {key.split(".")[0] for key in values if key.split(".")[0].endswith("_controller")}
    rates = []
    for component in controllers:
        k = {name.partition(".")[2]: v for name, v in values.items() if name.startswith(f"{component}.")}
        polys = [(1.0, (k["a1"] + k["a2"]) * k["beta"], k["a1"] * k["alpha"]),
                 (1.0, (k["b1"] + k["b2"]) * k["delta"], k["b1"] * k["gamma"]),
                 (1.0, (k["c1"] + k["c2"]) * k["eta"], k["c1"] * k["rho"])]
        polys += [(1.0, k[f"D2_{i}{i}"], k[f"D1_{i}{i}"]) for i in (1, 2, 3)]
        rates += [abs(r) for p in polys for r in np.roots(p)]
    return max(rates)


@pytest.fixture(scope="module")
def lambda_max(arrowhead) -> float:
    return fastest_pole(arrowhead)


@pytest.fixture(scope="module")
def example1(arrowhead):
    """Example 1 over HORIZON at every step of STEPS: the project's master and every tool."""
    runs = {"master": {h: engines.run_master(arrowhead, "example1", HORIZON, h) for h in STEPS}}
    for name, run in TOOLS.items():
        runs[name] = {h: run(arrowhead, "example1", HORIZON, h) for h in STEPS}
    return runs


def test_libcosim_applies_the_ssd_parameter_bindings(example1):
    """libcosim reads the SSD's per-component ``.ssv`` bindings itself (the first set bound,
    ``example1``): the initial positions are the paper's, not the FMU's defaults (0, 0, 0)."""
    row0 = example1["libcosim"][STEPS[0]][0]
    expected = {"leader": (0.0, 0.0, -5.0), "follower1": (12.0, 2.0, -5.0), "follower2": (8.0, -1.0, -5.0)}
    for quad, position in expected.items():
        assert [row0[f"{quad}_plant.{a}"] for a in "xyz"] == pytest.approx(position, abs=1e-12)


def test_libcosim_and_ecos_run_the_same_jacobi_step(example1):
    """Same algorithm, same initialization: libcosim and ecos agree to floating-point rounding;
    ecos's command line agrees with its Python API to its six decimals."""
    for h in STEPS:
        assert engines.position_gap(example1["libcosim"][h], example1["ecos"][h], h) < FLOAT_NOISE
        assert engines.position_gap(example1["ecos"][h], example1["ecos_cli"][h], h) <= ECOS_ROUNDING + FLOAT_NOISE


@pytest.mark.parametrize("tool", list(TOOLS))
def test_tool_converges_to_the_project_master_at_first_order(example1, lambda_max, tool):
    gaps = [engines.position_gap(example1["master"][h], example1[tool][h], h) for h in STEPS]
    rounding = 2 * ECOS_ROUNDING if tool == "ecos_cli" else 0.0
    for (h, e_h), e_half in zip(zip(STEPS, gaps), gaps[1:]):
        ratio = e_h / e_half
        slack = lambda_max * h + 2 * rounding / e_half
        assert abs(ratio - 2.0) <= slack, f"{tool}: gaps {gaps} at steps {STEPS}: ratio {ratio:.4f}"
        left_at_zero = 2 * e_half - e_h
        assert abs(left_at_zero) <= lambda_max * h * e_half + 3 * rounding, \
            f"{tool}: the extrapolated gap at h -> 0 is {left_at_zero:.3g} m (gaps {gaps})"
    # the gap is the Jacobi delay, not noise: it is far above rounding at the finest step
    assert gaps[-1] > 100 * (rounding + FLOAT_NOISE)


def _switch_on(result, d_star: float, after: float = 0.1) -> float:
    """First time after ``after`` that follower 2's supervisor sees its nearest neighbour closer
    than d*. (fmpy's simulate_ssp feeds all inputs 0.0 in its first steps, so there every quad
    seems to sit at the origin and the distance is 0 until t = 2h: skip the start.)"""
    distance = result["follower2_supervisor.distance"]
    return float(result["time"][np.flatnonzero((distance < d_star) & (result["time"] > after))[0]])


EX2_VARIABLES = engines.plant_positions() + ["follower2_supervisor.distance"]


@pytest.fixture(scope="module")
def example2(arrowhead):
    """Example 2 over EX2_HORIZON: master (Examples 1 and 2), libcosim (example2 set through its
    initial-value API), ecos (set chosen by name) and fmpy's simulate_ssp."""
    runs = {name: {} for name in ["master_example1", *engines.ENGINES]}
    for h in EX2_STEPS:
        runs["master_example1"][h] = engines.run_master(arrowhead, "example1", EX2_HORIZON, h)
        for name in engines.ENGINES:
            runs[name][h] = engines.run(name, arrowhead, "example2", EX2_HORIZON, h, variables=EX2_VARIABLES)
    return runs


@pytest.mark.parametrize("tool", OTHERS)
def test_example2_in_each_tool(arrowhead, example2, lambda_max, tool):
    d_star = read_parameter_set(arrowhead, "example2")["follower2_supervisor.d_star"]
    coarse, fine = EX2_STEPS
    master, theirs = example2["master"], example2[tool]
    t_on = _switch_on(master[fine], d_star)
    assert 3.0 < t_on < EX2_HORIZON - 0.5, f"the master's supervisor switches on at {t_on} s"

    # smooth part, before either run's supervisor can switch on: first-order convergence
    before = t_on - 0.2
    gaps = [_gap_until(master[h], theirs[h], h, before) for h in EX2_STEPS]
    ratio = gaps[0] / gaps[1]
    assert abs(ratio - 2.0) <= lambda_max * coarse, f"{tool}: gaps before the switch {gaps}"

    # the switch-on instant: shifted by the distance gap over the closing speed, plus one step
    for h in EX2_STEPS:
        t_master, t_tool = _switch_on(master[h], d_star), _switch_on(theirs[h], d_star)
        d = master[h]["follower2_supervisor.distance"]
        k = int(round(t_master / h))
        closing_speed = abs(d[k + 1] - d[k - 1]) / (2 * h)
        gap_at_switch = _gap_until(master[h], theirs[h], h, t_master)
        assert abs(t_tool - t_master) <= gap_at_switch / closing_speed + h + 1e-9, \
            f"{tool}: switch-on at {t_tool} s against the master's {t_master} s (h = {h})"

    # the example2 set really is applied: after the switch the tool follows the master's Example 2
    # and not its Example 1 (which differs by metres), and halving h still shrinks the gap
    for h in EX2_STEPS:
        to_example2 = engines.position_gap(master[h], theirs[h], h)
        to_example1 = engines.position_gap(example2["master_example1"][h], theirs[h], h)
        assert to_example2 < 0.05 * to_example1, f"{tool}: {to_example2} m from Example 2, {to_example1} m from Example 1"
    whole = [engines.position_gap(master[h], theirs[h], h) for h in EX2_STEPS]
    assert whole[1] < whole[0], f"{tool}: gaps over the whole run {whole}"


def test_libcosim_on_its_own_applies_the_first_set_bound(arrowhead, example2):
    """Left alone (no initial values set through its API), libcosim runs ``example1``, the first
    set bound to each component, although the SSD binds ``example2`` as well."""
    h = EX2_STEPS[0]
    alone = engines.run_libcosim(arrowhead, None, EX2_HORIZON, h)
    to_example1 = engines.position_gap(example2["master_example1"][h], alone, h)
    to_example2 = engines.position_gap(example2["master"][h], alone, h)
    assert to_example1 < 0.05 * to_example2, (to_example1, to_example2)


def _gap_until(ours, theirs, step, until):
    """position_gap restricted to communication points t <= until."""
    keep_ours = ours[ours["time"] <= until + 1e-12]
    keep_theirs = theirs[theirs["time"] <= until + 1e-12]
    return engines.position_gap(keep_ours, keep_theirs, step)


def test_ecos_command_line_chooses_the_parameter_set_by_name(arrowhead, example2):
    """``ecos simulate --parameterSet example2`` (libpython preloaded) reproduces the Python API's
    Example 2 to six decimals, switch-on included."""
    h = EX2_STEPS[0]
    cli = engines.run_ecos_cli(arrowhead, "example2", EX2_HORIZON, h)
    api = example2["ecos"][h]
    assert engines.position_gap(api, cli, h) <= ECOS_ROUNDING + FLOAT_NOISE
    assert np.abs(cli["follower2_supervisor.distance"] - api["follower2_supervisor.distance"]).max() \
        <= ECOS_ROUNDING + FLOAT_NOISE
    assert cli["follower2_supervisor.active"].any()


@pytest.fixture(scope="module")
def python_arrowhead(python_artefacts, tmp_path_factory):
    """A private copy of the arrowhead archive built with the pythonfmu controllers."""
    copy = tmp_path_factory.mktemp("interop-python") / "arrowhead.ssp"
    shutil.copy2(python_artefacts["arrowhead.ssp"], copy)
    return copy


def closest_approach(rows, a: str, b: str, rounding: float = 0.0) -> tuple[float, float, float]:
    """The closest approach of the plants of quads a and b: (smallest sampled distance, its time
    refined by the parabola through the three samples around it, the uncertainty of that time).

    A distance error of up to ``rounding`` per sample moves the parabola's vertex by at most
    ``rounding / (c h)``, ``c`` the parabola's curvature (second difference over h^2)."""
    d = np.sqrt(sum((rows[f"{a}_plant.{v}"] - rows[f"{b}_plant.{v}"]) ** 2 for v in ("x", "y", "z")))
    k = int(np.argmin(d))
    h = float(rows["time"][k + 1] - rows["time"][k])
    curvature = (d[k - 1] - 2 * d[k] + d[k + 1]) / h ** 2
    vertex = float(rows["time"][k]) + 0.5 * h * (d[k - 1] - d[k + 1]) / (curvature * h ** 2)
    return float(d[k]), vertex, rounding / (curvature * h)


def test_ecos_command_line_runs_the_native_fmus_without_libpython(arrowhead, lambda_max):
    """With the native controllers no FMU embeds Python: ``ecos simulate`` runs Example 1 with no
    LD_PRELOAD, and its followers collide when the project's master sees them collide: the gap
    between the two collision times is the O(h) gap of a Jacobi master (module docstring), so it
    halves with the step, ``|r - 2| <= lambda_max h`` for ``r = gap(h) / gap(h/2)``, widened by
    what ecos's six decimals (2 x 0.5e-6 m on a distance) do to the times."""
    gaps, uncertainty = {}, {}
    for h in (0.002, 0.001):
        # to 5 s: past the closest approach (4.8 s), which the check below keeps inside the run
        cli = engines.run_ecos_cli(arrowhead, "example1", 5.0, h, preload=False)
        master = engines.run_master(arrowhead, "example1", 5.0, h)
        d_cli, t_cli, e_cli = closest_approach(cli, "follower1", "follower2", 2 * ECOS_ROUNDING)
        d_master, t_master, _ = closest_approach(master, "follower1", "follower2")
        assert d_master < 0.5 and d_cli < 0.5        # the followers collide (paper: at 4.7 s)
        assert 4.5 < t_master < 5.0, t_master
        gaps[h], uncertainty[h] = t_cli - t_master, e_cli
    r = gaps[0.002] / gaps[0.001]
    widen = (uncertainty[0.002] + r * uncertainty[0.001]) / abs(gaps[0.001])
    assert abs(r - 2.0) <= lambda_max * 0.002 + widen, (gaps, r, widen)


def test_native_host_without_libpython_preloaded_fails_loudly(python_arrowhead, tmp_path):
    """The pythonfmu FMUs (``--controllers python``) resolve the CPython C API from the host
    process. A native host that has no libpython in it (``ecos simulate`` without ``LD_PRELOAD``)
    dies on the first Python call (SIGSEGV): it must fail, never write a result and pass silently.
    The same command with libpython preloaded succeeds. (50 steps: ecos itself dies of SIGFPE
    below 10 steps.)"""
    arrowhead = python_arrowhead
    exe = engines.ecos_executable(tmp_path)
    command = [str(exe), "simulate", "--path", str(arrowhead), "--stopTime", "0.0505",
               "--stepSize", "0.001", "-l", "warn"]
    result_file = tmp_path / "arrowhead.csv"
    scratch = {"TMPDIR": str(tmp_path)}  # ecos unpacks into TMPDIR and leaves it there
    proc = subprocess.run(command, cwd=tmp_path, env={**engines.native_env(preload=False), **scratch},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode in (-11, 139), (proc.returncode, proc.stderr[-500:])   # SIGSEGV
    assert not result_file.exists() or len(result_file.read_text().splitlines()) <= 1
    with pytest.raises(engines.ToolError, match="status"):
        engines.run_ecos_cli(arrowhead, "example1", 0.05, 0.001, preload=False)

    proc = subprocess.run(command, cwd=tmp_path, env={**engines.native_env(preload=True), **scratch},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-500:]
    assert len(result_file.read_text().splitlines()) == 1 + 51


# --------------------------------------------------------------------------- each FMU on its own

FMUS = ("QuadPlant.fmu", "FormationReference.fmu", "TrackingController.fmu", "CollisionSupervisor.fmu")


PYTHON_FMUS = ("FormationReference.fmu", "TrackingController.fmu", "CollisionSupervisor.fmu")


@pytest.mark.parametrize("name", PYTHON_FMUS)
def test_pythonfmu_code_needs_only_the_standard_library(python_artefacts, name, tmp_path):
    """What a host's Python must provide: the slave module and everything it imports come from the
    FMU's own ``resources/`` (pythonfmu, quadfmi_laws, quadfmi_fmubase) or the standard library.
    Checked in an isolated interpreter without site-packages (``python -S -I``)."""
    with zipfile.ZipFile(python_artefacts[name]) as zf:
        zf.extractall(tmp_path)
    resources = tmp_path / "resources"
    module = (resources / "slavemodule.txt").read_text().strip()
    bundled = sorted(p.stem if p.is_file() else p.name for p in resources.iterdir()
                     if p.suffix == ".py" or (p / "__init__.py").exists())
    probe = ("import importlib, json, sys; sys.path.insert(0, sys.argv[1]); "
             "importlib.import_module(sys.argv[2]); "
             "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} - set(sys.stdlib_module_names))))")
    proc = subprocess.run([sys.executable, "-S", "-I", "-c", probe, str(resources), module],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    outside = set(json.loads(proc.stdout)) - {"__main__"}
    assert outside <= set(bundled), f"{name} imports {outside - set(bundled)} from outside its resources"


@pytest.mark.parametrize("name", FMUS)
def test_fmu_passes_fmpy_validation(artefacts, name):
    assert validate_fmu(str(artefacts[name])) == []


def _free_fall(z0: float, g: float, t: float) -> float:
    return z0 + 0.5 * g * t * t                    # NED: z grows downwards


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_plant_alone_in_fmpy(artefacts, fmi_type):
    """No thrust: free fall from z0 = -5 (exact for the plant's own integrator, to CVode's
    tolerance in Model Exchange); Ub = m g from an input table: hover."""
    fmu = str(artefacts["QuadPlant.fmu"])
    tol = 1e-9 if fmi_type == "CoSimulation" else 1e-5
    extra = {} if fmi_type == "CoSimulation" else {"relative_tolerance": 1e-9}
    fall = simulate_fmu(fmu, fmi_type=fmi_type, stop_time=1.0, step_size=1e-3, output_interval=1e-2,
                        start_values={"z0": -5.0}, **extra)
    assert fall["z"][-1] == pytest.approx(_free_fall(-5.0, 9.81, 1.0), abs=tol)
    assert fall["vz"][-1] == pytest.approx(9.81, abs=tol)
    thrust = np.array([(0.0, 9.81), (1.0, 9.81)], dtype=[("time", float), ("Ub", float)])
    hover = simulate_fmu(fmu, fmi_type=fmi_type, stop_time=1.0, step_size=1e-3, output_interval=1e-2,
                         start_values={"z0": -5.0}, input=thrust, **extra)
    assert np.abs(hover["z"] + 5.0).max() < tol


def _circle(t, radius=10.0, omega=0.2):
    return radius * math.cos(omega * t), radius * math.sin(omega * t)


def test_controller_fmus_alone_in_fmpy(artefacts):
    h = 1e-3
    # the reference is exact on the step grid. It is sampled data: the outputs after doStep(t, h)
    # are the path at t (the start of the step; the path at t + h would serve as well)
    ref = simulate_fmu(str(artefacts["FormationReference.fmu"]), stop_time=1.0, step_size=h, output_interval=h)
    lag = h if ref["x_ref"][-1] == pytest.approx(_circle(1.0 - h)[0], abs=1e-12) else 0.0
    for row in ref[1::100]:
        assert (row["x_ref"], row["y_ref"]) == pytest.approx(_circle(row["time"] - lag), abs=1e-12)
    assert np.all(ref["z_ref"] == -5.0)
    # at rest on its (zero) reference the controller commands hover thrust m g and no torque
    ctl = simulate_fmu(str(artefacts["TrackingController.fmu"]), stop_time=0.1, step_size=h)
    assert ctl["Ub"][-1] == pytest.approx(9.81, abs=1e-12)
    assert [ctl[m][-1] for m in ("Mx", "My", "Mz")] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    # a disabled supervisor passes the commands through
    command = np.array([(0.0, 7.0, 0.1), (1.0, 7.0, 0.1)], dtype=[("time", float), ("Ub_cmd", float), ("Mx_cmd", float)])
    sup = simulate_fmu(str(artefacts["CollisionSupervisor.fmu"]), stop_time=0.1, step_size=h, input=command,
                       start_values={"enabled": False})
    assert sup["Ub"][-1] == pytest.approx(7.0) and sup["Mx"][-1] == pytest.approx(0.1)
    assert not sup["active"].any()


def test_each_fmu_alone_in_libcosim(artefacts):
    h = 1e-3
    plant = engines.run_fmu_libcosim(artefacts["QuadPlant.fmu"], 1.0, h, {"z0": -5.0})
    assert plant["time"] == pytest.approx(1.0, abs=1e-12)
    assert plant["z"] == pytest.approx(_free_fall(-5.0, 9.81, 1.0), abs=1e-9)
    hover = engines.run_fmu_libcosim(artefacts["QuadPlant.fmu"], 1.0, h, {"z0": -5.0, "Ub": 9.81})
    assert hover["z"] == pytest.approx(-5.0, abs=1e-9)
    ref = engines.run_fmu_libcosim(artefacts["FormationReference.fmu"], 1.0, h)
    assert (ref["x_ref"], ref["y_ref"]) in (pytest.approx(_circle(1.0 - h), abs=1e-12),
                                            pytest.approx(_circle(1.0), abs=1e-12))
    ctl = engines.run_fmu_libcosim(artefacts["TrackingController.fmu"], 0.1, h)
    assert (ctl["Ub"], ctl["Mx"], ctl["My"], ctl["Mz"]) == pytest.approx((9.81, 0.0, 0.0, 0.0), abs=1e-12)
    sup = engines.run_fmu_libcosim(artefacts["CollisionSupervisor.fmu"], 0.1, h,
                                   {"enabled": False, "Ub_cmd": 7.0, "Mx_cmd": 0.1})
    assert (sup["Ub"], sup["Mx"]) == pytest.approx((7.0, 0.1))


def test_libcosim_takes_the_step_from_the_osp_annotation(arrowhead):
    """Without an explicit step, ``from_ssp_file`` reads the DefaultExperiment's OSP
    ``FixedStepAlgorithm baseStepSize="0.001"``: one step advances libcosim's clock by 1 ms."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(arrowhead))
    assert execution.num_slaves() == 12
    assert execution.step(3)
    assert execution.status().current_time == 3_000_000      # ns


def test_ecos_without_a_set_name_applies_no_parameter_set(arrowhead):
    """Unlike libcosim and the project's master (the first set), ecos applies no set at all when
    none is named: every quad starts at the FMU defaults (the origin). Always name the set."""
    unnamed = engines.run_ecos(arrowhead, None, 0.01, 0.001)
    named = engines.run_ecos(arrowhead, "example1", 0.01, 0.001)
    assert [unnamed[0][f"follower1_plant.{a}"] for a in "xyz"] == [0.0, 0.0, 0.0]
    assert [named[0][f"follower1_plant.{a}"] for a in "xyz"] == [12.0, 2.0, -5.0]


def test_sixquad_in_libcosim_and_ecos(artefacts, tmp_path):
    """The paper's six-quad formation (Fig. 3, 24 FMU instances) loads in libcosim and ecos too:
    the two agree to rounding and converge to the project's master at first order."""
    ssp = tmp_path / "sixquad.ssp"
    shutil.copy2(artefacts["sixquad.ssp"], ssp)
    quads = sorted({key.split(".")[0][:-len("_plant")] for key in read_parameter_set(ssp, "example2")
                    if key.split(".")[0].endswith("_plant")})
    assert len(quads) == 6
    positions = engines.plant_positions(quads)
    horizon, steps = 0.5, (0.002, 0.001)
    gaps = []
    for h in steps:
        ours = engines.run_master(ssp, "example2", horizon, h)
        libcosim = engines.run_libcosim(ssp, "example2", horizon, h, variables=positions)
        ecos = engines.run_ecos(ssp, "example2", horizon, h, variables=positions)
        assert engines.position_gap(libcosim, ecos, h, positions) < FLOAT_NOISE
        gaps.append(engines.position_gap(ours, libcosim, h, positions))
    assert abs(gaps[0] / gaps[1] - 2.0) <= fastest_pole(ssp, "example2") * steps[0], gaps


@pytest.fixture(scope="module")
def grid12(artefacts, tmp_path_factory):
    """A generated 12-quad grid formation (``quadfmi formation --quads 12``) packed with the built FMUs."""
    from quadfmi.ssp.formations import generate_formation
    from quadfmi.ssp.writer import pack_ssp, write_formation_folder

    folder = tmp_path_factory.mktemp("grid12")
    formation = generate_formation(12, layout="grid")
    source = write_formation_folder(formation, folder / formation.name)
    return pack_ssp(source, artefacts["QuadPlant.fmu"].parent, folder / "grid12.ssp"), formation


def test_a_generated_12_quad_formation_runs_in_the_master_libcosim_and_ecos(grid12):
    """All three masters run the same generated archive (48 FMUs, supervisors on): libcosim and
    ``ecos simulate`` (no LD_PRELOAD) implement the same Jacobi step, so they agree to ecos's
    rounding; both converge to the project's Gauss-Seidel master at first order in h."""
    ssp, formation = grid12
    positions = engines.plant_positions(q.name for q in formation.quads)
    lam = fastest_pole(ssp, "example2")
    runs = {}
    for h in (0.002, 0.001):
        runs[h] = {"master": engines.run_master(ssp, "example2", HORIZON, h),
                   "libcosim": engines.run_libcosim(ssp, "example2", HORIZON, h, variables=positions),
                   "ecos_cli": engines.run_ecos_cli(ssp, "example2", HORIZON, h, preload=False)}
        assert engines.position_gap(runs[h]["libcosim"], runs[h]["ecos_cli"], h) <= ECOS_ROUNDING + FLOAT_NOISE
    for tool, rounding in (("libcosim", 0.0), ("ecos_cli", 2 * ECOS_ROUNDING)):
        gaps = [engines.position_gap(runs[h]["master"], runs[h][tool], h) for h in (0.002, 0.001)]
        ratio = gaps[0] / gaps[1]
        assert abs(ratio - 2.0) <= lam * 0.002 + 2 * rounding / gaps[1], (tool, gaps)
        assert gaps[1] > 100 * (rounding + FLOAT_NOISE)


# ------------------------------------------------------------------------------------------------
# FMI 3.0: which tools load the archives of build/fmi3/ssp

def test_ecos_runs_the_fmi3_arrowhead_bitwise_as_the_fmi2_one(artefacts):
    """ecos loads the FMI 3.0 FMUs (the same binaries' FMI 3.0 entry points): Example 2 over the
    supervisor's switch-on, through its Python API, is bitwise the FMI 2.0 archive's run, and its
    command line runs the FMI 3.0 archive too (within its six decimals of the API's values)."""
    h = 0.004
    fmi2 = engines.run_ecos(artefacts["arrowhead.ssp"], "example2", EX2_HORIZON, h)
    fmi3 = engines.run_ecos(artefacts["fmi3/arrowhead.ssp"], "example2", EX2_HORIZON, h)
    assert len(fmi3) == round(EX2_HORIZON / h) + 1
    assert_same_bytes(fmi2, fmi3)
    cli = engines.run_ecos_cli(artefacts["fmi3/arrowhead.ssp"], "example2", EX2_HORIZON, h, preload=False)
    assert engines.position_gap(fmi3, cli, h) <= ECOS_ROUNDING + FLOAT_NOISE


@pytest.mark.parametrize("tool", [name for name in OTHERS if name != "ecos"])
def test_fmi2_only_tools_refuse_the_fmi3_archive_by_name(artefacts, tool):
    """libcosim (FMI 1.0 / 2.0) and fmpy's simulate_ssp (FMI 2.0) cannot load FMI 3.0: a clear
    ToolError naming the archive's FMI 3.0 FMUs, not the tool's own opaque failure."""
    with pytest.raises(engines.ToolError, match=r"FMI 1\.0 and 2\.0 FMUs only; .*QuadPlant\.fmu.* are FMI 3\.0"):
        TOOLS[tool](artefacts["fmi3/arrowhead.ssp"], "example1", 0.1, 0.01)
    assert set(engines.archive_fmi_versions(artefacts["arrowhead.ssp"]).values()) == {"2.0"}
