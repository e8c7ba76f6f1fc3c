"""The wheel runs without a compiler: ``python -m build --wheel`` carries the FMUs prebuilt
(linux64 and win64), the compiled step loop and the committed SSP sources; installed in a fresh
virtual environment whose PATH holds no compiler and no CMake, ``quadfmi run arrowhead`` names
the committed system and runs Example 2 from the FMUs in the user cache folder.

Kept cheap: the wheel is built without isolation from a copy of the sources (the checkout is
not written to) over the test session's build, which is up to date, so nothing is compiled;
the fresh environment reaches the installed dependencies through a ``.pth`` line to this
environment's site-packages (not its ``.pth`` files, so not the editable quadfmi), and the wheel
is installed with ``--no-deps``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from bitwise import assert_same_bytes
from quadfmi.paths import PROJECT_DIR

#: what the wheel is built from (the files an sdist holds)
SOURCES = ("quadfmi", "fmu_src", "ssp", "pyproject.toml", "setup.py", "MANIFEST.in", "README.md")


def run(command, **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in command], capture_output=True, text=True, timeout=600, **kwargs)
    assert done.returncode == 0, f"{command[:4]} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def wheel(artefacts, tmp_path_factory) -> Path:
    """The wheel built from a copy of the sources over the session's build folder."""
    root = tmp_path_factory.mktemp("wheel")
    sources = root / "sources"
    for name in SOURCES:
        if (PROJECT_DIR / name).is_dir():
            shutil.copytree(PROJECT_DIR / name, sources / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "bundle"))
        else:
            shutil.copy2(PROJECT_DIR / name, sources / name)
    build_folder = artefacts["QuadPlant.fmu"].parent.parent
    done = run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", root / "dist", sources],
               env={**_environ(), "QUADFMI_BUILD_DIR": str(build_folder)})
    # nothing compiled: the FMUs' stamps count the project's files by their path inside it, so the
    # copy finds them up to date (an archive may be repacked: it names its FMUs by where they are)
    assert not re.search(r"^built .*\.fmu in", done.stderr, re.MULTILINE), done.stderr[-2000:]
    (found,) = (root / "dist").glob("quadfmi-*.whl")
    return found


def _environ() -> dict:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "QUADFMI_BUILD_DIR")}


def test_the_wheel_carries_the_prebuilt_fmus_and_the_ssp_sources(wheel, artefacts):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        manifest = json.loads(zf.read("quadfmi/bundle/build/manifest.json"))
        plant = zf.read("quadfmi/bundle/build/fmus/QuadPlant.fmu")
    assert {"quadfmi/bundle/ssp/arrowhead/SystemStructure.ssd", "quadfmi/bundle/fmu_src/CMakeLists.txt",
            "quadfmi/bundle/build/libquadfmi_steploop.so", "quadfmi/master/native/steploop.c"} <= names
    assert manifest["artefacts"]["fmi3/arrowhead.ssp"] == "fmi3/ssp/arrowhead.ssp"
    assert set(manifest["artefacts"]) == set(artefacts)
    with zipfile.ZipFile(artefacts["QuadPlant.fmu"]) as fmu:
        assert {"binaries/linux64/QuadPlant.so", "binaries/win64/QuadPlant.dll"} <= set(fmu.namelist())
    assert_same_bytes(plant, artefacts["QuadPlant.fmu"], "the wheel's QuadPlant.fmu")


def test_the_wheel_in_a_fresh_environment_without_a_compiler_runs_example2(wheel, artefacts, tmp_path):
    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv])
    python = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "--quiet", wheel],
        env=_environ())                 # a PYTHONPATH to a checkout: pip would find quadfmi installed
    # only now the dependencies: pip saw none of this environment's distributions
    site = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip())
    (site / "test-dependencies.pth").write_text("\n".join(dict.fromkeys(
        [sysconfig.get_path("purelib"), sysconfig.get_path("platlib")])) + "\n")
    env = {**_environ(), "PATH": str(venv / "bin"), "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "MPLCONFIGDIR": str(tmp_path / "mpl")}
    assert not any(shutil.which(tool, path=env["PATH"]) for tool in ("cc", "c++", "g++", "gcc", "cmake"))
    work = tmp_path / "work"
    work.mkdir()
    where = run([python, "-c", "import quadfmi; print(quadfmi.__file__)"], cwd=work, env=env).stdout
    assert where.startswith(str(site)), where
    done = run([venv / "bin" / "quadfmi", "run", "arrowhead", "--parameter-set", "example2", "--stop-time", "5",
                "--no-report", "--no-figures"], cwd=work, env=env)
    assert re.search(r"follower2 supervisor active 1x: \[3\.713, 5\.000\] s", done.stdout), done.stdout
    summary = json.loads((work / "results" / "arrowhead-example2" / "summary.json").read_text())
    archive = Path(summary["ssp"])
    assert archive.is_relative_to(tmp_path / "cache" / "quadfmi"), archive
    assert_same_bytes(archive, artefacts["arrowhead.ssp"], "the cached arrowhead.ssp")
