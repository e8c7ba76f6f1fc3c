"""The plant's build: incremental, and rebuildable from the FMU's own ``sources/``."""

from __future__ import annotations

import shutil
import subprocess
import zipfile

import numpy as np
from fmpy import read_model_description, simulate_fmu

from quadfmi.fmu.native_build import cmake_executable, eigen_prefix, fmi_headers_dir
from quadfmi.fmu.plant import build_plant_fmu


def test_rebuilds_only_when_changed(plant_fmu_only):
    before = plant_fmu_only.stat().st_mtime_ns
    again = build_plant_fmu(plant_fmu_only.parent)
    assert again == plant_fmu_only and again.stat().st_mtime_ns == before


def test_fmu_contents_and_rebuild_from_its_sources(plant_fmu_only, tmp_path):
    with zipfile.ZipFile(plant_fmu_only) as zf:
        names = set(zf.namelist())
        assert {"modelDescription.xml", "binaries/linux64/QuadPlant.so", "sources/CMakeLists.txt",
                "sources/quad_model.cpp", "sources/plant_model.cpp", "sources/fmi2_layer.cpp", "sources/README.txt"} <= names
        assert not any(n.startswith("sources/fmi2") and n.endswith(".h") for n in names)  # headers not copied
        zf.extractall(tmp_path / "fmu")
    cmd = [cmake_executable(), "-S", str(tmp_path / "fmu" / "sources"), "-B", str(tmp_path / "build"),
           "-DCMAKE_BUILD_TYPE=Release", f"-DFMI2_INCLUDE_DIR={fmi_headers_dir()}"]
    if eigen_prefix():
        cmd.append(f"-DCMAKE_PREFIX_PATH={eigen_prefix()}")
    subprocess.run(cmd, check=True, capture_output=True)
    subprocess.run([cmake_executable(), "--build", str(tmp_path / "build")], check=True, capture_output=True)
    # the rebuilt binary replaces the shipped one and behaves identically
    shutil.copy(tmp_path / "build" / "QuadPlant.so", tmp_path / "fmu" / "binaries" / "linux64" / "QuadPlant.so")
    md = read_model_description(str(plant_fmu_only))
    start = dict(z0=-5.0, theta0=0.1, q0=0.2, Ub=9.0, Mx=0.001)
    kwargs = dict(start_values=start, stop_time=1.0, output_interval=0.01, output=["x", "z", "phi", "theta"])
    shipped = simulate_fmu(str(plant_fmu_only), **kwargs)
    rebuilt = simulate_fmu(str(tmp_path / "fmu"), model_description=md, **kwargs)
    for k in ("x", "z", "phi", "theta"):
        np.testing.assert_array_equal(shipped[k], rebuilt[k])
