"""`quadfmi build`: build every FMU and SSP archive, rebuilding only what changed.

Layout of the output folder (``build`` by default)::

    build/fmus/QuadPlant.fmu, FormationReference.fmu, TrackingController.fmu,
               CollisionSupervisor.fmu
    build/ssp/arrowhead.ssp, ...
    build/.stamps/       content hashes of the inputs of each artefact
    build/fmi3/fmus/     the same four FMUs as FMI 3.0 (native controllers only)
    build/fmi3/ssp/      the same SSP archives over the FMI 3.0 FMUs

The FMUs come from :func:`quadfmi.fmu.build.build_fmus`, the archives from
:func:`quadfmi.ssp.writer.build_ssp_archives` (the committed ``ssp/`` sources over those FMUs).
"""

from __future__ import annotations

from pathlib import Path

from quadfmi.fmu.build import build_fmus
from quadfmi.paths import build_dir
from quadfmi.ssp.writer import build_ssp_archives

__all__ = ["build"]


def build(out_dir: Path | str | None = None, force: bool = False, verbose: bool = False,
          controllers: str | None = None, platforms=None) -> dict[str, Path]:
    """Build all FMUs into ``out_dir/fmus`` and all SSP archives into ``out_dir/ssp``.

    Parameters
    ----------
    out_dir : path
        Output folder (default :func:`quadfmi.paths.build_dir`: ``$QUADFMI_BUILD_DIR``, else the
        checkout's ``build/``).
    force, verbose, controllers, platforms
        As :func:`quadfmi.fmu.build.build_fmus` (rebuild everything, say what is rebuilt, the
        controllers' variant, the binaries' platforms); the archives are rebuilt when their FMUs or sources changed.

    Returns
    -------
    dict
        Artefact file name -> path, e.g. ``{"QuadPlant.fmu": Path(...), "arrowhead.ssp": ...}``;
        the FMI 3.0 ones as ``"fmi3/QuadPlant.fmu"``, ``"fmi3/arrowhead.ssp"``, ...
    """
    out = Path(out_dir) if out_dir is not None else build_dir()
    built = {}
    for folder, fmus in build_fmus(out, force=force, verbose=verbose, controllers=controllers,
                                     platforms=platforms).items():
        archives = build_ssp_archives(out / folder / "ssp", out / folder / "fmus", force=force, verbose=verbose)
        built.update((f"{folder}/{path.name}" if folder else path.name, path) for path in fmus + archives)
    return built
