"""Where the package, the project's sources and its built FMUs are, and where builds go (the
bottom of the import layers).

In a source checkout (the package's parent holds ``pyproject.toml`` and ``fmu_src/``),
:data:`PROJECT_DIR` is the checkout and the FMUs and SSP archives are built into its ``build/``.
Installed from a wheel, :data:`PROJECT_DIR` is the package's ``bundle/`` folder, which holds
what the wheel carries: ``fmu_src/``, the committed SSP sources ``ssp/`` and, prebuilt,
``build/`` (the FMUs, the archives, the step-loop library and ``manifest.json``); the FMUs and
archives are then used from a user cache folder. ``$QUADFMI_BUILD_DIR`` moves either
(:func:`build_dir`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from quadfmi.errors import UserError

PACKAGE_DIR = Path(__file__).resolve().parent
#: what a wheel carries beside the modules (made by ``quadfmi.build.bundle`` when the wheel is built)
BUNDLE_DIR = PACKAGE_DIR / "bundle"
#: the wheel's prebuilt FMUs, archives and step-loop library
PREBUILT_DIR = BUNDLE_DIR / "build"
#: in :data:`PREBUILT_DIR`: the artefacts by name (as ``quadfmi.build.build`` returns them) and their SHA-256
MANIFEST = "manifest.json"
#: the environment variable that moves every default build (FMUs, archives, the step loop)
BUILD_DIR_VARIABLE = "QUADFMI_BUILD_DIR"


def is_checkout(folder: Path) -> bool:
    """True when ``folder`` is a source checkout of the project (or an unpacked sdist)."""
    return (folder / "pyproject.toml").is_file() and (folder / "fmu_src" / "CMakeLists.txt").is_file()


#: the source checkout the package is imported from, or None (installed from a wheel)
CHECKOUT_DIR = PACKAGE_DIR.parent if is_checkout(PACKAGE_DIR.parent) else None
#: where ``fmu_src/`` and ``ssp/`` are: the checkout, or the wheel's bundle
PROJECT_DIR = CHECKOUT_DIR or BUNDLE_DIR


def build_dir() -> Path:
    """The folder that ``quadfmi build`` and every command that needs the FMUs use by default:
    ``$QUADFMI_BUILD_DIR`` when it is set, else the checkout's ``build/``, else (installed from a
    wheel) ``build-<digest>`` in the user cache folder (platformdirs), ``<digest>`` that of the
    wheel's manifest, so that another wheel never reuses this one's files."""
    if os.environ.get(BUILD_DIR_VARIABLE):
        return Path(os.environ[BUILD_DIR_VARIABLE]).resolve()
    if CHECKOUT_DIR is not None:
        return CHECKOUT_DIR / "build"
    import hashlib

    from platformdirs import user_cache_path

    if not (PREBUILT_DIR / MANIFEST).is_file():
        raise UserError(f"quadfmi is installed without its prebuilt FMUs ({PREBUILT_DIR / MANIFEST} missing): "
                        "install the wheel `python -m build` makes, or work in a source checkout")
    digest = hashlib.sha256((PREBUILT_DIR / MANIFEST).read_bytes()).hexdigest()[:16]
    return user_cache_path("quadfmi", appauthor=False) / f"build-{digest}"


def prebuilt_manifest() -> dict:
    """The wheel's ``manifest.json``: ``{"artefacts": {name: path relative to the build folder},
    "sha256": {path: digest}}``."""
    return json.loads((PREBUILT_DIR / MANIFEST).read_text())
