"""Build the three controller FMUs with pythonfmu (FMI 2.0 Co-Simulation).

``FormationReference.fmu``, ``TrackingController.fmu``, ``CollisionSupervisor.fmu`` from the
adapter classes in ``quadfmi/fmus/``.  Each FMU's ``resources/`` holds the adapter script, a copy
of ``quadfmi/laws`` under the top-level name ``quadfmi_laws`` and ``quadfmi/fmus/_base.py`` as
``quadfmi_fmubase.py``, so the FMU needs only a Python standard library (plus the pythonfmu
runtime pythonfmu itself bundles).  An FMU is rebuilt only when one of these sources, this file
or the pythonfmu version changed (:func:`quadfmi.build.inputs_digest`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from quadfmi.build_cache import PACKAGE_DIR, inputs_digest, is_up_to_date, record_build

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

SHIM_SOURCE = FMUS_DIR / "fmi2_status_shim.c"
#: name of pythonfmu's own library inside a shimmed FMU's binaries/linux64
INNER_LIBRARY = "pythonfmu-export.so"


def _fmi_headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def compile_status_shim(out_dir: Path) -> Path | None:
    """Compile ``fmi2_status_shim.c`` (linux64); None when no C compiler is available.

    The shim turns pythonfmu's fmi2Fatal for rejected parameters into fmi2Error (see the C file).
    """
    if not sys.platform.startswith("linux"):
        return None
    cc = shutil.which(sysconfig.get_config_var("CC").split()[0] if sysconfig.get_config_var("CC") else "cc") \
        or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    out = Path(out_dir) / "shim.so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", f"-I{_fmi_headers()}",
           f'-DPYTHONFMU_LIBRARY="{INNER_LIBRARY}"', "-o", str(out), str(SHIM_SOURCE), "-ldl"]
    subprocess.run(cmd, check=True, capture_output=True)
    return out


def _install_shim(fmu: Path, shim: Path) -> None:
    """Put the shim in front of pythonfmu's linux64 library inside ``fmu`` (rewrites the zip)."""
    with zipfile.ZipFile(fmu) as z:
        items = [(info, z.read(info.filename)) for info in z.infolist()]
        model_id = None
        for info, _ in items:
            parts = info.filename.split("/")
            if parts[:2] == ["binaries", "linux64"] and parts[-1].endswith(".so"):
                model_id = parts[-1][:-3]
    if model_id is None:
        return
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in items:
            if info.filename == f"binaries/linux64/{model_id}.so":
                z.writestr(f"binaries/linux64/{INNER_LIBRARY}", data)
                z.write(shim, f"binaries/linux64/{model_id}.so")
            else:
                z.writestr(info, data)
    tmp.replace(fmu)


def _law_files() -> list[Path]:
    return sorted(LAWS_DIR.glob("*.py"))


def _inputs(script: Path) -> list[Path]:
    return [script, FMUS_DIR / "_base.py", SHIM_SOURCE, Path(__file__).resolve()] + _law_files()


def _settings() -> str:
    import pythonfmu
    return f"pythonfmu={pythonfmu.__version__};python={sys.version_info[:2]};options={sorted(_OPTIONS.items())}"


def _forget_modules(names) -> None:
    """Drop cached modules so pythonfmu imports the freshly staged copies."""
    for mod in list(sys.modules):
        if mod.split(".")[0] in names:
            del sys.modules[mod]


def build_pythonfmu(script: Path, target: Path, extra_files=(), options=None, shim: Path | None = None) -> Path:
    """Build one pythonfmu FMU from ``script`` into ``target``, bundling the laws package.

    With ``shim`` (from :func:`compile_status_shim`) the linux64 binary is the status shim in front
    of pythonfmu's library.
    """
    from pythonfmu import FmuBuilder

    script = Path(script)
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    # written next to the target and renamed over it at the end: a process reading the FMU while
    # another rebuilds it sees either the old or the new archive, never a partial one
    partial = target.with_name(f".{target.stem}.{os.getpid()}.partial.fmu")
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
            built = FmuBuilder.build_FMU(staged_script, dest=partial, project_files=project_files,
                                         **(options or _OPTIONS))
        finally:
            while str(stage) in sys.path:
                sys.path.remove(str(stage))
            _forget_modules(_BUNDLE_MODULES + (script.stem,))
    try:
        if shim is not None:
            _install_shim(Path(built), shim)
        os.replace(built, target)
    finally:
        if partial.exists():
            partial.unlink()
    return target


def build_controller_fmus(fmu_dir: Path | str, force: bool = False, verbose: bool = False) -> list[Path]:
    """Build the reference, tracking-controller and supervisor FMUs into ``fmu_dir``.

    Returns the paths of the three FMUs (rebuilt only when their sources changed, or ``force``).
    """
    fmu_dir = Path(fmu_dir)
    fmu_dir.mkdir(parents=True, exist_ok=True)
    out = []
    with tempfile.TemporaryDirectory(prefix="quadfmi_shim_") as tmp:
        shim = None
        shim_done = False
        for name, script in CONTROLLER_FMUS.items():
            target = fmu_dir / name
            digest = inputs_digest(_inputs(script), _settings())
            if force or not is_up_to_date(target, digest):
                if not shim_done:
                    shim = compile_status_shim(Path(tmp))
                    shim_done = True
                    if shim is None:
                        print("warning: no C compiler: controller FMUs report bad parameters "
                              "as fmi2Fatal (pythonfmu's status) instead of fmi2Error", file=sys.stderr)
                if verbose:
                    print(f"building {target}")
                build_pythonfmu(script, target, shim=shim)
                record_build(target, digest)
            elif verbose:
                print(f"{target} is up to date")
            out.append(target)
    return out


class FMUInstance:
    """A small convenience wrapper over fmpy's ``FMU2Slave`` (used by the tests and the benchmark).

    ``FMUInstance(path, name, real=..., integer=..., boolean=...)`` instantiates, sets up the
    experiment at ``start_time``, applies the parameters in initialization mode and, unless
    ``initialize=False``, leaves initialization mode.  ``messages`` collects the FMU's log
    messages as ``(status, category, text)``.
    """

    def __init__(self, path, name="instance", real=None, integer=None, boolean=None,
                 start_time=0.0, initialize=True, logging_on=False, unzip_dir=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, calloc, free

        self.path = Path(path)
        self.md = read_model_description(self.path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, category.decode() if category else "",
                                  message.decode(errors="replace") if message else ""))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb
        self._own_unzip_dir = unzip_dir is None  # extracted here: removed by free()
        self.unzip_dir = unzip_dir or extract(self.path)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(real=real, integer=integer, boolean=boolean)
        if initialize:
            self.fmu.exitInitializationMode()

    def set(self, real=None, integer=None, boolean=None):
        if real:
            self.fmu.setReal([self.vr[k] for k in real], [float(v) for v in real.values()])
        if integer:
            self.fmu.setInteger([self.vr[k] for k in integer], [int(v) for v in integer.values()])
        if boolean:
            self.fmu.setBoolean([self.vr[k] for k in boolean], [bool(v) for v in boolean.values()])

    def get(self, names):
        return self.fmu.getReal([self.vr[k] for k in names])

    def names(self, causality, type_="Real"):
        return [v.name for v in self.md.modelVariables if v.causality == causality and v.type == type_]

    def free(self):
        """fmi2Terminate, then :meth:`release`."""
        try:
            self.fmu.terminate()
        finally:
            self.release()

    def release(self):
        """fmi2FreeInstance without fmi2Terminate (all FMI 2.0 allows after an fmi2Error), and
        remove the unzipped copy this instance extracted."""
        self.fmu.freeInstance()
        if self._own_unzip_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
