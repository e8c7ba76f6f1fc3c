"""The engines behind one interface (:mod:`quadfmi.engines`), ``quadfmi run --engine`` and
``quadfmi compare`` (docs/interop.md).

Each run is Example 1 over 1 s at the archive's 1 ms step. libcosim, ecos and the master in
Jacobi step the same Jacobi loop in the same order of floating-point operations but for
libcosim's time in whole nanoseconds (``t_k`` one unit in the last place off at some ``k``):
they agree to rounding, 1e-9 m being the bound the issue sets (measured 1.1e-16 m). fmpy's
``simulate_ssp`` feeds every connected input 0.0 for the first step: one step of commands
differing by up to ``|Ub|/m ~ 10 m/s^2`` gives a velocity error up to ``10 h = 1e-2 m/s``, so
a position gap under 1e-2 m after 1 s (measured 2.9e-3 m), and well above rounding.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadfmi import engines
from quadfmi.cli import main
from quadfmi.compare import compare
from quadfmi.master.results import read_results

HORIZON = 1.0
H = 1e-3
INTERVAL = 0.01          # recorded every 10 steps; the summary still sees every step
ROUNDING = 1e-9          # the bound for Jacobi engines against each other
FMPY_FIRST_STEP = 1e-2   # fmpy's zero inputs in its first step, after 1 s (module docstring)
OTHERS = [name for name in engines.ENGINES if name != "master"]


def _run(arrowhead, out: Path, *options: str) -> Path:
    assert main(["run", str(arrowhead), "--parameter-set", "example1", "--stop-time", str(HORIZON),
                 "--output-interval", str(INTERVAL), "--no-report", "--out", str(out), *options]) == 0
    return out


@pytest.fixture(scope="module")
def runs(arrowhead, tmp_path_factory):
    """Results folders of ``quadfmi run``: the master in both algorithms and every other engine."""
    root = tmp_path_factory.mktemp("engines")
    folders = {"gauss-seidel": _run(arrowhead, root / "gauss-seidel"),
               "jacobi": _run(arrowhead, root / "jacobi", "--algorithm", "jacobi")}
    for name in OTHERS:
        folders[name] = _run(arrowhead, root / name, "--engine", name)
    return folders


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


@pytest.mark.parametrize("engine", OTHERS)
def test_run_engine_writes_the_masters_files(runs, engine):
    master, theirs = runs["jacobi"], runs[engine]
    assert _files(theirs) == _files(master)
    assert (theirs / "results.csv").read_text().splitlines()[0] == (master / "results.csv").read_text().splitlines()[0]
    ours, other = read_results(master / "results.csv"), read_results(theirs / "results.csv")
    assert len(other) == round(HORIZON / INTERVAL) + 1 and other["time"][0] == 0.0
    summary, their_summary = (json.loads((f / "summary.json").read_text()) for f in (master, theirs))
    assert set(their_summary) == set(summary) and their_summary["engine"] == engine
    assert their_summary["algorithm"] == "jacobi"
    gap = engines.position_gap(ours, other, H)
    bound = FMPY_FIRST_STEP if engine == "fmpy" else ROUNDING
    assert gap < bound, (engine, gap)
    if engine == "fmpy":
        assert gap > 1e3 * ROUNDING        # the first step's zero inputs do show
    for pair, theirs_pair in zip(summary["pairs"], their_summary["pairs"]):   # over every step, not the rows
        assert abs(pair["min_distance"] - theirs_pair["min_distance"]) < bound
        assert engine == "fmpy" or pair["t_min"] == theirs_pair["t_min"]


#: Example 2 to just past follower 2's first activation (3.71 s) at 2^-8 s (whole nanoseconds,
#: so libcosim's times are the master's), recorded every 8 steps
EXAMPLE2 = dict(stop_time=4.0, step=2.0 ** -8, output_interval=2.0 ** -5)
#: fmpy's zero inputs in its first step: a velocity error up to 10 m/s^2 h, for at most 4 s
FMPY_FIRST_STEP_4S = 10.0 * EXAMPLE2["step"] * EXAMPLE2["stop_time"]


@pytest.fixture(scope="module")
def example2_runs(arrowhead, tmp_path_factory):
    """``quadfmi run --parameter-set example2`` in every engine (the master in Jacobi): the set
    that differs from the first only by its supervisors' ``enabled``."""
    root = tmp_path_factory.mktemp("example2")
    options = ["--parameter-set", "example2", "--no-report", "--no-figures",
               *(f"--{k.replace('_', '-')}={v!r}" for k, v in EXAMPLE2.items())]
    folders = {}
    for name in engines.ENGINES:
        engine = ["--algorithm", "jacobi"] if name == "master" else ["--engine", name]
        assert main(["run", str(arrowhead), *options, *engine, "--out", str(root / name)]) == 0
        folders[name] = root / name
    return folders


@pytest.mark.parametrize("engine", OTHERS)
def test_run_engine_on_example2_applies_the_set_and_sees_the_activation(example2_runs, engine):
    """The same files as the master's; follower 2's supervisor (enabled by example2 only) active
    from the master's step on (fmpy: within two steps, after its first step's zero inputs), the
    positions as near as each engine's algorithm allows."""
    master, theirs = example2_runs["master"], example2_runs[engine]
    assert _files(theirs) == _files(master)
    summary, their_summary = (json.loads((f / "summary.json").read_text()) for f in (master, theirs))
    assert their_summary["parameter_set"] == "example2" and their_summary["supervision"] == summary["supervision"]
    rows = {f: read_results(f / "results.csv") for f in (master, theirs)}
    assert len(rows[theirs]) == round(EXAMPLE2["stop_time"] / EXAMPLE2["output_interval"]) + 1
    gap = engines.position_gap(rows[master], rows[theirs], EXAMPLE2["step"])
    assert gap < (FMPY_FIRST_STEP_4S if engine == "fmpy" else ROUNDING), (engine, gap)
    on = {name: next(s for s in s_["supervisors"] if s["quad"] == "follower2")["activations"]
          for name, s_ in (("master", summary), (engine, their_summary))}
    assert len(on["master"]) == len(on[engine]) == 1 and on["master"][0][0] == pytest.approx(3.70, abs=0.02)
    assert on[engine][0][0] == pytest.approx(on["master"][0][0], abs=2 * EXAMPLE2["step"] if engine == "fmpy" else 0)


def test_engines_run_gives_every_output_booleans_and_t0(arrowhead):
    """The interface itself, on Example 2 (supervisors on) over 20 steps."""
    master = engines.run_master(arrowhead, "example2", 0.02, H, algorithm="jacobi")
    for name in OTHERS:
        result = engines.run(name, arrowhead, "example2", 0.02, H)
        assert result.dtype == master.dtype, name            # same columns, Booleans as bool
        assert result.dtype["follower2_supervisor.active"] == np.bool_
        np.testing.assert_array_equal(result["time"], master["time"])
        if name != "fmpy":
            assert engines.position_gap(master, result, H, after=-1.0) < ROUNDING, name
            for column in (c for c in master.dtype.names if master.dtype[c] == np.bool_):   # t0 included
                np.testing.assert_array_equal(result[column], master[column], err_msg=f"{name} {column}")


def test_compare_jacobi_against_libcosim_is_within_1e_9(runs, tmp_path, capsys):
    figure = tmp_path / "deviation.png"
    assert main(["compare", str(runs["jacobi"]), str(runs["libcosim"]), "--tolerance", str(ROUNDING),
                 "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "within tolerance" in out and "0 over" in out and figure.stat().st_size > 0
    assert "follower2 formation error RMS" in out and "d(follower1, follower2)" in out


def test_compare_gauss_seidel_against_jacobi_is_over_1e_6(runs, tmp_path, capsys):
    assert main(["compare", str(runs["gauss-seidel"]), str(runs["jacobi"]), "--tolerance", "1e-6",
                 "--no-figure"]) == 1
    assert capsys.readouterr().out.rstrip().endswith("OVER TOLERANCE")


def test_compare_reports_a_planted_deviation_where_it_starts(runs, tmp_path):
    """A copy of a run with one column moved by 2e-6 from t = 0.5 s: found, sized and timed."""
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "summary.json").write_text((runs["jacobi"] / "summary.json").read_text())
    rows = read_results(runs["jacobi"] / "results.csv")
    moved = rows["follower2_plant.y"] + np.where(rows["time"] >= 0.5 - 1e-12, 2e-6, 0.0)
    rows["follower2_plant.y"] = moved
    np.save(copy / "results.npy", rows)
    report = compare(runs["jacobi"], copy, tolerance=1e-6, figure=None)
    assert report["over"] == ["follower2_plant.y"]
    worst = report["variables"][0]
    assert worst["variable"] == "follower2_plant.y" and worst["max_abs"] == pytest.approx(2e-6, rel=1e-6)
    assert worst["first_over"] == pytest.approx(0.5)
    assert all(v["max_abs"] == 0.0 for v in report["variables"][1:])


def test_bad_input_is_one_line_and_exit_2(runs, arrowhead, tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nothing"), str(runs["jacobi"])]) == 2
    assert main(["run", str(arrowhead), "--engine", "bogus", "--out", str(tmp_path / "x")]) == 2
    assert main(["run", str(arrowhead), "--engine", "ecos", "--algorithm", "gauss-seidel",
                 "--out", str(tmp_path / "y")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and "not a results folder" in errors[0]
    assert "unknown engine 'bogus'" in errors[1] and "master's only" in errors[2]


HIDE = """
import sys
class Hide:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in ("libcosimpy", "ecospy"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Hide())
"""


def test_a_missing_engine_package_is_one_line_naming_the_extra(arrowhead, tmp_path):
    """libcosimpy and ecospy hidden from a fresh interpreter (a finder that refuses them)."""
    (tmp_path / "sitecustomize.py").write_text(HIDE)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "quadfmi", "run", str(arrowhead), "--engine", "libcosim",
                           "--out", str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == ("quadfmi run: error: --engine libcosim: libcosim needs libcosimpy, not installed: "
                                   "pip install 'quadfmi[engines]'")
    listed = subprocess.run([sys.executable, "-c", "from quadfmi import engines; print(engines.missing(list(engines.ENGINES)))"],
                            env=env, capture_output=True, text=True, timeout=60)
    assert listed.stdout.strip() == "['libcosim', 'ecos']" and not (tmp_path / "out").exists()
