"""Building every FMU, rebuilding only what changed: the plant, the controllers and the radio,
FMI 2.0 and 3.0.

Both FMI versions are built in one build, in separate folders under the same model names: each
native binary exports the FMI 2.0 and 3.0 entry points (``fmu_src/fmi2_layer.cpp``,
``fmu_src/fmi3_layer.cpp``), so the FMI 3.0 FMUs cost no second compile, only their packing.
pythonfmu writes FMI 2.0 only: with ``controllers="python"`` there are no FMI 3.0 FMUs (the
plant and the radio are native either way).
The SSP archives over them are packed by :func:`quadfmi.build.build` (``quadfmi build``).

Every native FMU carries a binary per platform (``platforms``): linux64 compiled natively, win64
cross-compiled with mingw-w64 (``fmu_src/mingw-w64-x86_64.cmake``) in ``build/cmake/<name>-win64``
when ``x86_64-w64-mingw32-g++`` is installed.

An artefact is rebuilt when the SHA-256 over its input files (paths and contents) and its build
settings differs from the one recorded when it was last built, or when the artefact itself is
missing (:mod:`quadfmi.fmu.build_cache`).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["build_fmus"]


def build_fmus(out_dir: Path | str, force: bool = False, verbose: bool = False,
               controllers: str | None = None, platforms=None) -> dict[str, list[Path]]:
    """Build all FMUs into ``out_dir/fmus`` (FMI 2.0) and ``out_dir/fmi3/fmus`` (FMI 3.0, native
    controllers only).

    Parameters
    ----------
    out_dir : path
        Output folder.
    force : bool
        Rebuild even when the recorded input digests match.
    verbose : bool
        Print the build commands and their output (each FMU built is one line on stderr with
        its time either way, nothing for those up to date).
    controllers : {"native", "python"}, optional
        The controller FMUs' variant (default: native, see :mod:`quadfmi.fmu.controllers`).
    platforms : str or sequence of str, optional
        The binaries the native FMUs carry, e.g. ``"linux64,win64"`` (default: every platform
        whose compiler is installed; one line on stderr names those left out), see
        :func:`quadfmi.fmu.native_build.resolve_platforms`.

    Returns
    -------
    dict
        The folder under ``out_dir`` holding ``fmus/`` (``""``, and ``"fmi3"`` for FMI 3.0) ->
        the FMUs built there.
    """
    from quadfmi.fmu.controllers import DEFAULT_VARIANT, build_controller_fmus, build_native_controller_fmus
    from quadfmi.fmu.native_build import concurrently, resolve_platforms
    from quadfmi.fmu.plant import build_plant_fmu
    from quadfmi.fmu.radio import build_radio_fmu

    platforms = resolve_platforms(platforms)        # before any folder is made: a refusal leaves none
    variant = controllers or DEFAULT_VARIANT
    # what the builds import, imported here before their threads start: two threads importing
    # NumPy at once can find it half initialised (an ImportError of a "circular import"; every
    # other ``quadfmi build`` of a fresh process failed so, nothing having imported NumPy before)
    import fmpy  # noqa: F401  (and NumPy)
    if variant == "native":
        import casadi  # noqa: F401
    out = Path(out_dir)
    fmu_dir = out / "fmus"
    fmu_dir.mkdir(parents=True, exist_ok=True)
    common = {"force": force, "verbose": verbose, "platforms": platforms}
    # the models at once (each in its own CMake folder, under its own lock), FMI 2.0 first: the
    # FMI 3.0 FMUs reuse its compiles
    fmi2 = concurrently([
        lambda: [build_plant_fmu(fmu_dir, **common)],
        lambda: build_controller_fmus(fmu_dir, variant=variant, **common),
        lambda: [build_radio_fmu(fmu_dir, **common)]])
    built = {"": [fmu for fmus in fmi2 for fmu in fmus]}
    if variant == "native":
        fmi3_dir = out / "fmi3" / "fmus"
        fmi3 = concurrently([
            lambda: [build_plant_fmu(fmi3_dir, fmi_version=3, work_dir=out, **common)],
            lambda: build_native_controller_fmus(fmi3_dir, fmi_version=3, work_dir=out, **common),
            lambda: [build_radio_fmu(fmi3_dir, fmi_version=3, work_dir=out, **common)]])
        built["fmi3"] = [fmu for fmus in fmi3 for fmu in fmus]
    return built
