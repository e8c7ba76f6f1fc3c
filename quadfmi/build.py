"""`quadfmi build`: build every FMU and SSP archive, rebuilding only what changed.

Layout of the output folder (``build`` by default)::

    build/fmus/QuadPlant.fmu, FormationReference.fmu, TrackingController.fmu,
               CollisionSupervisor.fmu
    build/ssp/arrowhead.ssp, ...
    build/.stamps/       content hashes of the inputs of each artefact

An artefact is rebuilt when the SHA-256 over its input files (paths and
contents) and its build settings differs from the one recorded when it was
last built, or when the artefact itself is missing (:mod:`quadfmi.build_cache`).
"""

from __future__ import annotations

from pathlib import Path

# the cache helpers live in quadfmi.build_cache; re-exported for the FMU builders that import them here
from quadfmi.build_cache import PACKAGE_DIR, PROJECT_DIR, inputs_digest, is_up_to_date, record_build

__all__ = ["DEFAULT_OUT", "PACKAGE_DIR", "PROJECT_DIR", "build", "inputs_digest", "is_up_to_date", "record_build"]
DEFAULT_OUT = Path("build")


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
