"""`quadfmi animate`: what each frame draws (the data, not the pixels), the frame count and
duration against --fps and --speed, and the MP4 and GIF files read back."""

import imageio_ffmpeg
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from quadfmi import flight
from quadfmi.animate import animate, animation_frames, frame_times
from quadfmi.cli import main as cli_main
from quadfmi.run import run_formation
from quadfmi.master.summary import COLLISION_DISTANCE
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
