"""Build the three controller FMUs with pythonfmu (FMI 2.0 Co-Simulation).

``FormationReference.fmu``, ``TrackingController.fmu``, ``CollisionSupervisor.fmu`` from the
adapter classes in ``quadfmi/fmus/``.  Each FMU's ``resources/`` holds the adapter script, a copy
of ``quadfmi/laws`` under the top-level name ``quadfmi_laws`` and ``quadfmi/fmus/_base.py`` as
``quadfmi_fmubase.py``, so the FMU needs only a Python standard library (plus the pythonfmu
runtime pythonfmu itself bundles).  An FMU is rebuilt only when one of these sources, this file
or the pythonfmu version changed (:func:`quadfmi.build.inputs_digest`).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from quadfmi.build import PACKAGE_DIR, inputs_digest, is_up_to_date, record_build

FMUS_DIR = PACKAGE_DIR / "fmus"
LAWS_DIR = PACKAGE_DIR / "laws"

#: FMU file name -> adapter script in quadfmi/fmus
CONTROLLER_FMUS = {
    "FormationReference.fmu": FMUS_DIR / "formation_reference.py",
    "TrackingController.fmu": FMUS_DIR / "tracking_controller.py",
    "CollisionSupervisor.fmu": FMUS_DIR / "collision_supervisor.py",
}

# pythonfmu model options
_OPTIONS = dict(canHandleVariableCommunicationStepSize=True)

_BUNDLE_MODULES = ("quadfmi_laws", "quadfmi_fmubase")


def _law_files() -> list[Path]:
    return sorted(LAWS_DIR.glob("*.py"))


def _inputs(script: Path) -> list[Path]:
    return [script, FMUS_DIR / "_base.py", Path(__file__).resolve()] + _law_files()


def _settings() -> str:
    import pythonfmu
    return f"pythonfmu={pythonfmu.__version__};python={sys.version_info[:2]};options={sorted(_OPTIONS.items())}"


def _forget_modules(names) -> None:
    """Drop cached modules so pythonfmu imports the freshly staged copies."""
    for mod in list(sys.modules):
        if mod.split(".")[0] in names:
            del sys.modules[mod]


def build_pythonfmu(script: Path, target: Path, extra_files=(), options=None) -> Path:
    """Build one pythonfmu FMU from ``script`` into ``target``, bundling the laws package."""
    from pythonfmu import FmuBuilder

    script = Path(script)
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="quadfmi_fmu_") as tmp:
        stage = Path(tmp)
        staged_script = stage / script.name
        shutil.copy2(script, staged_script)
        shutil.copytree(LAWS_DIR, stage / "quadfmi_laws",
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        shutil.copy2(FMUS_DIR / "_base.py", stage / "quadfmi_fmubase.py")
        project_files = [stage / "quadfmi_laws", stage / "quadfmi_fmubase.py"]
        project_files += [Path(f) for f in extra_files]
        _forget_modules(_BUNDLE_MODULES + (script.stem,))
        sys.path.insert(0, str(stage))
        try:
            built = FmuBuilder.build_FMU(staged_script, dest=target, project_files=project_files,
                                         **(options or _OPTIONS))
        finally:
            while str(stage) in sys.path:
                sys.path.remove(str(stage))
            _forget_modules(_BUNDLE_MODULES + (script.stem,))
    return Path(built)


def build_controller_fmus(fmu_dir: Path | str, force: bool = False, verbose: bool = False) -> list[Path]:
    """Build the reference, tracking-controller and supervisor FMUs into ``fmu_dir``.

    Returns the paths of the three FMUs (rebuilt only when their sources changed, or ``force``).
    """
    fmu_dir = Path(fmu_dir)
    fmu_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for name, script in CONTROLLER_FMUS.items():
        target = fmu_dir / name
        digest = inputs_digest(_inputs(script), _settings())
        if force or not is_up_to_date(target, digest):
            if verbose:
                print(f"building {target}")
            build_pythonfmu(script, target)
            record_build(target, digest)
        elif verbose:
            print(f"{target} is up to date")
        out.append(target)
    return out
