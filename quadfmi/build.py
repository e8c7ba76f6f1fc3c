"""`quadfmi build`: build every FMU and SSP archive, rebuilding only what changed.

Layout of the output folder (``build`` by default)::

    build/fmus/QuadPlant.fmu, FormationReference.fmu, TrackingController.fmu,
               CollisionSupervisor.fmu, Radio.fmu
    build/ssp/arrowhead.ssp, ...
    build/.stamps/       content hashes of the inputs of each artefact
    build/fmi3/fmus/     the same five FMUs as FMI 3.0 (native controllers only)
    build/fmi3/ssp/      the same SSP archives over the FMI 3.0 FMUs

The FMUs come from :func:`quadfmi.fmu.build.build_fmus`, the archives from
:func:`quadfmi.ssp.writer.build_ssp_archives` (the committed ``ssp/`` sources over those FMUs).

:func:`project_artefacts` is what the commands use: the checkout's ``build/`` (built on first
use), or, installed from a wheel, the prebuilt artefacts :func:`bundle` put into it, copied
once into the user cache folder (:func:`quadfmi.paths.build_dir`); :func:`resolve_ssp` the archive
a command's argument names (a committed system, an archive, or a source folder packed over the
built FMUs).
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import shutil
from pathlib import Path

from quadfmi.errors import SSPError
from quadfmi.fmu.build import build_fmus
from quadfmi.fmu.build_cache import FileDigests, inputs_digest
from quadfmi.fmu.native_build import PLATFORMS
from quadfmi.paths import CHECKOUT_DIR, MANIFEST, PREBUILT_DIR, build_dir, prebuilt_manifest
from quadfmi.ssp.writer import SOURCE_DIR, SSD_NAME, build_ssp_archives, pack_ssp

__all__ = ["build", "bundle", "project_artefacts"]


def build(out_dir: Path | str | None = None, force: bool = False, verbose: bool = False,
          controllers: str | None = None, platforms=None) -> dict[str, Path]:
    """Build all FMUs into ``out_dir/fmus`` and all SSP archives into ``out_dir/ssp``.

    Parameters
    ----------
    out_dir : path
        Output folder (default :func:`quadfmi.paths.build_dir`: ``$QUADFMI_BUILD_DIR``, else the
        checkout's ``build/``, else the user cache folder).
    force, verbose, controllers, platforms
        As :func:`quadfmi.fmu.build.build_fmus` (rebuild everything, print the build commands,
        the controllers' variant, the binaries' platforms); the archives are rebuilt when their
        FMUs or sources changed. Each FMU and archive built is one line on stderr with its time;
        nothing is printed for those up to date.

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
        archives = build_ssp_archives(out / folder / "ssp", out / folder / "fmus", force=force)
        built.update((f"{folder}/{path.name}" if folder else path.name, path) for path in fmus + archives)
    return built


def project_artefacts() -> dict[str, Path]:
    """The project's FMUs and archives by name, as :func:`build` returns them: built (only what
    changed) into the checkout's ``build/``, or, installed from a wheel, the wheel's prebuilt
    ones, copied once into the user cache folder (no compiler needed)."""
    folder = build_dir()
    if CHECKOUT_DIR is not None:
        return build(folder)
    if not (folder / MANIFEST).is_file():
        # staged beside and renamed: a reader sees every file or none; of two first runs one wins
        staging = folder.with_name(f".{folder.name}.partial-{os.getpid()}")
        shutil.rmtree(staging, ignore_errors=True)
        shutil.copytree(PREBUILT_DIR, staging)
        try:
            staging.rename(folder)
        except OSError:
            shutil.rmtree(staging)
    return {name: folder / path for name, path in prebuilt_manifest()["artefacts"].items()}


def bundle(out_dir: Path | str, bundle_dir: Path | str) -> Path:
    """Build every FMU and archive for every platform into ``out_dir`` (only what changed) and
    the step-loop library, and copy them with ``manifest.json`` into ``bundle_dir/build``: the
    prebuilt part of a wheel (``setup.py`` calls this when the wheel is built)."""
    from quadfmi.master.steploop import LIBRARY_NAME, build_library

    out = Path(out_dir).resolve()
    target = Path(bundle_dir) / "build"
    shutil.rmtree(target, ignore_errors=True)
    artefacts = {name: path.relative_to(out).as_posix() for name, path in build(out, platforms=tuple(PLATFORMS)).items()}
    sources = {relative: out / relative for relative in artefacts.values()}
    sources[LIBRARY_NAME] = build_library(out / "cmake" / "steploop")
    for relative, source in sources.items():
        (target / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target / relative)
    digests = {relative: hashlib.sha256((target / relative).read_bytes()).hexdigest() for relative in sorted(sources)}
    (target / MANIFEST).write_text(json.dumps({"artefacts": artefacts, "sha256": digests}, indent=1) + "\n")
    return target


def resolve_ssp(path: Path | str) -> Path:
    """An ``.ssp`` archive for ``path``: the archive itself, or a source folder packed with the built FMUs.

    A folder of the project's ``ssp/``, or the bare name of one (``arrowhead``) when no file or
    folder of that name is here, is the archive ``quadfmi build`` packs, ``<build>/ssp/<name>.ssp``
    (``<build>``: :func:`quadfmi.paths.build_dir`, the checkout's ``build/`` or, installed from a
    wheel, the user cache folder). Any other source folder is packed into
    ``<build>/ssp-sources/<name>-<where>-<what>.ssp``, keyed
    by the SHA-256 of its path (``where``) and of its contents and the built FMUs (``what``):
    never onto the project's archive of the same name, and never reused once a file of it
    changed. The digest of each file is kept beside, in ``.<name>-<where>.digests.json``
    (:class:`~quadfmi.fmu.build_cache.FileDigests`): only the files whose size or modification
    time changed are read again. Only the newest archive of each source folder is kept: packing
    one removes the folder's earlier ones.
    """
    path = Path(path)
    if not path.exists() and path.name == str(path) and (SOURCE_DIR / path.name / SSD_NAME).is_file():
        return project_artefacts()[f"{path.name}.ssp"]
    if path.is_dir():
        if not (path / SSD_NAME).exists():
            raise SSPError(f"{path}: a folder but not an SSP source (no {SSD_NAME})")
        folder = build_dir()
        artefacts = project_artefacts()
        if path.resolve() == (SOURCE_DIR / path.name).resolve():
            return artefacts[f"{path.name}.ssp"]
        where = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:8]
        known = FileDigests(folder / "ssp-sources" / f".{path.name}-{where}.digests.json")
        what = inputs_digest([p for p in path.rglob("*") if p.is_file()] + sorted((folder / "fmus").glob("*.fmu")),
                             known=known)
        archive = folder / "ssp-sources" / f"{path.name}-{where}-{what[:16]}.ssp"
        if not archive.exists():
            pack_ssp(path, folder / "fmus", archive)
            for older in archive.parent.glob(f"{glob.escape(path.name)}-{where}-*.ssp"):
                if older != archive:
                    older.unlink(missing_ok=True)
        known.save()
        return archive
    if not path.exists():
        raise SSPError(f"{path}: no such file or folder")
    return path
