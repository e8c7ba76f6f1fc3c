"""Reproducible builds and builds that say what they do: a second ``quadfmi build --force``, at
another time into another folder (deeper, with a longer name), gives the same bytes for every
FMU and SSP archive as the test run's own build (no link time stamp in the DLLs, no build folder
in a binary), one line per artefact built and none when nothing is
rebuilt; a sweep made over one build resumes over the other.

The second build compiles everything again (every platform installed, as the run's build), in
a fixture (the per-test timeout times test bodies only): the one test module that must.
"""

from __future__ import annotations

import contextlib
import csv
import io
import re
import zipfile
from pathlib import Path

import pytest

from bitwise import first_difference
from quadfmi.cli import main as cli_main
from quadfmi.paths import PROJECT_DIR


def binaries_naming(data: bytes, needles: list[bytes]) -> list[str]:
    """The members of a zip archive (and of the ``.fmu`` archives in it) that hold one of ``needles``."""
    found = []
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        for info in archive.infolist():
            content = archive.read(info)
            if info.filename.endswith(".fmu"):
                found += [f"{info.filename}!{name}" for name in binaries_naming(content, needles)]
            elif any(needle in content for needle in needles):
                found.append(info.filename)
    return found


@pytest.fixture(scope="module")
def two_builds(artefacts, tmp_path_factory):
    """The run's build and a second ``quadfmi build --force`` into another folder, with the
    second's stderr. Returns the two folders, the artefacts' paths inside them and that stderr."""
    first = artefacts["QuadPlant.fmu"].parent.parent
    second = tmp_path_factory.mktemp("reproducible") / "second-build" / "of-the-same-sources"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli_main(["build", "--out", str(second), "--force"]) == 0
    return first, second, sorted(path.relative_to(first).as_posix() for path in artefacts.values()), err.getvalue()


def test_two_builds_into_two_folders_give_the_same_bytes(two_builds):
    first, second, names, _ = two_builds
    assert {"fmus/QuadPlant.fmu", "fmi3/fmus/CollisionSupervisor.fmu", "ssp/arrowhead.ssp", "fmi3/ssp/crossing.ssp"} <= set(names)
    differing = {name: first_difference((first / name).read_bytes(), (second / name).read_bytes()) for name in names}
    assert {name: where for name, where in differing.items() if where} == {}


def test_no_build_folder_in_any_binary(two_builds):
    """Neither build folder, nor the checkout, appears in any member of any FMU or archive (the
    binaries' debug paths, ``__FILE__``, the generated sources' comments)."""
    first, second, names, _ = two_builds
    needles = [str(first).encode(), str(second).encode(), str(PROJECT_DIR).encode()]
    found = {name: binaries_naming((second / name).read_bytes(), needles) for name in names}
    assert {name: members for name, members in found.items() if members} == {}


def test_a_build_says_one_line_per_artefact_built_with_its_time(two_builds):
    """The forced build: one line on stderr per FMU and archive, with its seconds, nothing else."""
    _, second, names, err = two_builds
    lines = err.strip().splitlines()
    built = [re.fullmatch(rf"built {re.escape(str(second))}/(\S+) in \d+\.\d s(?: \(one compile with [\w., ]+\))?",
                          line) for line in lines]
    assert all(built), lines
    assert sorted(match.group(1) for match in built) == names


def test_a_build_with_nothing_to_do_says_nothing(two_builds, capsys):
    _, second, names, _ = two_builds
    assert cli_main(["build", "--out", str(second)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert len(captured.out.splitlines()) == len(names)     # the artefacts listed, on stdout


def test_a_copy_of_the_project_finds_its_build_up_to_date(tmp_path, monkeypatch):
    """The build stamps count the project's files by their path inside it: two copies of the
    project, one before and one after a file outside it in path order (the FMI headers in
    site-packages), give one digest, so a wheel built from a copy compiles nothing again; a
    file renamed or changed gives another."""
    import quadfmi.fmu.build_cache as build_cache

    outside = tmp_path / "m" / "fmi2Functions.h"
    outside.parent.mkdir()
    outside.write_text("header")
    digests = []
    for root in (tmp_path / "a", tmp_path / "z"):
        (root / "fmu_src").mkdir(parents=True)
        (root / "fmu_src" / "quad_model.cpp").write_text("model")
        monkeypatch.setattr(build_cache, "PROJECT_DIR", root)
        digests.append(build_cache.inputs_digest([root / "fmu_src" / "quad_model.cpp", outside], "settings"))
    assert digests[0] == digests[1]
    (root / "fmu_src" / "quad_model.cpp").rename(root / "fmu_src" / "plant_model.cpp")
    assert build_cache.inputs_digest([root / "fmu_src" / "plant_model.cpp", outside], "settings") != digests[0]
    (root / "fmu_src" / "plant_model.cpp").write_text("model!")
    assert build_cache.inputs_digest([root / "fmu_src" / "plant_model.cpp", outside], "settings") != digests[0]


def test_a_refused_platform_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli_main(["build", "--out", str(out), "--platforms", "win32"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown platform win32" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_over_one_build_resumes_over_the_other(two_builds, tmp_path, capsys):
    """The archive's digest is the sweep's identity (``ssp_sha256``): a sweep of the first
    build's archive, cut to its first row as a kill would leave it, is taken up over the second
    build's archive and runs only the missing point."""
    first, second, _, _ = two_builds
    out = tmp_path / "sweep"

    def sweep(build_folder: Path) -> int:
        return cli_main(["sweep", str(build_folder / "ssp" / "arrowhead.ssp"), "--parameter-set", "example2",
                         "--stop-time", "0.1", "--workers", "1", "--vary", "follower2_supervisor.d_star=1.5,2.0",
                         "--out", str(out)])

    assert sweep(first) == 0
    header, *rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 2
    (out / "sweep.csv").write_text("\n".join([header, rows[0]]) + "\n")
    capsys.readouterr()
    assert sweep(second) == 0, capsys.readouterr().err
    resumed = (out / "sweep.csv").read_text().splitlines()
    assert resumed[:2] == [header, rows[0]] and len(resumed) == 3
    # the point run again gives the same figures (all but its wall time and worker)
    assert next(csv.reader([resumed[2]]))[:-2] == next(csv.reader([rows[1]]))[:-2]
