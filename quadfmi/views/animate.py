"""`quadfmi animate`: a results folder as a moving picture (MP4 through imageio-ffmpeg, GIF through Pillow).

Each frame shows the quads at one time, with short trails (thick where the quad's supervisor is
active: evading), a circle of radius ``d*`` around every watching quad (``d_s`` too for the
barrier filters, methods 1 and 2; red while it evades, dotted grey if its supervisor is off), the time on
screen, and below a distance panel with a moving cursor: every pair for small formations, the
closest pair and the closest watched pair above :data:`quadfmi.formation.summary.MANY_QUADS` quads.

The frames are the run sampled at ``speed / fps`` intervals of simulated time, each the recorded
row nearest to its time (:func:`animation_frames` returns exactly what is drawn, for tests and
other tools); the distance panel uses up to :data:`PANEL_SAMPLES` samples. The results file is
never read whole (:mod:`quadfmi.views.flight`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from quadfmi.errors import UserError
from quadfmi.formation.summary import COLLISION_DISTANCE, MANY_QUADS, closest_pairs
from quadfmi.views.flight import (Flight, box_aspect, pair_distances, pairs_of, quad_colours, read_flight,
                                  results_file, row_count, time_span, watched_pairs_of)

#: Output formats by suffix.
VIDEO_FORMATS = (".mp4", ".gif")
#: Length of the trails behind the quads (s of simulated time).
TRAIL_SECONDS = 2.0
#: Samples of the distance panel's curves.
PANEL_SAMPLES = 2000
#: A GIF is held in memory until written, one byte per pixel and frame: at most this many bytes
#: (1500 frames at the default 100 dpi); longer ones go to MP4.
MAX_GIF_BYTES = 1500 * 800 * 800
#: The frame rates a video may have (frames per second).
FPS_RANGE = (1.0, 120.0)
#: The resolutions a frame may have (dots per inch of its 8 x 8 inches).
DPI_RANGE = (20, 300)
#: The most frames a video may have: 100,000 frames, 83 min at 20 fps, drawn in about half an hour.
MAX_FRAMES = 100_000
#: Colour of a supervisor while it evades.
EVADING = "red"


def frame_times(start: float, stop: float, fps: float, speed: float) -> np.ndarray:
    """The simulated time of each frame: ``start, start + speed/fps, ...`` up to ``stop``.

    The video lasts ``len(frame_times) / fps`` seconds, ``(stop - start) / speed`` up to a frame.
    ``fps`` must lie in :data:`FPS_RANGE`, and the video have at most :data:`MAX_FRAMES` frames.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise UserError(f"--fps {fps}: must be a positive number of frames per second")
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise UserError(f"--fps {fps:g}: must be from {FPS_RANGE[0]:g} to {FPS_RANGE[1]:g} frames per second")
    if not (np.isfinite(speed) and speed > 0):
        raise UserError(f"--speed {speed}: must be a positive factor of simulated per real time")
    interval = speed / fps
    count = np.floor((stop - start) / interval + 1e-9) + 1
    if count > MAX_FRAMES:
        raise UserError(f"--fps {fps:g} --speed {speed:g}: {count:.3g} frames for {stop - start:g} s of flight, "
                        f"a video has at most {MAX_FRAMES:,} (lower --fps or raise --speed)")
    return start + interval * np.arange(int(count))


def _read(folder, fps: float, speed: float) -> tuple[Flight, Flight]:
    """The frames and the distance panel's samples, read in one pass over the results."""
    start, stop = time_span(results_file(folder))
    frames = frame_times(start, stop, fps, speed)
    panel = np.linspace(start, stop, row_count(folder, PANEL_SAMPLES))
    flight = read_flight(folder, np.concatenate([frames, panel]))
    return flight.take(slice(0, len(frames))), flight.take(slice(len(frames), None))


def animation_frames(folder: Path | str, fps: float = 20.0, speed: float = 1.0) -> Flight:
    """What each frame of :func:`animate` draws: the run sampled at :func:`frame_times`.

    Returns
    -------
    quadfmi.views.flight.Flight
        ``time[k]``, ``positions[k]``, ``active[k]`` are frame ``k``'s time on screen, quad
        markers and evading flags.
    """
    return _read(folder, fps, speed)[0]


def _panel_curves(panel: Flight) -> list[tuple[str, np.ndarray]]:
    """``(label, distances)`` of the distance panel: every pair, or the closest pairs."""
    pairs = pairs_of(panel)
    if len(panel.quads) <= MANY_QUADS:
        d = pair_distances(panel.positions, pairs)
        return [(f"d({panel.quads[a]}, {panel.quads[b]})", d[:, k]) for k, (a, b) in enumerate(pairs)]
    result = panel.as_result()
    curves = [("closest pair", closest_pairs(result)["distance"])]
    watched = watched_pairs_of(panel)
    if watched:
        curves.append(("closest watched pair", closest_pairs(result, watched)["distance"]))
    return curves


def _draw_panel(ax, panel: Flight, frames: Flight):
    """The distance panel; returns the cursor and the markers of the current distances."""
    curves = _panel_curves(panel)
    for label, d in curves:
        ax.plot(panel.time, d, linewidth=1.0, label=label)
    sup = panel.supervision.values()
    for value in sorted({s["d_star"] for s in sup if s["method"] == 0}):
        ax.axhline(value, color="k", linestyle="--", linewidth=0.8, label=f"d* = {value:g} m")
    for value in sorted({s["d_s"] for s in sup if s["method"] != 0}):
        ax.axhline(value, color="k", linestyle="-.", linewidth=0.8, label=f"d_s = {value:g} m")
    ax.axhline(COLLISION_DISTANCE, color=EVADING, linestyle=":", linewidth=0.8,
               label=f"collision < {COLLISION_DISTANCE:g} m")
    cursor = ax.axvline(frames.time[0], color="0.3", linewidth=1.0)
    dots = ax.scatter([], [], s=12, color="k", zorder=3)
    ax.set_xlim(panel.time[0], panel.time[-1])
    # the distances that matter are near d* and d_s: the axis stops at 3 times the largest radius
    radii = [s["d_star"] if s["method"] == 0 else s["d_s"] for s in sup]
    top = max([float(np.nanmax(c[1])) * 1.05 for c in curves] + [1.0])
    ax.set_ylim(0.0, min(top, max(3.0 * max(radii, default=0.0), 5.0)))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="x-small", ncols=3 if len(curves) > 3 else 2)
    return cursor, dots, [c[1] for c in curves], panel.time


def _circles(flight: Flight) -> list[tuple[int, float, str, str]]:
    """``(quad index, radius, linestyle, kind)`` of every circle drawn around a watching quad."""
    out = []
    for quad, s in flight.supervision.items():
        if quad in flight.quads:
            style = "--" if s["enabled"] else ":"
            radius, kind = (s["d_s"], "d_s") if s["method"] != 0 else (s["d_star"], "d*")
            out.append((flight.index(quad), radius, style if s["method"] == 0 else "-.", kind))
    return out


def _limits(frames: Flight, circles) -> np.ndarray:
    """``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` holding every frame's quads and circles."""
    margin = max([r for _, r, _, _ in circles] + [0.5])
    low = np.nanmin(frames.positions, axis=(0, 1)) - margin
    high = np.nanmax(frames.positions, axis=(0, 1)) + margin
    return np.array([low, high])


def _set_trails(collection, active: np.ndarray, points: np.ndarray, colours: np.ndarray, width: float) -> None:
    """Each quad's trail (``points``: quads x samples x 2 or 3) as one line of ``collection``,
    and over them the evading stretches (``active``: samples x quads) of the quads that evaded
    along their trail, thick (NaN breaks a line)."""
    on = active.T
    evaded = np.flatnonzero(on.any(axis=1))
    evading = np.where(on[evaded, :, None], points[evaded], np.nan)
    collection.set_segments(list(points) + list(evading))
    collection.set_color(np.concatenate([colours, colours[evaded]]))
    collection.set_linewidths([width] * len(points) + [3.5] * len(evaded))


class _TopView:
    """The x-y view: trails (a LineCollection), markers (a scatter), circles (EllipseCollection)."""

    def __init__(self, ax, frames: Flight, colours):
        from matplotlib.collections import EllipseCollection, LineCollection

        self.frames, self.colours = frames, np.array(colours)
        self.circles = _circles(frames)
        if frames.reference is not None:
            ax.plot(frames.reference[:, 0], frames.reference[:, 1], ":", color="0.7", linewidth=0.8,
                    label="leader path")
        self.trails = ax.add_collection(LineCollection([], linewidths=1.2))
        self.markers = ax.scatter(*frames.positions[0, :, :2].T, s=30, c=self.colours, zorder=4,
                                  edgecolors="k", linewidths=0.5)
        radii = np.array([2.0 * r for _, r, _, _ in self.circles])
        self.rings = ax.add_collection(EllipseCollection(
            radii, radii, np.zeros(len(radii)), units="xy", offsets=np.zeros((len(radii), 2)),
            offset_transform=ax.transData, facecolors="none", edgecolors="0.5", linewidths=0.9,
            linestyles=[style for _, _, style, _ in self.circles] or "solid"))
        self.artists = [self.trails, self.markers, self.rings]
        low, high = _limits(frames, self.circles)
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)

    def update(self, k: int) -> None:
        f = self.frames
        j = int(np.searchsorted(f.time, f.time[k] - TRAIL_SECONDS))
        points = f.positions[j:k + 1, :, :2].transpose(1, 0, 2)            # quads x samples x 2
        # one polyline per quad, and over it one of its evading stretches (NaN breaks the line)
        _set_trails(self.trails, f.active[j:k + 1], points, self.colours, 1.2)
        self.markers.set_offsets(f.positions[k, :, :2])
        self.markers.set_edgecolors([EVADING if a else "k" for a in f.active[k]])
        self.markers.set_linewidths(np.where(f.active[k], 2.0, 0.5))
        if self.circles:
            index = [i for i, _, _, _ in self.circles]
            self.rings.set_offsets(f.positions[k, index, :2])
            self.rings.set_edgecolors([EVADING if f.active[k, i] else "0.5" for i in index])


class _View3D:
    """The 3-D view as collections, drawn at once whatever the number of quads: the trails and
    their thick evading stretches (a Line3DCollection), the markers (one 3-D scatter), the circles
    as rings (a Line3DCollection)."""

    RING = np.linspace(0.0, 2.0 * np.pi, 49)

    def __init__(self, ax, frames: Flight, colours):
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        self.frames, self.colours = frames, np.array(colours)
        self.circles = _circles(frames)
        self.trails = ax.add_collection3d(Line3DCollection([], linewidths=1.0), autolim=False)
        self.markers = ax.scatter(*frames.positions[0].T, s=25, c=self.colours, edgecolors="k", linewidths=0.5,
                                  depthshade=False)
        styles = [style for _, _, style, _ in self.circles]
        self.rings = ax.add_collection3d(Line3DCollection([], colors="0.5", linewidths=0.8, linestyles=styles or "solid"),
                                         autolim=False)
        self.artists = [self.trails, self.rings, self.markers]
        low, high = _limits(frames, self.circles)
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_zlim(low[2], high[2])
        ax.set_box_aspect(box_aspect(np.array([[low, high]])), zoom=1.25)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")

    def update(self, k: int) -> None:
        f = self.frames
        j = int(np.searchsorted(f.time, f.time[k] - TRAIL_SECONDS))
        points = f.positions[j:k + 1].transpose(1, 0, 2)                     # quads x samples x 3
        _set_trails(self.trails, f.active[j:k + 1], points, self.colours, 1.0)
        self.markers._offsets3d = tuple(f.positions[k].T)
        self.markers.set_edgecolors([EVADING if a else "k" for a in f.active[k]])
        if self.circles:
            index = [i for i, _, _, _ in self.circles]
            radii = np.array([r for _, r, _, _ in self.circles])[:, None]
            centres = f.positions[k, index]
            self.rings.set_segments(np.stack([centres[:, None, 0] + radii * np.cos(self.RING),
                                              centres[:, None, 1] + radii * np.sin(self.RING),
                                              np.repeat(centres[:, None, 2], len(self.RING), axis=1)], axis=2))
            self.rings.set_color([EVADING if f.active[k, i] else "0.5" for i in index])
        for artist in self.artists:        # blitting draws them without the axes: project them here
            artist.do_3d_projection()


def _title(summary: dict, n: int) -> str:
    system = summary.get("system") or (Path(summary["ssp"]).stem if summary.get("ssp") else "flight")
    label = f" [{summary['parameter_set']}]" if summary.get("parameter_set") else ""
    return f"{system}{label}: {n} quads"


def _figure(frames: Flight, panel: Flight, view: str, dpi: int):
    """The figure, its view, the panel's artists and the time text."""
    from quadfmi.views import plots  # noqa: F401  (matplotlib on its Agg backend)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 8), dpi=dpi)
    colours = quad_colours(len(frames.quads))
    if view == "3d":
        main = _View3D(fig.add_axes((0.02, 0.33, 0.96, 0.6), projection="3d"), frames, colours)
    else:
        main = _TopView(fig.add_axes((0.1, 0.36, 0.85, 0.57)), frames, colours)
    panel_ax = fig.add_axes((0.1, 0.06, 0.85, 0.22))
    cursor, dots, curves, panel_time = _draw_panel(panel_ax, panel, frames)
    fig.suptitle(_title(frames.summary, len(frames.quads)), fontsize="medium", y=0.99)
    clock = fig.text(0.02, 0.975, "", fontsize="large", family="monospace", va="top")
    if len(frames.quads) <= MANY_QUADS:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], marker="o", linestyle="", color=c, markeredgecolor="k", label=q)
                   for q, c in zip(frames.quads, colours)]
        fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.965), fontsize="small",
                   ncols=len(handles), frameon=False)

    # blitting: the axes, labels and legends drawn once, only the moving artists on every frame
    moving = main.artists + [cursor, dots, clock]
    for artist in moving:
        artist.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def draw(k: int) -> np.ndarray:
        t = frames.time[k]
        main.update(k)
        cursor.set_xdata([t, t])
        dots.set_offsets(np.column_stack([np.full(len(curves), t),
                                          [np.interp(t, panel_time, c) for c in curves]]))
        clock.set_text(f"t = {t:6.2f} s")
        fig.canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        return np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()

    return fig, draw


def _write_mp4(path: Path, frames, size, fps: float) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(os.fspath(path), size, fps=fps, codec="libx264", quality=6,
                                         macro_block_size=16, ffmpeg_log_level="error")
    writer.send(None)
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()


def _write_gif(path: Path, frames, size, fps: float) -> None:
    from PIL import Image

    # fast octree keeps the quads' colours apart (median cut at 64 merged blue into green)
    images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.FASTOCTREE,
                                          dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=round(1000.0 / fps), loop=0, disposal=1)


def _check_options(out: Path, view: str, dpi) -> None:
    """The output's format, the view and the resolution, before anything is read."""
    if out.suffix.lower() not in VIDEO_FORMATS:
        raise UserError(f"--out {out}: use a .mp4 or .gif file")
    if view not in ("top", "3d"):
        raise UserError(f"--view {view!r}: use top or 3d")
    if not (isinstance(dpi, (int, np.integer)) and DPI_RANGE[0] <= dpi <= DPI_RANGE[1]):
        raise UserError(f"--dpi {dpi}: must be a whole number from {DPI_RANGE[0]} to {DPI_RANGE[1]} "
                        f"(a frame of 8 x 8 inches)")
    if out.suffix.lower() == ".mp4" and (8 * dpi) % 16:
        raise UserError(f"--dpi {dpi}: an MP4 frame of 8 x {dpi} pixels must be a multiple of 16 (use an even dpi)")


def _check_gif_memory(out: Path, frames: int, dpi: int) -> None:
    pixels = (8 * dpi) ** 2
    if out.suffix.lower() == ".gif" and frames * pixels > MAX_GIF_BYTES:
        raise UserError(f"--out {out}: {frames} frames of {8 * dpi} x {8 * dpi} pixels, a GIF of that size holds "
                        f"at most {MAX_GIF_BYTES // pixels} (kept in memory until written: at most "
                        f"{MAX_GIF_BYTES / 1e6:.0f} MB; lower --fps or --dpi, raise --speed, or write an .mp4)")


def _video_check(out: Path, frames: int, size):
    """A check of the staged video: it reads back with ``frames`` frames of ``size`` pixels."""
    def check(staged: Path) -> None:
        try:
            if out.suffix.lower() == ".gif":
                from PIL import Image

                with Image.open(staged) as gif:
                    found, found_size = gif.n_frames, gif.size
            else:
                import imageio_ffmpeg

                reader = imageio_ffmpeg.read_frames(str(staged))
                found_size = tuple(next(reader)["size"])
                reader.close()
                found = imageio_ffmpeg.count_frames_and_secs(str(staged))[0]     # stream copied, not decoded
        except (OSError, RuntimeError, ValueError, StopIteration) as exc:
            reason = (str(exc).splitlines() or [type(exc).__name__])[0].split(". ")[0].replace(str(staged), "it")
            raise UserError(f"--out {out}: the video written ({staged.stat().st_size} bytes) does not read back "
                            f"({reason}); nothing was replaced") from None
        if (found, tuple(found_size)) != (frames, tuple(size)):
            raise UserError(f"--out {out}: the video written reads back with {found} frames of {found_size}, "
                            f"not {frames} of {tuple(size)}; nothing was replaced")
    return check


def animate(folder: Path | str, out: Path | str | None = None, fps: float = 20.0, speed: float = 1.0,
            view: str = "top", dpi: int = 100, progress=None) -> Path:
    """Write the animation of a results folder; return its path.

    Every option is checked before a frame is drawn (:data:`FPS_RANGE`, :data:`DPI_RANGE`,
    :data:`MAX_FRAMES`, :data:`MAX_GIF_BYTES`), and ``out`` too: a file that exists is replaced
    only if quadfmi wrote it (:func:`quadfmi.output.check_replaceable_file`). The video is written
    beside ``out``, read back (its frame count and size) and only then renamed onto it, and
    recorded, with the options, in the folder's manifest (:mod:`quadfmi.output`): a rerun of
    ``quadfmi run`` over a results folder redraws it. A failure (a full disk, a video that does
    not read back) is one :class:`~quadfmi.errors.UserError` and leaves ``out`` as it was.

    Parameters
    ----------
    folder : path
        A results folder (``results.csv`` or ``results.npy``, and ``summary.json`` if there is one).
    out : path, optional
        ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (Pillow); default ``<folder>/flight.mp4``.
    fps : float
        Frames per second of the video.
    speed : float
        Simulated seconds per second of video (2: twice as fast as the flight).
    view : {"top", "3d"}
        The x-y plane seen from above, or a 3-D view.
    dpi : int
        The frame is 8 x 8 inches: ``8 dpi`` pixels square (a multiple of 16 for MP4).
    progress : callable, optional
        Called with the fraction of frames drawn.
    """
    from quadfmi.output import check_replaceable_file, staged_file
    from quadfmi.views import plots

    results_file(folder)                        # a results folder, before anything else
    out = Path(out) if out is not None else Path(folder) / "flight.mp4"
    _check_options(out, view, dpi)
    check_replaceable_file(out)
    frames, panel = _read(folder, fps, speed)
    _check_gif_memory(out, len(frames.time), dpi)
    fig, draw = _figure(frames, panel, view, dpi)
    size = fig.canvas.get_width_height()

    def drawn():
        for k in range(len(frames.time)):
            yield draw(k)
            if progress is not None:
                progress((k + 1) / len(frames.time))

    options = {"fps": fps, "speed": speed, "view": view, "dpi": int(dpi)}
    try:
        with staged_file(out, "quadfmi animate", check=_video_check(out, len(frames.time), size),
                         options=options) as staging:
            (_write_mp4 if out.suffix.lower() == ".mp4" else _write_gif)(staging, drawn(), size, fps)
    except OSError as exc:
        raise UserError(f"--out {out}: could not be written ({exc.strerror or str(exc).splitlines()[0]}); "
                        "nothing was replaced") from None
    finally:
        plots.close(fig)
    return out
