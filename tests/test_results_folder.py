"""Results folders keep what is not theirs: a run lists its files in the folder's manifest, a rerun
replaces a folder holding only those and refuses (one line, exit 2, nothing touched) one holding
anything else; single files (videos, container FMUs) are replaced only when quadfmi wrote them;
staging left by a killed process is removed by the next write beside it.

Runs are a few steps of the arrowhead through the real FMUs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from PIL import Image

from quadfmi.views.animate import frame_times
from quadfmi.cli import main as cli_main
from quadfmi.output import MANIFEST, read_manifest
from test_cli import one_line_error

SHORT = ("--stop-time", "0.05", "--no-figures", "--no-report")


def cli(capsys, *args):
    code = cli_main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def contents(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.mark.parametrize("foreign", ["my_notes.txt", "flight.mp4", "subfolder"])
def test_a_rerun_replaces_its_own_folder_and_refuses_one_holding_a_foreign_file(capsys, arrowhead, tmp_path, foreign):
    out = tmp_path / "out"
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0
    assert set(read_manifest(out)) == {"results.csv", "summary.json"}
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0        # its own folder: replaced
    if foreign == "subfolder":
        (out / foreign).mkdir()
    else:
        (out / foreign).write_text("the user's own")          # a flight.mp4 quadfmi animate did not write
    before = contents(out) if foreign != "subfolder" else None
    code, _, err = cli(capsys, "run", arrowhead, *SHORT, "--out", out)
    one_line_error(code, err, str(out), foreign, "did not write", "refusing")
    if before is not None:
        assert contents(out) == before                      # the file intact, and every other one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]     # nothing staged left beside it


def test_a_file_put_into_the_folder_during_the_run_is_not_deleted(capsys, arrowhead, tmp_path, monkeypatch):
    """The folder is checked again just before the swap, not only before the run."""
    out = tmp_path / "out"
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0
    from quadfmi.views import report

    def write_report_and_a_note(folder, out_file=None):
        (out / "notes.txt").write_text("written while the run ran")
        return real(folder, out_file)

    real = report.write_report
    monkeypatch.setattr(report, "write_report", write_report_and_a_note)
    code, _, err = cli(capsys, "run", arrowhead, "--stop-time", "0.05", "--no-figures", "--out", out)
    one_line_error(code, err, "notes.txt", "refusing")
    assert (out / "notes.txt").read_text() == "written while the run ran"
    assert "report.html" not in contents(out)               # the earlier folder as it was


def test_a_rerun_redraws_the_animation_quadfmi_animate_added(capsys, arrowhead, tmp_path):
    out, video = tmp_path / "out", tmp_path / "out" / "slow.gif"
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0
    assert cli(capsys, "animate", out, "--out", video, "--fps", "20", "--speed", "0.5", "--dpi", "20")[0] == 0
    assert read_manifest(out)["slow.gif"]["written_by"] == "quadfmi animate"
    with Image.open(video) as gif:
        assert gif.n_frames == len(frame_times(0.0, 0.05, 20, 0.5)) == 3
    code, _, err = cli(capsys, "run", arrowhead, "--stop-time", "0.2", "--no-figures", "--no-report", "--out", out)
    assert code == 0, err
    with Image.open(video) as gif:             # redrawn from the new run, with its own options
        assert gif.n_frames == len(frame_times(0.0, 0.2, 20, 0.5)) == 9 and gif.size == (160, 160)
    assert read_manifest(out)["slow.gif"]["options"] == {"fps": 20.0, "speed": 0.5, "view": "top", "dpi": 20}
    video.write_bytes(video.read_bytes()[:-10])                 # no longer as animate wrote it
    code, _, err = cli(capsys, "run", arrowhead, *SHORT, "--out", out)
    one_line_error(code, err, "slow.gif", "not as it is now")


def test_animate_and_container_replace_only_a_file_quadfmi_wrote(capsys, arrowhead, tmp_path):
    out = tmp_path / "out"
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0
    animate = ("animate", out, "--fps", "5", "--dpi", "20")
    mine = tmp_path / "holiday.mp4"
    mine.write_bytes(b"not quadfmi's")
    code, _, err = cli(capsys, *animate, "--out", mine)
    one_line_error(code, err, str(mine), "did not write")
    assert mine.read_bytes() == b"not quadfmi's"
    assert cli(capsys, *animate)[0] == 0 and cli(capsys, *animate)[0] == 0     # its own video: replaced
    fmu = tmp_path / "my_model.fmu"
    fmu.write_bytes(b"the user's FMU")
    code, _, err = cli(capsys, "container", arrowhead, "--parameter-set", "example2", "--quad", "follower1",
                       "--out", fmu)
    one_line_error(code, err, str(fmu), "did not write")
    assert fmu.read_bytes() == b"the user's FMU"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["holiday.mp4", "my_model.fmu", "out"]


def test_staging_left_by_a_killed_process_is_removed_and_a_live_ones_kept(capsys, arrowhead, tmp_path):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    dead, alive = int(gone.stdout), os.getpid()
    abandoned = tmp_path / f".out.partial-{dead}-k1ll3d"
    abandoned.mkdir()
    (abandoned / "results.csv").write_text("3 GB once")
    in_use, other = tmp_path / f".out.partial-{alive}-busy", tmp_path / f".other.partial-{dead}x"
    in_use.mkdir()
    other.write_text("a name this module does not stage")
    out = tmp_path / "out"
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0
    assert not abandoned.exists() and in_use.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([in_use.name, other.name, "out"])
    staged_video = out / f".flight.mp4.partial-{dead}-0bad.mp4"       # a killed quadfmi animate's
    staged_video.write_bytes(b"half a video")
    assert cli(capsys, "run", arrowhead, *SHORT, "--out", out)[0] == 0       # not refused as foreign
    assert not staged_video.exists()
    assert json.loads((out / MANIFEST).read_text())["files"].keys() == {"results.csv", "summary.json"}
