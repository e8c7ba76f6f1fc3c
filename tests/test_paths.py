"""The paths users take through ``quadfmi run`` (issue 17): bounded memory, a summary computed by
the compiled loop, figures and output that scale, long and huge runs refused or announced, a full
disk, the progress bar; and the compiled loop's own checks on a real FMU."""

from __future__ import annotations

import gc
import json
import os
import pty
import re
import resource
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quadfmi.cli import main as cli_main
from quadfmi.errors import SimulationError
from quadfmi.master import simulate
from quadfmi.master.results import CsvResults, Decimated
from quadfmi.formation.summary import RunSummary, closest_pairs, summarize
from quadfmi.paths import PROJECT_DIR
from quadfmi.progress import ProgressBar
from quadfmi.run import MAX_STEPS, format_summary, run_formation
from quadfmi.ssp.formations import generate_formation
from quadfmi.ssp.writer import write_formation_folder

# A source that checks nothing: its output y turns NaN once a step ends after t_nan
NAN_SOURCE = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class NanSource(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_nan = 0.5
        self.y = 1.0
        self.register_variable(Real("t_nan", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = math.nan if current_time + step_size > self.t_nan + 1e-12 else 1.0
        return True
'''
NAN_SSD = '''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="nan">
  <ssd:System name="nan">
    <ssd:Elements>
      <ssd:Component name="source" type="application/x-fmu-sharedlibrary" source="resources/NanSource.fmu"/>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0"/>
</ssd:SystemStructureDescription>
'''


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


def test_the_compiled_loop_stops_an_output_that_turns_nan_after_the_start(tmp_path):
    """A pythonfmu FMU (built here) whose output turns NaN at t = 0.3 s: the compiled loop's own
    output check stops the run at that step, naming the component and the time; the rows before
    it are kept, all finite."""
    from pythonfmu import FmuBuilder

    (tmp_path / "NanSource.py").write_text(NAN_SOURCE)
    fmu = Path(FmuBuilder.build_FMU(tmp_path / "NanSource.py", dest=tmp_path))
    archive = tmp_path / "nan.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("SystemStructure.ssd", NAN_SSD)
        zf.write(fmu, "resources/NanSource.fmu")
    with pytest.raises(SimulationError, match=r"^component source: output source\.y is not finite at t = 0\.31 s") as failure:
        simulate(archive, stop_time=1.0, step=0.01, start_values={"source.t_nan": 0.3})
    partial = failure.value.partial
    assert len(partial) == 31 and partial["time"][-1] == pytest.approx(0.3)
    assert np.all(partial["source.y"] == 1.0)
    finished = simulate(archive, stop_time=1.0, step=0.01, start_values={"source.t_nan": 2.0})
    assert len(finished) == 101 and np.all(finished["source.y"] == 1.0)


def test_the_summary_of_a_system_starting_after_zero(arrowhead, tmp_path):
    """Start time 2 s, stop 8 s: the formation error counts from 2 + 0.5 (8 - 2) = 5 s, every time
    is within the run, and the compiled summary is summarize()'s over every step."""
    from test_cli import rewrite, ssd_edit

    later = rewrite(arrowhead, tmp_path / "later.ssp", ssd_edit('startTime="0.0"', 'startTime="2.0"'))
    summary = RunSummary(start_time=2.0, stop_time=8.0)
    result = simulate(later, parameter_set="example2", stop_time=8.0, observers=[summary])
    got, expected = summary.result(), summarize(result)
    assert result["time"][0] == 2.0
    assert [e["from_time"] for e in got["formation_error_rms"]] == [5.0, 5.0]
    assert [e["from_time"] for e in expected["formation_error_rms"]] == [5.0, 5.0]
    for e, f in zip(got["formation_error_rms"], expected["formation_error_rms"]):
        assert e["rms"] == pytest.approx(f["rms"], rel=1e-12)
    assert [(p["min_distance"], p["t_min"]) for p in got["pairs"]] == \
        [(p["min_distance"], p["t_min"]) for p in expected["pairs"]]
    assert all(2.0 <= p["t_min"] <= 8.0 for p in got["pairs"])
    assert got["supervisors"] == expected["supervisors"]
    written = run_formation(later, parameter_set="example2", stop_time=8.0, out_dir=tmp_path / "out", figures=False)
    assert [e["from_time"] for e in written["formation_error_rms"]] == [5.0, 5.0]


def test_simulate_takes_observers_none_and_returns_a_csv_handle(arrowhead, tmp_path):
    kept = Decimated(max_rows=64, patterns=["*_plant.x"])
    in_memory = simulate(arrowhead, parameter_set="example2", stop_time=0.5, observers=[kept])
    assert kept.stride == 8 and np.array_equal(kept.rows()["leader_plant.x"][:-1], in_memory["leader_plant.x"][::8])
    handle = simulate(arrowhead, parameter_set="example2", stop_time=0.5, results_file=tmp_path / "r.csv")
    assert isinstance(handle, CsvResults) and len(handle) == len(in_memory) == 501
    assert handle.dtype == in_memory.dtype
    assert np.array_equal(handle["follower2_plant.x"], in_memory["follower2_plant.x"])
    with pytest.raises(KeyError, match="no column 'nothing.x'"):
        handle["nothing.x"]
    assert np.array_equal(handle.read()["leader_plant.y"], in_memory["leader_plant.y"])


@pytest.mark.parametrize("blocks", [[10_000], [1] * 37 + [3000, 6963], [999] * 10 + [10]])
def test_decimated_keeps_at_most_its_rows_evenly_and_the_last(blocks):
    rows = np.zeros(sum(blocks), dtype=[("time", float), ("a.x", float), ("a.y", float), ("b", bool)])
    rows["time"] = np.arange(len(rows))
    rows["a.x"] = 2 * rows["time"]
    decimated = Decimated(max_rows=256, patterns=["a.x"])
    start = 0
    for n in blocks:
        decimated.record(rows[start:start + n])
        start += n
    kept = decimated.rows()
    assert kept.dtype.names == ("time", "a.x")
    stride = decimated.stride
    assert stride == 64                     # 10000 rows / 256 kept: the stride doubled to 64
    expected = rows[::stride]
    assert np.array_equal(kept["time"][:-1], expected["time"]) and kept["time"][-1] == len(rows) - 1
    assert np.array_equal(kept["a.x"], 2 * kept["time"])


def test_pair_minima_per_row_over_all_and_chosen_pairs(arrowhead):
    result = simulate(arrowhead, parameter_set="example1", stop_time=6.0, output_interval=0.01)
    every = closest_pairs(result, block_values=1000)
    quads = ["leader", "follower1", "follower2"]
    d = {(a, b): np.linalg.norm(np.column_stack([result[f"{a}_plant.{v}"] - result[f"{b}_plant.{v}"]
                                                 for v in "xyz"]), axis=1)
         for i, a in enumerate(quads) for b in quads[i + 1:]}
    assert np.array_equal(every["distance"], np.min(np.column_stack(list(d.values())), axis=1))
    i = int(np.argmin(every["distance"]))
    assert every["pairs"][every["pair"][i]] == ("follower1", "follower2")
    watched = closest_pairs(result, [("leader", "follower2")])
    assert np.array_equal(watched["distance"], d[("leader", "follower2")])


def _peak_rss_mb(argv) -> float:
    child = subprocess.Popen(argv, cwd=PROJECT_DIR, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, err.decode()
    return usage.ru_maxrss / 1024


def test_peak_memory_of_quadfmi_run_does_not_grow_with_the_stop_time(arrowhead, tmp_path):
    """Every step recorded to results.npy, figures on: 5 s and 60 s (a 72 MB file) peak alike;
    the figures used to be drawn from the whole memory-mapped file (its pages counted)."""
    peaks = {}
    for stop in (5, 60):
        peaks[stop] = _peak_rss_mb([sys.executable, "-m", "quadfmi", "run", str(arrowhead), "--parameter-set",
                                    "example2", "--stop-time", str(stop), "--output-interval", "0.001",
                                    "--results-format", "npy", "--out", str(tmp_path / f"r{stop}")])
    assert (tmp_path / "r60" / "results.npy").stat().st_size > 70e6
    assert peaks[60] - peaks[5] < 25, peaks


def test_a_run_pauses_the_collector_and_leaves_it_as_it_was(arrowhead, tmp_path):
    """No collection of any generation while :func:`run_formation` reads, sets up and steps
    (quadfmi/garbage.py), seen from its progress callbacks; the collector's state after the run
    as before, on or off."""
    collections, seen = [], []

    class Progress:
        def plan(self, steps, size):
            seen.append((gc.isenabled(), len(collections)))

        def __call__(self, fraction):
            seen.append((gc.isenabled(), len(collections)))

    def counted(phase, info):
        if phase == "start":
            collections.append(info["generation"])

    gc.callbacks.append(counted)
    try:
        for enabled in (True, False):
            gc.enable() if enabled else gc.disable()
            collections.clear()
            run_formation(arrowhead, parameter_set="example2", stop_time=0.2, report=False,
                          progress=Progress(), out_dir=tmp_path / f"enabled-{enabled}")
            assert gc.isenabled() is enabled
    finally:
        gc.callbacks.remove(counted)
        gc.enable()
    assert len(seen) > 2 and set(seen) == {(False, 0)}, seen


def test_the_quadfmi_program_leaves_the_collector_paused_after_a_run_and_only_then(arrowhead, tmp_path):
    """The ``quadfmi`` program ends with its command: after ``run`` the collector stays paused to
    the process's end (no full collection of the run's objects for nothing), and after any
    other command, or ``run`` called in-process (:func:`quadfmi.cli.main`), it is on again."""
    program = ("import atexit, gc, sys\n"
               "from quadfmi.cli import console_main\n"
               "atexit.register(lambda: print('collector on:', gc.isenabled()))\n"
               "sys.argv = ['quadfmi', *sys.argv[1:]]\n"
               "console_main()\n")
    seen = {}
    for command in (["run", str(arrowhead), "--stop-time", "0.01", "--no-figures", "--no-report",
                     "--out", str(tmp_path / "program")], ["stability", "--help"]):
        done = subprocess.run([sys.executable, "-c", program, *command], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        seen[command[0]] = done.stdout.strip().splitlines()[-1]
    assert seen == {"run": "collector on: False", "stability": "collector on: True"}
    assert cli_main(["run", str(arrowhead), "--stop-time", "0.01", "--no-figures", "--no-report",
                     "--out", str(tmp_path / "in-process")]) == 0
    assert gc.isenabled()


def test_a_run_past_the_step_cap_or_the_free_disk_is_refused_before_it_starts(capsys, arrowhead, tmp_path):
    out = tmp_path / "out"
    code = cli_main(["run", str(arrowhead), "--stop-time", "2e5", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "2e+08 communication steps" in err[0] and "--force" in err[0], err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    # 1e8 steps (the cap) of every output at every step as .npy
    size = 1e8 * simulate(arrowhead, stop_time=0.001).dtype.itemsize
    if shutil.disk_usage(tmp_path).free > size:
        pytest.skip("more free disk space than the largest run the cap allows")
    code = cli_main(["run", str(arrowhead), "--stop-time", "1e5", "--output-interval", "0.001",
                     "--results-format", "npy", "--out", str(out)])
    err = [line for line in capsys.readouterr().err.strip().splitlines() if "warning: algebraic loop" not in line]
    assert code == 2 and len(err) == 1, err
    assert re.search(rf"error: the results would take about {size / 1e9:.3g} GB and {tmp_path} has [\d.]+ GB free",
                     err[0]), err
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_during_a_run_is_one_line_exit_1_and_leaves_nothing(arrowhead, tmp_path):
    """The child may write files of at most 2 MB (RLIMIT_FSIZE, SIGXFSZ ignored: the write fails
    with EFBIG as on a full disk); 20 s of every step as CSV is ~60 MB."""
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2 << 20, 2 << 20))

    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "quadfmi", "run", str(arrowhead), "--stop-time", "20",
                           "--output-interval", "0.001", "--no-figures", "--out", str(out)],
                          cwd=PROJECT_DIR, preexec_fn=limit, capture_output=True, text=True)
    lines = [line for line in proc.stderr.strip().splitlines() if line and "warning:" not in line]
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and f"results folder {out}: File too large" in lines[0], proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_progress_bar_redraws_a_few_times_a_second_on_a_terminal_only():
    ticks = iter(np.arange(0.0, 10.002, 0.001))     # a call every millisecond for 10 s
    clock = lambda: next(ticks)                     # noqa: E731
    terminal, own = pty.openpty()
    with os.fdopen(own, "w") as stream:
        bar = ProgressBar(stream=stream, clock=clock)
        bar.plan(10_000, 2_000_000)
        for i in range(1, 10_000):
            bar(i / 10_000)
        bar(1.0)
        os.set_blocking(terminal, False)
        drawn = b""
        while True:
            try:
                drawn += os.read(terminal, 1 << 16)
            except BlockingIOError:
                break
    os.close(terminal)
    redraws = drawn.count(b"\r")
    assert 10 <= redraws <= 10 / ProgressBar.INTERVAL + 2, redraws
    assert b"100.0%" in drawn and b"s left" in drawn
    assert b"estimated" not in drawn               # 10 s: not announced
    from io import StringIO

    log = StringIO()
    bar = ProgressBar(stream=log, clock=iter(np.arange(0.0, 100.0, 1.0)).__next__)
    bar.plan(10 ** 6, 10 ** 9)
    for i in range(1, 50):
        bar(i / 50)
    assert log.getvalue() == "quadfmi run: 1000000 steps, results about 1 GB, estimated 50 s\n"


def test_the_estimate_times_the_stepping_not_the_set_up():
    """A 10 s run after a 60 s set-up (loading, instantiating) is not announced as a long one:
    the rate is timed from the first step's report (it was timed from the plan, before set-up)."""
    from io import StringIO

    now = [0.0]
    log = StringIO()
    bar = ProgressBar(stream=log, clock=lambda: now[0])
    bar.plan(10 ** 4, 10 ** 6)
    for i in range(1, 1000):
        now[0] = 60.0 + 0.01 * i
        bar(i / 1000)
    assert log.getvalue() == ""


def test_dropped_outputs_are_named_in_the_summary(capsys, arrowhead, tmp_path):
    code = cli_main(["run", str(arrowhead), "--parameter-set", "example2", "--stop-time", "5",
                     "--outputs", "*_plant.x", "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["figures"] == []
    assert set(summary["figures_left_out"]) == {"top_view.png", "distances.png", "controls_follower2.png"}
    assert "needs leader_reference.x_ref" in summary["figures_left_out"]["top_view.png"]
    assert "figure top_view.png left out: needs" in out


@pytest.fixture(scope="module")
def eight_quads(tmp_path_factory):
    folder = tmp_path_factory.mktemp("formation") / "grid8"
    write_formation_folder(generate_formation(8), folder)
    return folder


def test_a_formation_above_six_quads_gets_the_figures_and_output_that_scale(eight_quads, tmp_path):
    summary = run_formation(eight_quads, parameter_set="example2", stop_time=4.0, out_dir=tmp_path / "out")
    active_for = {s["quad"]: sum(b - a for a, b in s["activations"]) for s in summary["supervisors"] if s["activations"]}
    assert active_for and len(summary["pairs"]) == 28
    longest = sorted(active_for, key=lambda q: -active_for[q])[:3]        # plots.MAX_CONTROLS
    assert set(summary["figures"]) == {"top_view.png", "closest_pair.png", "min_distance.png",
                                       "formation_error.png"} | {f"controls_{q}.png" for q in longest}
    if len(active_for) > 3:
        assert summary["figures_left_out"]["controls_<quad>.png"].startswith(f"{len(active_for) - 3} more quads")
    assert summary["system"] == "grid8" and "-" in Path(summary["ssp"]).stem   # the archive's name is hashed
    text = format_summary(summary)
    assert "28 pairs" in text and sum(line.lstrip().startswith("d(") for line in text.splitlines()) == 10
    closest = min(summary["pairs"], key=lambda p: p["min_distance"])
    assert f"d({closest['a']}, {closest['b']}): min {closest['min_distance']:.3f} m" in text.splitlines()[2]
    from quadfmi.views import plots
    from quadfmi.ssp.reader import read_parameter_set

    rows = simulate(summary["ssp"], parameter_set="example2", stop_time=4.0, output_interval=0.01)
    drawn = plots.formation_figures(rows, summary, read_parameter_set(summary["ssp"], "example2"),
                                    figures_for=["leader"])
    try:
        assert "controls_leader.png" in drawn
        for name, figure in drawn.items():
            assert figure.axes[0].get_title().startswith("grid8 [example2]: "), name
        top = drawn["top_view.png"]
        assert len(top.axes) == 2 and top.axes[1].get_ylabel() == "quad index (0 = leader)"  # the colour bar
        labels = [t.get_text() for t in top.axes[0].get_legend().get_texts()]
        assert len(labels) <= 4 and "follower3" not in labels
        line = drawn["closest_pair.png"].axes[0].get_lines()
        assert any(closest["a"] in l.get_label() and f"{closest['min_distance']:.3f} m" in l.get_label() for l in line)
    finally:
        for figure in drawn.values():
            plots.close(figure)


def test_figures_for_an_unknown_quad_is_a_one_line_error(capsys, arrowhead, tmp_path):
    code = cli_main(["run", str(arrowhead), "--stop-time", "0.01", "--figures-for", "follower9",
                     "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--figures-for follower9: " in err[0] and "no quad 'follower9'" in err[0]
    assert MAX_STEPS == 10 ** 8
