"""The wheel carries the project's FMUs prebuilt: building it (``python -m build``) runs the
project's own build (``quadfmi.build.bundle``: every FMU and SSP archive for linux64 and win64,
and the compiled step loop) and puts them, with ``fmu_src/`` and the committed SSP sources
``ssp/``, into the package's ``bundle/`` folder. An editable install (``pip install -e .``)
bundles nothing: a checkout builds into its own ``build/`` on first use.

The wheel's FMUs are built in ``$QUADFMI_BUILD_DIR``, default ``build/`` (only what changed is
rebuilt).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithFMUs(build_py):
    """``build_py``, then the bundle: the FMU and SSP sources and the prebuilt artefacts."""

    def run(self):
        super().run()
        if self.editable_mode:
            return
        bundle = Path(self.build_lib).resolve() / "quadfmi" / "bundle"
        shutil.rmtree(bundle, ignore_errors=True)
        for name in ("fmu_src", "ssp"):
            shutil.copytree(ROOT / name, bundle / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        out = Path(os.environ.get("QUADFMI_BUILD_DIR") or ROOT / "build").resolve()
        # the sources' own package (not an installed quadfmi), in the interpreter that builds the wheel
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
        subprocess.run([sys.executable, "-c", "import sys; from quadfmi.build import bundle; bundle(sys.argv[1], sys.argv[2])",
                        str(out), str(bundle)], cwd=ROOT, env=env, check=True)


class WithBinaries(Distribution):
    """The package holds binaries (the step loop, the FMUs): a platform wheel, its files at the
    root of the platform's library folder."""

    def has_ext_modules(self):
        return True


class PlatformWheel(bdist_wheel):
    """Tagged for this platform (the step loop is a linux x86_64 library) and any Python 3: the
    library is loaded with ctypes and uses no Python ABI."""

    def get_tag(self):
        return ("py3", "none", super().get_tag()[2])


setup(distclass=WithBinaries, cmdclass={"build_py": BuildPyWithFMUs, "bdist_wheel": PlatformWheel})
