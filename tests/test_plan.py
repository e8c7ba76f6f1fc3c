"""The run plan (docs/architecture.md, "The run plan"): frozen, built once per run, each default
applied in one place (:mod:`quadfmi.defaults`) and each value checked once with one message, and
what the sweep sends its workers.

Runs are a few steps of the arrowhead (section V) through the real FMUs.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import sys

import pytest

import quadfmi.ssp.reader as reader
from quadfmi import defaults
from quadfmi.cli import main, make_parser
from quadfmi.errors import SSPError
from quadfmi.master import Simulation, simulate
from quadfmi.master.plan import RunPlan, make_plan
from quadfmi.run import run_formation

SHORT = dict(stop_time=0.005, figures=False, report=False)


def _counted(monkeypatch, name: str) -> list:
    """Count the calls of ``quadfmi.ssp.reader.<name>`` through every module that imported it."""
    original, calls = getattr(reader, name), []

    def counting(*args, **kwargs):
        calls.append(args)
        return original(*args, **kwargs)

    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("quadfmi") and getattr(module, name, None) is original:
            monkeypatch.setattr(module, name, counting)
    return calls


def test_a_plan_is_frozen_and_travels_without_its_system(arrowhead):
    plan = make_plan(arrowhead, parameter_set="example2", stop_time=0.01, start_values={"leader_plant.x0": 1.0})
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.threads = 2
    assert plan.start_values == (("leader_plant.x0", 1.0),) and plan.system is not None
    assert (plan.parameter_set, plan.n_steps, plan.step, plan.threads) == ("example2", 10, 0.001, defaults.THREADS)
    sent = pickle.loads(pickle.dumps(plan))
    assert sent == plan and sent.system is None
    with pytest.raises(SSPError, match="bound to no system"):
        simulate(sent)
    assert (simulate(sent.on(plan.system)) == simulate(plan)).all()


def test_a_run_plans_once_and_reads_its_archive_once(arrowhead, tmp_path, monkeypatch):
    """``quadfmi run``: one choice of the parameter set, one count of the steps, one read of the
    archive (before: three, two and two)."""
    calls = {name: _counted(monkeypatch, name) for name in ("choose_parameter_set", "communication_steps",
                                                             "read_system")}
    summary = run_formation(arrowhead, parameter_set="example2", out_dir=tmp_path / "out", **SHORT)
    assert {name: len(c) for name, c in calls.items()} == {name: 1 for name in calls}
    assert summary["parameter_set"] == "example2" and summary["output_interval"] == defaults.RUN_OUTPUT_INTERVAL


@pytest.mark.parametrize("engine", ["libcosim", "ecos", "fmpy"])
def test_run_with_another_engine_chooses_the_set_once_and_reads_the_archive_once(arrowhead, tmp_path,
                                                                                  monkeypatch, engine):
    """``quadfmi run --engine``: the engine runs the plan (before: the keywords, the set chosen
    and the archive read again by the recording and the engine). The engine checks its own grid
    from the plan's stop time and step: a second ``communication_steps``, no default in it."""
    pytest.importorskip({"libcosim": "libcosimpy", "ecos": "ecospy", "fmpy": "fmpy"}[engine])
    calls = {name: _counted(monkeypatch, name) for name in ("choose_parameter_set", "read_system",
                                                             "communication_steps")}
    summary = run_formation(arrowhead, parameter_set="example2", engine=engine, out_dir=tmp_path / "out", **SHORT)
    assert {name: len(c) for name, c in calls.items()} == {"choose_parameter_set": 1, "read_system": 1,
                                                           "communication_steps": 2}
    assert summary["engine"] == engine and summary["parameter_set"] == "example2"
    assert [args[1:] for args in calls["communication_steps"]][1] == (SHORT["stop_time"], 0.001)


def test_simulate_with_keywords_plans_once(arrowhead, monkeypatch):
    calls = {name: _counted(monkeypatch, name) for name in ("choose_parameter_set", "communication_steps")}
    with Simulation(arrowhead, parameter_set="example2", stop_time=0.003) as sim:
        sim.run_until()
        assert isinstance(sim.plan, RunPlan) and sim.plan.parameter_set == "example2"
    assert {name: len(c) for name, c in calls.items()} == {name: 1 for name in calls}


def test_options_beside_a_plan_are_refused(arrowhead, tmp_path):
    plan = make_plan(arrowhead, stop_time=0.002)
    with pytest.raises(TypeError, match="threads: given beside a RunPlan"):
        simulate(plan, threads=2)
    with pytest.raises(TypeError, match="step: given beside a RunPlan"):
        run_formation(plan, step=0.001, out_dir=tmp_path / "out")


def test_the_defaults_come_from_one_place(arrowhead, tmp_path, monkeypatch, capsys):
    """Changed in :mod:`quadfmi.defaults`, every entry point follows: the library, ``quadfmi run``
    from the command line, the sweep's plan (no second default anywhere on the way)."""
    monkeypatch.setattr(defaults, "THREADS", 2)
    monkeypatch.setattr(defaults, "RUN_OUTPUT_INTERVAL", 0.002)
    stats: dict = {}
    simulate(arrowhead, stop_time=0.002, stats=stats)
    assert stats["threads"] == 2
    out = tmp_path / "run"
    assert main(["run", str(arrowhead), "--stop-time", "0.004", "--no-figures", "--no-report",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["threads"], summary["output_interval"]) == (2, 0.002)
    import quadfmi.sweep.runner as runner

    class Planned(Exception):
        pass

    def planned(todo, points, csv_path, columns, plugin, plan, *args, **kwargs):
        raise Planned(plan)

    monkeypatch.setattr(runner, "run_on_cluster", planned)
    with pytest.raises(Planned) as sent:
        main(["sweep", str(arrowhead), "--vary", "follower2_supervisor.d_star=1,2", "--stop-time", "0.002",
              "--out", str(tmp_path / "sweep")])
    assert sent.value.args[0].threads == 2
    with pytest.raises(Planned) as sent:            # the library's sweep() has no default of its own
        runner.sweep(arrowhead, vary={"follower2_supervisor.d_star": [1, 2]}, stop_time=0.002,
                     out_dir=tmp_path / "sweep-library")
    assert sent.value.args[0].threads == 2
    parser = make_parser()
    for command in (["run", "x"], ["sweep", "x"]):
        args = parser.parse_args(command)
        assert args.threads is None and getattr(args, "output_interval", None) is None


def test_no_set_has_one_label(tmp_path, arrowhead):
    """An archive without parameter sets: ``none`` in the plan, hence in the run's and the sweep's
    default folders and the summary (the sweep said ``default``)."""
    plan = make_plan(arrowhead)
    bare = dataclasses.replace(plan, parameter_set=None)
    assert bare.set_label == defaults.NO_PARAMETER_SET == "none" and plan.set_label == "example1"


@pytest.mark.parametrize("option, value, message", [
    ("threads", 0, "threads = 0: a whole number >= 1"),
    ("threads", 1.5, "threads = 1.5: a whole number >= 1"),
    ("step", -1.0, "the communication step must be a positive number, got -1.0"),
    ("output_interval", 0.0015, "output interval 0.0015 is not a whole multiple of the step 0.001"),
    ("parameter_set", "nope", "unknown parameter set 'nope' (available: example1, example2, cbf)"),
    ("results_format", "txt", "results format 'txt': use one of csv, npy"),
])
def test_one_message_per_bad_value(arrowhead, tmp_path, option, value, message):
    """The same message whichever way the value comes in: the plan, simulate, the step-by-step API,
    quadfmi run (the library and the command line)."""
    options = {option: value, "stop_time": 0.01}
    texts = []
    for call in (lambda: make_plan(arrowhead, **options),
                 lambda: run_formation(arrowhead, out_dir=tmp_path / "out", figures=False, **options)):
        with pytest.raises(SSPError) as caught:
            call()
        texts.append(str(caught.value))
    if option != "results_format":
        for call in (lambda: simulate(arrowhead, **options), lambda: Simulation(arrowhead, **options)):
            with pytest.raises(SSPError) as caught:
                call()
            texts.append(str(caught.value))
    assert all(message in text for text in texts) and len(set(texts)) == 1, texts


def test_the_sweep_sends_each_worker_a_plan(arrowhead, tmp_path, monkeypatch):
    """Each run submitted is a plan, the point's values its start values, with no settings dict."""
    import distributed

    from quadfmi.sweep import workers
    from quadfmi.sweep.runner import _points_plan

    submitted = []

    class Done:
        def __init__(self, args):
            self.args = args

        def result(self):
            return {"status": "error", "message": "not run", "wall_seconds": 0.0, "worker": ""}

        def cancel(self):
            pass

    class Client:
        def register_plugin(self, plugin, name):
            pass

        def submit(self, function, *args, **kwargs):
            submitted.append((function, args))
            return Done(args)

    monkeypatch.setattr(distributed, "as_completed", lambda futures: list(futures))
    monkeypatch.setattr(workers, "table_row", lambda i, point, outcome: {"run": i})
    plan = _points_plan(reader.read_ssp(arrowhead), "example2", 0.01, None, None)
    points = [{"follower2_supervisor.d_star": 1.5}, {"follower2_supervisor.d_star": 3.0}]
    plugin = workers.ArchiveOnWorker(arrowhead.read_bytes(), arrowhead.name)
    workers.run_on_cluster([0, 1], points, tmp_path / "sweep.csv", ["run"], plugin, plan, 0.1,
                            client=Client(), scheduler=None, workers=None, progress=None, total=2)
    assert [f for f, _ in submitted] == [workers.run_point] * 2
    for (_, (name, sent, distance)), point in zip(submitted, points):
        assert isinstance(sent, RunPlan) and dict(sent.start_values) == point and distance == 0.1
        assert (sent.parameter_set, sent.n_steps, sent.output_interval) == ("example2", 10, plan.n_steps * plan.step)
        assert pickle.loads(pickle.dumps(sent)).system is None
