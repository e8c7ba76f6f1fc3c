"""`quadfmi animate`: what each frame draws (the data, not the pixels), the frame count and
duration against --fps and --speed, and the MP4 and GIF files read back."""

import subprocess
import sys

import imageio_ffmpeg
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from quadfmi.views import flight
from quadfmi.views.animate import animate, animation_frames, frame_times
from quadfmi.cli import main as cli_main
from quadfmi.run import run_formation
from quadfmi.formation.summary import COLLISION_DISTANCE
from quadfmi.output import MANIFEST, read_manifest

#: Example 1's collision (README): followers 1 and 2 closest, 0.039 m, at t = 4.771 s.
COLLISION_TIME = 4.771
STOP = 6.0


@pytest.fixture(scope="module")
def example(artefacts, tmp_path_factory):
    """Examples 1 and 2 for 6 s (past the collision), as results folders (CSV; Example 2 also .npy)."""
    root = tmp_path_factory.mktemp("animate")
    folders = {}
    for name, fmt in (("example1", "csv"), ("example2", "csv"), ("example2", "npy")):
        folders[name, fmt] = root / f"{name}-{fmt}"
        run_formation(artefacts["arrowhead.ssp"], parameter_set=name, stop_time=STOP, out_dir=folders[name, fmt],
                      results_format=fmt, figures=False, report=False)
    return folders


def follower_distance(frames, k):
    p = frames.positions[k]
    return float(np.linalg.norm(p[frames.index("follower1")] - p[frames.index("follower2")]))


@pytest.mark.parametrize("fps, speed", [(10, 1.0), (5, 1.0), (10, 2.0), (4, 0.5)])
def test_frame_count_and_times_follow_fps_and_speed(example, fps, speed):
    frames = animation_frames(example["example1", "csv"], fps=fps, speed=speed)
    # one frame every speed/fps simulated seconds: a video of STOP/speed seconds
    assert len(frames.time) == int(round(STOP * fps / speed)) + 1
    asked = frame_times(0.0, STOP, fps, speed)
    assert np.diff(asked) == pytest.approx(speed / fps, abs=1e-9)
    # each frame draws the recorded row nearest to its time (rows every 0.01 s)
    assert np.abs(frames.time - asked).max() <= 0.005 + 1e-9
    # the last frame is shown at STOP / speed seconds of video, for 1 / fps
    assert len(frames.time) / fps == pytest.approx(STOP / speed + 1.0 / fps)


def test_the_collision_frame_draws_the_followers_within_the_collision_distance(example):
    frames = animation_frames(example["example1", "csv"], fps=10, speed=1.0)
    k = int(np.argmin(np.abs(frames.time - COLLISION_TIME)))
    assert frames.time[k] == pytest.approx(4.8)
    assert follower_distance(frames, k) < COLLISION_DISTANCE
    # and only there: two seconds before, the markers are metres apart
    assert follower_distance(frames, int(np.argmin(np.abs(frames.time - 2.8)))) > 1.0
    # with the supervisor (Example 2) the same frame keeps them apart
    supervised = animation_frames(example["example2", "csv"], fps=10, speed=1.0)
    assert follower_distance(supervised, k) > 3 * COLLISION_DISTANCE


def test_frames_are_the_recorded_rows_and_the_evading_flags_the_summary(example):
    folder = example["example2", "csv"]
    frames = animation_frames(folder, fps=10, speed=1.0)
    rows = pd.read_csv(folder / "results.csv")
    for k in (0, 17, len(frames.time) - 1):
        row = rows.iloc[int(np.argmin(np.abs(rows["time"] - frames.time[k])))]
        assert row["time"] == frames.time[k]
        for q, quad in enumerate(frames.quads):
            assert frames.positions[k, q] == pytest.approx([row[f"{quad}_plant.{a}"] for a in "xyz"], abs=0)
    # follower 2 evades from 3.713 s (summary.json): drawn so at 4 and 5 s, not at 3 s, nobody else
    f2 = frames.index("follower2")
    at = {t: int(np.argmin(np.abs(frames.time - t))) for t in (3.0, 4.0, 5.0)}
    assert [bool(frames.active[at[t], f2]) for t in (3.0, 4.0, 5.0)] == [False, True, True]
    assert not frames.active[:, [frames.index("leader"), frames.index("follower1")]].any()
    assert frames.supervision["follower2"]["d_star"] == 1.5


def test_npy_and_streamed_csv_give_the_same_frames(example, monkeypatch):
    from_npy = animation_frames(example["example2", "npy"], fps=7, speed=1.3)
    whole = animation_frames(example["example2", "csv"], fps=7, speed=1.3)
    monkeypatch.setattr(flight, "CHUNK_ROWS", 7)       # frames resolved across many block boundaries
    streamed = animation_frames(example["example2", "csv"], fps=7, speed=1.3)
    for other in (whole, streamed):
        assert np.array_equal(from_npy.time, other.time)
        assert np.array_equal(from_npy.positions, other.positions)
        assert np.array_equal(from_npy.active, other.active)


@pytest.mark.parametrize("view", ["top", "3d"])
def test_the_mp4_reads_back_with_its_frames_size_and_rate(example, tmp_path, view):
    out = tmp_path / "flight.mp4"
    seen = []
    animate(example["example2", "npy"], out=out, fps=4, speed=2.0, view=view, dpi=40, progress=seen.append)
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8) for f in reader]
    assert meta["size"] == (320, 320) and meta["fps"] == 4
    assert len(frames) == len(frame_times(0.0, STOP, 4, 2.0)) == 13
    assert all(len(f) == 320 * 320 * 3 for f in frames)
    assert frames[0].std() > 10 and not np.array_equal(frames[0], frames[-1])   # drawn, and moving
    assert seen[-1] == 1.0 and len(seen) == 13
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST, "flight.mp4"]      # nothing staged left
    assert read_manifest(tmp_path)["flight.mp4"]["options"] == {"fps": 4, "speed": 2.0, "view": view, "dpi": 40}


def test_the_gif_has_a_frame_per_time_and_the_frame_duration(example, tmp_path):
    out = tmp_path / "flight.gif"
    animate(example["example1", "csv"], out=out, fps=2, speed=3.0, dpi=30)
    with Image.open(out) as gif:
        assert gif.n_frames == len(frame_times(0.0, STOP, 2, 3.0)) == 5
        assert gif.size == (240, 240)
        assert gif.info["duration"] == 500


def test_cli_writes_the_default_file_and_names_bad_input(example, tmp_path, capsys):
    folder = tmp_path / "copy"
    folder.mkdir()
    for name in ("results.csv", "summary.json"):
        (folder / name).write_bytes((example["example1", "csv"] / name).read_bytes())
    assert cli_main(["animate", str(folder), "--fps", "1", "--speed", "6", "--dpi", "20"]) == 0
    assert (folder / "flight.mp4").stat().st_size > 0
    for args, words in ((["--out", str(tmp_path / "f.avi")], ["f.avi", ".mp4 or .gif"]),
                        (["--fps", "0"], ["--fps", "positive"]),
                        (["--speed", "-1"], ["--speed", "positive"]),
                        (["--dpi", "25"], ["--dpi", "multiple of 16"])):
        capsys.readouterr()
        assert cli_main(["animate", str(folder), *args]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    (folder / "results.csv").unlink()
    assert cli_main(["animate", str(folder)]) == 2
    assert "no results.csv" in capsys.readouterr().err
    assert cli_main(["animate", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err


@pytest.mark.parametrize("rows, coarse", [(1, 4), (2, 1), (1000, 16), (20001, 64)])
def test_nearest_rows_of_a_mapped_column_are_the_nearest(rows, coarse):
    rng = np.random.default_rng(rows)
    time = np.cumsum(rng.uniform(0.001, 0.02, rows))
    targets = np.sort(rng.uniform(time[0] - 1.0, time[-1] + 1.0, 500))
    chosen = flight._nearest_mapped(time, targets, coarse=coarse)
    best = np.abs(time[None, :] - targets[:, None]).min(axis=1)
    assert np.array_equal(np.abs(time[chosen] - targets), best)


def test_the_time_span_of_a_csv_whose_rows_are_longer_than_the_tail_read(tmp_path):
    path = tmp_path / "results.csv"
    columns = [f"q{k}_plant.x" for k in range(6000)]             # rows of about 100 kB
    row = ",".join(["0.123456789012345"] * len(columns))
    path.write_text('"time",' + ",".join(f'"{c}"' for c in columns) + f"\n0.0,{row}\n0.5,{row}\n1.25,{row}\n")
    assert flight.time_span(path) == (0.0, 1.25)


# --- bad input: one line naming the option or file and its limit, nothing replaced ---------------

@pytest.fixture
def good_video(example, tmp_path):
    """A copy of Example 1's results folder holding a good flight.mp4 that quadfmi animate wrote."""
    folder = tmp_path / "copy"
    folder.mkdir()
    for name in ("results.csv", "summary.json"):
        (folder / name).write_bytes((example["example1", "csv"] / name).read_bytes())
    animate(folder, fps=2, speed=3.0, dpi=20)
    return folder, (folder / "flight.mp4").read_bytes()


def assert_refused(code, err, folder, video, *words):
    """Exit 2, one line holding ``words``, the good video as it was and nothing staged left."""
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and all(w in err for w in words), err
    assert (folder / "flight.mp4").read_bytes() == video
    assert not [p.name for p in folder.iterdir() if ".partial-" in p.name]


@pytest.mark.parametrize("args, words", [
    (["--fps", "1e-6"], ["--fps 1e-06", "from 1 to 120"]),             # no frame at all in a second
    (["--fps", "1e6"], ["--fps 1e+06", "from 1 to 120"]),
    (["--speed", "1e-9"], ["--speed 1e-09", "1.2e+11 frames", "at most 100,000"]),  # 298 GiB of times once
    (["--speed", "0.001"], ["--speed 0.001", "1.2e+05 frames", "at most 100,000"]),
    (["--dpi", "0"], ["--dpi 0", "from 20 to 300"]),
    (["--dpi", "1000"], ["--dpi 1000", "from 20 to 300"]),
    (["--out", "{folder}/summary.json/flight.gif"], ["summary.json is not a folder"]),
    (["--out", "{folder}/flight.gif", "--fps", "40", "--dpi", "300"], ["241 frames", "2400 x 2400", "at most 166"]),
])
def test_bad_options_are_refused_before_drawing(good_video, capsys, monkeypatch, args, words):
    folder, video = good_video
    from quadfmi.views import animate as module

    monkeypatch.setattr(module, "_figure", lambda *a: pytest.fail("drew frames"))
    code = cli_main(["animate", str(folder), *(a.format(folder=folder) for a in args)])
    assert_refused(code, capsys.readouterr().err, folder, video, *words)


@pytest.mark.parametrize("out", ["flight.mp4", "flight.gif"])
def test_a_full_disk_is_one_line_and_the_good_video_stays(good_video, out):
    """A file-size limit of 8 kB (as a full disk: ffmpeg is killed, Pillow gets EFBIG) over the
    good video: MP4's staged file does not read back, the GIF's write fails; neither replaces it."""
    folder, video = good_video
    script = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (8000, 8000)); "
              "from quadfmi.cli import main; sys.exit(main(sys.argv[1:]))")
    done = subprocess.run([sys.executable, "-c", script, "animate", str(folder), "--out", str(folder / out),
                           "--fps", "10", "--dpi", "40"], capture_output=True, text=True, timeout=300)
    words = ["does not read back", "nothing was replaced"] if out.endswith("mp4") else ["File too large"]
    assert_refused(done.returncode, done.stderr, folder, video, f"--out {folder / out}", *words)
    assert done.stdout == ""
    assert not (folder / "flight.gif").exists()


def test_a_missing_folder_of_out_is_created(good_video, tmp_path):
    folder, _ = good_video
    out = tmp_path / "new" / "deeper" / "flight.gif"
    assert animate(folder, out=out, fps=1, speed=6.0, dpi=20) == out
    with Image.open(out) as gif:
        assert gif.n_frames == 2


def _set_cell(rows, row, column, text):
    """``rows[row]``'s cell of the CSV column ``column`` set to ``text``."""
    cells = rows[row].split(",")
    cells[rows[0].split(",").index(f'"{column}"')] = text
    rows[row] = ",".join(cells)


@pytest.mark.parametrize("edit, words", [
    (lambda s, r: s["supervisors"][1].pop("activations"), ["summary.json", "supervisors[1] has no activations"]),
    (lambda s, r: s.update(output_interval=0), ["summary.json", "output_interval is 0"]),
    (lambda s, r: s.update(supervision={"follower2": {"method": 0}}), ["summary.json", "'follower2' has no d_star"]),
    (lambda s, r: s.update(closest_by_time={"time": [0.0], "distance": ["near"], "a": ["leader"], "b": ["follower1"]}),
     ["summary.json", "closest_by_time's distance is not a list (number or null each)"]),
    (lambda s, r: s.update(closest_by_time={"time": [0.0, 0.1], "distance": [0.5], "a": ["leader"], "b": [None]}),
     ["summary.json", "closest_by_time's lists differ in length"]),
    (lambda s, r: _set_cell(r, 301, "follower1_plant.x", "nan"), ["results.csv", "follower1_plant.x is nan", "t = 3.0 s"]),
    (lambda s, r: _set_cell(r, 1, "leader_plant.y", "inf"), ["results.csv", "leader_plant.y is inf", "t = 0.0 s"]),
])
def test_a_broken_results_folder_is_one_line_for_the_report_and_the_animation(example, tmp_path, capsys, edit,
                                                                               words):
    import json

    from quadfmi.errors import UserError
    from quadfmi.views.report import write_report

    source = example["example1", "csv"]
    summary = json.loads((source / "summary.json").read_text())
    rows = (source / "results.csv").read_text().splitlines()
    edit(summary, rows)
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "results.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(UserError) as refused:
        write_report(folder)
    assert all(w in str(refused.value) for w in words) and "\n" not in str(refused.value), refused.value
    assert cli_main(["animate", str(folder), "--fps", "10", "--dpi", "20"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and all(w in err for w in words), err
    assert sorted(p.name for p in folder.iterdir()) == ["results.csv", "summary.json"]


def test_the_age_aware_filter_is_drawn_with_its_d_s(artefacts, tmp_path):
    """Method 2 (the age-aware barrier filter) keeps d_s as method 1 does: its circle and its line
    are d_s, not the paper's d* (the views drew it as the paper's rule)."""
    from quadfmi.views.animate import _circles

    out = tmp_path / "agecbf"
    run_formation(artefacts["arrowhead-radio.ssp"], parameter_set="agecbf-20ms", stop_time=0.05, out_dir=out,
                  figures=False, report=False)
    frames = flight.read_flight(out, np.array([0.0, 0.05]))
    methods = {quad: s["method"] for quad, s in frames.supervision.items()}
    assert methods and set(methods.values()) == {2}, methods
    circles = _circles(frames)
    assert circles and all(kind == "d_s" and radius == frames.supervision[frames.quads[i]]["d_s"]
                           for i, radius, _, kind in circles), circles
