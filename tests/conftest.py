"""Shared fixtures: the FMUs and SSP archives are built once per test session by `quadfmi build`."""

from pathlib import Path

import pytest

from quadfmi.build import PROJECT_DIR, build

BUILD_DIR = PROJECT_DIR / "build"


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
    from quadfmi.plant_fmu import build_plant_fmu

    return build_plant_fmu(BUILD_DIR / "fmus")


@pytest.fixture(scope="session")
def controller_fmus() -> dict[str, Path]:
    """The three controller FMUs (the default, native variant) built by their own builder alone,
    by file name."""
    from quadfmi.controller_fmus import build_controller_fmus

    return {p.name: p for p in build_controller_fmus(BUILD_DIR / "fmus")}


@pytest.fixture(scope="session")
def python_artefacts() -> dict[str, Path]:
    """``quadfmi build --controllers python --out build/python``: the FMUs with the pythonfmu
    controllers and the SSP archives made of them, by file name."""
    return build(BUILD_DIR / "python", controllers="python")


@pytest.fixture(scope="session")
def python_controller_fmus(python_artefacts) -> dict[str, Path]:
    """The three pythonfmu controller FMUs, by file name."""
    from quadfmi.controller_fmus import CONTROLLER_FMUS

    return {name: python_artefacts[name] for name in CONTROLLER_FMUS}
