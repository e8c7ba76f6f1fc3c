"""`quadfmi container`: the arrowhead formation (and one quad of it) as one FMU, by fmucontainer.

The container's interface is what quadfmi.container promises (plant states, supervisor flags,
the parameter set as start values), both checkers accept it, and in its sequential mode it
reproduces the project's Gauss-Seidel master bit for bit where the two read every connection
alike (Example 1: no supervisor), while the container's default (Jacobi) mode does not.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from quadfmi.cli import main
from quadfmi.container import PLANT_OUTPUTS, SUPERVISOR_OUTPUTS, build_container
from quadfmi.master import simulate

QUADS = ("leader", "follower1", "follower2")
pytest.importorskip("fmu_manipulation_toolbox")


@pytest.fixture(scope="module")
def formation(artefacts, tmp_path_factory):
    """The FMI 2.0 and 3.0 containers of the arrowhead's Example 2, by version."""
    out = tmp_path_factory.mktemp("containers")
    return {2: build_container(artefacts["arrowhead.ssp"], out / "formation.fmu", parameter_set="example2"),
            3: build_container(artefacts["fmi3/arrowhead.ssp"], out / "formation3.fmu", parameter_set="example2",
                               fmi_version=3)}


@pytest.mark.parametrize("version", [2, 3])
def test_checkers_accept_the_container(formation, version):
    fmu = formation[version]
    assert validate_fmu(str(fmu)) == []
    toolbox = shutil.which("fmutool")
    assert toolbox, "fmu-manipulation-toolbox's fmutool is not on PATH"
    res = subprocess.run([toolbox, "-input", str(fmu), "-check"], capture_output=True, text=True)
    log = res.stdout + res.stderr
    assert res.returncode == 0 and f"compliant with FMI-{version}.0" in log and "No semantic error" in log, log
    folders = ("linux64", "win64") if version == 2 else ("x86_64-linux", "x86_64-windows")
    suffixes = {"linux64": "so", "win64": "dll", "x86_64-linux": "so", "x86_64-windows": "dll"}
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    if shutil.which("x86_64-w64-mingw32-g++"):
        assert all(f"binaries/{f}/{fmu.stem}.{suffixes[f]}" in names for f in folders), sorted(names)[:5]


def test_container_interface(formation):
    md = read_model_description(str(formation[2]))
    by_name = {v.name: v for v in md.modelVariables}
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert outputs == ({f"{q}_plant.{o}" for q in QUADS for o in PLANT_OUTPUTS} |
                       {f"{q}_supervisor.{o}" for q in QUADS for o in SUPERVISOR_OUTPUTS})
    # the set's values are the start values; the paper's Example 2 (d* = 1.5, k1 = 2.5, k2 = 0.8)
    starts = {name: by_name[name].start for name in
              ("follower2_supervisor.d_star", "follower2_supervisor.k1", "follower2_supervisor.k2",
               "follower1_plant.x0", "follower1_plant.y0", "follower2_plant.x0", "follower2_supervisor.enabled")}
    assert starts == {"follower2_supervisor.d_star": "1.5", "follower2_supervisor.k1": "2.5",
                      "follower2_supervisor.k2": "0.8", "follower1_plant.x0": "12.0", "follower1_plant.y0": "2.0",
                      "follower2_plant.x0": "8.0", "follower2_supervisor.enabled": "true"}
    assert all(by_name[n].causality == "parameter" for n in starts)
    assert "follower2_supervisor.d_s" in by_name and "follower2_controller.D1_11" in by_name
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["unconnected"]


def test_quad_container_exposes_its_neighbour_signals(artefacts, tmp_path):
    fmu = build_container(artefacts["arrowhead.ssp"], tmp_path / "follower2.fmu", parameter_set="example2",
                          quad="follower2")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"follower2_supervisor.n1_x", "follower2_supervisor.n1_ax", "follower2_supervisor.n1_jx"} <= inputs
    assert not any(name.startswith(("leader", "follower1")) for name in inputs | outputs)
    # what the other quads read from follower 2 is exposed, so quad FMUs can be wired together
    assert {"follower2_plant.ax", "follower2_supervisor.jx", "follower2_plant.x"} <= outputs


def _positions(rows):
    return np.array([[rows[f"{q}_plant.{c}"] for c in "xyz"] for q in QUADS], dtype=float)


def test_sequential_container_is_the_master_bitwise(artefacts, tmp_path):
    """Example 1, 2 s: the sequential container's positions equal the master's bit for bit; the
    container's default mode (every FMU on the previous step's values) differs by millimetres."""
    ssp = artefacts["arrowhead.ssp"]
    outputs = [f"{q}_plant.{c}" for q in QUADS for c in "xyz"]
    master = _positions(simulate(ssp, parameter_set="example1", stop_time=2.0, outputs=outputs))
    runs = {}
    for mode in ("sequential", "parallel"):
        fmu = build_container(ssp, tmp_path / f"{mode}.fmu", parameter_set="example1",
                              sequential=mode == "sequential")
        runs[mode] = _positions(simulate_fmu(str(fmu), stop_time=2.0, step_size=0.001, output_interval=0.001,
                                             output=outputs))
    assert np.array_equal(runs["sequential"], master)
    jacobi = np.max(np.abs(runs["parallel"] - master))
    assert 1e-4 < jacobi < 1e-2, jacobi


def test_cli_container(artefacts, tmp_path, capsys):
    out = tmp_path / "f2.fmu"
    assert main(["container", str(artefacts["arrowhead.ssp"]), "--parameter-set", "example2",
                 "--quad", "follower2", "--out", str(out)]) == 0
    assert out.exists() and "quad follower2" in capsys.readouterr().out
    assert main(["container", str(artefacts["arrowhead.ssp"]), "--parameter-set", "nope",
                 "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown parameter set 'nope'" in err[0]
    assert not (tmp_path / "x.fmu").exists()


def test_any_fmu_name_and_the_first_set_by_default(artefacts, tmp_path, capsys):
    """``--out arrowhead-example1.fmu`` was refused ("must be an identifier") and ``--out x.zip``
    accepted; ``--parameter-set`` was required where ``run`` takes the first set."""
    out = tmp_path / "arrowhead-example1.fmu"
    assert main(["container", str(artefacts["arrowhead.ssp"]), "--out", str(out)]) == 0
    assert "parameter set example1" in capsys.readouterr().out
    md = read_model_description(str(out))
    assert md.coSimulation.modelIdentifier == "arrowhead_example1" and validate_fmu(str(out)) == []
    assert {v.name: v.start for v in md.modelVariables}["follower2_supervisor.enabled"] == "false"   # example1
    for name in ("x.zip", "x.FMU", "x"):
        assert main(["container", str(artefacts["arrowhead.ssp"]), "--out", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and f"{tmp_path / name}: a container is an .fmu file" in err, err
        assert not (tmp_path / name).exists()


@pytest.mark.parametrize("stem, identifier", [("arrowhead-example1", "arrowhead_example1"), ("2quads", "_2quads"),
                                              ("f2 (copy)", "f2__copy_"), ("_ok", "_ok"), ("Ärger", "_rger")])
def test_a_model_identifier_from_any_file_name(stem, identifier):
    from quadfmi.container import model_identifier

    assert model_identifier(stem) == identifier and identifier.isidentifier() and identifier.isascii()


def test_simulating_a_container_logs_no_error(formation):
    """Every ``simulate_fmu`` of a container printed ``[ERROR] Solver configure....`` (the
    runtime's trace, at status Error, of a call that succeeds); the runtime's other messages
    still come through. In a process of its own, as a user's run is (inside this module's
    process, after its other tests, none of fmpy's printed messages reached ``capsys``)."""
    code = f"from fmpy import simulate_fmu; simulate_fmu({str(formation[2])!r}, stop_time=0.003, step_size=0.001)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    log = res.stdout + res.stderr
    assert res.returncode == 0 and "[WARNING] FMUContainer" in log, log
    assert "Solver configure" not in log and "[ERROR]" not in log, log


def test_the_solver_trace_is_the_only_change_to_the_runtime(formation):
    """Of each runtime binary the toolbox ships, the container carries a copy that differs in the
    five bytes of that one call; any other binary passes unchanged."""
    from fmu_manipulation_toolbox import __file__ as toolbox
    from quadfmi.container import NOP5, SOLVER_TRACE_CALLS, without_solver_trace

    resources = Path(toolbox).parent / "resources"
    with zipfile.ZipFile(formation[2]) as zf:
        carried = {name.split("/")[1]: zf.read(name) for name in zf.namelist()
                   if name.startswith("binaries/") and name.count("/") == 2}
    for platform, runtime in (("linux64", "container.so"), ("win64", "container.dll")):
        original = (resources / platform / runtime).read_bytes()
        offset, call = SOLVER_TRACE_CALLS[hashlib.sha256(original).hexdigest()]
        changed = [i for i, (a, b) in enumerate(zip(original, carried[platform])) if a != b]
        assert len(carried[platform]) == len(original) and changed and changed[0] >= offset
        assert changed[-1] < offset + 5 and carried[platform][offset:offset + 5] == NOP5
        assert original[offset:offset + 5].hex() == call
    assert without_solver_trace(b"not a runtime") == b"not a runtime"
