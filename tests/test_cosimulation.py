"""The co-simulation master on the paper's arrowhead (section V), through the real FMUs.

Horizons are short (the followers meet within 5 s); the 20 s runs belong to ``bench/``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quadfmi.views import plots
from quadfmi.cli import main as cli_main
from quadfmi.errors import SSPError
from quadfmi.master import SimulationError, hosting, simulate
from quadfmi.formation.summary import active_intervals, positions, summarize
from quadfmi.run import run_formation
from quadfmi.ssp.formations import FORMATIONS
from quadfmi.ssp.reader import read_parameter_set
from quadfmi.ssp.writer import SOURCE_DIR, write_formation_sources

EXAMPLE1_HORIZON = 6.0   # s: past the paper's collision at 4.7 s
EXAMPLE2_HORIZON = 12.0  # s: the followers have passed each other and re-formed by then


@pytest.fixture(scope="session")
def example1(arrowhead):
    stats = {}
    result = simulate(arrowhead, parameter_set="example1", stop_time=EXAMPLE1_HORIZON, stats=stats)
    return result, stats


@pytest.fixture(scope="session")
def example2(arrowhead):
    return simulate(arrowhead, parameter_set="example2", stop_time=EXAMPLE2_HORIZON)


def follower_distance(result):
    return np.linalg.norm(positions(result, "follower1") - positions(result, "follower2"), axis=1)


def test_committed_ssp_sources_match_the_formations(tmp_path):
    for formation in FORMATIONS:
        fresh = write_formation_sources(formation, tmp_path / formation.name)
        committed = SOURCE_DIR / formation.name
        fresh_files = sorted(p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file())
        committed_files = sorted(p.relative_to(committed) for p in committed.rglob("*") if p.is_file())
        assert fresh_files == committed_files, f"ssp/{formation.name} is stale: run python -m quadfmi.ssp"
        for rel in fresh_files:
            assert (fresh / rel).read_bytes() == (committed / rel).read_bytes(), f"ssp/{formation.name}/{rel} is stale"


def test_master_orders_each_quad_reference_controller_supervisor_plant(example1):
    order = example1[1]["order"]
    for quad in ("leader", "follower1", "follower2"):
        positions_in_order = [order.index(f"{quad}_{role}") for role in ("reference", "controller", "supervisor", "plant")]
        assert positions_in_order == sorted(positions_in_order)


def test_plant_integrates_each_step_with_the_command_from_its_state_at_that_step(arrowhead):
    """No extra delay: over [t, t + h) the plant holds the command computed from its state at t.

    The supervisor's output recorded at t + h is the command it computed at t. The thrust the
    plant actually held over [t, t + h) is recovered from its own outputs at t + h, since
    az = g - Ub cos(phi) cos(theta) / m there. Gauss-Seidel makes the two equal at every step;
    a Jacobi master would show the command of t - h instead (and those differ at every step).
    """
    m, g = 1.0, 9.81
    result = simulate(arrowhead, parameter_set="example1", stop_time=0.01)
    for quad in ("leader", "follower1", "follower2"):
        command = result[f"{quad}_supervisor.Ub"]
        held = m * (g - result[f"{quad}_plant.az"]) / (
            np.cos(result[f"{quad}_plant.phi"]) * np.cos(result[f"{quad}_plant.theta"]))
        assert np.all(np.abs(np.diff(command[1:])) > 1e-9), "commands must differ step to step"
        np.testing.assert_allclose(held[1:], command[1:], rtol=1e-12, atol=1e-12)


def test_example1_followers_collide_as_in_fig5(example1):
    result, _ = example1
    d = follower_distance(result)
    i = int(np.argmin(d))
    assert d[i] < 0.1, f"closest approach {d[i]:.3f} m"
    assert abs(result["time"][i] - 4.7) <= 0.15, f"closest approach at t = {result['time'][i]:.3f} s"


D_STAR = 1.5  # m, the paper's d* (section V), in the example2 parameter set


def test_supervisor_is_active_exactly_while_its_neighbour_is_inside_d_star(example2):
    """Eqs. (21)-(22) both ways, at every step: follower 2's supervisor is active at t_k + h
    (its output recorded then, held over the step) if and only if follower 1 (its one enabled
    neighbour) was closer than d* at t_k, the sampled-data offset of one step. Its distance
    output is that d(t_k), bit for bit. The other supervisors watch no enabled neighbour and
    are never active."""
    d = follower_distance(example2)
    active = example2["follower2_supervisor.active"]
    inside = d[:-1] < D_STAR
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(active[1:], inside)  # active wherever inside, and only there
    np.testing.assert_array_equal(example2["follower2_supervisor.distance"][1:], d[:-1])
    assert not active[0] and d[0] > D_STAR
    for quad in ("leader", "follower1"):
        assert not example2[f"{quad}_supervisor.active"].any()


def test_disabled_supervisor_stays_inactive_inside_d_star(example1):
    """Example 1 (supervisors off): the followers come inside d* and no supervisor engages."""
    result, _ = example1
    assert (follower_distance(result) < D_STAR).any()
    for quad in ("leader", "follower1", "follower2"):
        assert not result[f"{quad}_supervisor.active"].any()


@pytest.fixture(scope="session")
def example2_half_step(arrowhead):
    return simulate(arrowhead, parameter_set="example2", stop_time=EXAMPLE2_HORIZON, step=5e-4)


def test_example2_outcome_as_measured(example2, example2_half_step):
    """The measured outcome the README reports (h = 1 ms): follower 2's supervisor engages twice,
    over [3.713, 6.200] s and [7.894, 10.255] s, and the followers come within 0.416 m (no
    collision, but not above 1 m as the paper claims; see the README). (With eq. (9)'s thrust
    ``m Ū/cos φ`` under evasion instead of (26)'s ``m ‖a* − g e3‖``, docs/supervision.md:
    [3.713, 6.244], [7.872, 10.234] s and 0.402 m; before the exact evasive feedforward as well
    [3.713, 6.347], [7.789, 10.221] s and 0.394 m.)

    Tolerances from the numerics: the loop is first order in h, so the error of the h = 1 ms run
    is about twice its difference to the h = 0.5 ms run (Richardson); interval ends are also
    quantised to the step (one h); the README's numbers are rounded to 1 mm / 1 ms (half of it).
    """
    h = 1e-3
    runs = {}
    for step, result in ((h, example2), (h / 2, example2_half_step)):
        d = follower_distance(result)
        activations = next(s for s in summarize(result)["supervisors"] if s["quad"] == "follower2")["activations"]
        runs[step] = (d.min(), np.array(activations))
    (d_min, intervals), (d_min_half, intervals_half) = runs[h], runs[h / 2]
    assert intervals.shape == intervals_half.shape == (2, 2)
    assert d_min == pytest.approx(0.416, abs=2 * abs(d_min - d_min_half) + 0.5e-3)
    tolerance = 2 * np.abs(intervals - intervals_half) + h + 0.5e-3
    np.testing.assert_array_less(np.abs(intervals - [[3.713, 6.200], [7.894, 10.255]]), tolerance)
    assert d_min > 0.1  # no collision
    for s in summarize(example2)["supervisors"]:
        if s["quad"] != "follower2":
            assert s["activations"] == []


@pytest.fixture(scope="module")
def monolithic_example2():
    """The independent monolithic integration (tests/monolithic.py, about 20 s): exact evasive
    feedforward by automatic differentiation, and the tracking controller's ȧ_d, ä_d as before."""
    from monolithic import follower_separation

    return {exact: follower_separation(6.0, exact=exact, rtol=1e-9) for exact in (True, False)}


def test_example2_converges_to_the_monolithic_integration_with_exact_feedforward(
        example2, example2_half_step, monolithic_example2):
    """The co-simulation's minimum follower separation at h and h/2 against the monolithic
    integration with exact evasive feedforward (its own error: rtol 1e-9, below 1e-7 m measured
    against rtol 1e-11).  First order in h: the error at h is about 2 (d(h) - d(h/2))
    (Richardson), so |d(h) - d_ref| must be within 2 |d(h) - d(h/2)| and |d(h/2) - d_ref| within
    half of that (measured: 3.9e-4 and 6.0e-5 m against 6.5e-4 m).  Both directions: the same reference with the tracking controller's
    ȧ_d, ä_d (what the supervisor used before the partials were wired) is farther from the
    co-simulation than that tolerance by an order of magnitude."""
    (d_ref, t_ref), (d_old, _) = monolithic_example2[True], monolithic_example2[False]
    d_h, d_h2 = (follower_distance(r).min() for r in (example2, example2_half_step))
    richardson = 2 * abs(d_h - d_h2)
    assert abs(d_h - d_ref) <= richardson + 1e-6, (d_h, d_h2, d_ref)
    assert abs(d_h2 - d_ref) <= richardson / 2 + 1e-6, (d_h, d_h2, d_ref)   # and halves with h
    assert abs(d_h - d_old) > 10 * richardson, (d_h, d_old)
    assert t_ref == pytest.approx(4.7947, abs=1e-3)
    assert d_ref == pytest.approx(0.4167, abs=1e-4)                      # what docs/supervision.md reports


def test_example2_second_reference_integrates_the_attitude_error(
        example2, example2_half_step, monolithic_example2):
    """tests/attitude_error_reference.py, written from the paper alone, integrates the attitude
    error (13) instead of forming any feedforward, with the switches located as events: it must
    give the monolithic reference's minimum separation and time to within both integrations'
    errors (1e-6 m, 1e-4 s; measured 2e-9 m), and the co-simulation's activation intervals
    must converge to its intervals (error at h within 2 |I(h) - I(h/2)| plus one step, the
    quantisation).  Both thrusts are (26)'s ``m |a* - g e3|``.  Both directions: the same
    reference with eq. (9)'s ``m Ū/cos φ`` under evasion instead (the supervisor's before issue
    19's decision) is 14 mm away (0.40261 m); a supervisor dividing (26)'s norm by ``cos φ``
    moves the monolithic reference 9 mm away from this one (0.42547 m, measured)."""
    from attitude_error_reference import example as reference

    d, t, intervals, _ = reference(stop_time=12.0)
    d_ref, t_ref = monolithic_example2[True]
    assert abs(d - d_ref) < 1e-6 and abs(t - t_ref) < 1e-4, (d, t, d_ref, t_ref)
    h = 1e-3
    on = [np.array(next(s for s in summarize(r)["supervisors"] if s["quad"] == "follower2")["activations"])
          for r in (example2, example2_half_step)]
    assert on[0].shape == on[1].shape == np.shape(intervals) == (2, 2)
    np.testing.assert_array_less(np.abs(on[0] - intervals), 2 * np.abs(on[0] - on[1]) + h)
    d_roll = reference(stop_time=6.0, thrust="measured_roll")[0]
    assert abs(d_roll - d_ref) > 0.01 and d_roll == pytest.approx(0.40261, abs=1e-5), d_roll


def test_halving_the_step_converges_at_first_order(arrowhead):
    """The sampled-data loop (ZOH of the commands) is first order in h: differences halve with h."""
    horizon = 3.0
    runs = {h: simulate(arrowhead, parameter_set="example1", stop_time=horizon, step=h,
                        output_interval=0.004) for h in (0.004, 0.002, 0.001)}
    def gap(a, b):
        return max(np.abs(positions(runs[a], q) - positions(runs[b], q)).max()
                   for q in ("leader", "follower1", "follower2"))
    coarse, fine = gap(0.004, 0.002), gap(0.002, 0.001)
    assert fine < coarse
    assert 1.5 < coarse / fine < 2.7, f"ratio {coarse / fine:.2f} (first order gives 2)"


def test_fmpy_simulate_ssp_agrees_to_within_its_jacobi_delay(arrowhead):
    """fmpy's simulate_ssp is Jacobi: every connection adds one step of delay (three along
    reference -> controller -> supervisor -> plant), so it differs from this master by O(h):
    the difference must shrink about linearly as the step is halved."""
    from quadfmi.engines import run_fmpy_ssp

    horizon = 1.0
    gaps = []
    for h in (0.004, 0.002):
        ours = simulate(arrowhead, parameter_set="example1", stop_time=horizon, step=h)
        theirs = run_fmpy_ssp(arrowhead, "example1", stop_time=horizon, step=h, t0=False)  # rows t = h .. T
        np.testing.assert_allclose(theirs["time"], ours["time"][1:])
        gap = max(np.abs(ours[f"{q}_plant.{a}"][1:] - theirs[f"{q}_plant.{a}"]).max()
                  for q in ("leader", "follower1", "follower2") for a in "xyz")
        gaps.append(gap)
    assert gaps[0] < 0.05, f"Jacobi and Gauss-Seidel differ by {gaps[0]:.3g} m at h = 4 ms"
    assert 1.5 < gaps[0] / gaps[1] < 2.7, f"gaps {gaps}"


def test_active_intervals():
    t = np.arange(8.0)
    assert active_intervals(t, [0, 1, 1, 0, 0, 1, 0, 0]) == [[1.0, 3.0], [5.0, 6.0]]
    assert active_intervals(t, [1, 1, 0, 0, 0, 0, 1, 1]) == [[0.0, 2.0], [6.0, 7.0]]
    assert active_intervals(t, [0] * 8) == []


def test_run_writes_results_summary_and_figures(arrowhead, tmp_path):
    summary = run_formation(arrowhead, parameter_set="example2", stop_time=6.0, out_dir=tmp_path)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert {p["a"] + "-" + p["b"] for p in written["pairs"]} == {
        "leader-follower1", "leader-follower2", "follower1-follower2"}
    assert [s["quad"] for s in written["supervisors"]] == ["leader", "follower1", "follower2"]
    header = (tmp_path / "results.csv").read_text().splitlines()[0]
    assert header.startswith('"time","leader_reference.')
    assert '"follower2_plant.x"' in header
    for name in ("top_view.png", "distances.png", "controls_follower2.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert summary["out_dir"] == str(tmp_path)


def test_figures_have_the_papers_axes_and_shaded_intervals(example2, arrowhead):
    summary = summarize(example2)
    summary["watched_pairs"] = [["follower2", "follower1"]]
    parameters = read_parameter_set(arrowhead, "example2")
    figures = plots.formation_figures(example2, summary, parameters)
    activations = next(s for s in summary["supervisors"] if s["quad"] == "follower2")["activations"]

    ax = figures["top_view.png"].axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "y [m]")
    thick = [line for line in ax.get_lines() if line.get_linewidth() == plots.ACTIVE_LINEWIDTH]
    assert [line.get_label() for line in thick] == ["follower2 evading"]

    ax = figures["distances.png"].axes[0]
    assert ax.get_xlabel() == "t [s]"
    assert "d* = 1.5 m" in [line.get_label() for line in ax.get_lines()]

    axes = figures["controls_follower2.png"].axes
    assert [a.get_ylabel() for a in axes] == ["Ub [N]", "Mx [N m]", "My [N m]", "Mz [N m]"]
    for a in axes:
        spans = [p for p in a.patches if p.get_facecolor()[:3] == pytest.approx((0.8, 0.8, 0.8))]
        assert len(spans) == len(activations)
        for span, (t_on, t_off) in zip(spans, activations):
            assert (span.get_x(), span.get_x() + span.get_width()) == pytest.approx((t_on, t_off))
    for figure in figures.values():
        plots.close(figure)


# --- bad input: a clear message naming the problem, a non-zero exit, no result file ---------------

def _rewrite(archive: Path, target: Path, edit) -> Path:
    """Copy an .ssp, passing every member through ``edit(name, data) -> data | None`` (None drops it)."""
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = edit(item.filename, src.read(item.filename))
            if data is not None:
                dst.writestr(item.filename, data)
    return target


def _run_cli(capsys, *args):
    code = cli_main(["run", *map(str, args), "--no-figures"])
    return code, capsys.readouterr().err


def _assert_clean_failure(code, err, out_dir: Path, *expected):
    assert code != 0
    for text in expected:
        assert text in err, err
    assert not out_dir.exists() or not any(out_dir.iterdir())


def _broken(arrowhead, tmp_path, member, old, new):
    def edit(name, data):
        return data.replace(old.encode(), new.encode(), 1) if name == member else data
    return _rewrite(arrowhead, tmp_path / "broken.ssp", edit)


def test_missing_file(capsys, tmp_path):
    code, err = _run_cli(capsys, tmp_path / "nowhere.ssp", "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "nowhere.ssp", "no such file")


def test_not_an_ssp(capsys, tmp_path):
    bogus = tmp_path / "bogus.ssp"
    bogus.write_text("not a zip")
    code, err = _run_cli(capsys, bogus, "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "bogus.ssp", "not an SSP archive")


def test_ssd_naming_a_missing_fmu(capsys, arrowhead, tmp_path):
    broken = _rewrite(arrowhead, tmp_path / "broken.ssp",
                      lambda name, data: None if name == "resources/QuadPlant.fmu" else data)
    code, err = _run_cli(capsys, broken, "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "leader_plant", "resources/QuadPlant.fmu")


def test_ssd_naming_a_damaged_fmu(capsys, arrowhead, tmp_path):
    broken = _rewrite(arrowhead, tmp_path / "broken.ssp",
                      lambda name, data: b"not a zip" if name == "resources/QuadPlant.fmu" else data)
    code, err = _run_cli(capsys, broken, "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "leader_plant", "resources/QuadPlant.fmu", "modelDescription.xml")


def test_connection_to_a_missing_connector(capsys, arrowhead, tmp_path):
    broken = _broken(arrowhead, tmp_path, "SystemStructure.ssd", 'endConnector="Ub_cmd"', 'endConnector="Ub_nope"')
    code, err = _run_cli(capsys, broken, "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "leader_supervisor.Ub_nope")


def test_unknown_parameter_set(capsys, arrowhead, tmp_path):
    code, err = _run_cli(capsys, arrowhead, "--parameter-set", "example9", "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "example9", "example1, example2")


def test_parameter_set_naming_an_unknown_variable(capsys, arrowhead, tmp_path):
    broken = _broken(arrowhead, tmp_path, "resources/example1/follower1_plant.ssv", 'name="Jxx"', 'name="Jqq"')
    code, err = _run_cli(capsys, broken, "--parameter-set", "example1", "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "follower1_plant", "Jqq", "follower1_plant.ssv")


def test_parameter_set_failing_its_schema_names_the_ssv(capsys, arrowhead, tmp_path):
    broken = _broken(arrowhead, tmp_path, "resources/example2/follower2_supervisor.ssv",
                     '<ssv:Real value="1.5" />', '<ssv:Real value="wide" />')
    code, err = _run_cli(capsys, broken, "--parameter-set", "example2", "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "resources/example2/follower2_supervisor.ssv", "wide")


@pytest.mark.parametrize("args, message", [
    (("--step", "0"), "the communication step must be a positive number, got 0.0"),
    (("--step", "-0.001"), "the communication step must be a positive number, got -0.001"),
    (("--step", "nan"), "the communication step must be a positive number, got nan"),
    (("--stop-time", "0"), "stop time 0 s is not after the start time 0 s"),
    (("--stop-time", "-1"), "stop time -1 s is not after the start time 0 s"),
    (("--stop-time", "nan"), "the stop time must be a finite number, got nan"),
    (("--stop-time", "inf"), "the stop time must be a finite number, got inf"),
    (("--stop-time", "0.5", "--step", "2"), "the step 2 s is longer than the run from 0 s to 0.5 s"),
    (("--stop-time", "1.0005"), "stop time 1.0005 s is not a whole number of steps of 0.001 s"),
])
def test_bad_run_settings(capsys, arrowhead, tmp_path, args, message):
    """One line, exit 2, and no output folder (nor its parent) is created."""
    code, err = _run_cli(capsys, arrowhead, *args, "--out", tmp_path / "parent" / "out")
    assert code == 2
    assert err.strip().splitlines() == [f"quadfmi run: error: {arrowhead}: {message}"], err
    assert list(tmp_path.iterdir()) == []


def test_fmu_failing_during_the_run(capsys, arrowhead, tmp_path):
    """A pitch rate of 30 rad/s drives follower 1 through the theta = pi/2 singularity of L(xi)."""
    broken = _broken(arrowhead, tmp_path, "resources/example1/follower1_plant.ssv",
                     '<ssv:Parameter name="q0">\n      <ssv:Real value="0.0" />',
                     '<ssv:Parameter name="q0">\n      <ssv:Real value="30.0" />')
    with pytest.raises(SimulationError, match="follower1") as failure:
        simulate(broken, parameter_set="example1", stop_time=1.0)
    # the rows recorded before the failure come with the error, finite and in time order
    partial = failure.value.partial
    assert 1 < len(partial) < 1001 and np.all(np.diff(partial["time"]) > 0)
    assert np.all(np.isfinite(partial["follower1_plant.theta"]))
    code, err = _run_cli(capsys, broken, "--parameter-set", "example1", "--stop-time", "1", "--out", tmp_path / "out")
    _assert_clean_failure(code, err, tmp_path / "out", "follower1", "simulation failed")


def test_cli_end_to_end_in_a_subprocess(arrowhead, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "cli"
    proc = subprocess.run([sys.executable, "-m", "quadfmi", "run", str(arrowhead), "--parameter-set", "example1",
                           "--stop-time", "1", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "d(follower1, follower2)" in proc.stdout
    # the progress bar is drawn on a terminal only (tests/test_paths.py draws it through a pty)
    assert "100.0%" not in proc.stderr
    assert (out / "summary.json").exists() and (out / "results.csv").exists()

def test_a_refused_start_value_is_named_though_the_values_are_set_together():
    """Each component's values of one type go in one call; when the FMU refuses that call, they
    are set again one by one and the error names the first refused (here x0, the second of
    three; y0 before it was set, z0 after it was not)."""
    from types import SimpleNamespace

    set_calls = []

    class Refusing:
        def setReal(self, vrs, values):
            set_calls.append(list(vrs))
            if 3 in vrs:
                raise RuntimeError("fmi2SetReal returned fmi2Error")

    variables = {name: SimpleNamespace(valueReference=vr, causality="parameter", initial="exact", type="Real")
                 for vr, name in enumerate(("y0", "w0", "x0", "z0"), start=1)}
    inst = SimpleNamespace(variables=variables, fmu=Refusing(), calls=hosting.FMI_CALLS["2.0"], note=lambda exc: None)
    values = {f"leader_plant.{name}": ("1.5", "leader_plant.ssv") for name in ("y0", "x0", "z0")}
    with pytest.raises(SSPError) as error:
        hosting.apply_start_values("a.ssp", values, {"leader_plant": inst})
    assert str(error.value) == ("a.ssp: leader_plant.ssv: setting leader_plant.x0 = 1.5 failed: "
                                "fmi2SetReal returned fmi2Error")
    assert set_calls == [[1, 3, 4], [1], [3]]

