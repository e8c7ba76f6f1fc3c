"""What `quadfmi run` (and `container`) make of what the user gives: threads, start values and
their FMI types, an .ssv value of the wrong type, the help texts, a benchmark without its extra.

Runs are a few steps of the arrowhead (section V) through the real FMUs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
import warnings
import zipfile

import pytest

from quadfmi.cli import main, make_parser
from quadfmi.master import simulate
from quadfmi.paths import PROJECT_DIR
from quadfmi.ssp.reader import INT32_RANGE, parse_value

SHORT = ("--stop-time", "0.005", "--no-figures", "--no-report")
#: the arrowhead's components: four per quad
COMPONENTS = 12


def _one_line(capsys, code, *expected):
    """Exit 2 and one short line on stderr holding every ``expected`` text; returns the line."""
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err[:500]
    assert len(err) < 400 and all(text in err for text in expected), err[:500]
    return err


def test_threads_zero_is_one_short_line(arrowhead, tmp_path, capsys):
    """It printed the read system's whole repr (195,550 characters) before the message."""
    code = main(["run", str(arrowhead), *SHORT, "--threads", "0", "--out", str(tmp_path / "out")])
    _one_line(capsys, code, f"{arrowhead}: threads = 0", ">= 1")


def test_threads_beyond_the_components_are_capped_with_a_warning(arrowhead):
    """1000 threads for 12 components left 988 threads spinning at every step's barrier (16-32x
    slower than one): capped at one per component, the results the same to the bit."""
    one, many = {}, {}
    reference = simulate(arrowhead, parameter_set="example2", stop_time=0.01, stats=one)
    with pytest.warns(UserWarning, match=f"threads = 1000: capped at {COMPONENTS}, the number of components"):
        capped = simulate(arrowhead, parameter_set="example2", stop_time=0.01, stats=many, threads=1000)
    assert one["threads"] == 1 and many["threads"] == COMPONENTS
    assert capped.tobytes() == reference.tobytes()
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # as many threads as components: no warning
        simulate(arrowhead, parameter_set="example2", stop_time=0.002, threads=COMPONENTS)


@pytest.mark.parametrize("kind", ["Integer", "Enumeration"])
def test_integers_are_range_checked_as_int32_both_ways(kind):
    low, high = INT32_RANGE
    assert (low, high) == (-2 ** 31, 2 ** 31 - 1)
    assert parse_value(kind, str(high)) == high and parse_value(kind, str(low)) == low
    for outside in (high + 1, low - 1, 4294967297):
        with pytest.raises(ValueError, match="32 bits"):
            parse_value(kind, str(outside))


@pytest.mark.parametrize("text, value", [("TRUE", True), ("True", True), ("true", True), (" 1 ", True),
                                         ("FALSE", False), ("False", False), ("0", False)])
def test_booleans_read_in_any_case(text, value):
    assert parse_value("Boolean", text) is value


@pytest.mark.parametrize("garbage", ["yes", "Tru", "2", ""])
def test_booleans_refuse_anything_else(garbage):
    with pytest.raises(ValueError, match="not a Boolean"):
        parse_value("Boolean", garbage)


def test_an_integer_start_value_out_of_int32_is_refused(arrowhead, tmp_path, capsys):
    """``method=4294967297`` wrapped silently to 1 (the barrier filter) in the FMU."""
    out = tmp_path / "out"
    code = main(["run", str(arrowhead), *SHORT, "--out", str(out),
                 "--start-value", "follower2_supervisor.method=4294967297"])
    _one_line(capsys, code, "follower2_supervisor.method", "4294967297", "32 bits")
    assert not out.exists()


def _summary(capsys, arrowhead, out, *start_values, parameter_set="example2"):
    args = [arg for value in start_values for arg in ("--start-value", value)]
    assert main(["run", str(arrowhead), *SHORT, "--parameter-set", parameter_set, "--out", str(out), *args]) == 0
    capsys.readouterr()
    return json.loads((out / "summary.json").read_text())


def test_the_summary_records_the_supervision_the_run_applied(arrowhead, tmp_path, capsys):
    """summary.json's "supervision" read only the parameter set: d* = 1.5 after ``d_star=3.0``,
    ``enabled`` true after ``enabled=false``. Capitalised Booleans both ways."""
    plain = _summary(capsys, arrowhead, tmp_path / "plain")["supervision"]["follower2"]
    assert (plain["d_star"], plain["enabled"]) == (1.5, True)
    changed = _summary(capsys, arrowhead, tmp_path / "changed", "follower2_supervisor.d_star=3.0",
                       "follower2_supervisor.enabled=FALSE")["supervision"]["follower2"]
    assert (changed["d_star"], changed["enabled"]) == (3.0, False)
    switched_on = _summary(capsys, arrowhead, tmp_path / "on", "follower2_supervisor.enabled=True",
                           parameter_set="example1")["supervision"]["follower2"]
    assert switched_on["enabled"] is True
    code = main(["run", str(arrowhead), *SHORT, "--out", str(tmp_path / "bad"),
                 "--start-value", "follower2_supervisor.enabled=yes"])
    _one_line(capsys, code, "follower2_supervisor.enabled", "not a Boolean")


@pytest.fixture
def string_for_a_real(arrowhead, tmp_path):
    """The arrowhead with ``<ssv:String value="1.5"/>`` for follower 2's d* (a Real) in example2."""
    member = "resources/example2/follower2_supervisor.ssv"
    target = tmp_path / "string.ssp"
    with zipfile.ZipFile(arrowhead) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == member:
                text = data.decode()
                head, _, tail = text.partition('<ssv:Parameter name="d_star">')
                tail = tail.replace('<ssv:Real value="1.5" />', '<ssv:String value="1.5" />', 1)
                data = (head + '<ssv:Parameter name="d_star">' + tail).encode()
                assert data != src.read(member)
            dst.writestr(item, data)
    return target, member


@pytest.mark.parametrize("command", ["run", "container"])
def test_a_string_value_for_a_real_parameter_is_one_line(string_for_a_real, tmp_path, capsys, command):
    """It was a traceback (reader.py: "unsupported parameter type String") in both commands."""
    archive, member = string_for_a_real
    extra = [*SHORT, "--out", str(tmp_path / "out")] if command == "run" else ["--out", str(tmp_path / "c.fmu")]
    code = main([command, str(archive), "--parameter-set", "example2", *extra])
    _one_line(capsys, code, str(archive), member, "follower2_supervisor.d_star", "String", "Real")
    assert not (tmp_path / "out").exists() and not (tmp_path / "c.fmu").exists()


def _subcommands():
    parser = make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("name", list(_subcommands()))
def test_every_subcommand_has_a_description_an_example_and_its_defaults(name, capsys):
    """Every subcommand's --help: a description line, an example of it, and the default of every
    option that has one (every option but the flags and the required ones)."""
    parser = _subcommands()[name]
    with pytest.raises(SystemExit) as exit_:
        main([name, "--help"])
    text = capsys.readouterr().out
    assert exit_.value.code == 0
    assert parser.description and parser.description.startswith(f"quadfmi {name}: ") and parser.description in text
    assert f"example:\n  quadfmi {name} " in text
    flags = (argparse._HelpAction, argparse._StoreTrueAction, argparse._VersionAction)
    for action in parser._actions:
        optional = action.option_strings or action.nargs == "?"
        if optional and not action.required and not isinstance(action, flags):
            assert "default" in (action.help or ""), f"{name} {action.option_strings or action.dest}: no default"


def test_one_wording_for_an_unknown_parameter_set(arrowhead, tmp_path, capsys):
    for command, extra in (("run", ["--out", str(tmp_path / "r")]), ("stability", []),
                           ("container", ["--out", str(tmp_path / "c.fmu")]),
                           ("sweep", ["--vary", "follower2_supervisor.d_star=1,2", "--out", str(tmp_path / "s")])):
        code = main([command, str(arrowhead), "--parameter-set", "nosuch", *extra])
        _one_line(capsys, code, "unknown parameter set 'nosuch' (available: example1, example2, cbf)")


def _bench(script: str, hidden: tuple[str, ...]):
    """``python bench/<script> --help`` with the packages ``hidden`` made unimportable."""
    code = (f"import runpy, sys; sys.modules.update(dict.fromkeys({hidden!r})); "
            f"sys.argv = ['{script}', '--help']; runpy.run_path('bench/{script}', run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code], cwd=PROJECT_DIR, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("script", ["bench_swarm.py", "bench_tools.py"])
def test_a_benchmark_without_the_other_tools_names_the_extra(script):
    """It ended in ``ModuleNotFoundError: libcosimpy``; with the tools installed it starts."""
    res = _bench(script, ("libcosimpy",))
    assert res.returncode == 1 and res.stderr.strip() == (
        f"{script}: libcosim needs libcosimpy, not installed: pip install 'quadfmi[engines]'"), res.stderr[-500:]
    assert _bench(script, ()).returncode == 0
    extras = tomllib.loads((PROJECT_DIR / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert {"libcosimpy", "ecospy"} <= {requirement.split("=")[0] for requirement in extras["engines"]}
