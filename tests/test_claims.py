"""The claims of the README and the docs, against what short runs print: the plant's rotor-mode
check, the master's algebraic-loop warning and its non-finite-output check, summary.json's
formation error and real-time factor, the interoperability tests failing (not skipping) under CI
when a tool package is missing; the numbers of the README, docs/ssp-and-master.md, docs/sweeps.md
and docs/supervision.md that a run of seconds repeats, read from the pages themselves; and the
docs as a reference (no history of the work in them)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from quadfmi.fmu.controllers import FMUInstance
from quadfmi.master import SimulationError, simulate
from quadfmi.formation.summary import positions
from quadfmi.paths import PROJECT_DIR
from quadfmi.run import run_formation

ERROR = 3


def rewrite(archive: Path, target: Path, edit) -> Path:
    """Copy an .ssp with its SSD passed through ``edit(text) -> text``."""
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                edited = edit(data.decode())
                assert edited != data.decode()
                data = edited.encode()
            dst.writestr(item.filename, data)
    return target


# --- the plant: rotor mode needs l, b, d > 0 (a nonsingular H of eq. 5) ----------------------------

@pytest.mark.parametrize("rotor, valid", [
    ({}, True),                                    # the defaults l = 0.2, b, d > 0
    ({"l": 0.0}, False), ({"l": -0.2}, False),
    ({"b": 0.0}, False), ({"b": -1e-5}, False),
    ({"d": 0.0}, False), ({"d": -1e-6}, False),
])
def test_rotor_mode_with_nonpositive_l_b_d_is_fmi2Error(plant_fmu_only, rotor, valid):
    plant = FMUInstance(plant_fmu_only, "rotor", real=rotor, boolean={"rotor_mode": True}, initialize=False,
                        logging_on=True)
    if valid:
        plant.fmu.exitInitializationMode()
        plant.set(real={"Omega1_sq": 1.0, "Omega2_sq": 1.0, "Omega3_sq": 1.0, "Omega4_sq": 1.0})
        plant.fmu.doStep(0.0, 1e-3)
        assert all(math.isfinite(v) for v in plant.get(["x", "y", "z", "p", "q", "r"]))
        plant.free()
        return
    with pytest.raises(FMICallException) as failure:
        plant.fmu.exitInitializationMode()
    assert failure.value.status == ERROR
    assert any("rotor mode needs l > 0, b > 0, d > 0" in text for _, _, text in plant.messages)
    plant.release()  # fmi2FreeInstance only: fmi2Terminate is not allowed after fmi2Error


# --- the master ------------------------------------------------------------------------------------

def to_top(text: str, component: str) -> str:
    """Move a component's element to the head of the SSD's Elements."""
    start = text.index(f'<ssd:Component name="{component}"')
    end = text.index("</ssd:Component>", start) + len("</ssd:Component>")
    element = text[start:end]
    text = text[:start] + text[end:]
    elements = text.index("<ssd:Elements>") + len("<ssd:Elements>")
    return text[:elements] + "\n      " + element + text[elements:]


def reconnect(text: str, start: str, end: str, new_start: str) -> str:
    """The connection ``start -> end`` (``component.connector``) now starts at ``new_start``."""
    def connection(a, b):
        (ae, ac), (be, bc) = a.split("."), b.split(".")
        return (f'<ssd:Connection startElement="{ae}" startConnector="{ac}" '
                f'endElement="{be}" endConnector="{bc}" />')
    assert connection(start, end) in text
    return text.replace(connection(start, end), connection(new_start, end))


def loop_with_stalled_components_listed_first(text: str) -> str:
    """The leader's controller reads x from its supervisor's a_cmd_x (a feedthrough output fed by
    the controller: an algebraic loop). Downstream of that loop, and listed before it in the SSD:
    the leader's plant and follower 1's controller (which now reads y from the leader's
    supervisor, and itself feeds follower 1's supervisor: it has successors, but no way back)."""
    text = reconnect(text, "leader_plant.x", "leader_controller.x", "leader_supervisor.a_cmd_x")
    text = reconnect(text, "follower1_plant.y", "follower1_controller.y", "leader_supervisor.a_cmd_y")
    return to_top(to_top(text, "leader_plant"), "follower1_controller")


#: the followers watch each other (set cbf): their supervisors depend on each other in a step
RECIPROCAL = ("algebraic loop through follower1_supervisor (inputs from follower2_plant, follower2_supervisor): "
              "those inputs are read as of the start of each step")


def loop_warnings(archive, parameter_set, **kwargs) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(archive, parameter_set=parameter_set, stop_time=0.003, **kwargs)
    return [str(w.message) for w in caught if "algebraic loop" in str(w.message)]


def test_algebraic_loop_is_cut_inside_the_loop_with_a_warning(arrowhead, tmp_path):
    looped = rewrite(arrowhead, tmp_path / "loop.ssp", loop_with_stalled_components_listed_first)
    stats = {}
    assert loop_warnings(looped, "cbf", stats=stats) == [
        "algebraic loop through leader_controller (inputs from leader_supervisor): "
        "those inputs are read as of the start of each step", RECIPROCAL]
    order = stats["order"]
    # what waits downstream of the loop still follows it, though listed first in the SSD
    assert order.index("leader_controller") < order.index("leader_supervisor") < order.index("leader_plant")
    assert order.index("leader_supervisor") < order.index("follower1_controller") < order.index("follower1_supervisor")
    # a loop the controller reads whatever the set: warned in the paper's examples too, alone
    assert loop_warnings(looped, "example1") == ["algebraic loop through leader_controller (inputs from "
                                                     "leader_supervisor): those inputs are read as of the start of each step"]


@pytest.mark.parametrize("parameter_set, start_values, expected", [
    ("cbf", {}, [RECIPROCAL]),                      # the followers watch each other (barrier filter)
    ("example1", {}, []),                            # follower 1 watches nobody: its slot 2 is off
    ("example2", {}, []),
    ("example2", {"follower1_supervisor.n2_enabled": "true"}, [RECIPROCAL]),   # switched on by hand
    ("cbf", {"follower1_supervisor.n2_enabled": False}, []),
])
def test_the_loop_of_reciprocal_watching_is_warned_only_when_the_slot_is_read(arrowhead, parameter_set,
                                                                              start_values, expected):
    """The arrowhead's SSD wires follower 2 into follower 1's slot 2 in every set (a loop); the
    warning said so on every run of the paper's examples, where that slot is switched off."""
    assert loop_warnings(arrowhead, parameter_set, start_values=start_values) == expected


# the pythonfmu supervisor hands its NaN to the master, whose check of every output names it; the
# native one refuses to produce it (its FMI layer returns fmi2Error naming the outputs)
NON_FINITE = {"python": r"^component follower2_supervisor: output follower2_supervisor\.\S+ is not finite at t = 0 s",
              "native": r"^component follower2_supervisor: fmi2ExitInitializationMode returned Error at "
                        r"t = 0 s; FMU log: .*the law fails \(NaN\) at the start time"}


@pytest.mark.parametrize("variant", ["native", "python"])
def test_output_becoming_non_finite_stops_the_run(request, variant, tmp_path):
    """Follower 2's plant takes its commands from the controller, so the supervisor's outputs
    only are monitored; with k1 = 1e308 and d* = 100 m its evasive acceleration (eq. 25)
    overflows at once, in its initialization: the error names the supervisor."""
    arrowhead = (request.getfixturevalue("arrowhead") if variant == "native"
                 else request.getfixturevalue("python_artefacts")["arrowhead.ssp"])
    def bypass(text):
        for v in ("Ub", "Mx", "My", "Mz"):
            text = text.replace(f'<ssd:Connection startElement="follower2_supervisor" startConnector="{v}" '
                                f'endElement="follower2_plant" endConnector="{v}" />',
                                f'<ssd:Connection startElement="follower2_controller" startConnector="{v}" '
                                f'endElement="follower2_plant" endConnector="{v}" />')
        return text
    bypassed = rewrite(arrowhead, tmp_path / "bypass.ssp", bypass)
    overflow = {"follower2_supervisor.k1": 1e308, "follower2_supervisor.d_star": 100.0}
    with pytest.raises(SimulationError, match=NON_FINITE[variant]) as failure:
        simulate(bypassed, parameter_set="example2", stop_time=0.01, start_values=overflow)
    assert failure.value.partial is None  # failed before the first step
    result = simulate(bypassed, parameter_set="example2", stop_time=0.01)  # finite gains: runs
    assert np.isfinite(result["follower2_supervisor.a_cmd_x"]).all()


# --- summary.json ------------------------------------------------------------------------------------

def slot(t: np.ndarray, offset: tuple[float, float]) -> np.ndarray:
    """The slot of a follower (eqs. 14-15), written out here: leader path x = 10 cos 0.2t,
    y = 10 sin 0.2t, z = -5 (section V), the offset in the frame whose x axis is the path tangent."""
    leader = np.column_stack([10 * np.cos(0.2 * t), 10 * np.sin(0.2 * t), np.full_like(t, -5.0)])
    heading = 0.2 * t + math.pi / 2
    forward, left = offset
    return leader + np.column_stack([forward * np.cos(heading) - left * np.sin(heading),
                                     forward * np.sin(heading) + left * np.cos(heading), np.zeros_like(t)])


def test_summary_formation_error_and_real_time_factor(arrowhead, tmp_path):
    """formation_error_rms: the RMS distance of each follower from its slot at the same time,
    over the second half of the run, [T/2, T) (the reference for the state at T is not recorded:
    the reference FMU holds the slot of t_k over [t_k, t_k + h)), checked against the slot
    computed here (the FMU evaluates the same closed form: they agree to rounding). real_time_factor: simulated
    time over the master's wall time, which is part of the whole call's."""
    stop = 2.0
    began = time.perf_counter()
    run_formation(arrowhead, parameter_set="example1", stop_time=stop, out_dir=tmp_path / "out", figures=False)
    elapsed = time.perf_counter() - began
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    result = simulate(arrowhead, parameter_set="example1", stop_time=stop)
    t = result["time"]
    settled = (t >= stop / 2) & (t < stop)
    for entry, offset in zip(summary["formation_error_rms"], ((-1.0, 1.0), (-1.0, -1.0))):
        error = np.linalg.norm(positions(result, entry["quad"]) - slot(t, offset), axis=1)[settled]
        assert entry["rms"] == pytest.approx(np.sqrt(np.mean(error ** 2)), rel=1e-9)
        assert entry["from_time"] == pytest.approx(stop / 2)
    assert [e["quad"] for e in summary["formation_error_rms"]] == ["follower1", "follower2"]
    assert 0 < summary["wall_time"] < elapsed
    assert summary["real_time_factor"] == pytest.approx(stop / summary["wall_time"], rel=1e-12)
    assert summary["real_time_factor"] > stop / elapsed


# --- CI: a missing tool package fails the interoperability tests -------------------------------------

@pytest.mark.parametrize("ci, expect_failure", [("1", True), ("", False)])
def test_interop_tests_fail_under_ci_without_their_packages(tmp_path, ci, expect_failure):
    hidden = tmp_path / "hidden"
    hidden.mkdir()
    (hidden / "ecospy.py").write_text('raise ImportError("hidden for this test")\n')
    env = {**os.environ, "PYTHONPATH": str(hidden), "CI": ci}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--collect-only",
                           "tests/test_interop.py"], cwd=PROJECT_DIR, env=env, capture_output=True, text=True,
                          timeout=300)
    if expect_failure:
        assert proc.returncode != 0 and "CI: the interoperability tests need ecospy" in proc.stdout, proc.stdout
    else:  # skipped at collection: nothing collected (pytest's status 5), no error
        assert proc.returncode == 5 and "error" not in proc.stdout.lower(), proc.stdout


# --- the front page's numbers and the paper table of docs/ssp-and-master.md, from the runs ---------

def _summary(ssp, parameter_set):
    from quadfmi.formation.summary import RunSummary

    summary = RunSummary(start_time=0.0, stop_time=20.0)
    simulate(ssp, parameter_set=parameter_set, stop_time=20.0, outputs=["*_plant.x"], observers=[summary])
    result = summary.result()
    return {"pairs": {f"{p['a']}-{p['b']}": (p["min_distance"], p["t_min"]) for p in result["pairs"]},
            "active": {s["quad"]: s["activations"] for s in result["supervisors"]},
            "rms": {e["quad"]: e["rms"] for e in result["formation_error_rms"]}}


def _quoted(text: str, pattern: str) -> tuple[str, ...]:
    """The numbers a page writes where ``pattern`` (a regex with groups) says."""
    found = __import__("re").search(pattern, " ".join(text.split()))
    assert found, f"the page no longer says {pattern!r}"
    return found.groups()


@pytest.fixture(scope="module")
def twenty_seconds(artefacts):
    """Every run the front page quotes: 20 s at the SSD's 1 ms."""
    runs = {(system, parameter_set): _summary(artefacts[f"{system}.ssp"], parameter_set)
            for system, parameter_set in (("arrowhead", "example1"), ("arrowhead", "example2"),
                                          ("arrowhead", "cbf"), ("sixquad", "cbf"), ("crossing", "cbf"))}
    return runs


def test_the_front_page_quotes_the_runs(twenty_seconds):
    """README's results, read from the README itself and compared with the runs at the digits it
    prints (it said 1.108 m and "0.383 m at t = 12.04 s" where the runs gave 1.1036 m and 0.382 m
    at 12.030 s): a page edited without a run, or a change of the results without the page, fails."""
    readme = (PROJECT_DIR / "README.md").read_text()
    ex1, ex2, cbf = (twenty_seconds[("arrowhead", s)] for s in ("example1", "example2", "cbf"))
    d, t = ex1["pairs"]["follower1-follower2"]
    assert _quoted(readme, r"collide, closest ([\d.]+) m at t = ([\d.]+) s") == (f"{d:.3f}", f"{t:.3f}")
    (a, b), (c, e) = ex2["active"]["follower2"]
    assert _quoted(readme, r"\(\[([\d.]+), ([\d.]+)\] s and \[([\d.]+), ([\d.]+)\] s\)") == \
        tuple(f"{v:.3f}" for v in (a, b, c, e))
    assert _quoted(readme, r"come within \*\*([\d.]+) m\*\*") == (f"{ex2['pairs']['follower1-follower2'][0]:.3f}",)
    closest = {key: min(d for d, _ in run["pairs"].values()) for key, run in twenty_seconds.items()}
    assert _quoted(readme, r"every pair ≥ ([\d.]+) m \(arrowhead\), ([\d.]+) m \(six quads\), ([\d.]+) m and back "
                           r"on slot \(crossing") == tuple(f"{closest[(system, 'cbf')]:.3f}"
                                                         for system in ("arrowhead", "sixquad", "crossing"))
    assert cbf["active"]                    # the filter acted (the distances are its doing)


def test_the_paper_table_of_the_docs_quotes_the_runs(twenty_seconds):
    """docs/ssp-and-master.md, "Measured against the paper": its measured column."""
    page = (PROJECT_DIR / "docs" / "ssp-and-master.md").read_text()
    ex1, ex2 = twenty_seconds[("arrowhead", "example1")], twenty_seconds[("arrowhead", "example2")]
    d, t = ex1["pairs"]["follower1-follower2"]
    assert _quoted(page, r"\| closest ([\d.]+) m at t = ([\d.]+) s \(test") == (f"{d:.3f}", f"{t:.3f}")
    (a, b), (c, e) = ex2["active"]["follower2"]
    assert _quoted(page, r"\| 2: \[([\d.]+), ([\d.]+)\] s and \[([\d.]+), ([\d.]+)\] s \(with") == \
        tuple(f"{v:.3f}" for v in (a, b, c, e))
    d, t = ex2["pairs"]["follower1-follower2"]
    assert _quoted(page, r"\| minimum ([\d.]+) m at t = ([\d.]+) s \(a monolithic") == (f"{d:.3f}", f"{t:.3f}")
    d, t = ex2["pairs"]["leader-follower2"]
    assert _quoted(page, r"\| minimum ([\d.]+) m at t = ([\d.]+) s \(the leader") == (f"{d:.3f}", f"{t:.2f}")
    assert _quoted(page, r"Ex\. 1: follower1 ([\d.]+) m, follower2 ([\d.]+) m; Ex\. 2: ([\d.]+) m, ([\d.]+) m") == (
        f"{ex1['rms']['follower1']:.4f}", f"{ex1['rms']['follower2']:.4f}",
        f"{ex2['rms']['follower1']:.4f}", f"{ex2['rms']['follower2']:.3f}")


def test_the_front_page_quotes_the_stability_analysis():
    """README: "the sampled loop stays stable up to a communication step of 0.29 s", from the
    analysis of the paper's gains (`quadfmi stability`), at the digits the page prints."""
    from quadfmi.analysis.gains import PAPER_GAINS
    from quadfmi.analysis.report import analyse

    readme = (PROJECT_DIR / "README.md").read_text()
    h_star = analyse(dict(PAPER_GAINS), None)["sampled"]["largest_stable_step"]
    assert _quoted(readme, r"stable up to a communication step of ([\d.]+) s") == (f"{h_star:.2f}",)


# --- docs/sweeps.md: worked example 1, the d* x k1 grid of Example 2 -------------------------------

def _grid_point(ssp, d_star: float, k1: float) -> float | None:
    """One point of the first sweep of docs/sweeps.md, as the sweep runs it (`simulate` +
    `RunSummary`, 20 s at 1 ms): the followers' minimum distance, or None for a failed run."""
    from quadfmi.formation.summary import RunSummary

    summary = RunSummary(start_time=0.0, stop_time=20.0)
    try:
        simulate(ssp, parameter_set="example2", stop_time=20.0, outputs=["*_plant.x"], observers=[summary],
                 start_values={"follower2_supervisor.d_star": d_star, "follower2_supervisor.k1": k1})
    except SimulationError:
        return None
    return next(p["min_distance"] for p in summary.result()["pairs"]
                if (p["a"], p["b"]) == ("follower1", "follower2"))


def _sweep_table(page: str) -> dict[tuple[float, float], str]:
    """The page's d* x k1 table as {(d*, k1): cell}, cells as printed ("0.84", "**1.09**", "failed")."""
    import re

    lines = page[page.index("| d\\* (m) \\ k1 |"):].splitlines()
    gains = [float(v) for v in lines[0].split("|")[2:-1]]
    table = {}
    for line in lines[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.split("|")[1:-1]]
        d_star = float(re.match(r"[\d.]+", cells[0]).group())
        table.update({(d_star, k1): cell for k1, cell in zip(gains, cells[1:])})
    return table


@pytest.fixture(scope="module")
def sweep_grid(arrowhead):
    """The rows of the first sweep that its text talks about: d* = 1.5 (the paper's) and 2 m."""
    return {(d, k): _grid_point(arrowhead, d, k) for d in (1.5, 2.0) for k in (2.5, 5.0, 10.0, 20.0, 40.0)}


def test_the_sweep_page_quotes_its_first_sweep(sweep_grid):
    """docs/sweeps.md, worked example 1: the d* = 1.5 and 2 m rows of its table at the two digits
    it prints, bold where at least 1 m (its d* = 2 row said 0.82/1.06/1.23/1.34/1.31 where the
    sweep gave 0.84/1.09/1.28/1.42/1.47), and the text's claims on them: only k1 = 40 reaches 1 m
    at the paper's d* (it said "no gain tried reaches 1 m" while k1 = 40 gave 1.012 m)."""
    page = (PROJECT_DIR / "docs" / "sweeps.md").read_text()
    table = _sweep_table(page)
    for key, distance in sweep_grid.items():
        expected = "failed" if distance is None else f"{distance:.2f}"
        if distance is not None and distance >= 1.0:
            expected = f"**{expected}**"
        assert table[key] == expected, (key, table[key], distance)
    reaching = [k for (d, k), v in sweep_grid.items() if d == 1.5 and v is not None and v >= 1.0]
    assert reaching == [40.0]
    text = " ".join(page.split())
    assert f"only `k1 = 40` reaches 1 m ({sweep_grid[(1.5, 40.0)]:.3f} m)" in text
    assert _quoted(text, r"\(([\d.]+) m at the paper's 2\.5, ([\d.]+) m at 20\)") == (
        f"{sweep_grid[(1.5, 2.5)]:.2f}", f"{sweep_grid[(1.5, 20.0)]:.2f}")
    window = min(sweep_grid[(2.0, k)] for k in (5.0, 10.0, 20.0))
    assert _quoted(text, r"`k1 = 5`-`20`: at least ([\d.]+) m of separation") == (f"{window:.2f}",)


# --- docs/ssp-and-master.md: what `quadfmi run` of 48 quads prints ------------------------------

def test_the_master_page_counts_the_lines_of_a_48_quad_run(artefacts, tmp_path, capsys):
    """docs/ssp-and-master.md: "A 48-quad run ... prints N lines" (it said 25 where the run printed
    26), for the page's own command: `quadfmi formation --quads 48`, then `quadfmi run` of it,
    `--parameter-set example2 --stop-time 5` (figures drawn, no report: the report prints nothing)."""
    from quadfmi.ssp.formations import generate_formation
    from quadfmi.ssp.writer import pack_ssp, write_formation_sources

    formation = generate_formation(48, layout="grid")
    source = write_formation_sources(formation, tmp_path / formation.name)
    ssp = pack_ssp(source, artefacts["QuadPlant.fmu"].parent, tmp_path / f"{formation.name}.ssp")
    from quadfmi.cli import main

    capsys.readouterr()
    assert main(["run", str(ssp), "--parameter-set", "example2", "--stop-time", "5", "--out", str(tmp_path / "out"),
                 "--no-report"]) in (0, None)
    printed = capsys.readouterr().out.strip().splitlines()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    page = " ".join((PROJECT_DIR / "docs" / "ssp-and-master.md").read_text().split())
    acted = sum(bool(s["activations"]) for s in summary["supervisors"])
    assert _quoted(page, r"--stop-time 5` prints (\d+) lines") == (str(len(printed)),)
    assert _quoted(page, r"\((\d+) of the 48 supervisors act\)") == (str(acted),)


def test_the_master_page_halves_the_step(arrowhead):
    """docs/ssp-and-master.md: Example 2 has 2 supervisor engagements, and "halving the step to
    0.5 ms changes the minimum by less than 1 mm" (the followers' minimum, 20 s)."""
    from quadfmi.formation.summary import RunSummary

    def run(step):
        summary = RunSummary(start_time=0.0, stop_time=20.0)
        simulate(arrowhead, parameter_set="example2", stop_time=20.0, step=step, outputs=["*_plant.x"],
                 observers=[summary])
        result = summary.result()
        pair = next(p for p in result["pairs"] if (p["a"], p["b"]) == ("follower1", "follower2"))
        return pair["min_distance"], {s["quad"]: len(s["activations"]) for s in result["supervisors"]}

    page = " ".join((PROJECT_DIR / "docs" / "ssp-and-master.md").read_text().split())
    (full, engagements), (half, _) = run(1e-3), run(5e-4)
    assert _quoted(page, r"\| Example 2: supervisor engagements \| 2 \| (\d+):") == (str(engagements["follower2"]),)
    assert "Halving the step to 0.5 ms changes the minimum by less than 1 mm" in page
    assert abs(full - half) < 1e-3


def test_the_supervision_page_quotes_the_runs(twenty_seconds):
    """docs/supervision.md: Example 2 under the paper's rule, and every pair's minimum under the
    barrier filter on the committed starts, at the digits the page prints."""
    page = " ".join((PROJECT_DIR / "docs" / "supervision.md").read_text().split())
    ex2 = twenty_seconds[("arrowhead", "example2")]
    (d, t), (a, b, c, e) = ex2["pairs"]["follower1-follower2"], (v for span in ex2["active"]["follower2"]
                                                                   for v in span)
    assert _quoted(page, r"closest followers ([\d.]+) m at ([\d.]+) s, follower 2 active over \[([\d.]+), ([\d.]+)\] "
                         r"and \[([\d.]+), ([\d.]+)\] s, leader-follower 2 ([\d.]+) m at ([\d.]+) s") == (
        f"{d:.3f}", f"{t:.3f}", *(f"{v:.3f}" for v in (a, b, c, e)),
        *(f"{v:.3f}" for v in ex2["pairs"]["leader-follower2"]))
    for name, system in (("Arrowhead", "arrowhead"), ("Crossing", "crossing"), ("Six-quad", "sixquad")):
        closest = min(d for d, _ in twenty_seconds[(system, "cbf")]["pairs"].values())
        assert _quoted(page, rf"\*\*{name} `cbf`\*\*: every pair ≥ ([\d.]+) m") == (f"{closest:.3f}",)


# --- the docs as a reference -----------------------------------------------------------------------

#: words that narrate how the work was organised ("round trip" of a state and "rounding" are fine)
WORK_WORDS = r"\bsessions?\b|\brounds?\b(?![- ]trips?)|\bsuperseded\b|\bwaves?\b|\bearlier versions?\b|\bhelpers?\b"


def test_the_docs_describe_the_project_not_its_work():
    """README.md and docs/*.md say what the project does now: no sessions, rounds, waves or
    superseded tables (the history is CHANGELOG.md's, which names no sessions either);
    docs/benchmarks.md under 15 kB, with the markers its benchmarks write their tables between."""
    import re

    pages = [PROJECT_DIR / "README.md", *sorted((PROJECT_DIR / "docs").glob("*.md"))]
    found = [f"{page.name}:{n}: {line.strip()}" for page in pages
             for n, line in enumerate(page.read_text().splitlines(), 1) if re.search(WORK_WORDS, line, re.I)]
    assert not found, "\n".join(found)
    assert not re.search(r"\bsessions?\b", (PROJECT_DIR / "CHANGELOG.md").read_text(), re.I)
    benchmarks = (PROJECT_DIR / "docs" / "benchmarks.md").read_text()
    assert len(benchmarks.encode()) < 15_000
    for name in ("bench_engine", "bench_swarm", "bench_peers", "bench_threads"):
        assert benchmarks.index(f"<!-- {name}:begin -->") < benchmarks.index(f"<!-- {name}:end -->")
    assert len((PROJECT_DIR / "README.md").read_text().encode()) < 10_000


def test_the_sweep_page_names_the_start_of_its_collision(arrowhead):
    """docs/sweeps.md, worked example 2: the one collision left with the supervisor is run 68 of
    the seeded draws, follower 2 starting at the printed point, at the printed distance from
    follower 1's start (12, 2), and it collides under the paper's rule (10 s)."""
    from quadfmi.formation.summary import RunSummary
    from quadfmi.sweep import parse_sample, sweep_points

    sample = dict(parse_sample(text) for text in ("follower2_plant.x0=uniform:4:14", "follower2_plant.y0=uniform:-4:4"))
    start = sweep_points(sample=sample, samples=200, seed=1)[68]
    x0, y0 = start["follower2_plant.x0"], start["follower2_plant.y0"]
    page = " ".join((PROJECT_DIR / "docs" / "sweeps.md").read_text().split())
    quoted = _quoted(page, r"run 68, which starts follower 2 at `\(([\d.]+), ([\d.]+)\)`, ([\d.]+) m from follower 1")
    assert quoted == (f"{x0:.2f}", f"{y0:.2f}", f"{math.hypot(x0 - 12.0, y0 - 2.0):.3f}")
    summary = RunSummary(start_time=0.0, stop_time=10.0)
    simulate(arrowhead, parameter_set="example2", stop_time=10.0, outputs=["*_plant.x"], observers=[summary],
             start_values=start)
    pair = next(p for p in summary.result()["pairs"] if (p["a"], p["b"]) == ("follower1", "follower2"))
    assert pair["min_distance"] < 0.1


def test_the_front_page_quotes_the_first_sweep(sweep_grid):
    """README: "with the paper's d* = 1.5 m no k1 up to 20 keeps the followers 1 m apart; d* = 2 m
    with k1 >= 5 does (A-B m)" (it said 1.06-1.34 m where the sweep gave 1.09-1.47 m)."""
    readme = " ".join((PROJECT_DIR / "README.md").read_text().split())
    assert max(sweep_grid[(1.5, k)] for k in (2.5, 5.0, 10.0, 20.0)) < 1.0
    kept = [sweep_grid[(2.0, k)] for k in (5.0, 10.0, 20.0, 40.0)]
    assert min(kept) >= 1.0
    assert _quoted(readme, r"d\\\* = 2 m with k1 >= 5 does \(([\d.]+)-([\d.]+) m\)") == (
        f"{min(kept):.2f}", f"{max(kept):.2f}")


def test_the_master_page_explains_the_separation_with_the_runs(arrowhead):
    """docs/ssp-and-master.md, why Example 2's separation falls below 1 m: the push starts once
    ‖d‖ < d* = 1.5 m, at "a closing speed of about 1.6 m/s" (it said 2), and the pair then closes
    "most of the remaining 1.1 m" (d* less the minimum), from the run's own positions and velocities."""
    result = simulate(arrowhead, parameter_set="example2", stop_time=6.0,
                      outputs=[f"follower{i}_plant.{v}" for i in (1, 2) for v in ("x", "y", "z", "vx", "vy", "vz")])
    position = {i: np.column_stack([result[f"follower{i}_plant.{v}"] for v in "xyz"]) for i in (1, 2)}
    velocity = {i: np.column_stack([result[f"follower{i}_plant.v{v}"] for v in "xyz"]) for i in (1, 2)}
    d = position[2] - position[1]
    distance = np.linalg.norm(d, axis=1)
    enter = int(np.argmax(distance < 1.5))                  # the first row inside d*
    closing = -np.dot(d[enter], velocity[2][enter] - velocity[1][enter]) / distance[enter]
    page = " ".join((PROJECT_DIR / "docs" / "ssp-and-master.md").read_text().split())
    assert _quoted(page, r"a closing speed of about ([\d.]+) m/s") == (f"{closing:.1f}",)
    assert _quoted(page, r"the pair closes most of the remaining ([\d.]+) m") == (f"{1.5 - distance.min():.1f}",)
