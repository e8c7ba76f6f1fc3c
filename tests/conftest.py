"""Shared fixtures: the FMUs and SSP archives are built once per test session by `quadfmi build`.

The session runs with a temporary folder of its own (``TMPDIR``, inherited by subprocesses) that
must be empty at the end: whoever extracts an FMU or stages a file there must remove it.
"""

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from quadfmi.build import build
from quadfmi.paths import PROJECT_DIR

BUILD_DIR = PROJECT_DIR / "build"


def pytest_configure(config):
    """Point every temporary file of the session (and of its subprocesses) at a fresh folder."""
    config.quadfmi_tmp = Path(tempfile.mkdtemp(prefix="quadfmi-test-session-"))
    config.quadfmi_tmp_before = (os.environ.get("TMPDIR"), tempfile.tempdir)
    os.environ["TMPDIR"] = str(config.quadfmi_tmp)
    tempfile.tempdir = str(config.quadfmi_tmp)


def pytest_sessionfinish(session, exitstatus):
    """Fail the session when it left anything in its temporary folder but pytest's own ``tmp_path``
    folders (``pytest-of-<user>``, removed with it)."""
    config = session.config
    environ_tmpdir, tempfile.tempdir = config.quadfmi_tmp_before
    if environ_tmpdir is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = environ_tmpdir
    left = sorted(p.name for p in config.quadfmi_tmp.iterdir() if not p.name.startswith("pytest-of-"))
    shutil.rmtree(config.quadfmi_tmp, ignore_errors=True)
    if left:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        print(f"\nthe test session left {len(left)} entries in its temporary folder: {', '.join(left[:10])}")


@pytest.fixture(scope="session")
def artefacts() -> dict[str, Path]:
    """Built FMUs and SSP archives, by file name (``QuadPlant.fmu``, ``arrowhead.ssp``, ...)."""
    return build(BUILD_DIR)


@pytest.fixture(scope="session")
def plant_fmu(artefacts) -> Path:
    return artefacts["QuadPlant.fmu"]


@pytest.fixture(scope="session")
def plant_fmu_only() -> Path:
    """``QuadPlant.fmu`` built by its own builder alone (does not need the other FMUs)."""
    from quadfmi.fmu.plant import build_plant_fmu

    return build_plant_fmu(BUILD_DIR / "fmus")


@pytest.fixture(scope="session")
def controller_fmus() -> dict[str, Path]:
    """The three controller FMUs (the default, native variant) built by their own builder alone,
    by file name."""
    from quadfmi.fmu.controllers import build_controller_fmus

    return {p.name: p for p in build_controller_fmus(BUILD_DIR / "fmus")}


@pytest.fixture(scope="session")
def python_artefacts() -> dict[str, Path]:
    """``quadfmi build --controllers python --out build/python``: the FMUs with the pythonfmu
    controllers and the SSP archives made of them, by file name."""
    return build(BUILD_DIR / "python", controllers="python")


@pytest.fixture(scope="session")
def python_controller_fmus(python_artefacts) -> dict[str, Path]:
    """The pythonfmu controller FMUs, by file name."""
    from quadfmi.fmu.controllers import controller_models

    return {f"{model}.fmu": python_artefacts[f"{model}.fmu"] for model in controller_models()}


@pytest.fixture(scope="session")
def arrowhead(artefacts) -> Path:
    """The paper's arrowhead system (section V), ``build/ssp/arrowhead.ssp``."""
    return artefacts["arrowhead.ssp"]
