"""`quadfmi build`: build every FMU and SSP archive, rebuilding only what changed.

Layout of the output folder (``build`` by default)::

    build/fmus/QuadPlant.fmu, FormationReference.fmu, TrackingController.fmu,
               CollisionSupervisor.fmu
    build/ssp/arrowhead.ssp, ...
    build/.stamps/       content hashes of the inputs of each artefact

An artefact is rebuilt when the SHA-256 over its input files (paths and
contents) and its build settings differs from the one recorded when it was
last built, or when the artefact itself is missing.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterable

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
DEFAULT_OUT = Path("build")


def inputs_digest(inputs: Iterable[Path], settings: str = "") -> str:
    """SHA-256 over the given files (sorted by path, contents included) and a settings string."""
    digest = hashlib.sha256(settings.encode())
    for path in sorted(Path(p).resolve() for p in inputs):
        digest.update(str(path).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stamp_path(target: Path) -> Path:
    target = Path(target)
    return target.parent.parent / ".stamps" / (target.name + ".sha256")


def is_up_to_date(target: Path, digest: str) -> bool:
    """True when ``target`` exists and was built from inputs with this digest."""
    stamp = _stamp_path(target)
    return Path(target).exists() and stamp.exists() and stamp.read_text() == digest


def record_build(target: Path, digest: str) -> None:
    """Remember that ``target`` now corresponds to inputs with this digest."""
    stamp = _stamp_path(target)
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(digest)


def build(out_dir: Path | str = DEFAULT_OUT, force: bool = False, verbose: bool = False,
          controllers: str | None = None) -> dict[str, Path]:
    """Build all FMUs into ``out_dir/fmus`` and all SSP archives into ``out_dir/ssp``.

    Parameters
    ----------
    out_dir : path
        Output folder (default ``build``).
    force : bool
        Rebuild even when the recorded input digests match.
    verbose : bool
        Print what is rebuilt.
    controllers : {"native", "python"}, optional
        The controller FMUs' variant (default: native, see :mod:`quadfmi.controller_fmus`).

    Returns
    -------
    dict
        Artefact file name -> path, e.g. ``{"QuadPlant.fmu": Path(...), "arrowhead.ssp": ...}``.
    """
    from quadfmi.plant_fmu import build_plant_fmu
    from quadfmi.controller_fmus import DEFAULT_VARIANT, build_controller_fmus
    from quadfmi.ssp import build_ssp_archives

    out = Path(out_dir)
    fmu_dir = out / "fmus"
    fmu_dir.mkdir(parents=True, exist_ok=True)
    artefacts = [build_plant_fmu(fmu_dir, force=force, verbose=verbose)]
    artefacts += build_controller_fmus(fmu_dir, force=force, verbose=verbose,
                                       variant=controllers or DEFAULT_VARIANT)
    artefacts += build_ssp_archives(out / "ssp", fmu_dir, force=force, verbose=verbose)
    return {path.name: path for path in artefacts}
