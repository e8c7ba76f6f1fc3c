"""win64 binaries in every native FMU (mingw-w64), checked under wine against linux64.

Each FMU of ``quadfmi build`` carries linux64 and win64 binaries (FMI 3.0: x86_64-linux and
x86_64-windows); every DLL imports only Windows' own DLLs. The cross-check driver
(``fmu_src/test/crosscheck_driver.c``, built for both platforms) steps each model's two binaries
with the inputs the master gave follower 2's components in Example 2 (``quadfmi.crosscheck``):

* linux64: bit for bit the master's own outputs (``_ref.csv``): the recording and the driver are
  exact;
* win64 under wine: within ``RTOL`` of the column's scale, Booleans exactly. Not bitwise: the
  DLL takes sin, cos, atan2, sqrt, ... from msvcrt.dll (wine's here, Microsoft's on Windows),
  whose results differ from glibc's by an ulp on some arguments (measured: at most 54 ulp of a
  column's largest magnitude, a few 1e-15 absolute, over 6 s). The inputs being recorded, such
  differences do not feed back.

Without mingw-w64 and wine (a developer's machine) these tests skip; under CI they fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import warnings
import zipfile

import numpy as np
import pytest

from quadfmi import crosscheck
from quadfmi.errors import UserError
from quadfmi.fmu.controllers import controller_models
from quadfmi.fmu.native_build import PLATFORMS, Platform, resolve_platforms

MODELS = ["QuadPlant", *controller_models(), "Radio"]
OBJDUMP = "x86_64-w64-mingw32-objdump"
#: DLLs a Windows installation always has
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll", "user32.dll", "advapi32.dll", "ws2_32.dll", "ntdll.dll"}
RTOL = 1e-12          # open loop: libm's last-ulp differences (module docstring)
STOP_TIME = 6.0       # covers the supervisor's first activation (3.713 s)


def _need(*programs):
    missing = [p for p in programs if shutil.which(p) is None]
    if missing:
        if os.environ.get("CI"):
            raise RuntimeError(f"CI: the win64 tests need {', '.join(missing)} (.ci/run installs them)")
        pytest.skip(f"{', '.join(missing)} not installed")


@pytest.fixture(scope="module")
def wine(tmp_path_factory):
    """A wine prefix of its own (created by the first run, ~5 s) with its server's folder beside it
    (``TMPDIR``), the server ended at the end."""
    _need("wine", "x86_64-w64-mingw32-gcc")
    folder = tmp_path_factory.mktemp("wine")
    env = {"WINEPREFIX": str(folder / "prefix"), "TMPDIR": str(folder), "WINEDEBUG": "-all"}
    yield env
    subprocess.run(["wineserver", "-k"], env={**os.environ, **env}, capture_output=True, timeout=60)


def _fmus(artefacts):
    return {name: path for name, path in artefacts.items() if name.endswith(".fmu")}


@pytest.mark.parametrize("version", [2, 3])
def test_every_fmu_carries_both_platforms(artefacts, version):
    _need("x86_64-w64-mingw32-g++")
    for model in MODELS:
        fmu = artefacts[f"{model}.fmu" if version == 2 else f"fmi3/{model}.fmu"]
        with zipfile.ZipFile(fmu) as zf:
            names = set(zf.namelist())
        for platform in PLATFORMS.values():
            assert platform.binary(version, model) in names, (fmu, platform.name)


def test_win64_dlls_import_only_windows_dlls(artefacts, tmp_path):
    """Linked statically: no libstdc++-6.dll, libgcc_s or libwinpthread; every FMI entry point exported."""
    _need(OBJDUMP)
    for model in MODELS:
        with zipfile.ZipFile(artefacts[f"{model}.fmu"]) as zf:
            dll = tmp_path / f"{model}.dll"
            dll.write_bytes(zf.read(PLATFORMS["win64"].binary(2, model)))
        dump = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
        imports = {line.split(":", 1)[1].strip().lower() for line in dump.splitlines() if "DLL Name:" in line}
        assert imports and imports <= SYSTEM_DLLS, (model, imports)
        for function in ("fmi2Instantiate", "fmi2DoStep", "fmi3InstantiateCoSimulation", "fmi3DoStep"):
            assert f"] {function}\n" in dump, (model, function)


def test_resolve_platforms(monkeypatch, capsys):
    """Named platforms are checked; the default leaves out, in one line, those not installed."""
    with pytest.raises(UserError, match="unknown platform win32"):
        resolve_platforms("linux64,win32")
    absent = Platform("plan9", {2: "plan9", 3: "x86_64-plan9"}, ".so", None, "no-such-compiler-xyz", "none")
    monkeypatch.setitem(PLATFORMS, "plan9", absent)
    with pytest.raises(UserError, match="plan9 needs no-such-compiler-xyz"):
        resolve_platforms(["plan9"])
    chosen = resolve_platforms()
    assert "plan9" not in chosen and "linux64" in chosen
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("plan9: not built (no-such-compiler-xyz not found")


def test_no_compiler_at_all_is_one_line_naming_each_and_the_wheel(monkeypatch, tmp_path):
    """With no platform's compiler on the PATH, a build (and so a first ``quadfmi run`` in a
    checkout) says which compilers would do, and that the wheel needs none: exit 2, no traceback."""
    from quadfmi.cli import main as cli_main

    monkeypatch.setenv("PATH", str(tmp_path))      # an empty folder: no compiler of any platform
    with pytest.raises(UserError, match=r"no C\+\+ compiler .*c\+\+ \(Debian package g\+\+\).*"
                                        r"x86_64-w64-mingw32-g\+\+.*wheel"):
        resolve_platforms()
    assert cli_main(["build", "--out", str(tmp_path / "build")]) == 2
    assert not (tmp_path / "build").exists()


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def recorded(request, artefacts, tmp_path_factory):
    """follower 2's four components in Example 2, recorded by the master (linux64)."""
    ssp = artefacts["arrowhead.ssp" if request.param == 2 else "fmi3/arrowhead.ssp"]
    out = tmp_path_factory.mktemp(f"crosscheck{request.param}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the master's note of the supervisors' loop it cuts
        return crosscheck.record(ssp, out, quad="follower2", parameter_set="example2", stop_time=STOP_TIME)


def _within(a, b, rtol, booleans=()):
    header, x = crosscheck.read_csv(a)
    _, y = crosscheck.read_csv(b)
    assert x.shape == y.shape
    scale = np.maximum(1.0, np.max(np.abs(np.where(np.isfinite(y), y, 0.0)), axis=0))
    with np.errstate(invalid="ignore"):       # inf - inf: a supervisor that watches no one
        diff = np.where(x == y, 0.0, np.abs(x - y))
    worst = {h: float(d / s) for h, d, s in zip(header, diff.max(axis=0), scale) if d > rtol * s}
    assert not worst, worst
    for name in booleans:
        j = header.index(name)
        assert np.array_equal(x[:, j], y[:, j]), name


def test_linux64_replay_is_the_master_bitwise(recorded, tmp_path):
    """The recorded inputs are what the master set: the driver reproduces its outputs exactly."""
    _need("cc")
    header, supervisor = crosscheck.read_csv(recorded["CollisionSupervisor"] / "CollisionSupervisor_ref.csv")
    active = supervisor[:, header.index("active")]
    assert 0 < active.sum() < len(active)           # the horizon covers an activation
    for model, folder in recorded.items():
        out = crosscheck.replay(folder, "linux64", tmp_path)
        diff = crosscheck.compare(out, folder / f"{model}_ref.csv")
        assert all(d == 0.0 for d in diff.values()), (model, {k: v for k, v in diff.items() if v})


def test_win64_replay_under_wine(recorded, wine, tmp_path):
    for model, folder in recorded.items():
        out = crosscheck.replay(folder, "win64", tmp_path, wine_prefix=wine["WINEPREFIX"], env=wine)
        _within(out, folder / f"{model}_ref.csv", RTOL, booleans=("active",) if model == "CollisionSupervisor" else ())


@pytest.mark.parametrize("recorded", [2], indirect=True, ids=["fmi2"])
def test_a_win64_replay_leaves_nothing_in_tmpdir(recorded, wine, tmp_path, monkeypatch):
    """Each replay left an empty ``wine-XXXXXX/server-*/lock`` folder in TMPDIR (wine's server
    folder, which outlives the server). The prefix's server of the other tests (under their own
    TMPDIR) is stopped first: one server per prefix."""
    subprocess.run(["wineserver", "-k"], env={**os.environ, **wine}, capture_output=True, timeout=60)
    mine = tmp_path / "tmpdir"
    mine.mkdir()
    monkeypatch.setenv("TMPDIR", str(mine))
    monkeypatch.setattr(tempfile, "tempdir", str(mine))
    out = crosscheck.replay(recorded["QuadPlant"], "win64", tmp_path / "work", wine_prefix=wine["WINEPREFIX"])
    assert out.stat().st_size > 0 and sorted(p.name for p in mine.rglob("*")) == []


def test_crosscheck_files_layout(recorded):
    """The FMI cross-check layout: <Model>_in.csv, _ref.csv, _ref.opt; the initialization row
    and the first step's row both at the start time."""
    folder = recorded["QuadPlant"]
    header, rows = crosscheck.read_csv(folder / "QuadPlant_in.csv")
    assert header == ["time", "Ub", "Mx", "My", "Mz"]
    assert rows[0, 0] == rows[1, 0] == 0.0 and np.all(np.diff(rows[1:, 0]) > 0)
    opt = (folder / "QuadPlant_ref.opt").read_text()
    assert "StartTime, 0.0" in opt and f"StopTime, {STOP_TIME}" in opt and "StepSize, 0.001" in opt
    names, values = crosscheck.read_csv(folder / "QuadPlant_par.csv")
    assert dict(zip(names, values[0]))["x0"] == 8.0       # follower 2 starts at (8, -1, -5)


def test_driver_rejects_bad_input(recorded, tmp_path):
    """A non-numeric input cell is one line naming the file and line, not a silent NaN."""
    _need("cc")
    folder = tmp_path / "QuadPlant"
    shutil.copytree(recorded["QuadPlant"], folder)
    lines = (folder / "QuadPlant_in.csv").read_text().splitlines()
    lines[5] = lines[5].replace(lines[5].split(",")[2], "nan", 1)
    (folder / "QuadPlant_in.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(RuntimeError, match=r"QuadPlant_in.csv:6: column 3 is not a finite number"):
        crosscheck.replay(folder, "linux64", tmp_path)


def test_container_under_wine(artefacts, wine, tmp_path):
    """The formation container (Example 2, 6 s: both platforms' runtimes and FMUs inside): linux64
    through the driver is fmpy's run bit for bit; win64 under wine within 1e-9 of the scale. The
    loop is closed inside the container, so libm's last-ulp differences feed back and grow
    (measured: 7e-13 m at 6 s, through the supervisor's activation)."""
    from quadfmi.container import build_container

    fmu = build_container(artefacts["arrowhead.ssp"], tmp_path / "formation.fmu", parameter_set="example2")
    folder = crosscheck.record_fmu(fmu, tmp_path / "crosscheck", stop_time=STOP_TIME, step=0.001)
    linux = crosscheck.replay(folder, "linux64", tmp_path)
    assert all(d == 0.0 for d in crosscheck.compare(linux, folder / "formation_ref.csv").values())
    windows = crosscheck.replay(folder, "win64", tmp_path, wine_prefix=wine["WINEPREFIX"], env=wine)
    _within(windows, linux, 1e-9, booleans=[f"{q}_supervisor.active" for q in ("leader", "follower1", "follower2")])
