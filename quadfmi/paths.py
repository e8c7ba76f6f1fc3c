"""Where the package and the project's checkout are, and where builds go (the bottom of the
import layers)."""

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
#: the environment variable that moves every default build (FMUs, archives, the step loop)
BUILD_DIR_VARIABLE = "QUADFMI_BUILD_DIR"


def build_dir() -> Path:
    """The folder that ``quadfmi build`` and every command that needs the FMUs build into by
    default: ``$QUADFMI_BUILD_DIR`` when it is set, else the checkout's ``build/``."""
    return Path(os.environ.get(BUILD_DIR_VARIABLE) or PROJECT_DIR / "build").resolve()
